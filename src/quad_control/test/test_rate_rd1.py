"""RD1 NDI rate loop (thesis eqs. 6.22-6.24, 5.7; thesis §6.1.2)."""
import math

import numpy as np
import pytest

from quad_common.types import MODE_ANG_ACCEL, MODE_ATTITUDE, MODE_GRAVITY, MODE_RATES, InnerCommand
from quad_common.vehicle import VehicleParams
from quad_control.gains import design_b2
from quad_control.rate_rd1 import RateController

VP = VehicleParams()
I = np.array(VP.inertia)


def model_wdot(res, w):
    """Rigid-body model (4.41) with the achieved moments."""
    return (res.achieved[:3] - np.cross(w, I * w)) / I


def test_ndi_inversion_against_the_model():
    rc = RateController(VP, l1_params={"enabled": False})
    rng = np.random.default_rng(3)
    Kw = np.array(rc.gains.K_omega)
    for _ in range(50):
        w_d = rng.uniform(-2, 2, 3)
        w = w_d + rng.uniform(-0.2, 0.2, 3) * np.array([1, 1, 0.3])
        rc.reset()                       # filter re-initialises on the first command: (6.24) exactly
        rc.set_command(InnerCommand(rates=w_d, thrust=6.0))
        res = rc.step(w, 0.001)
        assert not (res.sat_roll_pitch or res.sat_yaw)
        np.testing.assert_allclose(model_wdot(res, w), Kw * (w_d - w), rtol=1e-9, atol=1e-9)
        assert res.achieved[3] == pytest.approx(6.0)


def test_reference_filter_6_22():
    g = design_b2({"rate_filter_omega_xy": 60.0, "rate_filter_omega_z": 8.0})
    rc = RateController(VP, gains=g, l1_params={"enabled": False})
    rc.set_command(InnerCommand(rates=np.zeros(3), thrust=6.0))
    rc.step(np.zeros(3), 0.001)
    rc.set_command(InnerCommand(rates=np.array([1.0, 0, 0]), thrust=6.0))
    dt = 0.001
    a = 1 - math.exp(-60.0 * dt)
    res = rc.step(np.zeros(3), dt)
    wf = a * 1.0
    expect = wf / dt + 30.0 * (wf - 0.0)          # omega_f_dot + K_omega (omega_f - omega)
    assert model_wdot(res, np.zeros(3))[0] == pytest.approx(expect, rel=1e-9)
    assert rc.omega_f[0] == pytest.approx(wf)


def closed_loop(rc, cmd, t_end=0.5, dt=0.001, tau=VP.tau_motor):
    w = np.zeros(3)
    mom = np.zeros(3)
    out = []
    rc.set_command(cmd)
    for _ in range(int(t_end / dt)):
        res = rc.step(w, dt)
        mom += (1 - math.exp(-dt / tau)) * (res.achieved[:3] - mom)
        w = w + ((mom - np.cross(w, I * w)) / I) * dt
        out.append(w.copy())
    return np.array(out)


def test_rate_step_response_with_motor_lag():
    rc = RateController(VP, l1_params={"enabled": False})
    out = closed_loop(rc, InnerCommand(rates=np.array([1.0, -0.5, 0.3]), thrust=VP.hover_thrust))
    np.testing.assert_allclose(out[-1], [1.0, -0.5, 0.3], atol=2e-3)
    # bandwidth: 63 % of the step within ~ 1/K_omega + tau_motor
    t63 = np.argmax(out[:, 0] > 0.63) * 0.001
    assert t63 < 1 / 30.0 + VP.tau_motor + 0.01
    # damped: K_omega tau_motor = 0.9 gives zeta ~ 0.53 for s^2 tau + s + K (about 14 % overshoot)
    assert out[:, 0].max() < 1.20


def test_rate_limit():
    rc = RateController(VP, l1_params={"enabled": False})
    rc.set_command(InnerCommand(rates=np.array([20.0, -20.0, 20.0]), thrust=6.0))
    rc.step(np.zeros(3), 0.001)
    assert rc.sat_rates
    assert rc.omega_f[0] == pytest.approx(math.radians(300))
    assert rc.omega_f[1] == pytest.approx(-math.radians(300))
    assert rc.omega_f[2] == pytest.approx(math.radians(200))


def test_ang_accel_mode():
    rc = RateController(VP, l1_params={"enabled": False})
    w = np.array([0.5, -0.2, 0.1])
    rc.set_command(InnerCommand(mode=MODE_ANG_ACCEL, ang_accel=np.array([5.0, -3.0, 1.0]), thrust=6.0))
    res = rc.step(w, 0.001)
    np.testing.assert_allclose(model_wdot(res, w), [5.0, -3.0, 1.0], rtol=1e-9)


class ConstLaw:
    def __init__(self):
        self.calls = 0

    def angular_accel(self, cmd, q, omega, dt):
        self.calls += 1
        return np.array([1.0, 2.0, -0.5])


@pytest.mark.parametrize("mode", [MODE_GRAVITY, MODE_ATTITUDE])
def test_attitude_law_modes(mode):
    rc = RateController(VP, l1_params={"enabled": False})
    with pytest.raises(ValueError, match="attitude law"):
        rc.set_command(InnerCommand(mode=mode, thrust=6.0))
    law = ConstLaw()
    rc = RateController(VP, attitude_law=law, l1_params={"enabled": False})
    rc.set_command(InnerCommand(mode=mode, thrust=6.0))
    res = rc.step(np.zeros(3), 0.001, q=np.array([1.0, 0, 0, 0]))
    assert law.calls == 1
    np.testing.assert_allclose(model_wdot(res, np.zeros(3)), [1.0, 2.0, -0.5], rtol=1e-9)


def test_non_finite_inputs_rejected_output_finite():
    rc = RateController(VP)
    # before any good sample: still a finite output
    res = rc.step(np.array([math.nan, 0, 0]), 0.001)
    assert np.all(np.isfinite(res.n)) and rc.rejected == 1
    rc.set_command(InnerCommand(rates=np.array([0.3, 0, 0]), thrust=6.0))
    good = rc.step(np.zeros(3), 0.001).n.copy()
    res = rc.step(np.array([0.0, math.inf, 0.0]), 0.001)
    np.testing.assert_array_equal(res.n, good)
    assert not rc.set_command(InnerCommand(rates=np.array([math.nan, 0, 0]), thrust=6.0))
    assert rc.rejected == 3
    assert rc.cmd.rates[0] == 0.3


def test_thrust_extrapolated_with_thrust_rate():
    rc = RateController(VP, {"thrust_extrapolation_max": 0.005}, l1_params={"enabled": False})
    rc.set_command(InnerCommand(rates=np.zeros(3), thrust=6.0, thrust_rate=10.0))
    thrusts = [rc.step(np.zeros(3), 0.001).achieved[3] for _ in range(10)]
    assert thrusts[0] == pytest.approx(6.0)
    assert thrusts[2] == pytest.approx(6.02)
    assert thrusts[-1] == pytest.approx(6.05)     # capped at 5 ms


def test_mode_switch_to_rates_is_bumpless():
    g = design_b2({"rate_filter_omega_xy": 60.0})
    rc = RateController(VP, gains=g, l1_params={"enabled": False})
    w = np.array([0.8, -0.4, 0.1])
    rc.set_command(InnerCommand(mode=MODE_ANG_ACCEL, ang_accel=np.zeros(3), thrust=6.0))
    rc.step(w, 0.001)
    rc.set_command(InnerCommand(rates=w.copy(), thrust=6.0))    # rates command equal to the current rates
    res = rc.step(w, 0.001)
    # the reference filter starts at the measured rates: no angular-acceleration bump
    np.testing.assert_allclose(model_wdot(res, w), 0.0, atol=1e-9)
