"""ament_python package quad_common: executables go to lib/quad_common (see setup.cfg) for ros2 run."""
from setuptools import find_packages, setup

PKG = "quad_common"
EXECUTABLES = {}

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
    description="Shared foundations: rotations, frames, parameters, vehicle model, time, node base.",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={"console_scripts": [f"{k} = {v}" for k, v in EXECUTABLES.items()]},
)
