"""NDI / backstepping position and rate control, L1 augmentation, allocation (thesis ch. 5-7).

Default flight controller (design b2, thesis §6.1.2 + §7, the recommended baseline):

* :mod:`.gains` - every b2 gain from a few bandwidths (pole placement, TSS checks, stability margins of
  :mod:`.margins`), ``GAINS_SPECS``; ``flight_gains`` is what both controller loops fly
* :mod:`.designs` - the position designs and their one registry; ``designs.b2`` is the RD3 NDI position
  loop -> MODE_RATES command, ``POSITION_SPECS``
* :mod:`.heading` - PI yaw rate (6.28) / exact NDI heading (6.30 corrected), ``HEADING_SPECS``
* :mod:`.rate_rd1` - RD1 NDI rate loop (6.22-6.24, 5.7) + L1 + allocation, ``RATE_SPECS``
* :mod:`.l1_rate` - L1 augmentation of the rate loop (7.1-7.9), ``L1_SPECS``
* :mod:`.allocation` - inverse mixing with priorities (5.1-5.4), ``ALLOCATION_SPECS``
* :mod:`.supervisor` - arming, stale/NaN inputs, fallback, rotor sanitizing, ``SUPERVISOR_SPECS``

:data:`CONTROL_SPECS` maps each block to its parameter specs (the nodes declare them with a
prefix, e.g. ``rate.rate_limit_dps``). The alternative designs (b1, a, g1, g2, h) and their
registry live in :mod:`.designs`. The flight core's control side: :mod:`.inner_loop` (``InnerLoop``),
:mod:`.position_loop` (``PositionLoop``) and :mod:`.outer_loop` (``OuterLoop``).
"""
from .allocation import ALLOCATION_SPECS
from .gains import GAINS_SPECS
from .heading import HEADING_SPECS
from .l1_rate import L1_BLOCK_SPECS, L1_SPECS
from .designs.b2 import POSITION_SPECS
from .rate_rd1 import RATE_SPECS
from .supervisor import SUPERVISOR_SPECS

CONTROL_SPECS = {
    "gains": GAINS_SPECS,
    "position": POSITION_SPECS,
    "heading": HEADING_SPECS,
    "rate": RATE_SPECS,
    "l1": L1_BLOCK_SPECS,       # K_sp and C(s)'s bandwidth are the gains block's (gains.l1_ksp, l1_omega_c)
    "allocation": ALLOCATION_SPECS,
    "supervisor": SUPERVISOR_SPECS,
}

__all__ = ["CONTROL_SPECS", "GAINS_SPECS", "POSITION_SPECS", "HEADING_SPECS", "RATE_SPECS", "L1_SPECS",
           "ALLOCATION_SPECS", "SUPERVISOR_SPECS"]
