"""ament_python package quad_control: executables go to lib/quad_control (see setup.cfg) for ros2 run."""
from setuptools import find_packages, setup

PKG = "quad_control"
EXECUTABLES = {"position_controller": "quad_control.position_controller_node:main",
               "rate_controller": "quad_control.rate_controller_node:main"}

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
    description="NDI / backstepping position and rate control, L1 augmentation, allocation (thesis ch. 5-7).",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={"console_scripts": [f"{k} = {v}" for k, v in EXECUTABLES.items()]},
)
