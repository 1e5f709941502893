"""ament_python package quad_reference: executables go to lib/quad_reference (see setup.cfg) for ros2 run."""
from setuptools import find_packages, setup

PKG = "quad_reference"
EXECUTABLES = {"reference_model": "quad_reference.reference_node:main"}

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
    description="4th-order position reference model with nonlinear limits and trajectories (thesis §6.3).",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={"console_scripts": [f"{k} = {v}" for k, v in EXECUTABLES.items()]},
)
