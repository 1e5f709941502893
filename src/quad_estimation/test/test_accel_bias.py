"""Horizontal accelerometer bias in the AHRS (quad_estimation.accel_bias): learnt while the heading turns with
vision-aided compensation, frozen at its last value otherwise (hover, no vision), bounded, never NaN."""
import math

import numpy as np
from hypothesis import HealthCheck, Phase, given, settings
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


@SETTINGS
@given(lim=st.floats(1e-3, 10.0), std=st.floats(1e-4, 5.0), walk=st.floats(0.0, 1.0), turn=st.floats(1.0, 360.0),
       window=st.floats(0.1, 600.0), nominal=st.tuples(st.floats(-5.0, 5.0), st.floats(-5.0, 5.0)),
       ev=st.lists(st.tuples(st.sampled_from([0.0, 1e-9, 1e-3, 1e-3, 0.05, 3.0]), vec, vec, vec), min_size=1,
                   max_size=60))
def test_never_nan_and_bounded_for_any_input(lim, std, walk, turn, window, nominal, ev):
    a = AhrsEskf(dict(ON, accel_bias_max=lim, accel_bias_init_std=std, accel_bias_walk=walk,
                      accel_bias_min_turn_deg=turn, accel_bias_window_s=window, accel_bias_nominal=list(nominal)),
                 t0=0.0)
    t = 0.0
    for dt, w, f, aw in ev:
        t += dt
        a.predict(t, tuple(max(-20.0, min(20.0, x)) for x in w))
        a.update_accel(tuple(max(-60.0, min(60.0, x)) for x in f), aw, 10.5)
        a.update_heading(t, w[0])
        b = a.accel_bias
        assert all(math.isfinite(x) and abs(x) <= lim for x in b)
        assert np.all(np.isfinite(a.P)) and np.all(np.isfinite(a.q)) and all(math.isfinite(x) for x in a.accel_bias_std)
