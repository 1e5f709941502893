"""The control side of the flight core: InnerLoop, PositionLoop / ReferenceGenerator, OuterLoop (what the
rate_controller, position_controller and reference_model nodes run), in process on the ideal plant."""
from __future__ import annotations

import numpy as np
import pytest

from quad_common.params import ParamError
from quad_common.types import MODE_GRAVITY, ImuSample, InnerCommand, NavState
from quad_common.vehicle import VehicleParams
from quad_control.ideal_model import IdealQuad
from quad_control.inner_loop import InnerLoop
from quad_control.outer_loop import OuterLoop
from quad_control.supervisor import ARMED, DISARMED, FALLBACK_HOVER
from quad_reference.sampled_trajectory import SampledTrajectory

VP = VehicleParams()
G = np.array([0.0, 0.0, -9.81])


def _imu(t, w=(0.0, 0.0, 0.0)):
    return ImuSample(t, np.array(w, dtype=float), G.copy())


def test_inner_loop_arming_needs_fresh_inputs_and_disarmed_output_is_zero():
    il = InnerLoop(VP, {})
    ok, why = il.arm(0.0)
    assert not ok and "stale" in why
    out = il.step(_imu(0.001))
    assert out.state == DISARMED and not out.armed and np.all(out.n == 0.0)
    il.feed_command(InnerCommand(thrust=VP.hover_thrust), 0.001)
    ok, why = il.arm(0.0015)
    assert ok, why
    out = il.step(_imu(0.002))
    assert out.state == ARMED and out.following and out.state_changed and np.all(out.n > 0.0)


def test_inner_loop_rejects_bad_samples_and_holds_while_flying():
    il = InnerLoop(VP, {})
    il.feed_command(InnerCommand(thrust=VP.hover_thrust), 0.0)
    il.step(_imu(0.001))
    assert il.arm(0.001)[0]
    n_ok = il.step(_imu(0.002)).n.copy()
    out = il.step(_imu(0.002))                            # same stamp
    assert ("imu", "stamp not increasing") in out.rejected and np.allclose(out.n, n_ok) and out.armed
    out = il.step(ImuSample(0.003, np.array([np.nan, 0.0, 0.0]), G.copy()))
    assert ("imu", "non-finite") in out.rejected and np.allclose(out.n, n_ok) and out.armed


def test_inner_loop_refuses_modes_its_design_cannot_fly_and_copies_commands():
    il = InnerLoop(VP, {"design": "b2"})
    assert not il.feed_command(InnerCommand(mode=MODE_GRAVITY), 0.0) and "attitude law" in il.last_refusal
    cmd = InnerCommand(thrust=3.0)
    assert il.feed_command(cmd, 0.0)
    cmd.thrust = float("nan")                             # the caller reuses its object: the held copy is intact
    assert il.sup.cmd.thrust == 3.0
    assert not il.feed_command(cmd, 0.001) and il.sup.cmd.thrust == 3.0


def test_inner_loop_learns_the_gyro_bias_from_the_estimate():
    il = InnerLoop(VP, {})
    bias = np.array([0.01, -0.02, 0.005])
    for k in range(200):
        t = k * 0.001
        il.step(ImuSample(t, bias.copy(), G.copy()))
        il.feed_estimate(NavState(t=t), t, None)          # the estimator's corrected rates are zero
    assert np.allclose(il.gyro_bias, bias, atol=1e-4)


def test_inner_loop_resume_in_flight_starts_in_fallback_hover():
    il = InnerLoop(VP, {})
    il.resume_in_flight(None, 4.0)
    out = il.step(_imu(0.5))
    assert out.state == FALLBACK_HOVER and out.armed and np.all(out.n > 0.0)


def test_inner_loop_refuses_a_broken_parameter_set():
    with pytest.raises(ParamError):
        InnerLoop(VP, {"rate": {"rate_limit_dps": -1.0}})
    with pytest.raises(ParamError):
        InnerLoop(VP, {"rate": {"no_such_parameter": 1.0}})


def _fly(outer: OuterLoop, inner: InnerLoop, t_end: float, goal=None, traj=None):
    plant = IdealQuad(VP, 1e-3)
    plant.reset(r=(0.0, 0.0, -1.0))
    s = plant.state
    log = []
    for k in range(int(t_end / 1e-3)):
        t = k * 1e-3
        nav = NavState(r=s.r.copy(), v=s.v.copy(), q=s.q.copy(), omega=s.omega.copy(), f_b=s.f_b.copy(), t=t)
        inner.feed_estimate(nav, t, None)
        if k % 2 == 0:
            cmd = outer.step(nav, t)
            if cmd is not None:
                inner.feed_command(cmd, cmd.t)
        if k == 50:
            assert inner.arm(t)[0]
            if goal is not None:
                assert outer.set_goal(goal, 0.0)[0]
            if traj is not None:
                assert outer.set_trajectory(traj)[0]
        out = inner.step(_imu(t, s.omega))
        outer.set_armed(out.following)
        plant.step(out.n)
        s = plant.state
        log.append(s.r.copy())
    return np.array(log)


def test_outer_and_inner_loop_fly_to_a_goal():
    outer, inner = OuterLoop(VP, {}), InnerLoop(VP, {})
    r = _fly(outer, inner, 6.0, goal=(1.0, -0.5, -2.0))
    assert np.linalg.norm(r[-1] - (1.0, -0.5, -2.0)) < 0.05
    assert outer.status()["position"]["setpoints"] == "NORMAL"


def test_outer_loop_follows_a_trajectory_and_refuses_a_fast_one():
    outer, inner = OuterLoop(VP, {}), InnerLoop(VP, {})
    fast = SampledTrajectory([0.0, 1.0], [(0.0, 0.0, -1.0), (100.0, 0.0, -1.0)], v=[(100.0, 0.0, 0.0)] * 2)
    ok, why = outer.set_trajectory(fast)
    assert not ok and "speed" in why
    traj = SampledTrajectory([0.0, 2.0, 4.0], [(0.0, 0.0, -1.0), (1.0, 0.0, -1.0), (1.0, 1.0, -1.0)])
    r = _fly(outer, inner, 7.0, traj=traj)
    assert np.linalg.norm(r[-1] - (1.0, 1.0, -1.0)) < 0.05


def test_outer_loop_refuses_a_goal_outside_the_capture_volume():
    outer = OuterLoop(VP, {})
    ok, why = outer.set_goal((0.0, 0.0, -500.0))
    assert not ok and "capture" in why


# ---- the gains that fly (quad_control.gains.flight_gains)
@pytest.mark.parametrize("tau", [0.03, 0.05, 0.005])
def test_both_loops_fly_the_one_margin_checked_gain_design(tau):
    """The position loop and the inner loop (the two controller nodes) derive the same gains from the same
    gains block, the margin-constrained design (every loop >= 45 deg / 6 dB on the elements it flies), and
    the L1 filter the rate loop flies is gains.l1_omega_c."""
    from quad_control.gains import flight_gains
    from quad_control.margins import b2_margins
    from quad_control.position_loop import PositionLoop
    vp = VehicleParams(tau_motor=tau)
    inner, pos = InnerLoop(vp), PositionLoop(vp)
    g, el = flight_gains({}, tau)
    assert inner.gains == pos.gains == g
    assert inner.ctrl.l1.omega_c == g.l1_omega_c and tuple(inner.ctrl.l1.ksp) == tuple(g.l1_ksp)
    assert pos.loop_elements.fz_source == "complementary" and pos.loop_elements.accel_lpf_omega == 60.0
    assert inner.loop_elements == pos.loop_elements == el
    # the same gains whatever rate the position loop runs at (the hold is the gains block's position_delay)
    assert PositionLoop(vp, {"rate_hz": 1000.0}).gains == g
    for name, m in b2_margins(pos.gains, pos.loop_elements).items():
        assert m.pm >= 44.9 and m.gm >= 5.9, (name, m)
    # an explicit L1 filter bandwidth in the gains block is what flies
    assert InnerLoop(vp, {"gains": {"l1_omega_c": 1.0}}).ctrl.l1.omega_c == 1.0


def test_l1_block_cannot_override_the_gains_filter_bandwidth():
    """The l1 block has no omega_c / ksp (gains.l1_omega_c / gains.l1_ksp own them): refused, not ignored."""
    for name, value in (("omega_c", 10.0), ("ksp", [-20.0, -20.0, -10.0])):
        with pytest.raises(ParamError, match=f"unknown parameter '{name}'"):
            InnerLoop(VP, {"l1": {name: value}})


def test_position_loop_refuses_a_filter_that_leaves_no_vertical_margin():
    """The thesis's 20 rad/s measured f_z with explicit vertical poles at 3 rad/s on the Hummingbird keeps
    < 45 deg in the vertical loop: refused naming the loop; automatic gains lower the vertical bandwidth."""
    from quad_control.position_loop import PositionLoop
    thesis = {"accel_lpf_omega": 20.0, "fz_source": "measured"}
    with pytest.raises(ParamError, match="vertical loop"):
        PositionLoop(VP, {"gains": {"pos_omega_z": 3.0}, "position": thesis})
    auto = PositionLoop(VP, {"position": thesis}).gains
    assert auto.K2[2] < PositionLoop(VP).gains.K2[2]


def test_position_loop_keeps_the_accelerometer_beside_the_observer_specific_force():
    """``specific_force_source = observer``: the design's f_b is M_BW (a_W - g_W) from the estimator's
    acceleration, and the accelerometer's specific force stays in ``f_imu`` (what b2's disturbance-rate estimate
    reads); without an aided acceleration f_b is the accelerometer's and f_imu is None."""
    from quad_common.rotations import quat_from_euler
    from quad_control.position_loop import PositionLoop
    pl = PositionLoop(VP)
    q = np.asarray(quat_from_euler(0.1, -0.2, 0.3), dtype=float)
    acc = np.array([0.3, -0.2, -9.7])
    nav = NavState(r=np.zeros(3), v=np.zeros(3), q=q, omega=np.zeros(3), f_b=acc.copy(), t=0.01)
    a_w = np.array([0.5, -1.0, 0.2])
    pl.step(nav, 0.01, a_w=a_w)
    from quad_common.rotations import dcm_from_quat
    assert pl.nav.f_b == pytest.approx(dcm_from_quat(q).T @ (a_w - (0.0, 0.0, 9.81)), abs=1e-9)
    assert pl.nav.f_imu == pytest.approx(acc, abs=1e-12)
    nav2 = NavState(r=np.zeros(3), v=np.zeros(3), q=q, omega=np.zeros(3), f_b=acc.copy(), t=0.02)
    pl.step(nav2, 0.02)
    assert pl.nav.f_imu is None and pl.nav.f_b == pytest.approx(acc, abs=1e-12)
