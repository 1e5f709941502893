"""ament_python package quad_mavlink: executables go to lib/quad_mavlink (see setup.cfg) for ros2 run."""
from setuptools import find_packages, setup

PKG = "quad_mavlink"
EXECUTABLES = {
    "mavlink_bridge": "quad_mavlink.bridge_node:main",
    "sim_vehicle": "quad_mavlink.sim_vehicle:main",
    "mavlink_test_responder": "quad_mavlink.responder_node:main",
}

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
    description="MAVLink bridge to a real vehicle, and the simulator as a MAVLink vehicle (sim_vehicle).",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={"console_scripts": [f"{k} = {v}" for k, v in EXECUTABLES.items()]},
)
