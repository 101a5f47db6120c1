from glob import glob

from setuptools import find_packages, setup

package_name = "volley_perception"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="Volley cell maintainers",
    maintainer_email="volley@example.org",
    description="Puck perception of the volley cell: 250 Hz mocap emulator (mocap_tracker) and the puck state estimator.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "mocap_tracker = volley_perception.mocap_tracker_node:main",
        ],
    },
)
