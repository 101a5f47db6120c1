from glob import glob

from setuptools import find_packages, setup

package_name = "volley_description"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
        ("share/" + package_name + "/mjcf", glob("mjcf/*.xml")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="Volley cell maintainers",
    maintainer_email="volley@example.org",
    description="The volley cell: MJCF model generated from config/cell.yaml, Pinocchio arm models from the same source.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "calibrate_restitution = volley_description.calibrate_restitution:main",
            "write_mjcf = volley_description.mjcf:main",
        ],
    },
)
