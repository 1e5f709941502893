"""ament_python package quad_sim: executables go to lib/quad_sim (see setup.cfg) for ros2 run."""
from setuptools import find_packages, setup

PKG = "quad_sim"
EXECUTABLES = {"simulator": "quad_sim.simulator_node:main"}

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
    description="High-fidelity quadrotor simulator (thesis §4.1) as a pure core and a ROS 2 node.",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={"console_scripts": [f"{k} = {v}" for k, v in EXECUTABLES.items()]},
)
