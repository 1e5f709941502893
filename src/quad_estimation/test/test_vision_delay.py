"""VisionDelayEstimator: finds the delay of a moving vehicle's vision track, keeps the configured value
while the vehicle hovers, and stays finite on garbage."""
import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from quad_estimation.vision_delay import VisionDelayEstimator


def _fly(est, d_true, t_end=12.0, hover=False, seed=0, sigma_r=5e-4, bias=(0.15, -0.1, 0.05), sigma_a=0.05,
         period=6.0, size=1.5, attitude=None):
    """Figure-eight (or hover) world acceleration at 1 kHz, vision at 100 Hz stamped capture + d_true
    (s, or a function of the capture time)."""
    delay = d_true if callable(d_true) else (lambda t: d_true)
    rng = np.random.default_rng(seed)
    w = 2 * math.pi / period
    A = 0.0 if hover else size

    def pos(t):
        return np.array([A * math.sin(w * t), A * math.sin(2 * w * t) / 2, -1.0])

    def acc(t):
        return np.array([-A * w * w * math.sin(w * t), -2 * A * w * w * math.sin(2 * w * t), 0.0])

    dt, k_vis = 0.001, 10
    pending = []
    for k in range(int(t_end / dt)):
        t = k * dt
        est.push_imu(t, acc(t) - np.array([0.0, 0.0, 9.81]) + np.asarray(bias) + rng.normal(0, sigma_a, 3),
                     (0.0, 0.0, 0.0))
        if attitude is not None and k % 4 == 0:
            est.push_attitude(t, attitude)          # the body (= G here: no rotation) against the world
        if k % k_vis == 0:
            pending.append((t + delay(t), pos(t) + rng.normal(0, sigma_r, 3)))
        while pending and pending[0][0] <= t + 1e-12:
            ts, r = pending.pop(0)
            est.push_vision(ts, r)
    return est


@pytest.mark.parametrize("d_true", [0.02, 0.1, 0.2])
def test_finds_the_delay_with_a_wrong_configured_value(d_true):
    est = _fly(VisionDelayEstimator({"initial": 1.5 * d_true, "apply": True}), d_true)
    assert est.observable
    assert abs(est.delay - d_true) < 0.003, est.status()


def test_evidence_adds_up_over_windows():
    """The delay is constant: every finished window's residual curve joins the accumulated one, so after
    ten windows the standard deviation is about sqrt(10) below one window's (each window keeps its own
    frame fit; a window spans two periods of the motion), and the estimate is within a few of those
    standard deviations."""
    base = {"initial": 0.03, "apply": True, "window": 4.0}
    fl = {"t_end": 42.0, "sigma_a": 1.0, "period": 2.0, "size": 0.5}
    one = _fly(VisionDelayEstimator(dict(base, memory=0.0)), 0.05, **fl)
    acc = _fly(VisionDelayEstimator(base), 0.05, **fl)
    assert one.windows == 0 and acc.windows >= 9 and acc.changes == 0, acc.status()
    assert acc.std < 0.5 * one.std, (acc.std, one.std)
    assert abs(acc.estimate - 0.05) < 4.0 * acc.std + 1e-4, acc.status()


def test_a_delay_change_replaces_the_old_evidence():
    """The delay steps from 50 to 90 ms: the first full window after the step disagrees with the
    accumulated evidence by far more than its standard deviations, replaces it, and the estimate follows."""
    est = _fly(VisionDelayEstimator({"initial": 0.05, "apply": True, "window": 4.0}),
               lambda t: 0.05 if t < 20.0 else 0.09, t_end=34.0, period=2.0, size=0.5)
    assert est.changes >= 1, est.status()
    assert est.observable and abs(est.delay - 0.09) < 0.003, est.status()


def test_a_stream_stamped_at_capture_is_observable():
    """True delay 0 (a motion-capture system that stamps its capture time): the cost's minimum is the
    grid's first candidate; the parabola through the three end points still gives the curvature, so the
    estimate is 0 with a finite standard deviation and in use, not reported unobservable for ever."""
    est = _fly(VisionDelayEstimator({"initial": 0.0, "apply": True}), 0.0)
    assert est.observable and math.isfinite(est.std) and est.std < 0.002, est.status()
    assert est.delay == pytest.approx(0.0, abs=1e-3)


def test_hover_keeps_the_configured_delay():
    est = _fly(VisionDelayEstimator({"initial": 0.05, "apply": True}), 0.1, t_end=6.0, hover=True)
    assert not est.observable
    assert est.delay == pytest.approx(0.05)


@pytest.mark.parametrize("offset", [0.0, 0.0015])
def test_a_configured_delay_the_data_agree_with_is_kept(offset):
    """The configured delay is right (or within keep_min of it): the estimate is observable but does not
    differ from the configured value by keep_sigma standard deviations, so the configured delay is fused
    exactly, never replaced by an estimate with its own error."""
    est = _fly(VisionDelayEstimator({"initial": 0.04 + offset}), 0.04)
    assert est.p["apply"] and est.observable and not est.differs, est.status()
    assert est.delay == est.configured and not est.status()["vision_delay_in_use"]


def test_a_wrong_configured_delay_is_replaced_by_default():
    """With the defaults (apply on) a configured delay 20 ms off is rejected by the evidence and the
    estimate is fused; with apply off the same estimate is only reported; a disagreement must hold for
    keep_hold without interruption (60 s: never within the flight) before it replaces the configured value."""
    on = _fly(VisionDelayEstimator({"initial": 0.06}), 0.04)
    off = _fly(VisionDelayEstimator({"initial": 0.06, "apply": False}), 0.04)
    held = _fly(VisionDelayEstimator({"initial": 0.06, "keep_hold": 60.0}), 0.04)
    assert not held.differs and held.observable and held.delay == 0.06, held.status()
    assert on.differs and on.status()["vision_delay_in_use"] and abs(on.delay - 0.04) < 0.003, on.status()
    assert off.differs and off.estimate == on.estimate and off.delay == 0.06, off.status()


def test_disabled_keeps_configured():
    est = _fly(VisionDelayEstimator({"initial": 0.03, "enabled": False}), 0.1, t_end=3.0)
    assert est.delay == pytest.approx(0.03) and est.updates == 0


finite = st.floats(-1e6, 1e6, allow_nan=False)
#: wild samples: between two samples, or stamped before the newest
WILD_KINDS = ["imu", "imu_old", "vision", "vision_old", "attitude"]


def _smooth_flight(duration, d_true, amp, w, phase, omega, att0, seed, jitter):
    """A random smooth flight: r = amp sin(w t + phase) per axis (W), the body turning at the constant rate
    omega from the attitude att0 (Euler ZYX); IMU stamps at 1 ms with up to ``jitter`` ms of jitter, vision
    captured every 6-14 ms and stamped capture + d_true. Returns (t_imu, f_b, q_wb at t_imu, t_vis
    stamps, r at capture)."""
    from quad_common.rotations import G0, quat_from_euler
    from scipy.spatial.transform import Rotation
    rng = np.random.default_rng(seed)
    n = int(duration / 1e-3)
    t_imu = np.cumsum(1e-3 * (1.0 + jitter * rng.uniform(-1.0, 1.0, n)))
    amp, w, phase = np.asarray(amp), np.asarray(w), np.asarray(phase)
    acc = -amp * w * w * np.sin(np.outer(t_imu, w) + phase)
    rot = Rotation.from_quat(quat_from_euler(*att0), scalar_first=True) * Rotation.from_rotvec(np.outer(t_imu, omega))
    f_b = rot.inv().apply(acc - np.array([0.0, 0.0, G0]))
    q = rot.as_quat(scalar_first=True)
    n_vis = int(duration / 0.01)
    t_cap = 0.01 * np.arange(n_vis) + 0.004 * rng.uniform(0.0, 1.0, n_vis)     # increasing: steps of 6-14 ms
    r = amp * np.sin(np.outer(t_cap, w) + phase) + 5e-4 * rng.standard_normal((len(t_cap), 3))
    return t_imu, f_b, q, t_cap + d_true, r


@settings(max_examples=60, deadline=None)
@given(duration=st.floats(1.0, 3.0), d_true=st.floats(0.0, 0.2), amp=st.tuples(*[st.floats(0.0, 1.0)] * 3),
       w=st.tuples(*[st.floats(0.5, 6.0)] * 3), phase=st.tuples(*[st.floats(-math.pi, math.pi)] * 3),
       omega=st.tuples(*[st.floats(-0.5, 0.5)] * 3),
       att0=st.tuples(st.floats(-0.3, 0.3), st.floats(-0.3, 0.3), st.floats(-math.pi, math.pi)),
       attitude=st.booleans(), seed=st.integers(0, 2 ** 16), jitter=st.floats(0.0, 0.3),
       wild=st.lists(st.tuples(st.floats(0.0, 1.0), st.sampled_from(WILD_KINDS), finite, finite, finite), max_size=40))
def test_any_finite_input_gives_a_finite_delay(duration, d_true, amp, w, phase, omega, att0, attitude, seed, jitter,
                                               wild):
    """IMU at 1 kHz (with jitter) and vision at 100 Hz of a random smooth flight, the attitude estimate at
    250 Hz or not, with wild samples (any finite values, +-1e6) between the samples, or stamped before the
    newest (refused): the estimator updates, and its delay, estimate and status are finite."""
    est = VisionDelayEstimator({"initial": 0.05, "span": 0.02})
    t_imu, f_b, q, t_vis, r_vis = _smooth_flight(duration, d_true, amp, w, phase, omega, att0, seed, jitter)
    wild = sorted((x[0] * t_imu[-1],) + x[1:] for x in wild)
    wi = vi = 0
    for k, t in enumerate(t_imu):
        while wi < len(wild) and wild[wi][0] <= t:
            _, kind, x, y, z = wild[wi]
            wi += 1
            tw = t - 2e-4                             # between the previous sample and this one
            if kind == "imu":
                est.push_imu(tw, (x, y, z), (z, x, y))
            elif kind == "imu_old":
                est.push_imu(tw - 0.5, (x, y, z), (z, x, y))
            elif kind == "vision":
                est.push_vision(tw, (x, y, z))
            elif kind == "vision_old":
                est.push_vision(tw - 0.5, (x, y, z))
            else:
                est.push_attitude(tw, (x, y, z, 0.5 * x))
        est.push_imu(float(t), f_b[k], omega)
        if attitude and k % 4 == 0:
            est.push_attitude(float(t), q[k])
        while vi < len(t_vis) and t_vis[vi] <= t:
            est.push_vision(float(t_vis[vi]), r_vis[vi])
            vi += 1
    assert est.updates > 0, est.status()
    assert math.isfinite(est.delay) and 0.0 <= est.delay <= 0.4
    assert math.isfinite(est.estimate) and not math.isnan(est.std)
    assert all(not (isinstance(v, float) and math.isnan(v)) for v in est.status().values()), est.status()


class _Both:
    """One flight feeds several estimators."""

    def __init__(self, *ests):
        self.ests = ests

    def push_imu(self, *a):
        for e in self.ests:
            e.push_imu(*a)

    def push_vision(self, *a):
        for e in self.ests:
            e.push_vision(*a)


def _tilting_flight(est, d_true, imu_hz, t_end=14.0, seed=1, rate_error=(0.0, 0.0, 0.0), accel_scale=0.0,
                    yaw_rate=0.3, gyro_matrix=None):
    """A quadrotor-like vehicle (specific force along body z, roll and pitch swinging at up to ~60 deg/s,
    yaw turning) with noise-free instantaneous IMU samples at ``imu_hz`` and vision at 50 Hz stamped
    capture + d_true. World acceleration and position follow from the attitude and thrust exactly
    (fine-step integration)."""
    from quad_common.rotations import G0, dcm_from_quat, quat_from_euler
    h = 1e-4
    t = np.arange(0.0, t_end, h)
    w = 2 * math.pi / 4.0
    phi, dphi = 0.25 * np.sin(w * t), 0.25 * w * np.cos(w * t)
    th, dth = 0.2 * np.sin(2 * w * t + 0.5), 0.4 * w * np.cos(2 * w * t + 0.5)
    psi, dpsi = yaw_rate * t, np.full_like(t, yaw_rate)
    thrust = G0 * (1.0 + 0.2 * np.sin(1.5 * w * t))
    M = np.array([dcm_from_quat(quat_from_euler(a, b, c)) for a, b, c in zip(phi, th, psi)])
    f_b = np.zeros((t.size, 3))
    f_b[:, 2] = -thrust
    acc = np.einsum("kij,kj->ki", M, f_b) + np.array((0.0, 0.0, G0))
    vel = np.concatenate([np.zeros((1, 3)), np.cumsum(0.5 * h * (acc[1:] + acc[:-1]), axis=0)])
    pos = np.concatenate([np.zeros((1, 3)), np.cumsum(0.5 * h * (vel[1:] + vel[:-1]), axis=0)])
    # body rates of the ZYX Euler angles
    rates = np.stack([dphi - dpsi * np.sin(th),
                      dth * np.cos(phi) + dpsi * np.sin(phi) * np.cos(th),
                      -dth * np.sin(phi) + dpsi * np.cos(phi) * np.cos(th)], axis=1)
    step_imu, step_vis = int(round(1.0 / (imu_hz * h))), int(round(1.0 / (50.0 * h)))
    pending = []
    for k in range(0, t.size, step_imu):
        if k % step_vis == 0:
            pending.append((t[k] + d_true, pos[k]))
        while pending and pending[0][0] <= t[k] + 1e-12:
            est.push_vision(*pending.pop(0))
        w = rates[k] if gyro_matrix is None else np.asarray(gyro_matrix) @ rates[k]
        est.push_imu(t[k], f_b[k] * (1.0 + accel_scale), w + np.asarray(rate_error))
    return est


@pytest.mark.parametrize("imu_hz", [1000.0, 200.0])
def test_no_half_sample_shift_on_a_rotating_vehicle(imu_hz):
    """Instantaneous samples: the frame G turns with the interval's mean rate. Holding one end's rate
    shifts the estimate by half an IMU period (2.5 ms at 200 Hz) on a tilting vehicle."""
    est = _tilting_flight(VisionDelayEstimator({"initial": 0.02, "apply": True, "span": 0.1}), 0.06, imu_hz)
    assert est.observable, est.status()
    assert abs(est.estimate - 0.06) < 0.25 / imu_hz + 1e-4, est.status()


@pytest.mark.slow     # 17-25 s: a 40 s flight of the sensor model; the estimation bench measures the same
def test_gyro_rate_error_and_accel_scale_do_not_shift_the_delay():
    """A rate error the estimator is not told about (0.15 deg/s per axis, an uncalibrated gyro's bias) turns
    the gyro frame steadily against the world, and a 1 % accelerometer scale error stretches the IMU side:
    at a constant heading the affine fit (linear map, its linear drift in time, offset) absorbs both
    (measured 0.04 ms off); a single constant rotation does not (1.0 ms off)."""
    est = VisionDelayEstimator({"initial": 0.02, "apply": True, "span": 0.1})
    rot = VisionDelayEstimator({"initial": 0.02, "span": 0.1, "model": "rotation"})
    _tilting_flight(_Both(est, rot), 0.06, 1000.0, rate_error=(0.0026, -0.0026, 0.0026), accel_scale=0.01, yaw_rate=0.0)
    assert est.observable, est.status()
    assert abs(est.estimate - 0.06) < 3e-4, est.status()
    assert abs(rot.estimate - 0.06) > 3e-4, rot.status()


def _yawing_figure_eight(est, d_true, gyro_matrix, t_end=24.0, period=8.0, imu_hz=1000.0):
    """A figure-eight (1.2 x 3 m, ``period`` s) flown with the heading following the phase, as a
    vehicle that faces along its path: the attitude from the thrust direction and the heading
    (differential flatness), noise-free instantaneous IMU samples with the gyro read through
    ``gyro_matrix`` (cross-axis sensitivity), vision at 100 Hz stamped capture + d_true."""
    from quad_common.rotations import G0
    h = 1e-4
    t = np.arange(0.0, t_end, h)
    w = 2 * math.pi / period
    th = w * t
    pos = np.stack([1.2 * np.sin(2 * th), 3.0 * np.sin(th), np.full_like(t, -1.0)], axis=1)
    acc = np.stack([-4 * w * w * 1.2 * np.sin(2 * th), -w * w * 3.0 * np.sin(th), np.zeros_like(t)], axis=1)
    f_w = acc - np.array((0.0, 0.0, G0))
    zb = -f_w / np.linalg.norm(f_w, axis=1)[:, None]
    xc = np.stack([np.cos(th), np.sin(th), np.zeros_like(t)], axis=1)
    yb = np.cross(zb, xc)
    yb /= np.linalg.norm(yb, axis=1)[:, None]
    xb = np.cross(yb, zb)
    M = np.stack([xb, yb, zb], axis=2)                      # M_WB, columns = body axes in W
    f_b = np.einsum("kji,kj->ki", M, f_w)                   # M_BW f_W
    Wx = np.einsum("kji,kjl->kil", M, np.gradient(M, h, axis=0))
    rates = np.stack([Wx[:, 2, 1], Wx[:, 0, 2], Wx[:, 1, 0]], axis=1)
    step_imu, step_vis = int(round(1.0 / (imu_hz * h))), int(round(0.01 / h))
    pending = []
    Gm = np.asarray(gyro_matrix)
    for k in range(0, t.size, step_imu):
        if k % step_vis == 0:
            pending.append((t[k] + d_true, pos[k]))
        while pending and pending[0][0] <= t[k] + 1e-12:
            est.push_vision(*pending.pop(0))
        est.push_imu(t[k], f_b[k], Gm @ rates[k])
    return est


def test_heading_terms_absorb_a_gyro_cross_axis_error_on_a_yawing_vehicle():
    """A gyro whose z rate leaks 1 % into x and y (cross-axis sensitivity of a consumer MEMS part) on a
    figure-eight flown facing along the path: the gyro frame G tilts by a body-frame angle that turns
    with the heading, and the specific force's error follows the heading as a time shift of the path's
    acceleration does. The heading terms absorb its first-order part (measured 0.43 ms left, the
    second-order yaw error of G times the horizontal force remains); without them the estimate is 2.2 ms
    off (the simulator's figure-eight with yaw and 0.2 % misalignment: 2.6 ms without, 0.3 ms with)."""
    E = np.eye(3)
    E[0, 2], E[1, 2] = 0.01, -0.01
    on = VisionDelayEstimator({"initial": 0.02})
    off = VisionDelayEstimator({"initial": 0.02, "heading_terms": False})
    _yawing_figure_eight(_Both(on, off), 0.06, E)
    assert on.observable and abs(on.estimate - 0.06) < 6e-4, on.status()
    assert abs(off.estimate - 0.06) > 1.5e-3, off.status()
    assert abs(on.estimate - 0.06) < 0.3 * abs(off.estimate - 0.06)


def test_span_follows_the_vision_profile():
    """span 0 is the profile's: 0.25 s for millimetre VICON fixes, 1 s for the webcam's 5 cm at 25 Hz (the
    navigation core passes its observer's profile); an explicit span below 0.02 s is refused by name."""
    from quad_common.params import ParamError
    from quad_estimation.navigation import Navigation
    assert VisionDelayEstimator().p["span"] == 0.25
    assert VisionDelayEstimator({}, "webcam").p["span"] == 1.0
    assert VisionDelayEstimator({"span": 0.5}, "webcam").p["span"] == 0.5
    assert Navigation(None, {}, "webcam").position.delay_est.p["span"] == 1.0
    assert Navigation(None, {}, "vicon").position.delay_est.p["span"] == 0.25
    with pytest.raises(ParamError, match="span"):
        VisionDelayEstimator({"span": 0.01})


# the grid's last candidate lies half a step beyond max here (resolution 0.0195 s): the fused delay
# reached 0.25018 s for max 0.25
@example(window=2.0, memory=0.0, change_sigma=2.0, heading_terms=False, model="affine", solve_period=0.0, span=0.0,
         resolution=0.01953125, dmax=0.25, d_true=0.25, seed=0, keep_sigma=4.0, keep_min=0.002, keep_hold=1.0,
         heading_prior_std=0.003, heading_drift_std=0.009)
@settings(max_examples=25, deadline=None)
@given(window=st.floats(0.5, 3.0), memory=st.sampled_from([0.0, 0.6, 5.0, 600.0]), change_sigma=st.floats(2.0, 10.0),
       heading_terms=st.booleans(), model=st.sampled_from(["affine", "rotation"]), solve_period=st.floats(0.0, 0.5),
       span=st.sampled_from([0.0, 0.02, 0.1, 1.0]), resolution=st.floats(0.0005, 0.02), dmax=st.floats(0.01, 0.4),
       d_true=st.floats(0.0, 0.3), seed=st.integers(0, 3), keep_sigma=st.floats(0.0, 1e3),
       keep_min=st.floats(0.0, 0.5), keep_hold=st.floats(0.0, 60.0), heading_prior_std=st.floats(0.0, 1.0),
       heading_drift_std=st.floats(1e-6, 1.0))
def test_any_accepted_parameter_set_flies_a_figure_eight_without_nan(window, memory, change_sigma, heading_terms, model,
                                                                    solve_period, span, resolution, dmax, d_true, seed,
                                                                    keep_sigma, keep_min, keep_hold, heading_prior_std,
                                                                    heading_drift_std):
    """Every parameter set the parameter layer accepts (short windows that close and restart, the evidence
    kept or not, either model, a change test) on a 4 s figure-eight: no exception, the delay finite and in
    the searched range, the standard deviation never NaN."""
    est = VisionDelayEstimator({"initial": 0.5 * dmax, "apply": True, "window": window, "memory": memory,
                                "change_sigma": change_sigma, "heading_terms": heading_terms, "model": model,
                                "solve_period": solve_period, "span": span, "resolution": resolution, "max": dmax,
                                "keep_sigma": keep_sigma, "keep_min": keep_min, "keep_hold": keep_hold,
                                "heading_prior_std": heading_prior_std, "heading_drift_std": heading_drift_std})
    _fly(est, d_true, t_end=4.0, seed=seed, period=2.0, size=0.5, attitude=(1.0, 0.0, 0.0, 0.0))
    assert math.isfinite(est.delay) and 0.0 <= est.delay <= dmax + 1e-12, est.status()
    assert not math.isnan(est.std) and all(not (isinstance(v, float) and math.isnan(v)) for v in est.status().values())


def _rotation_unseen_by_the_gyro(est, d_true, gap_s, t_end=30.0, t_rot=12.0, angle=0.08):
    """The synthetic figure-eight of ``_fly`` (period 2 s, 0.5 m) whose body frame turns by ``angle`` about
    north at ``t_rot`` with the gyro reading zero throughout; with ``gap_s`` > 0 the IMU is silent over
    ``[t_rot, t_rot + gap_s)``, as over a link outage in which the vehicle turned."""
    rng = np.random.default_rng(1)
    w = 2 * math.pi / 2.0
    c, s_ = math.cos(angle), math.sin(angle)
    Rt = np.array([[1.0, 0.0, 0.0], [0.0, c, s_], [0.0, -s_, c]])      # world -> body after the turn
    pending = []
    for k in range(int(t_end / 0.001)):
        t = k * 0.001
        a = np.array([-0.5 * w * w * math.sin(w * t), -2 * 0.5 * w * w * math.sin(2 * w * t), 0.0])
        f = a - np.array([0.0, 0.0, 9.81]) + rng.normal(0, 0.05, 3)
        if t >= t_rot:
            f = Rt @ f
        if not (t_rot <= t < t_rot + gap_s):
            est.push_imu(t, f, (0.0, 0.0, 0.0))
        if k % 10 == 0:
            pending.append((t + d_true, np.array([0.5 * math.sin(w * t), 0.5 * math.sin(2 * w * t) / 2, -1.0])
                            + rng.normal(0, 5e-4, 3)))
        while pending and pending[0][0] <= t + 1e-12:
            est.push_vision(*pending.pop(0))
    return est


def test_an_imu_gap_breaks_the_gyro_frame_and_restarts_the_window():
    """The vehicle turns 0.08 rad during a 0.3 s IMU gap: the rotation over the gap is unknown, so the gyro
    frame G breaks there. The window closes at the gap (its evidence, consistent up to the gap, is kept) and
    no update reaches back across it, so the delay stays right; the same unseen turn without a gap (nothing
    tells the estimator) leaves a window that mixes two frames, whose fit leaves a larger residual."""
    base = {"initial": 0.03, "window": 40.0}
    gap = _rotation_unseen_by_the_gyro(VisionDelayEstimator(base), 0.05, gap_s=0.3)
    seen = _rotation_unseen_by_the_gyro(VisionDelayEstimator(base), 0.05, gap_s=0.0)
    assert gap.breaks == 1 and seen.breaks == 0, (gap.status(), seen.status())
    assert gap.observable and abs(gap.estimate - 0.05) < 1e-3, gap.status()
    assert seen.std > 3.0 * gap.std, (gap.status(), seen.status())


def test_the_configured_delay_is_rejected_only_by_an_uninterrupted_observable_disagreement():
    """The latch (keep_sigma, keep_min, keep_hold) on its own: a disagreement must be observable (in_use)
    and last keep_hold without interruption; one agreeing solve in between starts the hold again."""
    est = VisionDelayEstimator({"initial": 0.02, "keep_hold": 1.0})
    est.estimate, est.std = 0.04, 0.001           # 20 ms off at 1 ms: rejected by keep_sigma and keep_min

    def solve(t, in_use=True, estimate=0.04):
        est.observable, est.estimate = in_use, estimate
        est._test_configured(t)
        return est.differs

    assert not any(solve(t, in_use=False) for t in np.arange(0.0, 3.0, 0.1))     # not observable
    assert not any(solve(t) for t in np.arange(3.0, 3.85, 0.1))
    assert not solve(3.9, estimate=0.0205)                                         # agrees once
    assert not any(solve(t) for t in np.arange(4.0, 4.95, 0.1))
    assert solve(5.0) and solve(5.1, estimate=0.02)                                # held 1 s: latched


def test_keep_sigma_weighs_the_disagreement_against_the_estimates_std():
    """keep_min 0: a configured delay 3 ms off is rejected at 4 standard deviations of a sub-millisecond
    estimate, and kept when the test asks for 1000 of them (3 ms is within that)."""
    strict = _fly(VisionDelayEstimator({"initial": 0.043, "keep_min": 0.0}), 0.04)
    lenient = _fly(VisionDelayEstimator({"initial": 0.043, "keep_min": 0.0, "keep_sigma": 1e3}), 0.04)
    assert strict.std < 1e-3 and strict.differs and abs(strict.delay - 0.04) < 1e-3, strict.status()
    assert lenient.observable and not lenient.differs and lenient.delay == 0.043, lenient.status()


def test_a_delay_change_is_seen_with_imu_gaps_more_often_than_a_window():
    """IMU gaps every 3 s with 4 s windows: every window closes early at a gap, and those that spanned half
    a window are judged, so the step from 50 to 90 ms is still detected and followed."""
    est = VisionDelayEstimator({"initial": 0.05, "window": 4.0})
    delay = (lambda t: 0.05 if t < 20.0 else 0.09)
    rng = np.random.default_rng(2)
    w = 2 * math.pi / 2.0
    pending = []
    for k in range(int(40.0 / 0.001)):
        t = k * 0.001
        a = np.array([-0.5 * w * w * math.sin(w * t), -2 * 0.5 * w * w * math.sin(2 * w * t), 0.0])
        if t % 3.0 >= 0.15:                                     # 150 ms without IMU every 3 s
            est.push_imu(t, a - np.array([0.0, 0.0, 9.81]) + rng.normal(0, 0.05, 3), (0.0, 0.0, 0.0))
        if k % 10 == 0:
            pending.append((t + delay(t), np.array([0.5 * math.sin(w * t), 0.25 * math.sin(2 * w * t), -1.0])
                            + rng.normal(0, 5e-4, 3)))
        while pending and pending[0][0] <= t + 1e-12:
            est.push_vision(*pending.pop(0))
    assert est.breaks >= 12 and est.changes >= 1, est.status()
    assert est.observable and abs(est.delay - 0.09) < 0.003, est.status()


def _circle(est, d_true, t_end=30.0, seed=0, attitude=None, radius=1.0, omega=2.0, yaw_rate=0.0):
    """A steady circle at a held heading (world acceleration at 1 kHz, G = world: no rotation), vision at
    100 Hz stamped capture + d_true; ``attitude``: the attitude estimate pushed at 250 Hz (q_WB), or None."""
    rng = np.random.default_rng(seed)
    pending = []
    for k in range(int(t_end / 0.001)):
        t = k * 0.001
        a = (-radius * omega ** 2 * math.cos(omega * t), -radius * omega ** 2 * math.sin(omega * t), -9.81)
        est.push_imu(t, np.asarray(a) + (0.15, -0.1, 0.05) + rng.normal(0, 0.05, 3), (0.0, 0.0, yaw_rate))
        if attitude is not None and k % 4 == 0:
            est.push_attitude(t, attitude(t) if callable(attitude) else attitude)
        if k % 10 == 0:
            r = (radius * math.cos(omega * t), radius * math.sin(omega * t), -1.0)
            pending.append((t + d_true, np.asarray(r) + rng.normal(0, 5e-4, 3)))
        while pending and pending[0][0] <= t + 1e-12:
            est.push_vision(*pending.pop(0))
    return est


def test_a_steady_circle_needs_the_heading_prior():
    """On a steady circle a time shift of the acceleration is a rotation about the vertical, which the fit's
    free map takes up: without an attitude estimate the delay is not observable and the configured value
    holds; with the gyro frame's heading from the attitude estimate (the prior) it is found."""
    free = _circle(VisionDelayEstimator({"initial": 0.02}), 0.06)
    assert not free.observable and free.delay == 0.02
    est = _circle(VisionDelayEstimator({"initial": 0.02}), 0.06, attitude=(1.0, 0.0, 0.0, 0.0))
    assert est.observable and est.applied
    assert abs(est.delay - 0.06) < 1e-3
    off = _circle(VisionDelayEstimator({"initial": 0.02, "heading_prior_std": 0.0}), 0.06, attitude=(1.0, 0.0, 0.0, 0.0))
    assert not off.observable                                 # heading_prior_std 0: the map stays free


def test_an_attitude_that_is_not_a_unit_quaternion_is_refused():
    est = VisionDelayEstimator({})
    est.push_imu(0.0, (0.0, 0.0, -9.81), (0.0, 0.0, 0.0))
    est.push_imu(0.001, (0.0, 0.0, -9.81), (0.0, 0.0, 0.0))
    for q in ((1e200, 1e200, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0), (2.0, 0.0, 0.0, 0.0), (math.nan, 0.0, 0.0, 1.0)):
        est.push_attitude(0.001, q)
    assert est.rejected == 4 and est._q_wg is None
    est.push_attitude(0.001, (1.0, 0.0, 0.0, 0.0))
    assert est._q_wg is not None


def test_a_heading_error_of_the_attitude_estimate_shifts_the_circle_by_its_phase():
    """The prior's heading error eps turns up as a delay error eps / omega on a circle flown at omega (the
    prior is all that tells the delay there): 6 mrad at 2 rad/s is 3 ms."""
    c, s_ = math.cos(0.003), math.sin(0.003)                 # q of a 6 mrad turn about the vertical
    est = _circle(VisionDelayEstimator({"initial": 0.02}), 0.06, attitude=(c, 0.0, 0.0, s_))
    assert est.observable
    assert abs(abs(est.delay - 0.06) - 0.003) < 1e-3


def test_the_heading_prior_is_off_while_the_vehicle_turns():
    """A turning vehicle's attitude estimate fuses the vision heading at the delay in use, so its heading is off
    by the yaw rate times that delay's error: above heading_prior_max_rate the prior does not enter."""
    est = _circle(VisionDelayEstimator({"initial": 0.02, "heading_prior_max_rate": 0.05}), 0.06,
                  attitude=lambda t: (math.cos(0.05 * t), 0.0, 0.0, math.sin(0.05 * t)), yaw_rate=0.1, t_end=10.0)
    assert est._heading_prior(7) is None                      # the estimate's heading turns at 0.1 rad/s
    still = _circle(VisionDelayEstimator({"initial": 0.02}), 0.06, attitude=(1.0, 0.0, 0.0, 0.0), t_end=10.0)
    assert still._heading_prior(7) is not None


def test_a_heading_biased_circle_does_not_replace_a_right_configured_delay():
    """The prior is one window's evidence, never accumulated over windows: with the attitude estimate's
    heading 6 mrad off on a steady circle (3 ms of delay) the standard deviation stays near the prior's
    (heading_prior_std / omega = 1.5 ms) however many windows pass, so a right configured delay is kept."""
    c, s_ = math.cos(0.003), math.sin(0.003)
    est = _circle(VisionDelayEstimator({"initial": 0.06, "window": 8.0}), 0.06, attitude=(c, 0.0, 0.0, s_),
                  t_end=40.0)
    assert est.windows >= 3
    assert est.std > 0.001
    assert not est.differs and est.delay == 0.06
