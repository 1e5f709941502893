"""Trajectory sources: derivative consistency, min-snap properties, limit checks."""
import math

import numpy as np
import pytest

from quad_reference import ReferenceModel4
from quad_reference.min_snap import MinSnapTrajectory, solve_min_snap
from quad_reference.trajectories import (Command3211, StepCommand, check_limits, circle, feed, figure_eight,
                                         lissajous)

WAYPOINTS = [[0, 0, -1], [2, 1, -1.5], [4, -1, -2], [5, 3, -1], [1, 2, -1.2]]


def _sources():
    return [
        circle([0.0, 0.0, -2.0], 2.0, 2.5, laps=1.2, t_ramp=1.5, yaw_follow=True),
        figure_eight([1.0, 0.0, -2.0], 4.0, 2.0, period=6.0, t_ramp=1.0),
        lissajous([0, 0, -3], (2.0, 1.5, 0.5), (1.0, 2.0, 3.0), (0.3, 0.0, 1.0), period=9.0, t_ramp=2.0),
        MinSnapTrajectory(WAYPOINTS, avg_speed=1.5, yaws=[0.0, 1.0, 3.0, -3.0, 0.5]),
    ]


def _d(traj, t, h):
    """Central differences of r, v, a, j (and yaw) at t."""
    p, m = traj.sample(t + h), traj.sample(t - h)
    return ((p.r - m.r) / (2 * h), (p.v - m.v) / (2 * h), (p.a - m.a) / (2 * h), (p.j - m.j) / (2 * h),
            math.remainder(p.yaw - m.yaw, 2 * math.pi) / (2 * h), (p.yaw_rate - m.yaw_rate) / (2 * h))


@pytest.mark.parametrize("idx", range(4))
def test_derivatives_consistent_with_finite_differences(idx):
    traj = _sources()[idx]
    h = 1e-5
    for t in np.linspace(0.05, traj.duration - 0.05, 37):
        s = traj.sample(t)
        dr, dv, da, dj, dyaw, dyr = _d(traj, t, h)
        scale = 1.0 + max(np.abs(s.v).max(), np.abs(s.a).max(), np.abs(s.j).max(), np.abs(s.s).max())
        for num, ana in ((dr, s.v), (dv, s.a), (da, s.j), (dj, s.s)):
            np.testing.assert_allclose(num, ana, atol=1e-5 * scale)
        assert dyaw == pytest.approx(s.yaw_rate, abs=1e-5 * scale)
        assert dyr == pytest.approx(s.yaw_acc, abs=1e-5 * scale)


@pytest.mark.parametrize("idx", range(3))
def test_periodic_sources_start_and_end_at_rest(idx):
    traj = _sources()[idx]
    for t in (0.0, traj.duration):
        s = traj.sample(t)
        for x in (s.v, s.a, s.j, s.s):
            np.testing.assert_allclose(x, 0.0, atol=1e-9)


def test_circle_geometry_and_speed():
    c = circle([1.0, -1.0, -2.0], 3.0, 2.0, laps=1.0, t_ramp=1.0)
    s0 = c.sample(0.0)
    np.testing.assert_allclose(s0.r, [4.0, -1.0, -2.0], atol=1e-12)
    for t in np.linspace(1.0, c.duration - 1.0, 20):
        s = c.sample(t)
        assert np.linalg.norm(s.r[:2] - [1.0, -1.0]) == pytest.approx(3.0)
        assert np.linalg.norm(s.v) == pytest.approx(2.0)
        assert np.linalg.norm(s.a) == pytest.approx(4.0 / 3.0)
    np.testing.assert_allclose(c.sample(c.duration).r, s0.r, atol=1e-9)    # full lap


def test_min_snap_passes_through_waypoints_with_continuous_derivatives():
    traj = MinSnapTrajectory(WAYPOINTS, times=[1.0, 2.0, 1.5, 3.0])
    for k, t in enumerate(traj.waypoint_times):
        np.testing.assert_allclose(traj.sample(t).r, WAYPOINTS[k], atol=1e-9)
    for t in traj.waypoint_times[1:-1]:
        left = traj.derivatives(t - 1e-9, 6)
        right = traj.derivatives(t + 1e-9, 6)
        scale = 1.0 + np.abs(left).max(axis=1, keepdims=True)
        np.testing.assert_allclose(left, right, atol=1e-6 * scale.max())
    for t in (0.0, traj.duration):                 # rest to rest (v, a, j = 0)
        np.testing.assert_allclose(traj.derivatives(t, 3)[1:], 0.0, atol=1e-9)


def test_min_snap_is_cheaper_than_another_smooth_interpolant():
    # same waypoints and times; a C3 alternative: per segment the septic Hermite polynomial with
    # finite-difference velocities and zero acceleration and jerk at the knots
    W = np.array(WAYPOINTS, float)
    T = np.array([1.0, 2.0, 1.5, 3.0])
    ms = MinSnapTrajectory(W, times=T)
    knots_v = np.zeros_like(W)
    for i in range(1, len(W) - 1):
        knots_v[i] = (W[i + 1] - W[i - 1]) / (T[i - 1] + T[i])
    alt_cost = 0.0
    for i in range(len(T)):
        c = solve_min_snap(W[i:i + 2], T[i:i + 1], start=[knots_v[i], [0] * 3, [0] * 3],
                           end=[knots_v[i + 1], [0] * 3, [0] * 3])
        seg = MinSnapTrajectory(W[i:i + 2], times=T[i:i + 1])
        seg.coeffs = c
        alt_cost += seg.snap_cost()
    assert ms.snap_cost() < alt_cost
    # optimality: rebuilding segment by segment from the optimum's knot (v, a, j) reproduces its cost,
    # and any perturbation of an interior knot's (v, a, j) costs more

    def piecewise_cost(knot_d):
        cost = 0.0
        for i in range(len(T)):
            seg = MinSnapTrajectory(W[i:i + 2], times=T[i:i + 1])
            seg.coeffs = solve_min_snap(W[i:i + 2], T[i:i + 1], start=knot_d[i], end=knot_d[i + 1])
            cost += seg.snap_cost()
        return cost

    kd = np.array([ms.derivatives(t, 3)[1:] for t in ms.waypoint_times])    # (K, 3, 3)
    kd[0] = kd[-1] = 0.0
    assert piecewise_cost(kd) == pytest.approx(ms.snap_cost(), rel=1e-8)
    rng = np.random.default_rng(3)
    for _ in range(5):
        pert = kd.copy()
        pert[rng.integers(1, len(W) - 1)] += rng.normal(0.0, 0.05, (3, 3))
        assert piecewise_cost(pert) > ms.snap_cost()
    slow = ms.scaled(2.0)
    assert slow.snap_cost() == pytest.approx(ms.snap_cost() / 2.0 ** 7, rel=1e-9)   # snap^2 dt ~ k^-7


def test_min_snap_fit_to_limits():
    rm = ReferenceModel4()
    fast = MinSnapTrajectory(WAYPOINTS, avg_speed=8.0)
    assert check_limits(fast, rm.limits)                 # too fast as allotted
    fit = fast.fit_to_limits(rm.limits)
    assert check_limits(fit, rm.limits) == []
    assert fit.duration > fast.duration
    for k, t in enumerate(fit.waypoint_times):
        np.testing.assert_allclose(fit.sample(t).r, WAYPOINTS[k], atol=1e-9)
    with pytest.raises(ValueError, match="capture volume"):
        MinSnapTrajectory([[0, 0, -1], [500, 0, -1]], avg_speed=1.0).fit_to_limits(rm.limits)


def test_check_limits_reports_violations():
    rm = ReferenceModel4()
    L = rm.limits
    fast = circle([0, 0, -2], 1.0, 6.0, laps=1.0, t_ramp=0.5)          # 36 m/s^2 centripetal
    q = {v["quantity"] for v in check_limits(fast, L)}
    assert {"a_x", "a_y", "tilt", "v_x"} <= q
    worst = [v for v in check_limits(fast, L) if v["quantity"] == "a_x"][0]
    assert worst["value"] == pytest.approx(36.0, rel=0.02) and worst["limit"] == L["a_max"][0]
    slow = circle([0, 0, -2], 2.0, 1.0, laps=1.0, t_ramp=2.0)
    assert check_limits(slow, L) == []
    out = circle([0, 0, -2], 150.0, 1.0, laps=0.5, t_ramp=2.0)
    assert any(v["quantity"].startswith("position") for v in check_limits(out, L, dt=0.2))
    # a command source is checked for the capture volume only
    assert check_limits(StepCommand([0, 0, -1], [20, 0, -1]), L) == []
    assert check_limits(StepCommand([0, 0, -1], [200, 0, -1]), L)


def test_3211_command_pattern_and_reference_response():
    cmd = Command3211([0.0, 0.0, -2.0], direction=(0.0, 1.0, 0.0), amplitude=4.0, t_unit=1.5, t0=1.0)
    # edges at 1.0, 5.5 (3 units), 8.5 (2), 10.0 (1), 11.5 (1)
    offs = [cmd.offset(t) for t in (0.5, 1.1, 5.4, 5.6, 8.4, 8.6, 9.9, 10.1, 11.4, 11.6)]
    assert offs == [0.0, 4.0, 4.0, -4.0, -4.0, 4.0, 4.0, -4.0, -4.0, 0.0]
    rm = ReferenceModel4({"omega": 2.0, "v_max_xy": 8.0})
    rm.reset(cmd.sample(0.0).r)
    vmax = 0.0
    for k in range(int(cmd.duration / 2e-3)):
        feed(rm, cmd, k * 2e-3)
        o = rm.step(2e-3)
        vmax = max(vmax, abs(o.v[1]))
    assert 2.0 < vmax <= 8.0
    np.testing.assert_allclose(rm.out.r, [0.0, 0.0, -2.0], atol=1e-3)
