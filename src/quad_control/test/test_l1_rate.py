"""L1 augmentation of the rate loop (thesis §7.2, eqs. 7.4-7.8; thesis ch. 7, R-21)."""
import math

import numpy as np
import pytest

from quad_common.types import InnerCommand
from quad_common.vehicle import VehicleParams
from quad_control.l1_rate import L1RateAugmentation, adaptation_gain
from quad_control.rate_rd1 import RateController

VP = VehicleParams()
I = np.array(VP.inertia)


def test_adaptation_gain_7_7():
    ts = 0.001
    for k in (-1.0, -20.0, -200.0):
        g = adaptation_gain(k, ts)
        e = math.exp(k * ts)
        assert g == pytest.approx(k * e / (1 - e))
        if abs(k * ts) < 0.05:
            assert g == pytest.approx(-1.0 / ts, rel=0.02)   # thesis §7.2 [D]: ~ -1/T_s for |k T_s| << 1
    with pytest.raises(ValueError):
        adaptation_gain(1.0, ts)


def run_rate_loop(disturbance, l1_on, t_end=1.0, dt=0.001, actuator_lag=False, cmd_rates=(0.0, 0.0, 0.0),
                  switch=None):
    """Rigid-body rate plant (4.41) + lumped disturbance (7.1) driven by the full rate controller."""
    rc = RateController(VP, l1_params={"enabled": l1_on, "actuator_model": actuator_lag})
    rc.set_command(InnerCommand(rates=np.array(cmd_rates, dtype=float), thrust=VP.hover_thrust))
    w = np.zeros(3)
    mom = np.zeros(3)
    log = []
    for k in range(int(round(t_end / dt))):
        if switch is not None and k == switch[0]:
            rc.l1.set_enabled(switch[1])
        res = rc.step(w, dt)
        m_cmd = res.achieved[:3]
        if actuator_lag:
            mom += (1 - math.exp(-dt / VP.tau_motor)) * (m_cmd - mom)
        else:
            mom = m_cmd.copy()
        wdot = (mom - np.cross(w, I * w)) / I + disturbance
        w = w + wdot * dt
        log.append((w.copy(), np.array(rc.l1.sigma_hat), np.array(rc.l1.adaptive)))
    return rc, log


def test_predictor_converges_to_known_disturbance():
    d = np.array([2.0, -1.5, 0.5])          # rad/s^2 (R-21: the thesis's roll estimate was about 2)
    rc, log = run_rate_loop(d, l1_on=True, t_end=1.0)
    w, sigma, adaptive = log[-1]
    np.testing.assert_allclose(sigma, d, rtol=0.05, atol=0.02)
    np.testing.assert_allclose(adaptive, -d, rtol=0.05, atol=0.02)
    # the disturbance is compensated: the rate error is a few % of the un-augmented d / K_omega
    # (the piecewise-constant law converges to e^{K_sp T_s}-ish of d, one-sample delay)
    assert np.all(np.abs(w) < 0.05 * np.abs(d) / np.array(rc.gains.K_omega))
    # fast: the adaptive term settles within 0.5 s (C(s) at 10 rad/s)
    _, _, a_half = log[499]
    np.testing.assert_allclose(a_half, -d, rtol=0.05, atol=0.02)


def test_without_l1_the_rate_error_remains():
    d = np.array([2.0, -1.5, 0.5])
    rc, log = run_rate_loop(d, l1_on=False, t_end=1.0)
    w = log[-1][0]
    np.testing.assert_allclose(w, d / np.array(rc.gains.K_omega), rtol=0.02)
    # the estimate is still computed while the augmentation is off
    np.testing.assert_allclose(log[-1][1], d, rtol=0.05, atol=0.02)
    np.testing.assert_allclose(log[-1][2], 0.0, atol=1e-12)


def test_with_motor_lag_and_actuator_model():
    d = np.array([3.0, 0.0, 0.0])
    rc, log = run_rate_loop(d, l1_on=True, t_end=1.5, actuator_lag=True, cmd_rates=(0.5, -0.3, 0.1))
    w, sigma, adaptive = log[-1]
    np.testing.assert_allclose(w, [0.5, -0.3, 0.1], atol=5e-3)
    np.testing.assert_allclose(sigma[0], 3.0, rtol=0.05)


def test_switching_is_bumpless():
    d = np.array([4.0, 0.0, 0.0])
    rc, log = run_rate_loop(d, l1_on=True, t_end=1.0, switch=(500, False))
    a = np.array([x[2][0] for x in log])
    jumps = np.abs(np.diff(a))
    cf = 1 - math.exp(-rc.l1.omega_c * 0.001)
    # no step larger than one filter increment of the full estimate, before or after the switch
    assert jumps.max() <= cf * 4.0 * 1.2
    assert abs(a[499]) > 3.5 and abs(a[-1]) < 0.05 * 4.0     # decays smoothly after switching off
    # and switched on again
    rc, log = run_rate_loop(d, l1_on=False, t_end=1.0, switch=(300, True))
    a = np.array([x[2][0] for x in log])
    assert np.abs(np.diff(a)).max() <= cf * 4.0 * 1.2
    assert a[-1] == pytest.approx(-4.0, rel=0.05)


def test_reset_and_report():
    l1 = L1RateAugmentation()
    l1.adapt(0.1, 0.2, 0.3, 0.001)
    l1.propagate(0.1, 0.2, 0.3, 1.0, 0.0, 0.0)
    l1.adapt(0.0, 0.0, 0.0, 0.001)
    rep = l1.report()
    assert set(rep) == {"enabled", "adaptive", "estimate", "predictor_error"}
    assert np.any(rep["predictor_error"] != 0)
    l1.reset((0.5, 0.0, 0.0))
    rep = l1.report()
    assert np.all(rep["adaptive"] == 0) and np.all(rep["estimate"] == 0)
    assert l1.omega_hat == [0.5, 0.0, 0.0]


def test_adaptive_term_limited():
    l1 = L1RateAugmentation({"adaptive_limit": [1.0, 1.0, 1.0], "omega_c": 100.0})
    for _ in range(200):
        l1.adapt(1.0, -1.0, 0.0, 0.001)        # predictor stuck at 0 -> large estimate
    assert max(abs(x) for x in l1.adaptive) <= 1.0
