"""No exception and no NaN from any estimator core, for any finite input and any parameter set the
parameter layer accepts (issue: control that cannot crash, first bullet, estimators).

Hypothesis drives the AHRS, the position observer, the EKF, the alignment in motion and the
navigation core with random parameter sets drawn from their ParamSpec ranges and random event
sequences. Four events in five are plausible: samples consistent with the filter's current estimate
(a specific force of about g along its vertical, a heading, a field, a position and a GPS fix near
it, stamped at or just before the filter time, with positive accuracies) plus small noise, so the
measurement updates run and not only their rejections. The fifth is wild: zero and huge time steps,
duplicate and out-of-order stamps, huge but finite samples (+-1e300), tumbling rates, vision far
away. The observer starts initialised (from r0, or from its first fix), the EKF with its barometer
zeroed and a fix fused. Each example ends with a probe: a still IMU sample and one sample of every
sensor consistent with the estimate, stamped after every earlier one, which the filter accepts
(unless the parameter set refuses every such sample, as a horizontal-field test near 1 does, or, for
the EKF, wild samples have driven its estimate beyond any physical value). The alignment in motion
and the navigation core are fed IMU samples at 1 kHz and vision fixes (or GPS) of one kinematic
truth, long enough for the alignment window, the calibrations at rest or the alignment in motion:
the alignment becomes ready and solves, the navigation estimate becomes valid. Fixed inputs follow
the property tests where a core's delayed-measurement replay or covariance propagation spans an IMU
gap. Examples are bounded (the whole file runs in well under a minute). Parameters that only size
the delay histories (history_s, imu_dt) are drawn from a reduced range so an example does not
allocate millions of history slots; every other numeric parameter spans its full accepted range.
"""
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from quad_common.geodesy import altitude_from_pressure, ned_to_geodetic, pressure_from_altitude
from quad_common.rotations import G0, dcm_from_quat, quat_from_euler, yaw_from_quat
from quad_common.types import BaroSample, GpsSample, ImuSample, MagSample, VisionSample
from quad_estimation.ahrs_eskf import AHRS_PARAMS, AhrsEskf
from quad_estimation.ekf_full import EKF_PARAMS, P_CAP, FullStateEkf
from quad_estimation.motion_alignment import MotionAlignment
from quad_estimation.navigation import Navigation
from quad_estimation.observer_gains import PROFILES
from quad_estimation.position_observer import POSITION_OBSERVER_PARAMS, PositionObserver

SETTINGS = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow],
                    phases=(Phase.explicit, Phase.reuse, Phase.generate))    # no shrinking: bounded time
SIZING = {"history_s": (0.0, 0.5), "imu_dt": (1e-4, 0.05)}
BIG = 1e300
G_W = np.array([0.0, 0.0, G0])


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
unit = st.floats(-1.0, 1.0)
units = st.tuples(unit, unit, unit, unit)
KINDS = ["imu", "imu", "imu", "vision", "mag", "gps", "baro", "accel_w"]
#: (kind, wild (one in five), dt and samples of a wild event, noise of a plausible one)
events = st.lists(st.tuples(st.sampled_from(KINDS), st.integers(0, 4).map(lambda k: k == 0), dts, vec, vec, units),
                  min_size=20, max_size=80)


def finite(*xs) -> bool:
    return all(bool(np.all(np.isfinite(np.asarray(x, dtype=float)))) for x in xs)


def plausible(v):
    """A wild sample clipped to a physically possible range."""
    return tuple(max(-50.0, min(50.0, x)) for x in v)


def plausible_dt(p) -> float:
    """An IMU period of 1 ms with up to 30 % jitter."""
    return 0.001 * (1.0 + 0.3 * p[3])


def attitude(q) -> np.ndarray:
    """M_WB of the attitude an estimator's quaternion q_WB stands for (q normalised)."""
    q = np.asarray(q, dtype=float)
    return dcm_from_quat(q / np.linalg.norm(q))


def specific_force(q, a_w=(0.0, 0.0, 0.0)):
    """The specific force (B) of a vehicle at attitude q_WB accelerating at a_w (W): M_BW (a_w - g_W)."""
    return attitude(q).T @ (np.asarray(a_w, dtype=float) - G_W)


def horizontal_field(q, declination_rad: float, vertical: float = 0.0):
    """A magnetic field (B) whose horizontal part points at the declination's azimuth, at attitude q_WB."""
    m_w = np.array([0.3 * math.cos(declination_rad), 0.3 * math.sin(declination_rad), vertical])
    return attitude(q).T @ m_w


# ============================================================================ AHRS
def _ahrs_f(a, a_w=(0.0, 0.0, 0.0)):
    """The specific force the AHRS expects at its estimate (its horizontal accelerometer bias added back)."""
    ba = a.accel_bias
    return specific_force(a.q, a_w) + (ba[0], ba[1], 0.0)


def _ahrs_plausible(a, kind: str, t: float, p) -> None:
    """One plausible event at ``t``: rates below 1 rad/s and a specific force within 0.35 m/s^2 of the
    estimate's, a heading within 0.02 rad, a field within 2 deg, stamped at the filter time or up to 6 ms
    before."""
    n = np.array(p[:3])
    if kind == "imu":
        a.predict(t, tuple(0.5 * n))
        a.update_accel(tuple(_ahrs_f(a) + 0.2 * n))
    elif kind == "vision":
        a.update_heading(a.t if p[3] >= 0.0 else a.t + 0.006 * p[3], a.yaw + 0.02 * p[0])
    elif kind == "mag":
        a.update_mag(a.t, tuple(horizontal_field(a.q, math.radians(a.params["mag_declination_deg"]), 0.2) + 0.01 * n))
    elif kind == "accel_w":
        a_w = 2.0 * n
        a.update_accel(tuple(_ahrs_f(a, a_w) + 0.1 * n), a_w=tuple(a_w), a_w_bandwidth=10.5 * (1.0 + 0.9 * p[3]))


def _ahrs_probe(a, t_after: float) -> None:
    """After the gyro-saturation hold, a still sample and one consistent sample of every sensor: accepted
    (the magnetometer's unless its horizontal-part test refuses every field, mag_min_horizontal ~ 1)."""
    t = t_after + a.params["sat_hold_s"] + 0.1
    assert a.predict(t, (0.0, 0.0, 0.0)) and not a.saturated
    rej = a.health.rejected
    assert a.update_accel(tuple(_ahrs_f(a))), rej["accel"]
    a_w = (1.0, -0.5, 0.3)
    s_w = a_w if a.params["accel_compensation"] == "external" else (0.0, 0.0, 0.0)    # 'none' ignores a_w
    assert a.update_accel(tuple(_ahrs_f(a, s_w)), a_w=a_w, a_w_bandwidth=10.5), rej["accel"]
    assert a.update_heading(t, a.yaw), rej["vision_heading"]
    ok = a.update_mag(t, tuple(horizontal_field(a.q, math.radians(a.params["mag_declination_deg"]))))
    assert ok or a.params["mag_min_horizontal"] >= 0.99, rej["mag"]


@SETTINGS
@given(params=spec_values(AHRS_PARAMS, skip=("integrator",)), integ=st.sampled_from(["thesis", "exact"]), ev=events)
def test_ahrs_never_raises_nor_returns_nan(params, integ, ev):
    a = AhrsEskf(dict(params, integrator=integ), t0=0.0)
    t = t_max = 0.0
    for kind, wild, dt, x, y, p in ev:
        if wild:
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
        else:
            t += plausible_dt(p)
            _ahrs_plausible(a, kind, t, p)
        t_max = max(t_max, t)
        a.refresh_health()
        # eq. 4.5 keeps |q| near 1 by its norm feedback (not exactly): bounded, and normalised on output use
        assert finite(a.q, a.P, a.gyro_bias) and 0.5 < np.linalg.norm(a.q) < 1.5
    _ahrs_probe(a, t_max)
    a.refresh_health()
    assert finite(a.q, a.P, a.gyro_bias) and 0.5 < np.linalg.norm(a.q) < 1.5


# ============================================================================ position observer
def _observer_start(params, start: str, r0, v0, q):
    """An observer initialised at r0, v0 (``start`` 'r0'), or by its first fix after one step ('fix')."""
    if start == "r0":
        ob = PositionObserver(params, r0=r0, v0=v0, t0=0.0)
    else:
        ob = PositionObserver(params)
        assert ob.step(0.0, tuple(specific_force(q)), q)
        assert ob.update_vision(0.0, r0)          # the first fix initialises the position
    assert ob.initialized
    return ob


def _observer_plausible(ob, kind: str, t: float, p, q) -> float:
    """One plausible event at ``t``: the specific force of an acceleration below 1.7 m/s^2 at attitude q,
    a fix within one position std of the estimate at its capture time (up to the VICON latency before
    the filter time). Returns the largest stamp used."""
    n = np.array(p[:3])
    if kind == "imu":
        ob.step(t, tuple(specific_force(q, n) + 0.05 * n), q)
    elif kind == "vision":
        tc = min(t, ob.t) if p[3] >= 0.0 else ob.t + 0.04 * p[3]
        r = ob.state_at(tc)
        r = ob.r if r is None else np.array(r[:3])
        ob.update_vision(tc, tuple(r + ob.pos_std * n))
        return max(t, tc)
    return t


def _observer_probe(ob, t_after: float, q) -> None:
    """A step after every earlier stamp, then a fix at the estimate: it initialises the observer (after an
    IMU gap dropped its state) or is fused."""
    t = max(t_after, ob.t) + 0.002
    assert ob.step(t, tuple(specific_force(q)), q)
    accepted = ob.health.accepted["vision"]
    assert ob.update_vision(t, tuple(ob.r)), ob.health.rejected["vision"]
    assert ob.initialized and ob.health.accepted["vision"] == accepted + 1


@SETTINGS
@given(params=spec_values(POSITION_OBSERVER_PARAMS), start=st.sampled_from(["r0", "fix"]),
       r0=st.tuples(*[st.floats(-10.0, 10.0)] * 3), v0=st.tuples(*[st.floats(-2.0, 2.0)] * 3),
       att0=st.tuples(st.floats(-0.3, 0.3), st.floats(-0.3, 0.3), st.floats(-math.pi, math.pi)), ev=events)
def test_observer_never_raises_nor_returns_nan(params, start, r0, v0, att0, ev):
    q = tuple(quat_from_euler(*att0))
    ob = _observer_start(params, start, r0, v0, q)
    t = t_max = 0.0
    for kind, wild, dt, x, y, p in ev:
        if wild:
            t += dt
            if kind == "imu":
                ob.step(t, plausible(x), q)
            elif kind == "vision":
                ob.update_vision(t - 0.04, x)
            elif kind == "accel_w":
                q = tuple(np.asarray(plausible(x) + (1.0,)) / np.linalg.norm(plausible(x) + (1.0,)))
            t_max = max(t_max, t)
        else:
            t += plausible_dt(p)
            if kind == "accel_w":
                q = tuple(quat_from_euler(0.3 * p[0], 0.3 * p[1], math.pi * p[2]))     # a new attitude
            t_max = max(t_max, _observer_plausible(ob, kind, t, p, q))
        ob.refresh_health()
        assert finite(ob.state_tuple, ob.covariance, ob.accel_world, ob.pos_std)
    _observer_probe(ob, t_max, q)
    ob.refresh_health()
    assert finite(ob.state_tuple, ob.covariance, ob.accel_world, ob.pos_std)


# ============================================================================ EKF
def _gps_fix(ekf, r) -> tuple:
    """(lat, lon, alt) of the NED position r about the EKF's origin."""
    return ned_to_geodetic(r[0], r[1], r[2], ekf.origin)


def _baro_ref(ekf) -> float:
    """The barometer's reference altitude: 0 for the first sample's 101325 Pa when auto-zeroed, else the
    configured one."""
    return altitude_from_pressure(101325.0) if ekf.params["baro_auto_zero"] else ekf.params["baro_ref_alt"]


def _baro_at(ekf, z: float):
    """The pressure the barometer reads at the height z (NED) after its zeroing, or None outside the ISA
    troposphere."""
    h = _baro_ref(ekf) - z
    return pressure_from_altitude(h) if -5e3 < h < 3e4 else None


def _ekf_start(params):
    """An EKF at the origin whose barometer zeroes on its first sample and which fuses a fix at its
    estimate (that sets the origin with origin_from_first_fix)."""
    ekf = FullStateEkf(params, t0=0.0)
    if _baro_at(ekf, 0.0) is not None:
        assert ekf.update_baro(0.0, _baro_at(ekf, 0.0))
    assert ekf.update_gps(0.0, *_gps_fix(ekf, ekf.r), v_ned=(0.0, 0.0, 0.0), h_acc_m=1.0, v_acc_m=2.0)
    return ekf


def _ekf_plausible(ekf, kind: str, t: float, p) -> float:
    """One plausible event at ``t``: rates below 0.6 rad/s and the specific force of an acceleration below
    0.9 m/s^2 at the estimate's attitude; a fix (GPS with accuracies of 1-3 m, vision, barometer) within
    its noise of the estimate, a field within 1 deg, stamped at the filter time or up to 4 ms before.
    Returns the largest stamp used."""
    n = np.array(p[:3])
    tc = ekf.t if p[3] >= 0.0 else ekf.t + 0.004 * p[3]
    if kind == "imu":
        ekf.predict(t, tuple(0.3 * n), tuple(specific_force(ekf.q, 0.5 * n) - ekf.accel_bias + 0.05 * n))
    elif kind == "vision":
        ekf.update_vision(tc, tuple(ekf.r + 0.01 * n), yaw=yaw_from_quat(ekf.q) + 0.01 * p[3])
    elif kind == "mag":
        ekf.update_mag(tc, tuple(horizontal_field(ekf.q, math.radians(ekf.params["mag_declination_deg"]), 0.2)
                                 + 0.005 * n))
    elif kind == "gps":
        h_acc, v_acc = 1.0 + 2.0 * abs(p[0]), 1.5 + 2.0 * abs(p[1])
        r = ekf.r + ekf.gps_error + np.array([h_acc * p[0], h_acc * p[1], v_acc * p[2]])
        ekf.update_gps(tc, *_gps_fix(ekf, r), v_ned=tuple(ekf.v + 0.1 * n), h_acc_m=h_acc, v_acc_m=v_acc)
    elif kind == "baro":
        pa = _baro_at(ekf, ekf.r[2] + ekf.params["baro_std"] * p[0])
        if pa is not None:
            ekf.update_baro(tc, pa)
    return max(t, tc)


def _ekf_bounded(ekf) -> bool:
    """The estimate is a navigation solution (position within 100 km, speed below 1 km/s, accelerometer bias
    below 100 m/s^2, every variance below the covariance cap, |q| within 0.5 of 1), not one that wild
    samples have driven beyond any physical value (a GPS velocity of 1e9 m/s fused with an inflated R in a
    recovery window; rates of 50 rad/s over long steps, which leave the forward-Euler quaternion step's
    norm feedback without bound)."""
    return (float(np.linalg.norm(ekf.r)) < 1e5 and float(np.linalg.norm(ekf.v)) < 1e3
            and float(np.linalg.norm(ekf.accel_bias)) < 1e2 and float(np.max(np.diag(ekf.P))) < P_CAP
            and 0.5 < float(np.linalg.norm(ekf.q)) < 1.5)


def _ekf_probe(ekf, t_after: float) -> bool:
    """A still sample after every earlier stamp, then one consistent sample of every sensor. While the
    estimate is bounded (:func:`_ekf_bounded`) each is accepted (the magnetometer unless its horizontal-part
    test refuses every field, the barometer within the ISA troposphere). Returns whether it was bounded."""
    t = max(t_after, ekf.t) + 0.002
    bounded = _ekf_bounded(ekf)
    rej = ekf.health.rejected
    ok = ekf.predict(t, (0.0, 0.0, 0.0), tuple(specific_force(ekf.q) - ekf.accel_bias))
    assert ok or not bounded, rej["imu"]
    ok = ekf.update_gps(t, *_gps_fix(ekf, ekf.r + ekf.gps_error), v_ned=tuple(ekf.v), h_acc_m=1.0, v_acc_m=2.0)
    assert ok or not bounded, rej["gps"]
    ok = ekf.update_vision(t, tuple(ekf.r), yaw=yaw_from_quat(ekf.q))
    assert ok or not bounded, rej["vision"]
    ok = ekf.update_mag(t, tuple(horizontal_field(ekf.q, math.radians(ekf.params["mag_declination_deg"]))))
    assert ok or not bounded or ekf.params["mag_min_horizontal"] >= 0.99, rej["mag"]
    pa = _baro_at(ekf, ekf.r[2])
    if pa is not None:
        ok = ekf.update_baro(t, pa)
        assert ok or not bounded, rej["baro"]
    return bounded


@SETTINGS
@given(params=spec_values(EKF_PARAMS, skip=("origin",)), ev=events)
def test_ekf_never_raises_nor_returns_nan(params, ev):
    ekf = _ekf_start(params)
    o = ekf.origin
    t = t_max = 0.0
    for kind, wild, dt, x, y, p in ev:
        if wild:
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
            t_max = max(t_max, t)
        else:
            t += plausible_dt(p)
            t_max = max(t_max, _ekf_plausible(ekf, kind, t, p))
        ekf.refresh_health()
        assert finite(ekf._x, ekf.P, ekf.accel_world)
    _ekf_probe(ekf, t_max)
    ekf.refresh_health()
    assert finite(ekf._x, ekf.P, ekf.accel_world)


def test_ekf_vision_before_its_history_is_rejected_not_raised():
    """GPS fixes stamped before the start, then a vision fix at a capture time the stamp check lets
    through but the restarted history does not hold: a rejection (too old), counted."""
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


def test_ekf_fix_replayed_across_imu_gaps_stays_finite():
    """IMU samples 5 s apart (the stream stalled) at a 1 rad/s roll rate, then a vision fix captured at the
    first of them, which the replay carries across every gap to now: the state stays finite."""
    ekf = FullStateEkf({}, t0=0.0)
    ekf.predict(0.001, (0.0, 0.0, 0.0), (0.0, 0.0, -G0))
    t = 0.001
    for _ in range(7):
        t += 5.0
        ekf.predict(t, (1.0, 0.0, 0.0), (0.0, 0.0, -G0))
    ekf.update_vision(0.001, (0.0, 0.0, 0.0))
    ekf.refresh_health()
    assert finite(ekf._x, ekf.P, ekf.accel_world), ekf._x


def test_ekf_quaternion_stays_a_rotation_after_a_long_fast_step():
    """One 50 ms step at 50 rad/s (forward Euler of (4.5) grows |q| to 2.4, where the norm feedback then
    overshoots and diverges), then steps 50 ms apart at rest: the attitude is normalised back into the
    feedback's basin and every sample is accepted."""
    ekf = FullStateEkf({}, t0=0.0)
    assert ekf.predict(0.001, (0.0, 0.0, 0.0), (0.0, 0.0, -G0))
    assert ekf.predict(0.051, (50.0, 0.0, 0.0), (0.0, 0.0, -G0))
    t = 0.051
    for _ in range(20):
        t += 0.05
        assert ekf.predict(t, (0.0, 0.0, 0.0), (0.0, 0.0, -G0))
        assert abs(float(np.linalg.norm(ekf._x[6:10])) - 1.0) < 0.1, ekf._x[6:10]


@pytest.mark.parametrize("params, gap", [({}, 1e300), ({"coast_timeout_s": 1e6}, 20.0)])
def test_observer_covariance_over_a_long_imu_gap_stays_finite(params, gap):
    """A fix, then the next step ``gap`` s later (finite): the covariance propagated over the gap (open loop
    after coast_timeout_s, else closed loop) stays a covariance: finite, a non-negative position variance."""
    ob = PositionObserver(params, r0=(0.0, 0.0, 0.0), t0=0.0)
    q = (1.0, 0.0, 0.0, 0.0)
    ob.step(0.001, (0.0, 0.0, -G0), q)
    assert ob.update_vision(0.001, (0.0, 0.0, 0.0))
    ob.step(0.001 + gap, (0.0, 0.0, -G0), q)
    P = ob.axis_covariance
    assert finite(P) and P[0, 0] >= 0.0 and P[1, 1] >= 0.0, P
    ob.refresh_health()
    assert finite(ob.state_tuple, ob.covariance, ob.pos_std)


def test_observer_fix_replayed_across_an_imu_gap_stays_finite():
    """reinit_gap_s 0 (an IMU gap does not drop the state): steps at finite but far-apart stamps, then a fix
    captured before the gap, which the replay carries across it to now: the state stays finite."""
    ob = PositionObserver({"reinit_gap_s": 0.0}, r0=(0.0, 0.0, 0.0), t0=0.0)
    q = (1.0, 0.0, 0.0, 0.0)
    for t in (0.001, 0.002, 1e300, 2e300):
        ob.step(t, (0.0, 0.0, -G0), q)
    ob.update_vision(0.002, (0.01, 0.0, 0.0))
    ob.refresh_health()
    assert finite(ob.state_tuple, ob.covariance, ob.accel_world, ob.pos_std), ob.state_tuple


# ============================================================================ kinematic truth
class Truth:
    """r(t) = r0 + v0 t + amp sin(w t) (W, NED); attitude q_WB = q0 turning at the constant body rate
    omega (so the gyro reads omega exactly); specific force M_BW (a - g_W)."""

    def __init__(self, r0, v0, amp, w, att0, omega):
        self.r0, self.v0, self.amp, self.w = np.array(r0), np.array(v0), np.array(amp), float(w)
        self.att0 = tuple(att0)
        self.rot0 = Rotation.from_quat(quat_from_euler(*att0), scalar_first=True)
        self.omega = np.array(omega, dtype=float)

    def at(self, t):
        """(r, v, q, f_b, yaw) at the times t (arrays, one row per time)."""
        t = np.asarray(t, dtype=float)
        s, c = np.sin(self.w * t)[:, None], np.cos(self.w * t)[:, None]
        r = self.r0 + np.outer(t, self.v0) + self.amp * s
        v = self.v0 + self.amp * self.w * c
        a = -self.amp * self.w ** 2 * s
        rot = self.rot0 * Rotation.from_rotvec(np.outer(t, self.omega))
        q = rot.as_quat(scalar_first=True)
        q[q[:, 0] < 0.0] *= -1.0
        f_b = rot.inv().apply(a - G_W)
        return r, v, q, f_b, rot.as_euler("ZYX")[:, 0]


motions = st.builds(Truth, st.tuples(*[st.floats(-5.0, 5.0)] * 3), st.tuples(*[st.floats(-3.0, 3.0)] * 3),
                    st.tuples(*[st.floats(-0.5, 0.5)] * 3), st.floats(0.5, 3.0),
                    st.tuples(st.floats(-0.4, 0.4), st.floats(-0.4, 0.4), st.floats(-math.pi, math.pi)),
                    st.tuples(*[st.floats(-1.0, 1.0)] * 3))


def imu_times(t_end: float, rng, jitter: float = 0.3, t0: float = 0.0):
    """IMU stamps every 1 ms, each period off by up to the fraction ``jitter`` of it, from t0 to about t_end."""
    n = int((t_end - t0) / 0.001) + 2
    return t0 + np.cumsum(0.001 * (1.0 + jitter * rng.uniform(-1.0, 1.0, n)))


# ============================================================================ alignment in motion
WILD_ALIGN = ["imu_duplicate", "imu_back", "imu_huge", "imu_wild", "gap", "fix_far", "fix_huge", "fix_yaw_huge",
              "fix_before", "mag_wild"]


@SETTINGS
@given(window=st.floats(1e-3, 3.0), world=st.booleans(), min_fixes=st.integers(3, 12), truth=motions,
       noise=st.floats(0.0, 1e-3), delay=st.floats(0.0, 0.3), jitter=st.floats(0.0, 0.3),
       heading=st.sampled_from(["vision", "mag", "none"]), seed=st.integers(0, 2 ** 16),
       wild=st.lists(st.tuples(st.floats(0.0, 1.0), st.sampled_from(WILD_ALIGN), vec), max_size=8))
def test_motion_alignment_never_raises_nor_returns_nan(window, world, min_fixes, truth, noise, delay, jitter, heading,
                                                       seed, wild):
    """An IMU stream at 1 kHz and vision fixes (``delay`` of a window late) of one trajectory, with wild
    events in its first part: the alignment becomes ready, every solution is finite (a unit quaternion),
    and a clean window of 0.2 s or more (fixes with up to 1 mm of noise) is solved. After each solution the
    alignment starts over (a consumer that re-aligns)."""
    rng = np.random.default_rng(seed)
    al = MotionAlignment(window, min_fixes=min_fixes, world=world)
    t_wild = 0.35 * (5.0 * window + 1.0)              # wild events in [0, t_wild); then a clean tail
    t_end = t_wild + 2.6 * window + 1.0               # room for a spoilt window, a restart and a clean window
    t_imu = imu_times(t_end, rng, jitter)
    spacing = min(0.01, window / (2 * min_fixes + 2))
    t_fix = np.arange(0.0, t_end, spacing)
    r_fix, _, _, _, yaw_fix = truth.at(t_fix)
    r_fix = r_fix + noise * rng.standard_normal(r_fix.shape)
    _, _, q_imu, f_imu, _ = truth.at(t_imu)
    m_w = np.array([0.2, 0.0, 0.4])                   # declination 0: the field's azimuth is north
    gyro = truth.omega
    wild = sorted((w[0] * t_wild, w[1], w[2]) for w in wild)
    wi = fi = 0
    gap_until = -math.inf
    ready = solved = 0
    solved_clean = False
    for k, t in enumerate(t_imu):
        while wi < len(wild) and wild[wi][0] <= t:
            _, kind, x = wild[wi]
            wi += 1
            if kind == "imu_duplicate" and k > 0:
                al.push_imu(t_imu[k - 1], plausible(x), x, q=q_imu[k - 1])
            elif kind == "imu_back" and k > 1:
                al.push_imu(t_imu[k - 1] - 0.0005, gyro, f_imu[k - 1], q=q_imu[k - 1])
            elif kind == "imu_huge":
                al.push_imu(t - 1e-4, x, (BIG, -BIG, BIG), q=(BIG, 0.0, 0.0, 0.0))
            elif kind == "imu_wild":
                al.push_imu(t - 1e-4, plausible(x), x, q=q_imu[k])
            elif kind == "gap":
                gap_until = t + 0.06 + 0.4 * abs(math.tanh(x[0]))      # longer than max_dt: the window restarts
            elif kind == "fix_far":
                al.push_fix(t - 1e-4, (1e6, -1e6, 1e6), 0.0)
            elif kind == "fix_huge":
                al.push_fix(t - 1e-4, x, x[0])
            elif kind == "fix_yaw_huge":
                al.push_fix(t - 1e-4, plausible(x), 1e9)
            elif kind == "fix_before":
                al.push_fix(al.t0 - 1.0 if math.isfinite(al.t0) else -1.0, plausible(x), 0.0)
            elif kind == "mag_wild":
                al.push_mag(t - 1e-4, x)
        if t < gap_until:
            continue
        al.push_imu(t, gyro, f_imu[k], q=q_imu[k] if world else None)
        if heading == "mag" and k % 20 == 0:
            al.push_mag(t, dcm_from_quat(q_imu[k]).T @ m_w + 0.002 * rng.standard_normal(3))
        while fi < len(t_fix) and t_fix[fi] + delay * window <= t:
            al.push_fix(t_fix[fi], r_fix[fi], float(yaw_fix[fi]) if heading == "vision" else None)
            fi += 1
        if al.ready:
            ready += 1
            res = al.solve()
            if res is not None:
                assert finite(res.r, res.v, res.q, res.residual_m, res.accel_w, res.t), res
                assert abs(np.linalg.norm(res.q) - 1.0) < 1e-9 and res.n_fixes >= min_fixes
                solved += 1
                solved_clean = solved_clean or t > t_wild + window
                al.reset()
                if solved_clean:
                    break                 # a clean window was solved: the stream has shown what it can
    assert ready > 0, (al.span, len(al._usable()), al.failures)
    if window >= 0.2:
        assert solved_clean, (ready, solved, al.failures)


# ============================================================================ navigation
ORIGIN = (48.2656, 11.6708, 480.0)            # the EKF's default origin
FIELD_W = np.array([0.21, 0.0, 0.43])         # a magnetic field (W), declination 0


def _latency(profile: str) -> float:
    return 0.1 if profile == "gps" else PROFILES[profile]["delay_s"]


def _push_truth(nav, profile: str, truth: Truth, kind: str, t: float, n) -> None:
    """One sample of ``kind`` of the trajectory at ``t`` (vision and GPS captured one latency earlier), with
    the noise ``n`` (3 values in [-1, 1]) scaled to the sensor's."""
    lat = _latency(profile)
    if kind == "imu":
        _, _, _, f_b, _ = truth.at([t])
        nav.push(ImuSample(t, truth.omega + 0.002 * n, f_b[0] + 0.02 * n))
    elif kind == "vision":
        r, _, _, _, yaw = truth.at([t - lat])
        nav.push(VisionSample(t - lat, t, r[0] + 1e-3 * n, float(yaw[0])))
    elif kind == "gps":
        r, v, _, _, _ = truth.at([t - lat])
        la, lo, al = ned_to_geodetic(*r[0], ORIGIN)
        nav.push(GpsSample(t - lat, t, la, lo, al, v[0] + 0.05 * n, 0.5, 1.0))
    elif kind == "mag":
        _, _, q, _, _ = truth.at([t])
        nav.push(MagSample(t, dcm_from_quat(q[0]).T @ FIELD_W + 0.002 * n))
    elif kind == "baro":
        r, _, _, _, _ = truth.at([t])
        nav.push(BaroSample(t, pressure_from_altitude(-r[0][2]) + 2.0 * n[0]))


def _navigation_start(nav, profile: str, moving: bool, truth: Truth, seed: int) -> float:
    """Feed the navigation core the start of a flight along ``truth`` (at rest or in motion): IMU at 1 kHz,
    vision at the profile's rate and latency (GPS at 5 Hz with a barometer, and a magnetometer at 50 Hz),
    long enough for its start-up (calibration at rest, alignment in motion). Returns the last IMU stamp."""
    rng = np.random.default_rng(seed)
    if profile == "gps":
        dur, rate = 0.5, 5.0
    else:
        rate = PROFILES[profile]["rate_hz"]
        if moving:     # the alignment windows of the attitude and the position (navigation.ALIGN), the latency
            dur = {"vicon": 0.7, "webcam": 3.0}[profile] + 2.0 * _latency(profile) + 0.3
        else:          # the calibrations at rest
            dur = nav.attitude.cfg["calibration_time"] + nav.position.cfg["bias_calibration_time"] + 0.3
    t_imu = imu_times(dur, rng, 0.2)
    _, _, q, f_b, _ = truth.at(t_imu)
    noise = rng.uniform(-1.0, 1.0, (len(t_imu), 3))
    t_vis = np.arange(0.0, dur, 1.0 / rate) + _latency(profile)
    vi = 0
    for k, t in enumerate(t_imu):
        while vi < len(t_vis) and t_vis[vi] <= t:
            if profile == "gps":
                _push_truth(nav, profile, truth, "gps", float(t_vis[vi]), noise[k])
                _push_truth(nav, profile, truth, "baro", float(t_vis[vi]), noise[k])
            else:
                _push_truth(nav, profile, truth, "vision", float(t_vis[vi]), noise[k])
            vi += 1
        if profile == "gps" and k % 20 == 0:
            nav.push(MagSample(float(t), dcm_from_quat(q[k]).T @ FIELD_W))
        nav.push(ImuSample(float(t), truth.omega + 0.002 * noise[k], f_b[k] + 0.02 * noise[k]))
    return float(t_imu[-1])


@SETTINGS
@given(profile=st.sampled_from(["vicon", "webcam", "gps"]), cal=st.sampled_from([0.0, 0.01, 1.0]),
       pos_cal=st.sampled_from([0.0, 0.05, 1.0]), bias=st.booleans(),
       start=st.sampled_from(["still", "still", "moving", "moving", "none"]), truth=motions,
       rate=st.floats(0.3, 1.0), seed=st.integers(0, 2 ** 16), ev=events)
def test_navigation_never_raises_nor_returns_nan(profile, cal, pos_cal, bias, start, truth, rate, seed, ev):
    """A start at rest (level within 3 deg) or in motion (turning at ``rate`` rad/s) makes the estimate
    valid; then random events never make it raise or NaN: plausible ones continue the trajectory, wild
    ones are the samples of the tests above."""
    nav = Navigation(None, {"ahrs": {"calibration_time": cal, "ahrs": {"estimate_gyro_bias": bias}},
                            "position_observer": {"bias_calibration_time": pos_cal},
                            "ekf": {"mag_wait": cal}}, profile)
    if start == "still":
        tilt = (0.05 * math.tanh(truth.v0[0]), 0.05 * math.tanh(truth.v0[1]), 0.0)
        truth = Truth(truth.r0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 1.0, tilt, (0.0, 0.0, 0.0))
    else:
        n = np.linalg.norm(truth.omega)
        axis = truth.omega / n if n > 1e-3 else np.array([0.0, 0.0, 1.0])
        truth = Truth(truth.r0, truth.v0, truth.amp, truth.w, truth.att0, rate * axis)
    t = 0.0
    if start != "none":
        t = _navigation_start(nav, profile, start == "moving", truth, seed)
        e = nav.estimate()
        assert e.valid, nav.status()
        assert finite(e.nav.r, e.nav.v, e.nav.q, e.pos_std, e.vel_std)
    for kind, wild, dt, x, y, p in ev:
        if wild:
            t += dt
            if kind == "imu":
                nav.push(ImuSample(t, np.array(plausible(x)) * 0.1, np.array(plausible(y))))
            elif kind == "vision":
                nav.push(VisionSample(t - 0.04, t, np.array(x), y[0]))
            elif kind == "mag":
                nav.push(MagSample(t, np.array(x)))
            elif kind == "gps":
                nav.push(GpsSample(t - 0.1, t, 48.2656 + x[0] * 1e-9, 11.6708, 480.0 + x[2], np.array(y), abs(y[0]),
                                   1.0))
            elif kind == "baro":
                nav.push(BaroSample(t, 101325.0 + x[0]))
        else:
            t += plausible_dt(p)
            _push_truth(nav, profile, truth, "imu" if kind == "accel_w" else kind, t, np.array(p[:3]))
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
