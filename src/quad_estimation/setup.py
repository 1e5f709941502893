"""ament_python package quad_estimation: executables go to lib/quad_estimation (see setup.cfg) for ros2 run."""
from setuptools import find_packages, setup

PKG = "quad_estimation"
EXECUTABLES = {"ahrs": "quad_estimation.ahrs_node:main",
               "position_observer": "quad_estimation.position_observer_node:main",
               "ekf": "quad_estimation.ekf_node:main"}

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
    description="AHRS, delayed-vision position observer and full-state EKF (thesis §4.2, §8).",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={"console_scripts": [f"{k} = {v}" for k, v in EXECUTABLES.items()]},
)
