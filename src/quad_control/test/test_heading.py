"""Heading control (thesis §6.1.4, eqs. 6.28-6.31; docs/thesis.md E-20, E-21)."""
import math

import numpy as np
import pytest

from quad_common.rotations import G0, gravity_body, quat_from_euler
from quad_control.heading import HeadingController


def test_pi_rate_is_6_28_with_the_rate_loop():
    kp, ki = 8.0, 2.0
    h = HeadingController({"mode": "pi_rate"}, k_p=kp, k_i=ki)
    q = quat_from_euler(0, 0, 0)
    dt = 0.002
    integ = 0.0
    r_meas = [0.1, 0.05, -0.02, 0.0, 0.3]
    for r in r_meas:
        r_d, ff = h.step(0.0, 0.2, 0.5, q, (0, 0, r), dt)
        integ += (0.2 - r) * dt
        # rate loop: r_dot_d = ff + kp (r_d - r) == r_dot_r + kp (r_r - r) + ki int(r_r - r)
        assert ff + kp * (r_d - r) == pytest.approx(0.5 + kp * (0.2 - r) + ki * integ)


def test_pi_integrator_clamped_and_frozen():
    h = HeadingController({"mode": "pi_rate", "integral_limit": 0.1}, k_p=8.0, k_i=2.0)
    q = quat_from_euler(0, 0, 0)
    for _ in range(1000):
        h.step(0.0, 1.0, 0.0, q, (0, 0, 0), 0.01)
    assert h.integral == pytest.approx(0.1)
    h.reset()
    h.step(0.0, 1.0, 0.0, q, (0, 0, 0), 0.01, freeze=True)
    assert h.integral == 0.0


def psi_dot(q, omega):
    """(4.48): Psi_dot = g/(g^2 - g_x^2) (g_y q + g_z r)."""
    gx, gy, gz = gravity_body(q)
    return G0 / (G0 ** 2 - gx ** 2) * (gy * omega[1] + gz * omega[2])


@pytest.mark.parametrize("phi, theta", [(0.0, 0.0), (0.3, 0.0), (0.2, 0.4), (-0.5, -0.6)])
def test_ndi_exact_inversion(phi, theta):
    h = HeadingController({"mode": "ndi", "yaw_rate_limit_dps": 2000}, k_p=8.0, k_psi=2.0)
    psi, psi_ref, rate_ref = 0.3, 0.5, 0.1
    q = quat_from_euler(phi, theta, psi)
    qm = 0.4
    r_d, _ = h.step(psi_ref, rate_ref, 0.0, q, (0.0, qm, 0.0), 0.01)
    psi_dot_v = rate_ref + 2.0 * (psi_ref - psi)
    assert psi_dot(q, (0.0, qm, r_d)) == pytest.approx(psi_dot_v, rel=1e-9)
    # the thesis's printed (6.30) is exact only at Theta = 0 (docs/thesis.md E-20)
    gx, gy, gz = gravity_body(q)
    r_printed = (G0 * psi_dot_v - gy * qm) / gz
    if abs(theta) > 0.1:
        assert abs(psi_dot(q, (0.0, qm, r_printed)) - psi_dot_v) > 1e-3


def test_pd_heading_wraps():
    h = HeadingController({"mode": "pd"}, k_p=8.0, k_psi=1.0)
    q = quat_from_euler(0, 0, math.radians(179))
    r_d, _ = h.step(math.radians(-179), 0.0, 0.0, q, (0, 0, 0), 0.01)
    assert r_d == pytest.approx(math.radians(2), rel=1e-6)


def test_rate_limited():
    h = HeadingController({"mode": "pd", "yaw_rate_limit_dps": 90}, k_p=8.0, k_psi=10.0)
    r_d, _ = h.step(3.0, 0.0, 0.0, np.array([1.0, 0, 0, 0]), (0, 0, 0), 0.01)
    assert r_d == pytest.approx(math.radians(90))
