"""Delayed-vision position observer (thesis eqs. 8.6, 8.9; SPEC §2.3) on synthetic truth."""
import math

import numpy as np
import pytest

from quad_estimation import health as H
from quad_estimation import kinematic_truth as kt
from quad_estimation.position_observer import PositionObserver


def run(tr, acc, vis, params=None, r0=True, drop=None, hook=None):
    ob = PositionObserver(params, r0=tr.r[0] if r0 else None, v0=tr.v[0] if r0 else None, t0=0.0)
    vi = 0
    n = len(tr.t)
    R, V = np.zeros((n, 3)), np.zeros((n, 3))
    R[0], V[0] = tr.r[0], tr.v[0]
    for k in range(1, n):
        t = tr.t[k]
        ob.step(t, acc[k - 1], tr.q[k - 1])
        while vi < len(vis) and vis[vi][1] <= t + 1e-9:
            tc, _, y, _ = vis[vi]
            if drop is None or not (drop[0] <= tc < drop[1]):
                ob.update_vision(tc, y)
            vi += 1
        R[k], V[k] = ob.r, ob.v
        if hook is not None:
            hook(k, t, ob)
    return ob, R, V


def rms(x):
    return float(np.sqrt(np.mean(np.sum(x * x, axis=1))))


def test_replay_equals_the_delay_free_observer():
    # exact replay: once the sample captured at c has arrived, the corrected history up to c equals
    # the trajectory of an observer that received every sample at its capture time
    rng = np.random.default_rng(0)
    tr = kt.figure_eight(6.0, speed=3.0)
    _, a = kt.imu(tr, rng, accel_std=0.2, accel_bias=(0.0, 0.0, 0.2))
    vis = kt.vision(tr, rng, delay_s=0.04)
    now = [(tc, tc, y, psi) for tc, _, y, psi in vis]
    ob_d, _, _ = run(tr, a, vis, {"delay_mode": "replay"})
    ob_0, R_0, _ = run(tr, a, now, {"delay_mode": "thesis"})
    c_last = max(tc for tc, td, _, _ in vis if td <= tr.t[-1] + 1e-9)
    ks = [k for k in range(len(tr.t) - 250, len(tr.t)) if tr.t[k] <= c_last + 1e-12]
    assert len(ks) > 150
    for k in ks:
        np.testing.assert_allclose(ob_d.state_at(tr.t[k])[:3], R_0[k], atol=1e-9)
    # while the thesis form (8.9) is only approximately so
    ob_t, _, _ = run(tr, a, vis, {"delay_mode": "thesis"})
    assert max(abs(ob_t.state_at(tr.t[k])[0] - R_0[k][0]) for k in ks) > 1e-5


@pytest.mark.parametrize("profile,rate,delay,std", [("vicon", 100.0, 0.04, 0.001), ("webcam", 25.0, 0.1, 0.02)])
def test_delay_compensation(profile, rate, delay, std):
    rng = np.random.default_rng(1)
    tr = kt.figure_eight(12.0, speed=2.0)
    _, a = kt.imu(tr, rng, accel_std=0.2)
    vis = kt.vision(tr, rng, rate_hz=rate, delay_s=delay, pos_std=std)
    e = {}
    for mode in ("none", "thesis", "replay"):
        _, R, _ = run(tr, a, vis, {"profile": profile, "delay_mode": mode})
        e[mode] = rms(R[3000:] - tr.r[3000:])
    assert e["replay"] < 0.3 * e["none"]
    assert e["thesis"] < 0.3 * e["none"]
    assert e["replay"] < (0.002 if profile == "vicon" else 0.03)


def test_bz_estimation():
    rng = np.random.default_rng(2)
    tr = kt.figure_eight(30.0, speed=1.0)
    _, a = kt.imu(tr, rng, accel_std=0.1, accel_bias=(0.0, 0.0, 0.3))   # measured = true + 0.3 (body z)
    vis = kt.vision(tr, rng)
    ob, _, _ = run(tr, a, vis, {"gains": "design", "w_b": 0.1})
    assert ob.b_z == pytest.approx(-0.3, abs=0.03)                       # true = measured + b_z (8.4)


def test_dropout_coasts_and_recovers_smoothly():
    rng = np.random.default_rng(3)
    tr = kt.figure_eight(12.0, speed=2.0)
    _, a = kt.imu(tr, rng, accel_std=0.1, accel_bias=(0.15, -0.1, 0.0))  # drift while coasting
    vis = kt.vision(tr, rng)
    log = {"status": [], "std": [], "dv": []}
    prev = {"v": None}

    def hook(k, t, ob):
        log["status"].append(ob.refresh_health())
        log["std"].append(ob.pos_std)
        v = ob.v
        if prev["v"] is not None:
            log["dv"].append(float(np.linalg.norm(v - prev["v"])))
        prev["v"] = v

    ob, R, V = run(tr, a, vis, {}, drop=(4.0, 6.0), hook=hook)
    st = np.array(log["status"])
    std = np.array(log["std"])
    k_mid, k_end = 5500, 5990
    assert st[k_mid] == H.COASTING and st[3900] == H.OK
    assert std[k_end] > 5.0 * std[3900]                                 # covariance grows ...
    assert np.all(np.diff(std[4200:6000]) >= -1e-12)                    # ... monotonically while coasting
    err = np.linalg.norm(R - tr.r, axis=1)
    assert err[6030] > 0.05                                             # drifted during the dropout
    assert err[9000] < 1.5 * err[3000:3900].max() + 0.001               # re-converged
    assert st[9000] == H.OK
    # smooth recovery: no velocity step larger than the bounded correction (clip) of one vision sample,
    # k2 |e|_clip T_vision (0.021 m/s with Table 8.2, 0.030 with the sampled design), plus a dt of flight
    dv = np.array(log["dv"])[6000:7000]
    assert dv.max() < ob._k2 * ob._clip * ob.period + 0.005
    assert ob.health.count("vision") == 0


def test_rejections_and_gate():
    rng = np.random.default_rng(4)
    tr = kt.hover(1.0)
    _, a = kt.imu(tr, rng)
    ob = PositionObserver({"history_s": 0.2}, r0=(0, 0, 0), t0=0.0)
    for k in range(1, 500):
        ob.step(tr.t[k], a[k - 1], tr.q[k - 1])
    t = tr.t[499]
    assert ob.update_vision(t - 0.04, (0.0, 0.0, 0.0))
    assert not ob.update_vision(t - 0.04, (0.0, 0.0, 0.0))        # duplicate
    assert not ob.update_vision(t - 0.05, (0.0, 0.0, 0.0))        # out of order
    assert not ob.update_vision(t - 0.03, (math.nan, 0.0, 0.0))   # NaN
    assert not ob.update_vision(t + 0.6, (0.0, 0.0, 0.0))         # future beyond vision_wait_s
    r_before = ob.r.copy()
    assert not ob.update_vision(t - 0.02, (1.0, 0.0, 0.0))        # 1 m outlier: gated
    assert not ob.step(t, a[0], tr.q[0])                          # duplicate IMU stamp
    assert not ob.step(t + 0.001, (math.nan, 0, 0), tr.q[0])
    np.testing.assert_allclose(ob.r, r_before)
    c = ob.health.rejected["vision"]
    assert c[H.DUPLICATE] == 1 and c[H.OUT_OF_ORDER] == 1 and c[H.NAN] == 1 and c[H.FUTURE] == 1
    assert c[H.GATED] == 1
    assert ob.health.rejected["imu"][H.DUPLICATE] == 1 and ob.health.rejected["imu"][H.NAN] == 1


def test_too_old_measurement_rejected():
    rng = np.random.default_rng(5)
    tr = kt.hover(1.0)
    _, a = kt.imu(tr, rng)
    ob = PositionObserver({"history_s": 0.2}, r0=(0, 0, 0), t0=0.0)
    for k in range(1, 800):
        ob.step(tr.t[k], a[k - 1], tr.q[k - 1])
    assert not ob.update_vision(tr.t[799] - 0.5, (0.0, 0.0, 0.0))
    assert ob.health.rejected["vision"][H.TOO_OLD] == 1


def test_persistent_offset_is_reacquired_after_gate_reset():
    rng = np.random.default_rng(6)
    tr = kt.hover(6.0)
    _, a = kt.imu(tr, rng)
    vis = [(tc, td, y + np.array([0.5, 0.0, 0.0]), psi) for tc, td, y, psi in kt.vision(tr, rng)]
    ob, R, _ = run(tr, a, vis, {"gate_reset_count": 5})
    assert ob.health.count("vision", H.GATED) >= 4
    assert abs(R[-1, 0] - 0.5) < 0.01


def test_init_from_first_vision_and_accel_world():
    rng = np.random.default_rng(7)
    tr = kt.figure_eight(8.0, speed=2.0)
    _, a = kt.imu(tr, rng, accel_std=0.1)
    vis = kt.vision(tr, rng)
    aw = []
    ob, R, _ = run(tr, a, vis, r0=False, hook=lambda k, t, o: aw.append(o.accel_world))
    assert np.linalg.norm(R[41] - tr.r[0]) < 0.01          # the first sample (40 ms old) sets r
    aw = np.array(aw)
    assert rms(aw[3000:] - tr.a[3001:]) < 0.3
    assert rms(R[3000:] - tr.r[3000:]) < 0.003


def test_vicon_default_is_the_sampled_design():
    """The VICON profile uses eq. 8.7 on the sampled noise (observer_gains.sampled_design), the webcam keeps
    Table 8.2; on synthetic truth with the thesis's in-flight accelerometer noise (0.3 m/s^2 per 1 kHz
    sample) and a 1 mm / 100 Hz / 40 ms camera it estimates position and velocity better than Table 8.2."""
    from quad_estimation.observer_gains import TABLE_8_2, profile_sampled_gains
    assert PositionObserver({"profile": "vicon"}).K == pytest.approx(profile_sampled_gains("vicon"))
    assert PositionObserver({"profile": "webcam"}).K == pytest.approx(TABLE_8_2["webcam"], rel=0.02)
    rng = np.random.default_rng(5)
    tr = kt.figure_eight(12.0, speed=2.0)
    _, a = kt.imu(tr, rng, accel_std=0.3)
    vis = kt.vision(tr, rng, rate_hz=100.0, delay_s=0.04, pos_std=0.001)
    e = {}
    for gains in ("profile", "table"):
        _, R, V = run(tr, a, vis, {"profile": "vicon", "gains": gains})
        e[gains] = (rms(R[3000:] - tr.r[3000:]), rms(V[3000:] - tr.v[3000:]))
    assert e["profile"][0] < 0.9 * e["table"][0]
    assert e["profile"][1] < e["table"][1]


def test_first_fix_while_moving_is_acquired_without_gating():
    """The first vision fix sets r but not v (init_vel_std): with the VICON gains the observer acquires a
    vehicle moving at 2 m/s without gating a sample (a steady-state covariance at the first fix would
    gate the acquisition and diverge)."""
    rng = np.random.default_rng(7)
    tr = kt.figure_eight(4.0, speed=2.0)
    _, a = kt.imu(tr, rng, accel_std=0.1)
    vis = kt.vision(tr, rng)
    for std, ok in ((1.0, True), (0.0, False)):
        ob, R, _ = run(tr, a, vis, {"init_vel_std": std}, r0=False)
        err = np.linalg.norm(R[2000:] - tr.r[2000:], axis=1).max()
        assert (ob.health.count("vision", H.GATED) == 0 and err < 0.03) == ok


def test_vision_ahead_of_a_lagging_imu_path_waits_instead_of_being_rejected():
    """The IMU reaches the observer through the AHRS, vision straight from the tracker: on a loaded
    machine the IMU time can lag the vision capture time. Such samples wait and are applied when the
    propagation gets there (a bench run rejected every one as "future" after start-up and the estimate
    ran away); beyond vision_wait_s a stamp is still rejected as future."""
    rng = np.random.default_rng(8)
    tr = kt.hover(2.0)
    _, a = kt.imu(tr, rng)
    ob = PositionObserver(None, r0=(0.3, -0.2, 0.1), t0=0.0)        # 37 cm off: vision must pull it in
    lag = 0.15                                                     # IMU path 150 ms behind the vision
    n = len(tr.t)
    for k in range(1, n):
        ob.step(tr.t[k], a[k - 1], tr.q[k - 1])
        t_vis = tr.t[k] + lag - 0.04                               # captured 40 ms before delivery
        if k % 10 == 0 and t_vis < tr.t[-1]:
            ob.update_vision(t_vis, tr.r[min(int(round(t_vis / (tr.t[1] - tr.t[0]))), n - 1)])
    c = ob.health.rejected["vision"]
    assert c[H.FUTURE] == 0
    assert ob.health.accepted["vision"] > 150
    assert np.linalg.norm(ob.r - tr.r[-1]) < 0.01, ob.r
    assert not ob.update_vision(ob.t + 0.6, (0.0, 0.0, 0.0))
    assert ob.health.rejected["vision"][H.FUTURE] == 1


def test_a_locked_out_estimate_widens_its_covariance_and_reconverges():
    """Clipped corrections cannot pull back an estimate 3 m and 5 m/s off: after lockout_s of clipped
    innovations above diverged_error_m the observer widens its covariance (the clip follows it) and
    re-converges, without restarting at rest."""
    rng = np.random.default_rng(9)
    tr = kt.hover(4.0)
    _, a = kt.imu(tr, rng)
    for reset_s, expect in ((1.0, True), (0.0, False)):
        ob = PositionObserver({"lockout_s": reset_s}, r0=(3.0, 0.0, 0.0), v0=(5.0, 0.0, 0.0), t0=0.0)
        for k in range(1, len(tr.t)):
            ob.step(tr.t[k], a[k - 1], tr.q[k - 1])
            if k % 10 == 0 and k > 40:
                ob.update_vision(tr.t[k - 40], tr.r[k - 40])
        ok = np.linalg.norm(ob.r - tr.r[-1]) < 0.05 and np.linalg.norm(ob.v) < 0.2
        assert ok == expect and (ob.lockouts >= 1) == expect, (reset_s, ob.r, ob.v, ob.lockouts)


def test_imu_gap_reinitialises_at_the_next_vision_fix_keeping_the_bias():
    """The AHRS died and came back 2 s later: the observer does not integrate on from its stale state;
    it starts over at the next vision fix (keeping its velocity, here 0) with the z bias it had."""
    from quad_estimation.position_observer import PositionObserver

    ob = PositionObserver({"profile": "vicon"})
    ob.reset((0.0, 0.0, -1.0), (0.0, 0.0, 0.0), b_z=-0.04, t0=0.0)
    q = (1.0, 0.0, 0.0, 0.0)
    f = (0.0, 0.0, -9.81)
    t = 0.0
    for k in range(200):
        t = 0.001 * (k + 1)
        assert ob.step(t, f, q)
    assert ob.initialized and ob.gap_reinits == 0
    t += 2.0                                         # the gap: meanwhile the vehicle moved to x = 0.5
    assert ob.step(t, f, q)
    assert not ob.initialized and ob.gap_reinits == 1
    assert ob.update_vision(t - 0.04, (0.5, 0.0, -1.0))
    assert ob.initialized
    np.testing.assert_allclose(ob.r, (0.5, 0.0, -1.0), atol=1e-9)
    assert ob.b_z == pytest.approx(-0.04)
