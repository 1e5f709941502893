"""Design b1, RD2 + RD2 with the gravity vector and with Euler angles (thesis §6.1.1)."""
import math

import numpy as np
import pytest

from quad_common.rotations import G0
from quad_common.types import NavState, RefState
from quad_common.vehicle import VehicleParams
from quad_control.designs import DesignStack, closed_loop
from quad_control.ideal_model import IdealQuad
from quad_control.designs.b1 import PositionB1Euler, PositionB1Gravity
from quad_reference.trajectories import circle

VP = VehicleParams()


def _hold(r):
    ref = RefState(r=np.array(r, dtype=float))
    return lambda t: ref


@pytest.mark.parametrize("design", ["b1g", "b1e"])
def test_hover_and_gentle_circle_ideal(design):
    traj = circle((0.0, 0.0, -2.0), 1.0, 1.0, laps=0.5, t_ramp=1.0)
    sim = IdealQuad(VP)
    sim.reset(r=(1.0, 0.0, -2.0))
    log = closed_loop(DesignStack(design, VP), sim, lambda t: traj.sample(t), traj.duration)
    e = log.pos_error
    assert e.max() < 0.08 and e[-1] < 0.03      # RD2: lowest bandwidth of the designs (Fig. 6.17)


def test_constant_disturbance_force_gravity_vs_euler():
    """AT-12 mechanism: a constant lateral force (drag-like). The gravity-vector b1 cancels it through
    the accelerometer (no steady position error, g_x,cmd -> -f_x); the Euler b1 needs a steady position
    error F / (m K_p)."""
    F = 0.4   # N, north
    out = {}
    for design in ("b1g", "b1e"):
        sim = IdealQuad(VP)
        sim.reset(r=(0.0, 0.0, -2.0))
        sim.ext_force_w[:] = (F, 0.0, 0.0)
        stack = DesignStack(design, VP)
        log = closed_loop(stack, sim, _hold((0.0, 0.0, -2.0)), 6.0)
        out[design] = (log, stack)
    lg, sg = out["b1g"]
    le, se = out["b1e"]
    kp = sg.position.kp[0]
    expected = F / (VP.mass * kp)
    assert abs(lg.r[-1, 0]) < 0.01 * expected
    assert le.r[-1, 0] == pytest.approx(expected, rel=0.05)
    fx = F / VP.mass                      # measured specific force along body x (level attitude)
    assert lg.g_xy_cmd[-1, 0] == pytest.approx(-fx, rel=0.02)


def test_thrust_and_tilt_limits():
    ctrl = PositionB1Gravity(VP, {"tilt_max_deg": 30.0})
    nav = NavState(r=np.array([0.0, 0.0, -2.0]))
    ref = RefState(r=np.array([50.0, 0.0, -40.0]))      # far away: saturating demand
    cmd = ctrl.step(nav, ref, 1e-3)
    assert np.hypot(*cmd.g_xy) <= G0 * math.sin(math.radians(30.0)) + 1e-9
    assert VP.thrust_min <= cmd.thrust <= VP.thrust_max
    ce = PositionB1Euler(VP, {"tilt_max_deg": 30.0}).step(nav, ref, 1e-3)
    tilt = math.degrees(math.acos(1.0 - 2.0 * (ce.q[1] ** 2 + ce.q[2] ** 2)))
    assert tilt <= 30.0 + 1e-6


@pytest.mark.parametrize("cls", [PositionB1Gravity, PositionB1Euler])
def test_non_finite_input_rejected(cls):
    ctrl = cls(VP)
    nav = NavState(r=np.array([0.0, 0.0, -2.0]))
    good = ctrl.step(nav, RefState(r=np.array([0.0, 0.0, -2.0])), 1e-3)
    thrust = good.thrust
    bad = NavState(r=np.array([np.nan, 0.0, -2.0]))
    cmd = ctrl.step(bad, RefState(), 1e-3)
    assert ctrl.rejected == 1
    assert cmd.thrust == thrust and np.all(np.isfinite(cmd.q)) and np.all(np.isfinite(cmd.g_xy))
