from glob import glob

from setuptools import find_packages, setup

package_name = "volley_planner"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
        ("share/" + package_name + "/motion_database", glob("motion_database/*")),
        ("share/" + package_name + "/motion_database_juggle", glob("motion_database_juggle/*")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="Volley cell maintainers",
    maintainer_email="volley@example.org",
    description="Pure numpy planning library of the volley cell (spline deformation, feasibility bounds, dynamics, motion database) and its nodes.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "build_motion_database = volley_planner.database.build_motion_database:main",
            "hit_strategy = volley_planner.hit_strategy_node:main",
            "deformation_planner = volley_planner.deformation_planner_node:main",
        ],
    },
)
