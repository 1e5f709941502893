"""Coarse alignment at start-up (pure core): roll and pitch from the specific force at rest, heading
from a heading measurement (vision yaw, or the tilt-compensated magnetometer field). The filters
start from it, because a large initial heading error would be gated out by their innovation tests."""
from __future__ import annotations

import math

import numpy as np

from quad_common.rotations import dcm_from_quat, quat_from_euler


def level_from_specific_force(f_b) -> tuple:
    """(Phi, Theta) from the specific force at rest, f_B = -g_B (thesis eq. 4.44)."""
    return math.atan2(-f_b[1], -f_b[2]), math.atan2(f_b[0], math.hypot(f_b[1], f_b[2]))


def heading_from_mag(field_b, phi: float, theta: float, declination_deg: float = 0.0) -> float:
    """Azimuth (NED) from the body field: Psi = declination - atan2(h_y, h_x), h = Ry(Theta) Rx(Phi) m_B."""
    h = dcm_from_quat(quat_from_euler(phi, theta, 0.0)) @ np.asarray(field_b, dtype=float)
    return math.radians(declination_deg) - math.atan2(h[1], h[0])


def initial_attitude(f_b, heading=None, declination_deg: float = 0.0):
    """q_WB from the specific force and ``heading``: None (north), a yaw in rad, or a body magnetic field."""
    phi, theta = level_from_specific_force(f_b)
    if heading is None:
        psi = 0.0
    elif isinstance(heading, float):
        psi = heading
    else:
        psi = heading_from_mag(heading, phi, theta, declination_deg)
    return quat_from_euler(phi, theta, psi), (phi, theta, psi)
