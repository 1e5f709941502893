"""Reference models, limits, pseudo-control hedging and trajectory sources (thesis §2.2.2-2.2.3, §6.3).

Pure Python (no rclpy). World NED, SI units. Public API:

* :class:`ReferenceModel4`, :data:`REFERENCE_PARAMS` - 4th-order position + heading reference (§6.3.2).
* :class:`FirstOrderReference`, :class:`SecondOrderReference`, :class:`NaiveSecondOrderReference` (§2.2.2, §6.3.1).
* trajectory sources and :func:`check_limits` (:mod:`quad_reference.trajectories`, :mod:`quad_reference.min_snap`).
"""
from .low_order import FirstOrderReference, NaiveSecondOrderReference, SecondOrderReference
from .reference_model4 import REFERENCE_PARAMS, ReferenceModel4

__all__ = ["REFERENCE_PARAMS", "ReferenceModel4", "FirstOrderReference", "SecondOrderReference",
           "NaiveSecondOrderReference"]
