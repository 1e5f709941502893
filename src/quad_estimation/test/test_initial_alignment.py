"""Coarse alignment: level from the specific force, heading from vision yaw or the magnetometer."""
import math

import numpy as np

from quad_common.rotations import dcm_from_quat, euler_from_quat, quat_from_euler
from quad_estimation.initial_alignment import initial_attitude


def test_alignment_recovers_attitude_from_gravity_and_field():
    q_true = quat_from_euler(0.1, -0.2, 1.3)
    m_wb = dcm_from_quat(q_true)
    f_b = m_wb.T @ np.array([0.0, 0.0, -9.81])                 # at rest: f_B = -g_B
    decl, incl = math.radians(3.0), math.radians(64.0)
    field_w = 48e-6 * np.array([math.cos(incl) * math.cos(decl), math.cos(incl) * math.sin(decl), math.sin(incl)])
    q, (phi, theta, psi) = initial_attitude(f_b, m_wb.T @ field_w, declination_deg=3.0)
    assert np.allclose(euler_from_quat(q), (0.1, -0.2, 1.3), atol=1e-9)
    q2, _ = initial_attitude(f_b, 0.7)
    assert np.allclose(euler_from_quat(q2), (0.1, -0.2, 0.7), atol=1e-9)
    q3, (_, _, psi3) = initial_attitude(f_b)
    assert psi3 == 0.0
