"""4th-order reference model (thesis §6.3.2, thesis §6.3.2.1 to §6.3.2.3, R-10): poles, limits, consistency, PCH."""
import math

import numpy as np
import pytest
from scipy.linalg import expm

from quad_common.params import ParamError
from quad_common.vehicle import VehicleParams
from quad_reference import ReferenceModel4
from quad_reference.trajectories import circle, feed, lissajous

FIG612 = dict(nonlinear_limits=False, v_max_xy=10.0, v_max_z=10.0, a_max_xy=15.0, a_max_z=15.0,
              j_max_xy=60.0, j_max_z=60.0, s_max_xy=400.0, s_max_z=400.0, speed_max=50.0, omega=8.0)


def _log(rm, t_end, dt, goals=(), traj=None, nonlinear=True, held=None):
    """Run; returns arrays of r, v, a, j, s (n, 3) after each step and the nonlinear states; ``held``
    (a list) gets the snap reported before each step, after its commands (the one the step holds)."""
    rows, nl = [], []
    goals = list(goals)
    for k in range(int(round(t_end / dt))):
        t = k * dt
        while goals and goals[0][0] <= t + 1e-12:
            _, g, y = goals.pop(0)
            rm.set_goal(g, y)
        if traj is not None:
            feed(rm, traj, t)
        if held is not None:
            held.append(rm.out.s.copy())
        o = rm.step(dt)
        rows.append(np.concatenate((o.r, o.v, o.a, o.j, o.s)))
        if nonlinear:
            nl.append(rm.nonlinear_state())
    X = np.array(rows)
    return [X[:, 3 * i:3 * i + 3] for i in range(5)], nl


def _assert_limits(rm, X, nl, tol=1e-9):
    L = rm.limits
    r, v, a, j, s = X
    for arr, key in ((v, "v_max"), (a, "a_max"), (j, "j_max"), (s, "s_max")):
        ratio = np.max(np.abs(arr), axis=0) / np.array(L[key])
        assert np.all(ratio <= 1.0 + tol), (key, ratio)
    assert np.max(np.linalg.norm(v, axis=1)) <= L["speed_max"] * (1 + tol)
    if not L["nonlinear"]:
        return
    T = np.array([n["thrust"] for n in nl])
    assert T.max() <= L["thrust_max"] * (1 + tol) and T.min() >= L["thrust_min"] * (1 - tol)
    tilt = np.arccos(np.clip([n["M_WB"][8] for n in nl], -1, 1))
    assert tilt.max() <= L["tilt_max"] * (1 + 1e-3)
    pq = np.array([n["rates"][:2] for n in nl])
    assert np.abs(pq).max() <= L["rate_max"] * (1 + 1e-3)
    ang = np.array([n["ang_accel"] for n in nl])
    assert np.all(np.abs(ang).max(axis=0) <= np.array(L["angacc_max"]) * (1 + 1e-6))
    assert max(abs(n["thrust_rate"]) for n in nl) <= L["thrust_rate_max"] * (1 + 1e-3)
    assert max(abs(n["thrust_acc"]) for n in nl) <= L["thrust_acc_max"] * (1 + 1e-6)


def test_pole_placement_small_signal_equals_k0_over_s_plus_omega_to_the_4():
    w, dt = 2.5, 1e-3
    rm = ReferenceModel4({"omega": w})
    step = np.array([1e-3, -2e-3, 1.5e-3])
    (r, v, a, j, s), _ = _log(rm, 6.0, dt, goals=[(0.0, step, None)], nonlinear=False)
    # continuous transfer function w^4/(s+w)^4: step response 1 - e^-wt (1 + wt + (wt)^2/2 + (wt)^3/6)
    t = np.arange(1, len(r) + 1) * dt
    x = w * t
    resp = 1.0 - np.exp(-x) * (1 + x + x ** 2 / 2 + x ** 3 / 6)
    np.testing.assert_allclose(r, np.outer(resp, step), atol=2e-3 * np.abs(step).max())
    # exact ZOH discretisation of the closed loop: s = k0 (r_c - r) - k1 v - k2 a - k3 j, poles all at -w
    k = [w ** 4, 4 * w ** 3, 6 * w ** 2, 4 * w]
    A = np.zeros((5, 5))
    A[0, 1] = A[1, 2] = A[2, 3] = A[3, 4] = 1.0
    Ad = expm(A * dt)
    x_s = np.zeros(5)
    out = []
    for _ in range(len(r)):
        x_s[4] = k[0] * (1.0 - x_s[0]) - k[1] * x_s[1] - k[2] * x_s[2] - k[3] * x_s[3]
        x_s = Ad @ x_s
        out.append(x_s[0])
    np.testing.assert_allclose(r[:, 0], np.array(out) * step[0], atol=1e-12)
    assert np.all(np.diff(r[:, 0]) >= -1e-15)     # critically damped: monotone, no overshoot
    cl = np.poly([-w] * 4)
    assert np.allclose(cl, [1, k[3], k[2], k[1], k[0]])


def test_fig_6_12_step_respects_limits_and_is_consistent():
    rm = ReferenceModel4(FIG612)
    dt = 1e-3
    held = []
    (r, v, a, j, s), _ = _log(rm, 8.0, dt, goals=[(1.0, [20.0, 0.0, 0.0], None)], nonlinear=False, held=held)
    _assert_limits(rm, (r, v, a, j, s), None)
    assert np.abs(v).max() > 9.9 and np.abs(a).max() > 14.0 and np.abs(j).max() > 50.0   # limits used
    assert np.abs(s).max() == pytest.approx(400.0)
    assert r[-1, 0] == pytest.approx(20.0, abs=1e-6)
    # consistency: integrating the reported snap (the one reported when the step starts) reproduces r
    rr, vv, aa, jj = np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3)
    err = 0.0
    for k, sk in enumerate(held):
        rr = rr + vv * dt + aa * dt ** 2 / 2 + jj * dt ** 3 / 6 + sk * dt ** 4 / 24
        vv = vv + aa * dt + jj * dt ** 2 / 2 + sk * dt ** 3 / 6
        aa = aa + jj * dt + sk * dt ** 2 / 2
        jj = jj + sk * dt
        err = max(err, float(np.abs(rr - r[k]).max()))
    assert err < 1e-9


@pytest.mark.parametrize("params", [FIG612, {}, {"pch_enabled": True, "pch_order": 4}])
def test_reported_snap_is_the_snap_of_the_same_step(params):
    """``out.s`` belongs to the same instant as ``out.j``: the jerk one step later is ``j + s dt`` (the snap
    the model holds over the next step), for a goal step, a trajectory with feed-forward and a hedged
    reference."""
    rm = ReferenceModel4(params)
    dt = 2e-3
    rm.reset([0.0, 0.0, -1.0], v=[0.5, 0.0, 0.0], a=[1.0, -0.5, 0.2], j=[3.0, 0.0, -1.0], yaw=0.3)
    assert np.abs(rm.out.s).max() > 1.0        # engaged in motion: a snap at once, before any step
    traj = lissajous([0.0, 0.0, -1.0], 1.5, 1.0, 0.0, period=4.0, t_ramp=1.0)
    j_prev = s_prev = None
    worst = peak = 0.0
    for k in range(1500):
        t = k * dt
        if k == 300:
            rm.set_goal([4.0, -2.0, -2.0], 1.5)
        if 700 <= k < 1100:
            feed(rm, traj, t - 700 * dt)
        if "pch_enabled" in params and 400 <= k < 450:
            rm.hedge([20.0, -10.0, 5.0])
        if j_prev is not None:     # the snap reported at the start of the step just made, after its commands
            worst = max(worst, float(np.abs(rm.out.j - (j_prev + s_prev * dt)).max()))
        o = rm.out
        j_prev, s_prev = o.j.copy(), o.s.copy()
        peak = max(peak, float(np.abs(o.s).max()))
        rm.step(dt)
    assert peak > 10.0
    assert worst < 1e-9 * max(1.0, peak), worst


def test_thesis_cascade_without_strict_limits_overshoots_intermediate_limits():
    # documents why strict_limits exists: the verbatim cascade exceeds v and a limits slightly
    rm = ReferenceModel4(dict(FIG612, strict_limits=False))
    (r, v, a, j, s), _ = _log(rm, 8.0, 1e-3, goals=[(1.0, [20.0, 0.0, 0.0], None)], nonlinear=False)
    assert np.abs(v).max() > 10.01 or np.abs(a).max() > 15.01


@pytest.mark.parametrize("omega", [1.0, 3.0, 6.0, 10.0])
def test_linear_limits_random_steps(omega):
    rng = np.random.default_rng(int(omega * 10))
    P = dict(nonlinear_limits=False, omega=omega, v_max_xy=float(rng.uniform(2, 12)), v_max_z=float(rng.uniform(1, 5)),
             a_max_xy=float(rng.uniform(2, 15)), a_max_z=float(rng.uniform(2, 8)), j_max_xy=float(rng.uniform(10, 80)),
             j_max_z=float(rng.uniform(10, 60)), s_max_xy=float(rng.uniform(100, 600)), s_max_z=float(rng.uniform(80, 400)),
             speed_max=float(rng.uniform(3, 12)))
    rm = ReferenceModel4(P)
    goals = [(0.2 + 2.5 * i, rng.uniform([-40, -40, -50], [40, 40, 0]), None) for i in range(5)]
    X, _ = _log(rm, 14.0, 2e-3, goals=goals, nonlinear=False)
    _assert_limits(rm, X, None)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_nonlinear_limits_respected_under_aggressive_steps(seed):
    rng = np.random.default_rng(seed)
    P = dict(omega=float(rng.uniform(2, 6)), v_max_xy=12.0, v_max_z=6.0, a_max_xy=20.0, a_max_z=15.0,
             j_max_xy=300.0, j_max_z=300.0, s_max_xy=5000.0, s_max_z=5000.0, tilt_max_deg=float(rng.uniform(20, 55)),
             rate_max_dps=float(rng.uniform(100, 400)), angacc_fraction=float(rng.uniform(0.3, 1.0)))
    rm = ReferenceModel4(P)
    goals = [(0.1 + 3.0 * i, rng.uniform([-30, -30, -40], [30, 30, 0]), float(rng.uniform(-3, 3))) for i in range(4)]
    X, nl = _log(rm, 12.0, 2e-3, goals=goals)
    _assert_limits(rm, X, nl)
    # the physical limits are actually reached (the test would not notice a limiter that does nothing)
    L = rm.limits
    tilt = np.arccos(np.clip([n["M_WB"][8] for n in nl], -1, 1)).max()
    assert tilt > 0.9 * L["tilt_max"] or max(n["thrust"] for n in nl) > 0.9 * L["thrust_max"]


def test_aggressive_trajectory_feed_forward_is_limited():
    rm = ReferenceModel4({"omega": 4.0})
    traj = circle([0.0, 0.0, -3.0], radius=2.0, speed=9.0, laps=1.5, t_ramp=0.3)   # needs 40 m/s^2
    rm.reset(traj.sample(0.0).r)
    X, nl = _log(rm, traj.duration + 3.0, 2e-3, traj=traj)
    _assert_limits(rm, X, nl)


def test_feasible_trajectory_is_tracked_with_feed_forward():
    # Fig. 6.13: feeding v_c and a_c forward leaves the error (s^4 + k3 s^3)/(s + w)^4 r_c instead of
    # (s^4 + k3 s^3 + k2 s^2 + k1 s)/(s + w)^4 r_c; the optional jerk feed-forward leaves s^4/(s + w)^4 r_c
    traj = lissajous([0.0, 0.0, -3.0], (2.0, 1.5, 0.5), (1.0, 2.0, 1.0), (0.0, 0.0, 0.0), period=8.0, laps=1.0)
    errs = {}
    dt = 2e-3
    for mode in ("none", "va", "vaj", "vajs"):
        rm = ReferenceModel4({"omega": 3.0})
        rm.reset(traj.sample(0.0).r)
        e = 0.0
        for k in range(int(traj.duration / dt)):
            smp = traj.sample(k * dt)
            if mode == "none":
                rm.set_goal(smp.r)
            else:
                rm.set_trajectory_sample(smp.r, smp.v, smp.a, j_c=smp.j if mode.startswith("vaj") else None,
                                         s_c=smp.s if mode == "vajs" else None)
            o = rm.step(dt)
            e = max(e, float(np.linalg.norm(o.r - traj.sample((k + 1) * dt).r)))
        errs[mode] = e
    w, wy = 3.0, 2.0 * 2.0 * math.pi / 8.0         # the fastest axis: y at twice the base frequency
    s_ = 1j * wy
    expected_va = 1.5 * abs(s_ ** 4 + 12.0 * s_ ** 3) / abs(s_ + w) ** 4
    assert errs["va"] == pytest.approx(expected_va, rel=0.25)
    assert errs["va"] < 0.5 * errs["none"]
    assert errs["vaj"] < 0.3 * errs["va"]
    assert errs["vajs"] < 0.05 * errs["vaj"]      # with the snap too the model has no lag left


def test_heading_wraps_the_short_way():
    rm = ReferenceModel4()
    rm.reset([0, 0, -1], yaw=3.0)
    rm.set_goal([0, 0, -1], -3.0)
    yaws = []
    for _ in range(3000):
        o = rm.step(2e-3)
        yaws.append(o.yaw)
        assert -math.pi <= o.yaw < math.pi
        assert abs(o.yaw_rate) <= math.radians(90.0) + 1e-9
        assert abs(o.yaw_acc) <= rm.yaw_acc_max + 1e-9
    assert abs(math.remainder(yaws[-1] + 3.0, 2 * math.pi)) < 1e-3
    assert min(abs(y) for y in yaws) > 2.9      # went through +-pi, not through 0


def test_engagement_from_moving_state_without_jump():
    rm = ReferenceModel4()
    r0, v0, a0 = np.array([1.0, -2.0, -3.0]), np.array([2.0, 1.0, -0.5]), np.array([0.5, -0.3, 0.2])
    o = rm.reset(r0, v0, a0, yaw=1.0, yaw_rate=0.2)
    np.testing.assert_allclose(o.r, r0)
    np.testing.assert_allclose(o.v, v0)
    dt = 2e-3
    o = rm.step(dt)
    np.testing.assert_allclose(o.r, r0 + v0 * dt + a0 * dt ** 2 / 2, atol=1e-6)
    np.testing.assert_allclose(o.v, v0 + a0 * dt, atol=1e-3)
    assert o.yaw == pytest.approx(1.0 + 0.2 * dt, abs=1e-5)
    prev = o.r.copy()
    for _ in range(3000):
        o = rm.step(dt)
        assert np.linalg.norm(o.r - prev) < 10.0 * dt      # no jump anywhere
        prev = o.r.copy()
    np.testing.assert_allclose(o.r, r0, atol=1e-3)           # holds the engagement point


def _pch_run(pch: bool):
    """Double-integrator plant with |a| <= 1.5 m/s^2 behind an RD2 error controller; PCH on order 2."""
    rm = ReferenceModel4({"omega": 3.0, "pch_enabled": pch, "pch_order": 2, "a_max_xy": 5.0})
    dt = 2e-3
    r, v = np.zeros(3), np.zeros(3)
    rm.set_goal([10.0, 0.0, 0.0])
    kp, kd = 9.0, 6.0
    err, ref_at_2s = 0.0, None
    for k in range(int(12.0 / dt)):
        o = rm.out
        a_cmd = o.a + kd * (o.v - v) + kp * (o.r - r)
        a_ach = np.clip(a_cmd, -1.5, 1.5)
        if pch:
            rm.hedge(a_cmd - a_ach)
        r = r + v * dt + a_ach * dt ** 2 / 2
        v = v + a_ach * dt
        o = rm.step(dt)
        err = max(err, float(np.linalg.norm(o.r - r)))
        if abs((k + 1) * dt - 2.0) < 1e-9:
            ref_at_2s = float(o.r[0])
    return err, ref_at_2s, r


def test_pch_slows_reference_under_saturation():
    err_off, ref_off, r_off = _pch_run(False)
    err_on, ref_on, r_on = _pch_run(True)
    assert ref_on < ref_off - 0.5            # the reference is slowed
    assert err_on < 0.5 * err_off            # and the vehicle stays close to it
    assert r_on[0] == pytest.approx(10.0, abs=0.05)


def test_hedge_rejected_when_disabled_or_invalid():
    rm = ReferenceModel4()
    assert rm.hedge([1.0, 0.0, 0.0]) is False
    rm = ReferenceModel4({"pch_enabled": True})
    assert rm.hedge([float("nan"), 0, 0]) is False
    assert rm.hedge([1.0, 0.0, 0.0], order=4) is False
    assert rm.hedge([1.0, 0.0, 0.0]) is True
    assert rm.hedge_rejected == 2


def test_hedge_times_out():
    rm = ReferenceModel4({"pch_enabled": True, "pch_order": 2, "pch_timeout": 0.05})
    rm.hedge([5.0, 0.0, 0.0])
    for _ in range(100):
        rm.step(2e-3)
    moved = rm.out.r[0]
    for _ in range(3000):
        rm.step(2e-3)
    assert moved < 0.0                      # hedge pushed it back briefly
    assert rm.out.r[0] == pytest.approx(0.0, abs=1e-4)   # then it is dropped and the goal recovered


def test_goal_validation():
    rm = ReferenceModel4({"capture_min": [-5.0, -5.0, -3.0], "capture_max": [5.0, 5.0, 0.0]})
    with pytest.raises(ValueError, match="capture volume"):
        rm.set_goal([6.0, 0.0, -1.0])
    with pytest.raises(ValueError, match="not finite"):
        rm.set_goal([float("nan"), 0.0, -1.0])
    with pytest.raises(ValueError):
        rm.set_trajectory_sample([0, 0, -1], [float("inf"), 0, 0])
    with pytest.raises(ValueError):
        rm.set_goal([0, 0])
    rm.set_goal([1.0, 2.0, -1.0])
    assert rm.validate_goal([1, 2, -1]) == (1.0, 2.0, -1.0)
    with pytest.raises(ValueError):
        rm.step(float("nan"))
    with pytest.raises(ParamError):
        ReferenceModel4({"omega": 100.0})
    with pytest.raises(ParamError):
        ReferenceModel4({"capture_min": [1.0, 0.0, 0.0], "capture_max": [0.0, 1.0, 1.0]})
    with pytest.raises(ParamError, match="hover thrust"):
        ReferenceModel4(vehicle=VehicleParams(mass=1.5))


def test_large_dt_is_subdivided_and_output_object_reused():
    a, b = ReferenceModel4(), ReferenceModel4()
    a.set_goal([3.0, 0.0, -2.0])
    b.set_goal([3.0, 0.0, -2.0])
    out = a.step(0.05)
    for _ in range(5):
        b.step(0.01)
    assert out is a.out
    np.testing.assert_allclose(a.out.r, b.out.r, atol=1e-12)
    assert np.all(np.isfinite(a.out.s))


def test_f2_block_limits_thrust_on_body_z_only_and_tilt_separately():
    # thesis §6.3.2.3: T_d limited on body z only, attitude (g_xy) kept - no proportional scaling
    rm = ReferenceModel4({"a_max_xy": 50.0, "a_max_z": 50.0})
    mw = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)        # level reference attitude
    m = rm.mass
    ax, ay, az = rm._limit_accel(2.0, -1.0, -20.0, mw, mw, m * 9.81)
    assert (ax, ay) == pytest.approx((2.0, -1.0))             # horizontal part untouched
    assert m * (9.81 - az) == pytest.approx(rm.thrust_hi)    # thrust at its upper limit
    ax, ay, az = rm._limit_accel(30.0, 0.0, 0.0, mw, mw, m * 9.81)
    assert ax == pytest.approx(rm.gxy_max) and az == pytest.approx(0.0)   # tilt limit, thrust kept
    assert rm._limit_accel(1.0, 0.5, -1.0, mw, mw, m * 9.81) == (1.0, 0.5, -1.0)   # inside: unchanged
