"""NDI / backstepping position and rate control, L1 augmentation, allocation (thesis ch. 5-7).

Default flight controller (design b2, thesis §6.1.2 + §7, the recommended baseline):

* :mod:`.gains` - every b2 gain from a few bandwidths (pole placement, TSS checks, stability margins of
  :mod:`.margins`), ``GAINS_PARAMS``; ``flight_gains`` is what both controller loops fly
* :mod:`.designs` - the position designs and their one registry; ``designs.b2`` is the RD3 NDI position
  loop -> MODE_RATES command, ``POSITION_PARAMS``
* :mod:`.heading` - PI yaw rate (6.28) / exact NDI heading (6.30 corrected), ``HEADING_PARAMS``
* :mod:`.rate_rd1` - RD1 NDI rate loop (6.22-6.24, 5.7) + L1 + allocation, ``RATE_PARAMS``
* :mod:`.l1_rate` - L1 augmentation of the rate loop (7.1-7.9), ``L1_PARAMS``
* :mod:`.allocation` - inverse mixing with priorities (5.1-5.4), ``ALLOCATION_PARAMS``
* :mod:`.supervisor` - arming, stale/NaN inputs, fallback, rotor sanitizing, ``SUPERVISOR_PARAMS``

:data:`CONTROL_PARAMS` maps each block to its parameter specs (the nodes declare them with a
prefix, e.g. ``rate.rate_limit_dps``). The alternative designs (b1, a, g1, g2, h) and their
registry live in :mod:`.designs`. The flight core's control side: :mod:`.inner_loop` (``InnerLoop``),
:mod:`.position_loop` (``PositionLoop``) and :mod:`.outer_loop` (``OuterLoop``).
"""
from .allocation import ALLOCATION_PARAMS
from .gains import GAINS_PARAMS
from .heading import HEADING_PARAMS
from .l1_rate import L1_BLOCK_PARAMS, L1_PARAMS
from .designs.b2 import POSITION_PARAMS
from .rate_rd1 import RATE_PARAMS
from .supervisor import SUPERVISOR_PARAMS

CONTROL_PARAMS = {
    "gains": GAINS_PARAMS,
    "position": POSITION_PARAMS,
    "heading": HEADING_PARAMS,
    "rate": RATE_PARAMS,
    "l1": L1_BLOCK_PARAMS,       # K_sp and C(s)'s bandwidth are the gains block's (gains.l1_ksp, l1_omega_c)
    "allocation": ALLOCATION_PARAMS,
    "supervisor": SUPERVISOR_PARAMS,
}

__all__ = ["CONTROL_PARAMS", "GAINS_PARAMS", "POSITION_PARAMS", "HEADING_PARAMS", "RATE_PARAMS", "L1_PARAMS",
           "ALLOCATION_PARAMS", "SUPERVISOR_PARAMS"]
