"""AHRS error-state Kalman filter (thesis §4.2.1, eqs. 4.5-4.20) on synthetic truth."""
import math

import numpy as np
import pytest

from quad_common.rotations import (G0, dcm_from_quat, quat_angle_between, quat_from_euler, quat_from_rotvec,
                                   quat_integrate, quat_mul)
from quad_estimation import health as H
from quad_estimation import kinematic_truth as kt
from quad_estimation.ahrs_eskf import AhrsEskf
from quad_estimation.float_kernels import dcm_f, quat_inject_f, quat_step_exact_f, quat_step_thesis_f


def run(tr, gyro, acc, params=None, q0=None, vis=None, mag=None, comp=True):
    ah = AhrsEskf(params, q0=tr.q[0] if q0 is None else q0, t0=0.0)
    vi = mi = 0
    err = np.zeros(len(tr.t))
    for k in range(1, len(tr.t)):
        t = tr.t[k]
        ah.predict(t, gyro[k - 1])
        ah.update_accel(acc[k], tr.a[k] if comp else None, 1e4)    # truth acceleration: no bandwidth cap
        while vis is not None and vi < len(vis) and vis[vi][1] <= t + 1e-9:
            ah.update_heading(vis[vi][0], vis[vi][3])
            vi += 1
        while mag is not None and mi < len(mag) and mag[mi][0] <= t + 1e-9:
            ah.update_mag(mag[mi][0], mag[mi][1])
            mi += 1
        err[k] = math.degrees(quat_angle_between(ah.q_tuple, tr.q[k]))
    return ah, err


def test_float_kernels_match_quad_common():
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = quat_from_euler(*rng.uniform(-1.5, 1.5, 3))
        w = rng.normal(0, 2.0, 3)
        np.testing.assert_allclose(np.array(dcm_f(*q)).reshape(3, 3), dcm_from_quat(q), atol=1e-12)
        np.testing.assert_allclose(quat_step_exact_f(*q, *w, 0.01), quat_integrate(q, w, 0.01), atol=1e-12)
        np.testing.assert_allclose(quat_step_thesis_f(*q, *w, 0.001, 50.0), quat_integrate(q, w, 0.001, 50.0),
                                   atol=1e-12)
        d = rng.normal(0, 0.01, 3)
        ref = quat_mul(quat_from_rotvec(d), q)
        assert quat_angle_between(quat_inject_f(*q, *d), ref) < 1e-5


@pytest.mark.parametrize("axis,sign", [(0, 1.0), (0, -1.0), (1, 1.0), (1, -1.0)])
def test_accel_update_sign_eq_4_19(axis, sign):
    # true attitude tilted by 2 deg about x (roll) or y (pitch); the estimate is level. One
    # accelerometer update must move the estimate towards the truth (4.19 with docs/thesis.md E-07).
    e = [0.0, 0.0, 0.0]
    e[axis] = sign * math.radians(2.0)
    q_true = quat_from_euler(*e)
    f_b = dcm_from_quat(q_true).T @ np.array([0.0, 0.0, -G0])
    ah = AhrsEskf({"accel_std": 0.01, "accel_guard": False}, t0=0.0)
    ah.update_accel(f_b)
    assert quat_angle_between(ah.q_tuple, q_true) < 0.05 * math.radians(2.0)


def test_convergence_from_wrong_initial_attitude():
    rng = np.random.default_rng(1)
    tr = kt.hover(8.0, q0=quat_from_euler(0.1, -0.05, 0.3), omega=(0.0, 0.0, 0.2))
    g, a = kt.imu(tr, rng)
    vis = kt.vision(tr, rng)
    q_wrong = quat_from_euler(0.1 + math.radians(30), -0.05 - math.radians(20), 0.3 + math.radians(90))
    ah, err = run(tr, g, a, q0=q_wrong, vis=vis)
    assert err[1] > 90.0
    assert np.max(err[3000:]) < 0.3
    assert ah.refresh_health() == H.OK


def test_gyro_bias_estimation():
    rng = np.random.default_rng(2)
    tr = kt.figure_eight(20.0, speed=1.0, yaw_amp=0.5)
    bias = np.array([0.01, -0.02, 0.015])
    g, a = kt.imu(tr, rng, gyro_bias=bias)
    vis = kt.vision(tr, rng)
    ah, err = run(tr, g, a, params={"estimate_gyro_bias": True, "gyro_bias_init_std": 0.03}, vis=vis)
    np.testing.assert_allclose(ah.gyro_bias, bias, atol=1e-3)
    # without bias estimation the same data leave a larger attitude error
    _, err0 = run(tr, g, a, vis=vis)
    assert np.sqrt(np.mean(err[10000:] ** 2)) < 0.5 * np.sqrt(np.mean(err0[10000:] ** 2))


def test_translational_compensation_beats_thesis_update_in_a_figure_eight():
    rng = np.random.default_rng(3)
    tr = kt.figure_eight(20.0, speed=3.0)
    g, a = kt.imu(tr, rng)
    vis = kt.vision(tr, rng)
    _, e_comp = run(tr, g, a, vis=vis, comp=True)
    _, e_thesis = run(tr, g, a, params={"accel_compensation": "none", "accel_guard": False, "accel_std": 10.0},
                      vis=vis)
    rms = lambda e: float(np.sqrt(np.mean(e[5000:] ** 2)))
    assert rms(e_comp) < 0.2
    assert rms(e_thesis) > 5.0 * rms(e_comp)


def test_guard_skips_implausible_specific_force_and_gyro_saturation():
    ah = AhrsEskf({}, t0=0.0)
    ah.predict(0.001, (0.0, 0.0, 0.0))
    q_before = ah.q_tuple
    assert not ah.update_accel((0.0, 0.0, -30.0))        # |f| 3 g at rest: guard
    assert ah.health.count("accel", H.GUARD) == 1
    assert ah.q_tuple == q_before
    # gyro saturated: the accelerometer update is skipped for sat_hold_s, health DEGRADED
    lim = math.radians(400.0)
    ah.predict(0.002, (lim, 0.0, 0.0))
    assert ah.saturated and ah.refresh_health() == H.DEGRADED
    assert not ah.update_accel((0.0, 0.0, -G0))
    assert ah.health.count("accel", H.SATURATED) == 1
    var_sat = ah.P[0, 0]
    t = 0.002
    for _ in range(300):
        t += 0.001
        ah.predict(t, (0.0, 0.0, 0.0))
    assert not ah.saturated
    assert ah.update_accel((0.0, 0.0, -G0))
    assert var_sat > math.radians(0.05) ** 2          # the saturation grew the variance


def test_rejections_nan_future_old_duplicate_out_of_order():
    ah = AhrsEskf({"history_s": 0.1}, t0=0.0)
    t = 0.0
    for _ in range(300):
        t += 0.001
        ah.predict(t, (0.0, 0.0, 0.1))
    assert not ah.predict(t, (0.0, 0.0, 0.1))                    # duplicate stamp
    assert not ah.predict(t - 0.01, (0.0, 0.0, 0.1))             # out of order
    assert not ah.predict(t + 0.001, (math.nan, 0.0, 0.0))
    assert not ah.update_accel((math.inf, 0.0, -G0))
    assert not ah.update_heading(t + 0.1, 0.0)                   # future
    assert not ah.update_heading(t - 0.5, 0.0)                   # older than the 0.1 s history
    assert not ah.update_heading(t - 0.05, math.nan)
    assert ah.update_heading(t - 0.05, ah.yaw)
    assert not ah.update_heading(t - 0.05, ah.yaw)               # duplicate capture stamp
    assert not ah.update_heading(t - 0.06, ah.yaw)               # out of order
    assert not ah.update_mag(t, (math.nan, 0.0, 0.0))
    c = ah.health.rejected
    assert c["gyro"][H.DUPLICATE] == 1 and c["gyro"][H.OUT_OF_ORDER] == 1 and c["gyro"][H.NAN] == 1
    assert c["accel"][H.NAN] == 1
    assert c["vision_heading"][H.FUTURE] == 1 and c["vision_heading"][H.TOO_OLD] == 1
    assert c["vision_heading"][H.NAN] == 1 and c["vision_heading"][H.DUPLICATE] == 1
    assert c["vision_heading"][H.OUT_OF_ORDER] == 1 and c["mag"][H.NAN] == 1
    assert all(math.isfinite(x) for x in ah.q_tuple)


def test_heading_stamped_a_hair_before_the_history_is_used_not_raised():
    """A heading stamped within the 1 ns tolerance below the oldest buffered entry passes the stamp checks;
    the lookup then bracketed at index -1, the ring's slot before the oldest, and raised TypeError on an
    empty slot (a vision stream stamped 1 ms after capture, the navigation core on a recorded flight)."""
    ah = AhrsEskf({"history_s": 0.1}, t0=0.0)
    t = 0.0
    for _ in range(30):
        t += 0.001
        ah.predict(t, (0.0, 0.0, 0.1))
    oldest = ah._hist.oldest_t
    assert ah.update_heading(oldest - 5e-10, ah.yaw)
    assert all(math.isfinite(x) for x in ah.q_tuple)


def test_delayed_heading_is_compared_with_the_buffered_yaw():
    # constant yaw rate 1 rad/s, vision heading 40 ms late: comparing with the current yaw would
    # pull the estimate ~40 mrad back; the buffered comparison (8.8) keeps it on the truth
    rng = np.random.default_rng(4)
    tr = kt.hover(5.0, omega=(0.0, 0.0, 1.0))
    g, a = kt.imu(tr, rng)
    vis = kt.vision(tr, rng, delay_s=0.04, yaw_std=0.002)
    _, err = run(tr, g, a, vis=vis)
    undelayed = [(tc + 0.04, td, r, y) for tc, td, r, y in vis]   # pretend the samples are current
    _, err_naive = run(tr, g, a, vis=undelayed)
    assert np.max(err[2000:]) < 0.15
    assert np.mean(err_naive[2000:]) > 5.0 * np.mean(err[2000:])


def test_magnetometer_heading_with_declination():
    rng = np.random.default_rng(5)
    tr = kt.hover(6.0, q0=quat_from_euler(0.05, 0.1, 1.0), omega=(0.0, 0.0, 0.1))
    g, a = kt.imu(tr, rng)
    dec = math.radians(3.0)
    field = (0.21 * math.cos(dec), 0.21 * math.sin(dec), 0.43)
    mag = kt.magnetometer(tr, rng, field_w=field, std=0.002)
    q0 = quat_from_euler(0.05, 0.1, 0.0)
    assert math.degrees(quat_angle_between(q0, tr.q[0])) > 50.0
    ah, err = run(tr, g, a, params={"mag_declination_deg": 3.0}, q0=q0, mag=mag)
    assert np.max(err[4000:]) < 0.5


def test_heading_outlier_gated_then_reacquired_after_persistent_offset():
    ah = AhrsEskf({"heading_gate_reset_count": 20, "init_att_std_deg": 1.0}, t0=0.0)
    t = 0.0
    for k in range(50):
        t += 0.001
        ah.predict(t, (0.0, 0.0, 0.0))
        ah.update_heading(t, 0.0)
    assert not ah.update_heading(t, math.radians(90.0))           # same stamp: duplicate, ignored
    assert ah.health.count("vision_heading", H.DUPLICATE) == 1
    t += 0.001
    ah.predict(t, (0.0, 0.0, 0.0))
    assert not ah.update_heading(t, math.radians(90.0))           # single outlier: gated
    assert abs(ah.yaw) < 1e-3
    for k in range(200):                                          # the heading reference really moved
        t += 0.001
        ah.predict(t, (0.0, 0.0, 0.0))
        ah.update_heading(t, math.radians(90.0))
    assert abs(ah.yaw - math.radians(90.0)) < math.radians(1.0)
    assert ah.health.count("vision_heading", H.GATED) >= 20


def test_cascade_gain_cap_keeps_the_ahrs_observer_loop_stable():
    # compensated AHRS + slow webcam-like observer with a gyro bias: with a high AHRS gain and no
    # cap the coupled loop diverges; with the cap (fraction of the observer's sqrt(k2)) it does not
    from quad_estimation.position_observer import PositionObserver
    rng = np.random.default_rng(8)
    tr = kt.figure_eight(15.0, speed=1.2, A=0.7, B=0.3)
    g, a = kt.imu(tr, rng, gyro_std=0.003, accel_std=0.3, gyro_bias=(0.005, -0.004, 0.001))
    vis = kt.vision(tr, rng, rate_hz=25, delay_s=0.1, pos_std=0.05, yaw_std=0.03)

    def max_err(bandwidth):
        ah = AhrsEskf({"estimate_gyro_bias": True, "gyro_bias_init_std": 0.02, "accel_comp_std": 0.3,
                       "heading_std_vision": 0.03}, q0=tr.q[0], t0=0.0)
        ob = PositionObserver({"profile": "webcam", "gains": "design", "w_a": 0.1, "w_b": 0.01, "v": 0.05,
                               "lockout_s": 0.0},   # the loop itself, no lock-out widening
                              r0=tr.r[0], v0=tr.v[0], t0=0.0)
        vi, emax = 0, 0.0
        for k in range(1, len(tr.t)):
            t = tr.t[k]
            ah.predict(t, g[k - 1])
            ob.step(t, a[k - 1], ah.q_tuple)
            ah.update_accel(a[k - 1], ob.accel_world_if_aided,
                            ob.accel_world_bandwidth if bandwidth is None else bandwidth)
            while vi < len(vis) and vis[vi][1] <= t + 1e-9:
                ob.update_vision(vis[vi][0], vis[vi][2])
                ah.update_heading(vis[vi][0], vis[vi][3])
                vi += 1
            if k > 2000:
                emax = max(emax, float(np.linalg.norm(ob.r - tr.r[k])))
            assert all(math.isfinite(x) for x in ah.q_tuple)
        return emax

    capped, uncapped = max_err(None), max_err(1e6)
    assert capped < 0.6
    assert uncapped > 10.0 * capped
