"""Horizontal accelerometer bias in the AHRS (quad_estimation.accel_bias): learnt while the heading turns with
vision-aided compensation, frozen at its last value otherwise (hover, no vision), bounded, never NaN."""
import math

import numpy as np
from hypothesis import HealthCheck, Phase, example, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from quad_common.rotations import G0
from quad_common.types import ImuSample, VisionSample
from quad_estimation import kinematic_truth as kt
from quad_estimation.accel_bias import HeadingExcitation, clamp_bias
from quad_estimation.ahrs_eskf import AhrsEskf
from quad_estimation.navigation import Navigation

BIAS = (0.12, -0.09, 0.0)          # a MEMS accelerometer's horizontal turn-on bias (m/s^2, body)
ON = {"estimate_gyro_bias": True, "estimate_accel_bias": True}


def tilt_rms_deg(Q, Qt) -> float:
    """RMS angle (deg) between the estimated and true body z axes."""
    zq = Rotation.from_quat(np.asarray(Q), scalar_first=True).apply([0.0, 0.0, 1.0])
    zt = Rotation.from_quat(np.asarray(Qt), scalar_first=True).apply([0.0, 0.0, 1.0])
    e = np.degrees(np.arccos(np.clip(np.sum(zq * zt, axis=1), -1.0, 1.0)))
    return float(np.sqrt(np.mean(e ** 2)))


def run_ahrs(truth, params, aided=True, seed=0, t_from=None):
    """AHRS alone on kinematic truth, the compensation fed with the true acceleration (the vision-aided
    observer's, ideal) when ``aided``, the vision heading at 100 Hz. Returns (ahrs, tilt RMS over t >= t_from)."""
    rng = np.random.default_rng(seed)
    gyro, acc = kt.imu(truth, rng, accel_bias=BIAS)
    yaw = Rotation.from_quat(truth.q, scalar_first=True).as_euler("ZYX")[:, 0]
    gyro, acc, a_w = gyro.tolist(), acc.tolist(), truth.a.tolist()
    a = AhrsEskf(params, q0=truth.q[0], t0=0.0)
    Q, Qt = [], []
    for k in range(1, len(truth.t)):
        t = float(truth.t[k])
        a.predict(t, gyro[k])
        a.update_accel(acc[k], a_w[k] if aided else None, 10.5)
        if k % 10 == 0:
            a.update_heading(t, float(yaw[k]))
            if t_from is not None and t >= t_from:
                Q.append(a.q_tuple)
                Qt.append(truth.q[k])
    return a, (tilt_rms_deg(Q, Qt) if Q else math.nan)


def test_heading_excitation_measures_the_turn_within_its_window():
    h = HeadingExcitation(2.0, math.radians(20.0))
    for k in range(300):                           # 3 s at a constant heading near the wrap
        h.push(0.01 * k, math.pi - 1e-3)
    assert not h.excited() and h.span < 1e-9
    for k in range(300, 400):                      # 1 s turning at 0.5 rad/s across +-pi
        h.push(0.01 * k, float(np.angle(np.exp(1j * (math.pi - 1e-3 + 0.5 * (0.01 * k - 3.0))))))
    assert h.excited() and abs(h.span - 0.5 * 0.99) < 0.02
    for k in range(400, 700):                      # steady again: the turn leaves the 2 s window
        h.push(0.01 * k, float(np.angle(np.exp(1j * (math.pi - 1e-3 + 0.5)))))
    assert not h.excited()
    h.push(math.nan, 0.0)                          # ignored
    h.push(1.0, 0.0)                               # time went back: starts over
    assert h.span == 0.0


def test_clamp_bias_bounds_and_replaces_non_finite():
    assert clamp_bias((0.7, -math.inf), 0.5) == (0.5, 0.0)
    assert clamp_bias((math.nan, -0.2), 0.5) == (0.0, -0.2)


def test_learnt_on_a_turning_flight_and_the_tilt_floor_removed():
    tr = kt.circle(8.0, speed=2.0, radius=2.0, yaw_rate=0.8)
    a_on, tilt_on = run_ahrs(tr, ON, t_from=5.0)
    a_off, tilt_off = run_ahrs(tr, {"estimate_gyro_bias": True}, t_from=5.0)
    b = np.array(a_on.accel_bias)
    assert np.linalg.norm(b - BIAS[:2]) < 0.04, b
    assert a_off.accel_bias == (0.0, 0.0)
    # without the state the tilt absorbs the bias: |b| / g = 0.88 deg
    assert tilt_off > 0.6
    assert tilt_on < 0.5 * tilt_off, (tilt_on, tilt_off)
    assert a_on.accel_bias_learning


def test_stays_put_in_a_hover_at_constant_heading():
    tr = kt.hover(4.0)
    a, tilt = run_ahrs(tr, dict(ON, accel_bias_nominal=[0.03, -0.02]), t_from=2.0)
    assert a.accel_bias == (0.03, -0.02)           # not observable: exactly the nominal value
    assert not a.accel_bias_learning
    _, tilt_off = run_ahrs(tr, {"estimate_gyro_bias": True, "accel_bias_nominal": [0.03, -0.02]}, t_from=2.0)
    assert abs(tilt - tilt_off) < 1e-9            # and the attitude is the filter's without the state


def test_stays_put_without_vision_even_while_turning():
    tr = kt.hover(4.0, omega=(0.0, 0.0, 0.8))     # turning on the spot, no aiding acceleration
    a, _ = run_ahrs(tr, ON, aided=False)
    assert a.accel_bias == (0.0, 0.0) and not a.accel_bias_learning


def test_learnt_value_kept_when_vision_is_lost():
    tr = kt.circle(6.0, speed=2.0, radius=2.0, yaw_rate=0.8)
    a, _ = run_ahrs(tr, ON)
    b = a.accel_bias
    assert np.linalg.norm(np.array(b) - BIAS[:2]) < 0.06
    rng = np.random.default_rng(3)
    t = a.t
    for k in range(1, 1000):                      # 1 s coasting (no a_W): frozen
        t += 1e-3
        a.predict(t, (0.0, 0.0, 0.8))
        a.update_accel((0.05 * rng.standard_normal(), 0.05 * rng.standard_normal(), -G0))
    assert a.accel_bias == b


def test_bias_bounded_by_its_limit():
    tr = kt.circle(3.0, speed=2.0, radius=2.0, yaw_rate=0.8)
    a, _ = run_ahrs(tr, dict(ON, accel_bias_max=0.05, accel_bias_nominal=[0.05, -0.05]))
    assert max(abs(x) for x in a.accel_bias) <= 0.05


def test_navigation_learns_it_and_the_observer_steps_with_the_corrected_specific_force():
    """The stack's composition (AHRS -> observer -> AHRS compensation) on a turning circle with VICON."""
    tr = kt.circle(6.0, speed=2.0, radius=2.0, yaw_rate=1.0)
    rng = np.random.default_rng(1)
    gyro, acc = kt.imu(tr, rng, accel_bias=BIAS)
    vis = kt.vision(tr, rng)
    nav = Navigation(None, {"ahrs": {"ahrs": ON}}, "vicon")
    vi = 0
    for k, t in enumerate(tr.t):
        while vi < len(vis) and vis[vi][1] <= t + 1e-9:
            tc, td, r, y = vis[vi]
            nav.push(VisionSample(tc, td, r, y))
            vi += 1
        nav.push(ImuSample(float(t), gyro[k], acc[k]))
    st = nav.status()
    b = np.array(st["attitude"]["accel_bias"])
    assert np.linalg.norm(b - BIAS[:2]) < 0.5 * np.linalg.norm(BIAS[:2]), b     # well on its way after 7 s
    # the observer matched the AHRS's bias from imu/data (corrected specific force), as the node does
    assert np.allclose(st["position"]["accel_bias_xy"], b, atol=2e-3)
    assert nav.estimate().valid


SETTINGS = settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow],
                    phases=(Phase.explicit, Phase.reuse, Phase.generate))
num = st.one_of(st.floats(-1e3, 1e3, allow_nan=False), st.sampled_from([0.0, 1e300, -1e300, 1e-300]))
vec = st.tuples(num, num, num)
#: a wild sample (dt, gyro, specific force, a_W) or a burst of plausible samples (its duration, s)
wild_sample = st.tuples(st.just("wild"), st.sampled_from([0.0, 1e-9, 1e-3, 1e-3, 0.05, 3.0]), vec, vec, vec)
burst = st.tuples(st.just("burst"), st.floats(0.02, 0.3))


def _clip(v, lim):
    return tuple(max(-lim, min(lim, x)) for x in v)


def _wild(a, t, w, f, aw):
    """One wild sample: rates and specific force clipped to a sensor's range, a_W and the heading as drawn."""
    a.predict(t, _clip(w, 20.0))
    a.update_accel(_clip(f, 60.0), aw, 10.5)
    a.update_heading(t, w[0])


def _check(a, lim):
    b = a.accel_bias
    assert all(math.isfinite(x) and abs(x) <= lim for x in b), b
    assert np.all(np.isfinite(a.P)) and np.all(np.isfinite(a.q)) and all(math.isfinite(x) for x in a.accel_bias_std)


@example(lim=0.5, std=0.2, walk=0.01, turn=20.0, window=5.0, nominal=(0.0, 0.0), bias=(0.12, -0.09), speed=2.0,
         radius=2.0, yaw_rate=1.0, first=2.0, seed=0,
         ev=[("wild", 3.0, (1e300, 0.0, 5.0), (0.0, 0.0, 0.0), (1e3,) * 3), ("burst", 0.2)])
@SETTINGS
@given(lim=st.floats(1e-3, 10.0), std=st.floats(1e-4, 5.0), walk=st.floats(0.0, 1.0),
       # the full ranges, and two times in three a turn and window that make the bias learnable
       turn=st.one_of(st.floats(1.0, 360.0), st.floats(1.0, 60.0), st.floats(1.0, 60.0)),
       window=st.one_of(st.floats(0.1, 600.0), st.floats(0.5, 10.0), st.floats(0.5, 10.0)),
       nominal=st.tuples(st.floats(-5.0, 5.0), st.floats(-5.0, 5.0)),
       bias=st.tuples(st.floats(-0.3, 0.3), st.floats(-0.3, 0.3)), speed=st.floats(0.5, 2.5),
       radius=st.floats(1.5, 4.0), yaw_rate=st.one_of(st.floats(0.3, 2.0), st.floats(-2.0, -0.3)),
       first=st.floats(1.0, 2.5), seed=st.integers(0, 2 ** 16),
       ev=st.lists(st.one_of(wild_sample, burst), min_size=1, max_size=24))
def test_never_nan_and_bounded_for_any_input(lim, std, walk, turn, window, nominal, bias, speed, radius, yaw_rate,
                                             first, seed, ev):
    """Any accepted parameter set on a stream of plausible samples (a circle flown at 1 kHz with the heading
    turning, the accelerometer biased, the compensation fed with the true world acceleration, the vision
    heading at 100 Hz) interleaved with wild ones: the bias stays within its bound, nothing is NaN. The
    stream starts with ``first`` s of plausible samples: when the heading turns by at least 1.2 times
    accel_bias_min_turn_deg within accel_bias_window_s over it (allowing for the excitation test's
    sampling, window / 50), the bias learns by its end and has left its start value (or sits at its bound)."""
    n_plausible = int(first * 1000) + sum(int(e[1] * 1000) for e in ev if e[0] == "burst") + 2
    tr = kt.circle(n_plausible * 1e-3, speed=speed, radius=radius, yaw_rate=yaw_rate)
    gyro, acc = kt.imu(tr, np.random.default_rng(seed), accel_bias=bias + (0.0,))
    yaw = Rotation.from_quat(tr.q, scalar_first=True).as_euler("ZYX")[:, 0]
    gyro, acc, a_w = gyro.tolist(), acc.tolist(), tr.a.tolist()
    a = AhrsEskf(dict(ON, accel_bias_max=lim, accel_bias_init_std=std, accel_bias_walk=walk,
                      accel_bias_min_turn_deg=turn, accel_bias_window_s=window, accel_bias_nominal=list(nominal)),
                 q0=tr.q[0], t0=0.0)
    b0 = a.accel_bias
    t, k = 0.0, 0

    def plausible(duration):
        nonlocal t, k
        for _ in range(int(duration * 1000)):
            k += 1
            t += 1e-3
            a.predict(t, gyro[k])
            a.update_accel(acc[k], a_w[k], 10.5)
            if k % 10 == 0:
                a.update_heading(t, float(yaw[k]))
            _check(a, lim)

    plausible(first)
    span = abs(yaw_rate) * (min(window, first) - 2.0 * window / 50.0 - 0.02)
    if span >= 1.2 * math.radians(turn):
        assert a.accel_bias_learning, (span, a.accel_bias, a.health.rejected["accel"])
        assert a.accel_bias != b0 or lim in (abs(a.accel_bias[0]), abs(a.accel_bias[1])), (a.accel_bias, b0)
    for e in ev:
        if e[0] == "burst":
            plausible(e[1])
        else:
            t += e[1]
            _wild(a, t, *e[2:])
            _check(a, lim)
