from glob import glob

from setuptools import find_packages, setup

package_name = "volley_bringup"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
        ("share/" + package_name + "/launch", glob("launch/*.launch.py")),
        ("share/" + package_name + "/foxglove", glob("foxglove/*.json")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="Volley cell maintainers",
    maintainer_email="volley@example.org",
    description="Cell orchestration: the volley command, parameter YAML and launch file of the volley cell.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "volley = volley_bringup.cli:main",
            "bag_recorder = volley_bringup.bag_recorder_node:main",
            "bag_player = volley_bringup.bag_player_node:main",
            "cell_markers = volley_bringup.cell_markers_node:main",
            "component_container = volley_bringup.container:main",
        ],
        # the ros_graph fixture for topic-level tests in any folder (volley_bringup.testing)
        "pytest11": ["volley_graph = volley_bringup.testing"],
    },
)
