"""The position observer's core learns the vision delay of fixes stamped at delivery: the estimate
converges on a figure-eight from a configured value 50 % off and the position error comes down to the
one with the true delay given; at rest the configured value holds."""
import math

import numpy as np
import pytest

from quad_estimation import kinematic_truth as KT
from quad_estimation.navigation import PositionEstimation


def _instantaneous(held):
    """kinematic_truth's rates are held over [t_k, t_k+1) (its attitude integrates them so); an IMU's sample is
    the rate at its stamp, which is the mean of the held rates either side to second order."""
    out = held.copy()
    out[1:] = 0.5 * (held[1:] + held[:-1])
    return out


def _run(truth, d_true, params, seed=1):
    rng = np.random.default_rng(seed)
    gyro, acc = KT.imu(truth, rng, accel_bias=(0.05, -0.04, 0.1))
    gyro = _instantaneous(gyro)
    fixes = KT.vision(truth, rng, rate_hz=100.0, delay_s=d_true, pos_std=5e-4)
    pe = PositionEstimation(params, profile="vicon")
    j, err = 0, []
    for k, t in enumerate(truth.t):
        pe.set_attitude(t, truth.q[k])
        while j < len(fixes) and fixes[j][1] <= t + 1e-12:
            _tc, td, r, _yaw = fixes[j]
            pe.push_vision(td, r)              # stamped at delivery: the delay is unknown to the stamp
            j += 1
        pe.push_imu(t, gyro[k], acc[k])
        if pe.valid and t > 0.6 * truth.t[-1]:
            err.append(np.linalg.norm(pe.r - truth.r[k]))
    return pe, math.sqrt(np.mean(np.square(err)))


@pytest.mark.parametrize("d_true", [0.04, 0.2])
def test_delay_learned_from_a_wrong_configured_value(d_true):
    truth = KT.figure_eight(20.0, speed=3.0)
    pe, rmse = _run(truth, d_true, {"vision_delay": {"initial": 0.5 * d_true, "apply": True}})
    st = pe.status()
    assert st["vision_delay_in_use"], st
    assert abs(st["vision_delay"] - d_true) < 0.003, st
    _, rmse_known = _run(truth, d_true, {"vision_delay": {"initial": d_true, "enabled": False}})
    _, rmse_wrong = _run(truth, d_true, {"vision_delay": {"initial": 0.5 * d_true, "enabled": False}})
    assert rmse < 1.1 * rmse_known + 2e-4, (rmse, rmse_known)
    assert rmse_wrong > 1.5 * rmse_known                  # the delay matters at all on this flight


def test_still_vehicle_keeps_configured_delay():
    truth = KT.hover(8.0)
    pe, _ = _run(truth, 0.1, {"vision_delay": {"initial": 0.05, "apply": True}})
    st = pe.status()
    assert not st["vision_delay_in_use"] and st["vision_delay"] == pytest.approx(0.05)


def test_delay_estimator_gets_every_raw_sample_bias_corrected():
    """imu/data comes every second raw sample (publish_every 2) with the bias-corrected rate of that sample:
    the delay estimator is fed each raw sample minus the AHRS bias, never the held (stale) output rate."""
    truth = KT.figure_eight(4.0, speed=3.0)
    rng = np.random.default_rng(2)
    gyro, acc = KT.imu(truth, rng)
    b = np.array((0.01, -0.02, 0.03))
    pe = PositionEstimation({"vision_delay": {"bias_smooth_s": 0.0}}, profile="vicon")
    fixes = KT.vision(truth, rng, rate_hz=100.0, delay_s=0.0, pos_std=5e-4)
    seen = []
    push = pe.delay_est.push_imu

    def spy(t, f_b, w, bias=None):
        seen.append((t, np.asarray(w, float) - (np.asarray(bias) if bias is not None else 0.0)))
        push(t, f_b, w, bias)
    pe.delay_est.push_imu = spy
    j = 0
    for k, t in enumerate(truth.t):
        raw = gyro[k] + b
        if k % 2 == 0:
            pe.set_attitude(t, truth.q[k], omega=raw - b)
        while j < len(fixes) and fixes[j][1] <= t + 1e-12:
            pe.push_vision(fixes[j][0], fixes[j][2])
            j += 1
        pe.push_imu(t, raw, acc[k])
    assert len(seen) > 1000
    idx = {round(t, 9): k for k, t in enumerate(truth.t)}
    worst = max(float(np.abs(w - gyro[idx[round(t, 9)]]).max()) for t, w in seen[1:])
    assert worst < 1e-12, worst


def test_shift_time_makes_the_state_consistent_with_a_new_delay():
    """Fixes fused with a delay 100 ms short leave a vision-locked estimate 100 ms behind the track (0.2 m at
    2 m/s); PositionObserver.shift_time(0.1) moves the state and its history forward by the shift, so the
    fixes fused with the corrected delay agree with it from the first one on."""
    from quad_common.rotations import G0
    from quad_estimation.position_observer import PositionObserver

    def run(shift):
        obs = PositionObserver({"profile": "vicon"}, r0=(0.0, 0.0, -1.0), v0=(2.0, 0.0, 0.0), t0=0.0)
        d_true, d_used, errs = 0.2, 0.1, []
        for k in range(1, 6001):
            t = k * 0.001
            obs.step(t, (0.0, 0.0, -G0), (1.0, 0.0, 0.0, 0.0))
            if t >= 4.0 and d_used != d_true:          # the delay estimate goes in use
                if shift:
                    obs.shift_time(d_true - d_used)
                d_used = d_true
            if k % 10 == 0 and t > d_true + 0.01:
                tc = t - d_true                          # captured then, delivered now
                obs.update_vision(t - d_used, (2.0 * tc, 0.0, -1.0))
            errs.append((t, abs(obs.r[0] - 2.0 * t)))
        return {name: max(e for tt, e in errs if lo <= tt < hi)
                for name, (lo, hi) in {"before": (3.5, 4.0), "after": (4.0, 4.5)}.items()}

    a, b = run(True), run(False)
    assert a["before"] == pytest.approx(0.2, rel=0.05), a
    assert a["after"] < 0.01, a                       # consistent at once
    assert b["after"] > 0.1, b                        # without the shift: re-converging from 0.2 m


def _run_ekf(truth, d_true, params, seed=1):
    """The EKF's core (GpsNavigation) with vision only, fixes stamped at delivery; returns it, the
    capture times it fused the fixes at, and the position RMSE over the last 40 % of the flight."""
    from quad_estimation.navigation import GpsNavigation
    rng = np.random.default_rng(seed)
    gyro, acc = KT.imu(truth, rng, accel_bias=(0.05, -0.04, 0.1))
    gyro = _instantaneous(gyro)
    fixes = KT.vision(truth, rng, rate_hz=100.0, delay_s=d_true, pos_std=5e-4)
    est = GpsNavigation({"ekf": {"origin": [48.0, 11.0, 500.0]}, "mag_wait": 0.0, "start_at_first_fix": False,
                         **params})
    fused = []
    update = est.core.update_vision
    est.core.update_vision = lambda tc, r: (fused.append(tc), update(tc, r))[1]
    j, err = 0, []
    for k, t in enumerate(truth.t):
        while j < len(fixes) and fixes[j][1] <= t + 1e-12:
            est.push_vision(fixes[j][1], fixes[j][2])
            j += 1
        est.push_imu(t, gyro[k], acc[k])
        if est.started and t > 0.6 * truth.t[-1]:
            err.append(np.linalg.norm(est.core.r - truth.r[k]))
    return est, fused, fixes[j - 1][1], math.sqrt(np.mean(np.square(err)))


def test_ekf_learns_the_delay_of_its_vision_fixes():
    """The EKF fuses vision (use_vision) at the stamp minus the delay its own estimator learns from the raw
    IMU samples and the fixes (the same core as the observer's), from a configured value 50 % low; the
    estimate is on its status, and the position error comes down from the one with the wrong value."""
    truth = KT.figure_eight(20.0, speed=3.0)
    est, fused, last_stamp, rmse = _run_ekf(truth, 0.06, {"use_vision": True,
                                                          "vision_delay": {"initial": 0.03, "apply": True}})
    st = est.status()
    assert st["vision_delay_in_use"] and abs(st["vision_delay_s"] - 0.06) < 0.003, st
    assert last_stamp - fused[-1] == pytest.approx(st["vision_delay_s"], abs=1e-12)
    _, _, _, rmse_wrong = _run_ekf(truth, 0.06, {"use_vision": True,
                                                 "vision_delay": {"initial": 0.03, "enabled": False}})
    assert rmse < 0.5 * rmse_wrong, (rmse, rmse_wrong)
    plain = _run_ekf(KT.figure_eight(2.0, speed=3.0), 0.06, {})[0]           # no vision: no estimator work
    assert plain.delay_est.updates == 0 and "vision_delay_s" not in plain.status()


def _heading_error_deg(stamp_delay, configured, duration=20.0, yaw_rate=1.0):
    """Navigation on a circle flown turning at ``yaw_rate`` (rad/s), vision fixes delivered 50 ms after
    capture and stamped ``stamp_delay`` after it, the vision delay configured (not estimated) at
    ``configured``: RMS heading error of the AHRS (deg) over the second half."""
    from quad_common.rotations import quat_angle_between
    from quad_common.types import ImuSample, VisionSample
    from quad_estimation.navigation import Navigation
    truth = KT.circle(duration, speed=2.0, radius=2.0, yaw_rate=yaw_rate)
    rng = np.random.default_rng(3)
    gyro, acc = KT.imu(truth, rng)
    gyro = _instantaneous(gyro)
    fixes = KT.vision(truth, rng, rate_hz=100.0, delay_s=0.05, pos_std=5e-4, yaw_std=0.002)
    nav = Navigation(None, {"ahrs": {"calibration_time": 0.0},
                            "position_observer": {"vision_delay": {"initial": configured, "enabled": False}}},
                     "vicon")
    j, err = 0, []
    for k, t in enumerate(truth.t):
        while j < len(fixes) and fixes[j][1] <= t + 1e-12:
            tc, td, r, yaw = fixes[j]
            nav.push(VisionSample(tc + stamp_delay, td, np.asarray(r), yaw))
            j += 1
        nav.push(ImuSample(t, gyro[k], acc[k]))
        if t > 0.5 * duration and nav.attitude.started:
            err.append(math.degrees(quat_angle_between(nav.estimate().nav.q, truth.q[k])))
    return math.sqrt(float(np.mean(np.square(err))))


def test_the_heading_is_fused_at_the_same_capture_time_as_the_position():
    """Fixes stamped at delivery (50 ms after capture) with that delay configured: the AHRS fuses the
    sample's heading at the stamp minus the delay, as the observer fuses its position, so a vehicle
    turning at 1 rad/s keeps the attitude error of capture-stamped fixes; at the stamp itself the heading
    would be 50 ms late, about 2.9 deg at that rate."""
    at_capture = _heading_error_deg(0.0, 0.0)
    at_delivery = _heading_error_deg(0.05, 0.05)
    assert at_capture < 1.0, at_capture
    assert at_delivery < 1.3 * at_capture + 0.1, (at_delivery, at_capture)
