"""ament_python package quad_bringup: executables go to lib/quad_bringup (see setup.cfg) for ros2 run."""
from setuptools import find_packages, setup

PKG = "quad_bringup"
EXECUTABLES = {"container": "quad_bringup.container:main"}

setup(
    name=PKG,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PKG]),
        ("share/" + PKG, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    description="Bring-up without ROS 2 launch.",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={"console_scripts": [f"{k} = {v}" for k, v in EXECUTABLES.items()]},
)
