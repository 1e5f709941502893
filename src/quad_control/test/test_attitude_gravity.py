"""Gravity-vector attitude designs a, c, d (thesis §5.3): derivations and closed-loop behaviour."""
import math

import numpy as np
import pytest

from quad_common.rotations import G0, euler_from_quat, gravity_body
from quad_common.types import MODE_GRAVITY, InnerCommand
from quad_common.vehicle import VehicleParams
from quad_control.attitude_gravity import (GravityBackstepping, GravityNDI, GravityNDIOriginal,
                                           make_gravity_attitude_law, rates_command, rates_reference)
from quad_control.gains import design_b2
from quad_control.ideal_model import IdealQuad, euler_trajectory
from quad_control.rate_rd1 import RateController


def _g_ref(t):
    """A smooth g_xy reference and its first two derivatives."""
    gx = 1.5 * math.sin(0.7 * t) + 0.5
    gy = -1.0 * math.cos(1.1 * t)
    return (gx, gy, 1.05 * math.cos(0.7 * t), 1.1 * math.sin(1.1 * t),
            -0.735 * math.sin(0.7 * t), 1.21 * math.cos(1.1 * t))


def _meas(t):
    q, w, *_ = euler_trajectory(t)
    gx, gy, gz = gravity_body(q)
    p, qq, r = w
    return q, w, (gx, gy, gz), (gy * r - gz * qq, gz * p - gx * r, gx * qq - gy * p)


def _rdot(t, h=1e-5):
    return (_meas(t + h)[1][2] - _meas(t - h)[1][2]) / (2 * h)


def test_gravity_kinematics_5_10():
    """g_B_dot = g_B x omega (5.10) against a finite difference of (4.44)."""
    t, h = 0.8, 1e-5
    gp = np.array(_meas(t + h)[2])
    gm = np.array(_meas(t - h)[2])
    assert np.allclose((gp - gm) / (2 * h), _meas(t)[3], atol=1e-7)


@pytest.mark.parametrize("t", [0.3, 1.7, 4.2])
def test_nonlinear_reference_5_17_matches_finite_difference(t):
    """[p_dot, q_dot]_r of (5.17) is the time derivative of [p, q]_r = G1^-1 (g_r_dot - f1)."""
    h = 1e-5

    def ref_rates(tt):
        _, w, (gx, gy, gz), (gxd, gyd, gzd) = _meas(tt)
        gr = _g_ref(tt)
        return rates_reference(gx, gy, gz, gzd, w[2], _rdot(tt), gxd, gyd, gr[2], gr[3], gr[4], gr[5])

    pr_p, qr_p, _, _ = ref_rates(t + h)
    pr_m, qr_m, _, _ = ref_rates(t - h)
    _, _, pr_d, qr_d = ref_rates(t)
    assert pr_d == pytest.approx((pr_p - pr_m) / (2 * h), abs=2e-6)
    assert qr_d == pytest.approx((qr_p - qr_m) / (2 * h), abs=2e-6)


@pytest.mark.parametrize("t", [0.5, 2.9])
def test_backstepping_d_virtual_control_derivative(t):
    """Design d (5.20): its terms besides K2 z2 and G1^T z1 are x2des_dot, the time derivative of the
    rate command (5.19) - checked by finite differences."""
    h = 1e-5
    k1 = 8.0

    def x2des(tt):
        _, w, (gx, gy, gz), _ = _meas(tt)
        gr = _g_ref(tt)
        return np.array(rates_command(gx, gy, gz, w[2], gr[0], gr[1], gr[2], gr[3], k1))

    fd = (x2des(t + h) - x2des(t - h)) / (2 * h)
    q, w, (gx, gy, gz), (gxd, gyd, gzd) = _meas(t)
    gr = _g_ref(t)
    law = GravityBackstepping({"omega0": 16.0, "rm_enable": False})
    k1_law, k2 = law.gains()
    assert k1_law == pytest.approx(k1)
    _, _, pr_d, qr_d = rates_reference(gx, gy, gz, gzd, w[2], _rdot(t), gxd, gyd, gr[2], gr[3], gr[4], gr[5])
    ref = gr
    pd, qd = law._law(ref, gx, gy, gz, gxd, gyd, gzd, w[0], w[1], w[2], _rdot(t))
    pcmd, qcmd = rates_command(gx, gy, gz, w[2], gr[0], gr[1], gr[2], gr[3], k1)
    ey, ex = gr[1] - gy, gx - gr[0]
    x2des_dot = (pd - k2 * (pcmd - w[0]) - gz * ey, qd - k2 * (qcmd - w[1]) - gz * ex)
    assert np.allclose(x2des_dot, fd, atol=5e-6)


def test_designs_a_and_c_invert_the_model():
    """With the true second derivative as pseudo-control, a and c reproduce the true angular
    acceleration (exact inversion, error dynamics 5.18)."""
    t, h = 1.1, 1e-5
    q, w, (gx, gy, gz), (gxd, gyd, gzd) = _meas(t)
    wdot = (_meas(t + h)[1] - _meas(t - h)[1]) / (2 * h)
    gdd = (np.array(_meas(t + h)[3]) - np.array(_meas(t - h)[3])) / (2 * h)
    ref = (gx, gy, gxd, gyd, gdd[0], gdd[1])      # the reference is the trajectory itself: zero error
    for cls in (GravityNDI, GravityNDIOriginal):
        law = cls({"rm_enable": False})
        pd, qd = law._law(ref, gx, gy, gz, gxd, gyd, gzd, w[0], w[1], w[2], wdot[2])
        assert (pd, qd) == pytest.approx((wdot[0], wdot[1]), abs=1e-5)


def _step_run(design, omega0, t_end=2.5, deg=15.0):
    vp = VehicleParams()
    sim = IdealQuad(vp)
    law = make_gravity_attitude_law(design, {"omega0": omega0})
    rc = RateController(vp, gains=design_b2({}, vp.tau_motor), attitude_law=law)
    rc.l1.set_enabled(False)
    cmd = InnerCommand(mode=MODE_GRAVITY, thrust=vp.hover_thrust)
    phi = []
    for k in range(int(t_end / 1e-3)):
        t = k * 1e-3
        ang = math.radians(deg) if 0.2 <= t < 1.4 else 0.0
        cmd.g_xy = np.array([0.0, G0 * math.sin(ang)])
        rc.set_command(cmd)
        sim.step(rc.step(sim.state.omega, 1e-3, q=sim.state.q).n)
        phi.append(math.degrees(euler_from_quat(sim.state.q)[0]))
    return np.array(phi)


def test_closed_loop_step_tracking_a_c_d():
    """Bank step of 15 deg: every design settles on the command; a and c track identically
    (same error dynamics, Fig. 5.4/5.5), d differs (5.22)."""
    res = {d: _step_run(d, 16.0) for d in ("a", "c", "c0", "d")}
    for d, phi in res.items():
        assert abs(phi[1300] - 15.0) < 0.3, d           # settled at t = 1.3 s
        assert abs(phi[-1]) < 0.3, d                   # back level
        assert phi.max() < 16.5, d
    assert np.max(np.abs(res["a"] - res["c"])) < 0.2
    assert np.max(np.abs(res["c"] - res["c0"])) < 0.2   # Fig. 5.5: modification term negligible
    assert np.max(np.abs(res["d"] - res["c"])) > 0.05   # d has different error dynamics


def test_non_finite_inputs_raise():
    law = make_gravity_attitude_law("c")
    cmd = InnerCommand(mode=MODE_GRAVITY)
    q = np.array([1.0, 0.0, 0.0, 0.0])
    cmd.g_xy = np.array([np.nan, 0.0])
    with pytest.raises(ValueError):
        law.angular_accel(cmd, q, np.zeros(3), 1e-3)
    cmd.g_xy = np.zeros(2)
    with pytest.raises(ValueError):
        law.angular_accel(cmd, q, np.array([0.0, np.inf, 0.0]), 1e-3)
    out = law.angular_accel(cmd, q, np.zeros(3), 1e-3)
    assert np.all(np.isfinite(out))


def test_gz_guard_near_90_deg():
    """At 90 deg pitch g_z = 0: the guard keeps the output finite."""
    law = make_gravity_attitude_law("a", {"rm_enable": False})
    q = np.array([math.cos(math.pi / 4), 0.0, math.sin(math.pi / 4), 0.0])
    out = law.angular_accel(InnerCommand(mode=MODE_GRAVITY), q, np.array([0.1, 0.2, 0.3]), 1e-3)
    assert np.all(np.isfinite(out))


def test_unknown_design():
    with pytest.raises(ValueError):
        make_gravity_attitude_law("e")
