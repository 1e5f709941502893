"""Design b2 moved to :mod:`quad_control.designs.b2`; this name re-exports it for the benches that still
import it (bench/tracking.py, bench/peer_rotorpy.py, bench/estimation.py)."""
from .designs.b2 import POSITION_PARAMS, PositionControllerRD3  # noqa: F401
