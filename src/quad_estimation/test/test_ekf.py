"""Full-state EKF (thesis §4.2.3, §8.2) on synthetic truth with GPS, baro and magnetometer."""
import math

import numpy as np
import pytest

from quad_common.geodesy import ned_to_geodetic, pressure_from_altitude
from quad_common.rotations import quat_angle_between, quat_from_euler, quat_mul
from quad_estimation import health as H
from quad_estimation import kinematic_truth as kt
from quad_estimation.ekf_full import FullStateEkf

ORIGIN = (48.2656, 11.6708, 480.0)
FIELD = (2.1e-5, 1.1e-6, 4.3e-5)


def gps_samples(tr, rng, std=(1.0, 1.0, 2.0), vstd=0.1, delay=0.1, rate=5.0, gm=None, outage=None,
                jump=(0.0, 0.0, 0.0)):
    """(t_capture, t_delivery, r, v) with white noise, optional Gauss-Markov error (sigma, tau),
    an outage window and a position jump of the error after the outage (re-acquisition)."""
    step = int(round(1.0 / (rate * tr.dt)))
    out, e = [], np.zeros(3)
    if gm is not None:
        e = np.asarray(gm[0]) * rng.standard_normal(3)
    a = math.exp(-1.0 / (rate * gm[1])) if gm is not None else 0.0
    jumped = False
    for k in range(0, len(tr.t), step):
        tc = tr.t[k]
        if gm is not None:
            e = a * e + math.sqrt(1 - a * a) * np.asarray(gm[0]) * rng.standard_normal(3)
        if outage is not None and outage[0] <= tc < outage[1]:
            continue
        if outage is not None and tc >= outage[1] and not jumped:
            e = e + np.asarray(jump)
            jumped = True
        r = tr.r[k] + e + np.asarray(std) * rng.standard_normal(3)
        v = tr.v[k] + vstd * rng.standard_normal(3)
        out.append((tc, tc + delay, r, v))
    return out


def run(tr, gyro, acc, gps, params=None, r0=None, q0=None, baro_bias=0.0, mag=True, geodetic=False, hook=None,
        rng=None):
    p = {"origin": list(ORIGIN), "mag_declination_deg": math.degrees(math.atan2(FIELD[1], FIELD[0]))}
    p.update(params or {})
    ekf = FullStateEkf(p, r0=tr.r[0] if r0 is None else r0, v0=tr.v[0], q0=tr.q[0] if q0 is None else q0, t0=0.0)
    rng = rng or np.random.default_rng(99)
    mags = kt.magnetometer(tr, rng, field_w=FIELD, std=1e-7) if mag else []
    gi = mi = 0
    n = len(tr.t)
    R, Q = np.zeros((n, 3)), np.zeros((n, 4))
    R[0], Q[0] = ekf.r, ekf.q
    for k in range(1, n):
        t = tr.t[k]
        ekf.predict(t, gyro[k - 1], acc[k - 1])
        if k % 20 == 0:     # 50 Hz barometer
            ekf.update_baro(t, pressure_from_altitude(ORIGIN[2] - tr.r[k, 2] + baro_bias) + 0.5 * rng.standard_normal())
        while mi < len(mags) and mags[mi][0] <= t + 1e-9:
            ekf.update_mag(mags[mi][0], mags[mi][1])
            mi += 1
        while gi < len(gps) and gps[gi][1] <= t + 1e-9:
            tc, _, r, v = gps[gi]
            if hook is not None:
                hook("before_gps", k, ekf)
            if geodetic:
                lat, lon, alt = ned_to_geodetic(r[0], r[1], r[2], ORIGIN)
                ekf.update_gps(tc, lat, lon, alt, v)
            else:
                ekf.update_gps_ned(tc, r, v)
            if hook is not None:
                hook("after_gps", k, ekf)
            gi += 1
        R[k], Q[k] = ekf.r, ekf.q
        if hook is not None:
            hook("step", k, ekf)
    return ekf, R, Q


def att_err(Q, tr, k0):
    return np.degrees([quat_angle_between(Q[k], tr.q[k]) for k in range(k0, len(tr.t), 10)])


def rms(x):
    return float(np.sqrt(np.mean(np.asarray(x) ** 2)))


@pytest.fixture(scope="module")
def flight():
    rng = np.random.default_rng(10)
    tr = kt.figure_eight(40.0, speed=3.0, yaw_amp=0.6)
    g, a = kt.imu(tr, rng, gyro_std=0.003, accel_std=0.3, accel_bias=(0.1, -0.1, 0.15))
    return tr, g, a, rng


def test_converges_and_estimates_accel_bias(flight):
    tr, g, a, rng = flight
    gps = gps_samples(tr, rng)
    q0 = quat_mul(quat_from_euler(0.05, -0.04, 0.2), tr.q[0])          # 3 deg tilt, 11 deg yaw off
    ekf, R, Q = run(tr, g, a, gps, {}, r0=tr.r[0] + np.array([3.0, -2.0, 0.0]), q0=q0)
    assert att_err(Q, tr, 0)[0] > 10.0
    assert rms(att_err(Q, tr, 25000)) < 0.4
    assert rms(np.linalg.norm(R[15000:] - tr.r[15000:], axis=1)) < 0.8
    np.testing.assert_allclose(ekf.accel_bias, (-0.1, 0.1, -0.15), atol=0.05)   # true = measured + b_a (4.35)
    assert ekf.refresh_health() == H.OK
    assert ekf.health.count() == 0


def test_geodetic_input_equals_local_input(flight):
    tr, g, a, rng = flight
    n = 4000
    sub = kt.Truth(tr.t[:n], tr.r[:n], tr.v[:n], tr.a[:n], tr.q[:n], tr.omega[:n], tr.f_b[:n], tr.dt)
    gps = gps_samples(sub, np.random.default_rng(1))
    e1, R1, _ = run(sub, g, a, gps, {}, rng=np.random.default_rng(2))
    e2, R2, _ = run(sub, g, a, gps, {}, geodetic=True, rng=np.random.default_rng(2))
    np.testing.assert_allclose(R1, R2, atol=1e-6)


def test_outage_coasts_and_recovery_bounds_attitude_steps(flight):
    tr, g, a, rng = flight
    gps = gps_samples(tr, np.random.default_rng(3), outage=(15.0, 25.0), jump=(6.0, -4.0, 3.0))
    bound = 0.1
    for params, expect_bounded in (({"max_att_step_deg": bound}, True), ({"max_att_step_deg": 0.0,
                                                                          "recovery_s": 0.0}, False)):
        log = {"steps": [], "status": {}, "std": {}}
        state = {}

        def hook(kind, k, ekf):
            if kind == "before_gps":
                state["q"] = ekf.q_tuple
            elif kind == "after_gps" and 25.0 < tr.t[k] < 31.0:      # the recovery window
                log["steps"].append(math.degrees(quat_angle_between(state["q"], ekf.q_tuple)))
            elif kind == "step" and k in (14000, 20000, 24900, 40000 - 1):
                log["status"][k] = ekf.refresh_health()
                log["std"][k] = math.sqrt(ekf.P[0, 0])

        ekf, R, Q = run(tr, g, a, gps, params, hook=hook)
        assert log["status"][14000] == H.OK and log["status"][20000] == H.COASTING
        assert log["std"][24900] > 3.0 * log["std"][14000]
        steps = np.array(log["steps"])
        if expect_bounded:
            assert steps.max() <= bound + 1e-6
            assert log["status"][39999] == H.OK
            assert rms(att_err(Q, tr, 30000)) < 0.6
        else:
            unbounded_max = steps.max()
    assert unbounded_max > bound        # the jump the bound prevents is real


def test_outlier_fix_gated_then_reacquired(flight):
    tr, g, a, rng = flight
    n = 15000
    sub = kt.Truth(tr.t[:n], tr.r[:n], tr.v[:n], tr.a[:n], tr.q[:n], tr.omega[:n], tr.f_b[:n], tr.dt)
    gps = gps_samples(sub, np.random.default_rng(4))
    bad = list(gps)
    i = 30
    bad[i] = (bad[i][0], bad[i][1], bad[i][2] + np.array([80.0, 0.0, 0.0]), bad[i][3])
    ekf, R, _ = run(sub, g, a, bad, {})
    assert ekf.health.count("gps", H.GATED) == 1
    assert np.max(np.linalg.norm(R - sub.r, axis=1)[8000:]) < 3.0
    # a persistent offset (e.g. a datum change) is re-acquired after gate_reset_count fixes, by a
    # bounded slew: the position moves towards it while the attitude stays undisturbed
    shifted = [(tc, td, r + (np.array([60.0, 0.0, 0.0]) if tc > 5.0 else 0.0), v) for tc, td, r, v in gps]
    Q0 = run(sub, g, a, gps, {})[2]
    ekf, R, Q = run(sub, g, a, shifted, {"gate_reset_count": 5})
    assert ekf.health.count("gps", H.GATED) == 4
    moved = R[:, 0] - sub.r[:, 0]
    assert moved[-1] > 10.0 and np.all(np.diff(moved[6000::500]) > 0.0)
    assert np.max(np.abs(att_err(Q, sub, 6000) - att_err(Q0, sub, 6000))) < 1.0


def test_rejections(flight):
    tr, g, a, rng = flight
    ekf = FullStateEkf({"history_s": 0.3, "origin": list(ORIGIN)}, r0=tr.r[0], v0=tr.v[0], q0=tr.q[0], t0=0.0)
    for k in range(1, 1000):
        ekf.predict(tr.t[k], g[k - 1], a[k - 1])
    t = tr.t[999]
    r = tr.r[900]
    assert not ekf.predict(t, g[0], a[0])                                 # duplicate IMU stamp
    assert not ekf.predict(t + 0.001, (math.nan, 0, 0), a[0])
    assert not ekf.update_gps_ned(t + 1.0, r)                             # future
    assert not ekf.update_gps_ned(t - 0.6, r)                             # older than the history
    assert not ekf.update_gps_ned(t - 0.1, (math.nan, 0.0, 0.0))
    assert not ekf.update_gps(t - 0.1, math.nan, 11.0, 480.0)
    assert ekf.update_gps_ned(tr.t[900], r, tr.v[900])
    assert not ekf.update_gps_ned(tr.t[900], r, tr.v[900])                # duplicate
    assert not ekf.update_gps_ned(tr.t[890], r, tr.v[900])                # out of order
    assert not ekf.update_baro(t, -5.0)
    assert not ekf.update_mag(t, (0.0, math.inf, 0.0))
    c = ekf.health.rejected
    assert c["imu"][H.DUPLICATE] == 1 and c["imu"][H.NAN] == 1
    assert c["gps"][H.FUTURE] == 1 and c["gps"][H.TOO_OLD] == 1 and c["gps"][H.NAN] == 2
    assert c["gps"][H.DUPLICATE] == 1 and c["gps"][H.OUT_OF_ORDER] == 1
    assert c["baro"][H.NAN] == 1 and c["mag"][H.NAN] == 1
    assert all(math.isfinite(x) for x in ekf.r) and all(math.isfinite(x) for x in ekf.q)


def test_delay_replay_beats_ignoring_the_delay(flight):
    tr, g, a, rng = flight
    n = 20000
    sub = kt.Truth(tr.t[:n], tr.r[:n], tr.v[:n], tr.a[:n], tr.q[:n], tr.omega[:n], tr.f_b[:n], tr.dt)
    gps = gps_samples(sub, np.random.default_rng(5), std=(0.05, 0.05, 0.05), vstd=0.02, delay=0.25)
    err = {}
    for mode in ("none", "thesis", "replay"):
        _, R, _ = run(sub, g, a, gps, {"delay_mode": mode, "gps_pos_std": [0.05, 0.05, 0.05], "gps_vel_std": 0.02,
                                       "use_gps_accuracy": False, "history_s": 0.5})
        err[mode] = rms(np.linalg.norm(R[8000:] - sub.r[8000:], axis=1))
    assert err["replay"] < 0.3 * err["none"]
    assert err["thesis"] < 0.5 * err["none"]


def test_gps_error_states_and_baro_zeroing():
    rng = np.random.default_rng(6)
    tr = kt.figure_eight(60.0, speed=3.0)
    g, a = kt.imu(tr, rng, gyro_std=0.003, accel_std=0.3)
    gps = gps_samples(tr, rng, std=(0.3, 0.3, 0.6), gm=((2.0, 2.0, 4.0), 30.0))
    common = {"init_pos_std": 0.1, "init_vel_std": 0.1}
    _, R0, _ = run(tr, g, a, gps, dict(common), baro_bias=3.0)
    _, R1, _ = run(tr, g, a, gps, dict(common, gps_error_states=True), baro_bias=3.0)
    e0 = rms(np.linalg.norm(R0[5000:, :2] - tr.r[5000:, :2], axis=1))
    e1 = rms(np.linalg.norm(R1[5000:, :2] - tr.r[5000:, :2], axis=1))
    assert e1 < 0.6 * e0
    # the 3 m barometer offset is zeroed on the first sample: altitude follows the truth
    assert rms(R1[5000:, 2] - tr.r[5000:, 2]) < 0.5
