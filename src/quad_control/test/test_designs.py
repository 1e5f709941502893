"""Design registry and every design in closed loop with the high-fidelity simulator (thesis ch. 5-6)."""
import math

import numpy as np
import pytest

from quad_common.types import MODE_ANG_ACCEL, MODE_ATTITUDE, MODE_GRAVITY, MODE_RATES, NavState, RefState
from quad_common.vehicle import VehicleParams
from quad_control import designs
from quad_control.designs import (INNER_MODE, POSITION_DESIGNS, DesignStack, attitude_law_for, closed_loop,
                                  make_attitude_law, make_position_controller)
from quad_reference.trajectories import circle
from quad_sim.simulator import Simulator

VP = VehicleParams()


@pytest.mark.parametrize("design", POSITION_DESIGNS)
def test_registry_common_interface(design):
    ctrl = make_position_controller(design, VP, {})
    nav = NavState(r=np.array([0.0, 0.0, -1.0]))
    ref = RefState(r=np.array([0.0, 0.0, -1.0]))
    ctrl.reset(nav.f_b, VP.hover_thrust)
    cmd = ctrl.step(nav, ref, 2e-3)
    assert cmd.mode == INNER_MODE[design]
    assert cmd.thrust == pytest.approx(VP.hover_thrust, rel=1e-3)
    cmd2 = ctrl.update(ref, nav, 2e-3)
    assert cmd2.mode == INNER_MODE[design]
    assert isinstance(ctrl.status(), dict)
    # a NaN input never reaches the output
    bad = NavState(r=np.array([0.0, np.nan, -1.0]))
    out = ctrl.step(bad, ref, 2e-3)
    for arr in (out.rates, out.ang_accel, out.g_xy, out.q):
        assert np.all(np.isfinite(arr))
    assert math.isfinite(out.thrust)
    assert ctrl.status()["rejected"] >= 1


def test_reset_accepts_a_nav_state():
    for design in ("b1g", "a", "g1", "h"):
        ctrl = make_position_controller(design, VP)
        ctrl.reset(NavState(), 4.0)
        assert ctrl.status()["thrust"] == pytest.approx(4.0)


def test_unknown_names():
    with pytest.raises(ValueError):
        make_position_controller("b3", VP)
    with pytest.raises(ValueError):
        make_attitude_law("quaternion")
    with pytest.raises(ValueError):
        attitude_law_for("x")


def test_attitude_law_selection():
    assert attitude_law_for("b2") is None and attitude_law_for("g1") is None
    assert attitude_law_for("b1g").design == "a"
    assert attitude_law_for("b1g", "gravity_d").design == "d"
    assert attitude_law_for("b1e").design == "euler"
    assert make_attitude_law("gravity_c0").params["modification"] is False
    assert {INNER_MODE[d] for d in POSITION_DESIGNS} == {MODE_RATES, MODE_GRAVITY, MODE_ATTITUDE, MODE_ANG_ACCEL}


def test_shared_parameter_names_with_b2():
    """Every design takes the b2 core's limit / accelerometer parameter names (one YAML block)."""
    from quad_control.designs.b2 import POSITION_PARAMS
    b2 = {s.name: s.default for s in POSITION_PARAMS}
    for s in designs.COMMON_PARAMS:
        assert b2[s.name] == s.default


@pytest.mark.parametrize("design", POSITION_DESIGNS)
def test_hover_then_gentle_circle_high_fidelity(design):
    """Every design hovers and tracks a gentle circle in the high-fidelity simulator, with the IMU's
    gyro and accelerometer (noise, bias, misalignment) in the loop and true position/attitude."""
    sim = Simulator(VP, {"vision_profile": "none", "baro_enabled": False, "mag_enabled": False}, seed=2)
    sim.reset(r=(1.0, 0.0, -2.0), landed=False)
    traj = circle((0.0, 0.0, -2.0), 1.0, 1.0, laps=0.35, t_ramp=1.0, t0=1.0)
    log = closed_loop(DesignStack(design, VP), sim, lambda t: traj.sample(t), 4.0)
    e = log.pos_error
    hover = e[: 1000]
    assert hover.max() < 0.05, f"{design} hover error {hover.max():.3f} m"
    assert e.max() < 0.15, f"{design} circle error {e.max():.3f} m"
    assert np.degrees(np.abs(log.omega[:, :2]).max()) < 100.0
