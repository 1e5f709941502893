"""quad_sim: pure-Python high-fidelity quadrotor simulator core (thesis §4.1).

No ROS here; the node (``*_node.py``) wraps :class:`quad_sim.simulator.Simulator`.
"""
from .parameter_mismatch import perturb_vehicle
from .sensors import BaroSample, GpsSample, ImuSample, MagSample, VisionSample
from .simulator import SIM_PARAMS, Simulator, SimState

__all__ = ["Simulator", "SimState", "SIM_PARAMS", "perturb_vehicle",
           "ImuSample", "VisionSample", "GpsSample", "BaroSample", "MagSample"]
