"""No exception and no NaN from any estimator core, for any finite input and any parameter set the
parameter layer accepts (issue: control that cannot crash, first bullet, estimators).

Hypothesis drives the AHRS, the position observer, the EKF, the alignment in motion and the
navigation core with random parameter sets drawn from their ParamSpec ranges and random event
sequences: zero and huge time steps, duplicate and out-of-order stamps, huge but finite samples
(+-1e300), tumbling rates, vision far away. Examples are bounded (the whole file runs in about a
minute). Parameters that only size the delay histories (history_s, imu_dt) are drawn from a
reduced range so an example does not allocate millions of history slots; every other numeric
parameter spans its full accepted range.
"""
import math

import numpy as np
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from quad_common.types import BaroSample, GpsSample, ImuSample, MagSample, VisionSample
from quad_estimation.ahrs_eskf import AHRS_PARAMS, AhrsEskf
from quad_estimation.ekf_full import EKF_PARAMS, FullStateEkf
from quad_estimation.motion_alignment import MotionAlignment
from quad_estimation.navigation import Navigation
from quad_estimation.position_observer import POSITION_OBSERVER_PARAMS, PositionObserver

SETTINGS = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow],
                    phases=(Phase.explicit, Phase.reuse, Phase.generate))    # no shrinking: bounded time
SIZING = {"history_s": (0.0, 0.5), "imu_dt": (1e-4, 0.05)}
BIG = 1e300


def spec_values(specs, skip=()):
    """A strategy of parameter dicts over the specs' accepted ranges (a random subset of keys)."""
    items = {}
    for s in specs:
        if s.name in skip or s.read_only:
            continue
        if s.choices is not None:
            items[s.name] = st.sampled_from(s.choices)
        elif s.kind is bool:
            items[s.name] = st.booleans()
        elif s.kind is int:
            lo, hi = int(s.lo), int(min(s.hi, 10 ** 4))
            items[s.name] = st.integers(lo, hi)
        elif s.kind is float:
            lo, hi = SIZING.get(s.name, (s.lo, s.hi))
            items[s.name] = st.one_of(st.just(float(lo)), st.just(float(hi)),
                                      st.floats(lo, hi, allow_nan=False, allow_infinity=False))
        elif s.kind is list and s.lo is not None:
            n = len(s.default)
            items[s.name] = st.lists(st.floats(s.lo, min(s.hi, 1e4), allow_nan=False), min_size=n, max_size=n)
    keys = sorted(items)
    return st.lists(st.sampled_from(keys), unique=True, max_size=len(keys)).flatmap(
        lambda ks: st.fixed_dictionaries({k: items[k] for k in ks}))


num = st.one_of(st.floats(-1e3, 1e3, allow_nan=False), st.sampled_from([0.0, BIG, -BIG, 1e9, -1e9, 1e-300]))
vec = st.tuples(num, num, num)
dts = st.sampled_from([0.0, -0.001, 1e-9, 0.001, 0.001, 0.001, 0.01, 0.3, 5.0])
events = st.lists(st.tuples(st.sampled_from(["imu", "imu", "imu", "vision", "mag", "gps", "baro", "accel_w"]),
                            dts, vec, vec), min_size=1, max_size=60)


def finite(*xs) -> bool:
    return all(bool(np.all(np.isfinite(np.asarray(x, dtype=float)))) for x in xs)


def plausible(v):
    """Half the time a physically plausible sample (so the filters run, not only reject)."""
    return tuple(max(-50.0, min(50.0, x)) for x in v)


@SETTINGS
@given(params=spec_values(AHRS_PARAMS, skip=("integrator",)), integ=st.sampled_from(["thesis", "exact"]), ev=events)
def test_ahrs_never_raises_nor_returns_nan(params, integ, ev):
    a = AhrsEskf(dict(params, integrator=integ), t0=0.0)
    t = 0.0
    for kind, dt, x, y in ev:
        t += dt
        if kind == "imu":
            a.predict(t, plausible(x) if dt > 0 else x)
            a.update_accel(y)
        elif kind == "vision":
            a.update_heading(t - 0.01, x[0])
        elif kind == "mag":
            a.update_mag(t, x)
        elif kind == "accel_w":
            a.update_accel(plausible(x), a_w=y, a_w_bandwidth=abs(y[0]))
        a.refresh_health()
        # eq. 4.5 keeps |q| near 1 by its norm feedback (not exactly): bounded, and normalised on output use
        assert finite(a.q, a.P, a.gyro_bias) and 0.5 < np.linalg.norm(a.q) < 1.5


@SETTINGS
@given(params=spec_values(POSITION_OBSERVER_PARAMS), ev=events)
def test_observer_never_raises_nor_returns_nan(params, ev):
    ob = PositionObserver(params)
    t = 0.0
    q = (1.0, 0.0, 0.0, 0.0)
    for kind, dt, x, y in ev:
        t += dt
        if kind == "imu":
            ob.step(t, plausible(x), q)
        elif kind == "vision":
            ob.update_vision(t - 0.04, x)
        elif kind == "accel_w":
            q = tuple(np.asarray(plausible(x) + (1.0,)) / np.linalg.norm(plausible(x) + (1.0,)))
        ob.refresh_health()
        assert finite(ob.state_tuple, ob.covariance, ob.accel_world, ob.pos_std)


@SETTINGS
@given(params=spec_values(EKF_PARAMS, skip=("origin",)), ev=events)
def test_ekf_never_raises_nor_returns_nan(params, ev):
    ekf = FullStateEkf(params, t0=0.0)
    t = 0.0
    o = ekf.origin
    for kind, dt, x, y in ev:
        t += dt
        if kind == "imu":
            ekf.predict(t, plausible(x), plausible(y))
        elif kind == "vision":
            ekf.update_vision(t - 0.01, x, yaw=y[0])
        elif kind == "mag":
            ekf.update_mag(t, x)
        elif kind == "gps":
            ekf.update_gps(t - 0.1, o[0] + x[0] * 1e-9, o[1] + x[1] * 1e-9, o[2] + x[2], v_ned=y,
                           h_acc_m=abs(y[0]), v_acc_m=abs(y[1]))
        elif kind == "baro":
            ekf.update_baro(t, 101325.0 + x[0])
        ekf.refresh_health()
        assert finite(ekf._x, ekf.P, ekf.accel_world)


def test_ekf_vision_before_its_history_is_rejected_not_raised():
    """Found by the property test above: GPS fixes stamped before the start, then a vision fix at a capture time
    the stamp check lets through but the restarted history does not hold; the buffer's "before the history"
    (None) reached the innovation (TypeError). It is a rejection now (too old), counted."""
    ekf = FullStateEkf({"recovery_pos_rate": 4409.826058213742, "outage_s": 1000000.0}, t0=0.0)
    o = ekf.origin
    t = 0.01
    ekf.update_gps(t - 0.1, o[0] + 0.0, o[1] - 5.0489827593620475e-9, o[2] - 1e300,
                   v_ned=(-613.8477931304294, 1e300, 1e-300), h_acc_m=613.8477931304294, v_acc_m=1e300)
    ekf.refresh_health()
    t += 0.001
    ekf.update_gps(t - 0.1, o[0] + 847.3553251344481e-9, o[1] + 0.35e-9, o[2] + 1e-300,
                   v_ned=(-104.72951760220872, -518.6922178532777, 81.67020531515618),
                   h_acc_m=104.72951760220872, v_acc_m=518.6922178532777)
    ekf.refresh_health()
    t -= 0.001
    before = ekf.health.rejected.get("vision", {}).get("too_old", 0)
    ekf.update_vision(t - 0.01, (-1e300, 1.1072399552668692e-52, -204.32581880680777), yaw=-1e9)
    ekf.refresh_health()
    assert finite(ekf._x, ekf.P, ekf.accel_world)
    assert ekf.health.rejected["vision"]["too_old"] == before + 1


@SETTINGS
@given(window=st.floats(1e-3, 3.0), world=st.booleans(), ev=events)
def test_motion_alignment_never_raises_nor_returns_nan(window, world, ev):
    al = MotionAlignment(window, world=world)
    t = 0.0
    for kind, dt, x, y in ev:
        t += dt
        if kind == "imu":
            q = np.asarray(plausible(x) + (1.0,))
            al.push_imu(t, plausible(x), plausible(y), q=q / np.linalg.norm(q))
        elif kind == "vision":
            al.push_fix(t - 0.01, plausible(x), y[0] if abs(y[0]) < 1e3 else None)
        elif kind == "mag":
            al.push_mag(t, x)
        if al.ready:
            res = al.solve()
            if res is not None:
                assert finite(res.r, res.v, res.q, res.residual_m)


@SETTINGS
@given(profile=st.sampled_from(["vicon", "webcam", "gps"]), cal=st.sampled_from([0.0, 0.01, 1.0]),
       bias=st.booleans(), ev=events)
def test_navigation_never_raises_nor_returns_nan(profile, cal, bias, ev):
    nav = Navigation(None, {"ahrs": {"calibration_time": cal, "ahrs": {"estimate_gyro_bias": bias}},
                            "ekf": {"mag_wait": cal}}, profile)
    t = 0.0
    for kind, dt, x, y in ev:
        t += dt
        if kind == "imu":
            nav.push(ImuSample(t, np.array(plausible(x)) * 0.1, np.array(plausible(y))))
        elif kind == "vision":
            nav.push(VisionSample(t - 0.04, t, np.array(x), y[0]))
        elif kind == "mag":
            nav.push(MagSample(t, np.array(x)))
        elif kind == "gps":
            nav.push(GpsSample(t - 0.1, t, 48.2656 + x[0] * 1e-9, 11.6708, 480.0 + x[2], np.array(y), abs(y[0]), 1.0))
        elif kind == "baro":
            nav.push(BaroSample(t, 101325.0 + x[0]))
        e = nav.estimate()
        n = e.nav
        assert finite(n.r, n.v, n.q, n.omega, n.f_b)
        assert not math.isnan(e.pos_std) and not math.isnan(e.vel_std)
        nav.status()


def test_navigation_tumbling_and_absurd_samples_stay_finite():
    """A tumbling vehicle (gyro beyond its range), the accelerometer at +-1e300 and vision 1e9 m away."""
    nav = Navigation(None, {"ahrs": {"calibration_time": 0.0}}, "vicon")
    t = 0.0
    rng = np.random.default_rng(0)
    for k in range(3000):
        t += 0.001
        g = rng.normal(0.0, 20.0, 3)
        f = rng.normal(0.0, 30.0, 3) if k % 97 else np.array([BIG, -BIG, BIG])
        nav.push(ImuSample(t, g, f))
        if k % 10 == 0:
            r = rng.normal(0.0, 1.0, 3) if k % 300 else np.array([1e9, -1e9, 1e9])
            nav.push(VisionSample(t - 0.04, t, r, float(rng.normal(0.0, 3.0))))
        e = nav.estimate()
        assert finite(e.nav.r, e.nav.v, e.nav.q, e.nav.omega, e.nav.f_b)
