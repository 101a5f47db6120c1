from setuptools import find_packages, setup

package_name = "volley_referee"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="Volley cell maintainers",
    maintainer_email="volley@example.org",
    description="The referee of the volley cell: contacts, rally rules, hit reports, torque audit; referee node.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "referee = volley_referee.referee_node:main",
        ],
    },
)
