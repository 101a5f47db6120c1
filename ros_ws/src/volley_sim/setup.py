from glob import glob

from setuptools import find_packages, setup

package_name = "volley_sim"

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
    description="MuJoCo air-table simulation of the volley cell: air_table_sim node.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "air_table_sim = volley_sim.air_table_sim_node:main",
            "puck_thrower = volley_sim.puck_thrower_node:main",
        ],
    },
)
