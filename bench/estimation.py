#!/usr/bin/env python
"""Estimation benchmark: AHRS, delayed-vision position observer and full-state EKF on simulated flights.

Flights (closed loop: quad_sim.Simulator + the flight core on true states, ``quad_control.truth_loop``:
design b2, RD3 position loop on the true state, RD1 rate loop + L1 on the measured gyro; the estimators run open loop on the recorded sensor
data, so every variant and every third-party filter sees exactly the same data):

* VICON: figure-eight (Lissajous 2:1, +-1.2 m x +-3 m, 8 s period) peaking at 3 m/s, 5 laps,
  inside the 3 x 7 m VICON volume (100 Hz, 40 ms, 1 mm);
* webcam: figure-eight +-0.3 m x +-0.7 m at <= 1.2 m/s inside the 1 x 2 m webcam volume
  (25 Hz, 100 ms, 5 cm; the webcam blurs above 2 m/s, Table 8.1 / §8.1, so 3 m/s is not
  possible there);
* GPS: the VICON figure-eight outdoors for 95 s with GPS (5 Hz, Gauss-Markov error 2 m / 4 m,
  100 ms latency), barometer and magnetometer; a 10 s GPS outage from t = 50 s.
* accelerometer bias: the VICON figure-eight twice more with a realistic accelerometer turn-on bias
  (``REALISTIC_ACCEL_BIAS`` = (0.12, -0.09, 0.05) m/s^2 body, plus the simulator's random walk and
  misalignment): heading following the path (45 deg/s, the horizontal bias observable) and at a constant
  heading (not observable). Our AHRS with and without its horizontal-bias state
  (``quad_estimation.accel_bias``) and the calibrated Madgwick peer run on the same data; the
  ``ahrs_vs_calibrated_madgwick_*`` keys are the maneuvering flight's.

Every flight is preceded by the thesis's start-up gyro calibration (§4.2.1: 2 s at rest on the
ground, same seed so the same turn-on bias); all filters, ours and third-party, get the
calibrated gyro.

Third-party filters (ahrs 0.4.0): Madgwick MARG and Mahony MARG and ahrs' EKF on the VICON
flight's IMU + magnetometer, in their frame conventions (Madgwick: NWU world / FLU body with x on
magnetic north, output rotated by the declination; Mahony: ENU / FLU; EKF: NED with
acc = -specific force and the simulator's field as reference), each tuned by a grid search on
the first 15 s. Timings (us per call) are measured in the same run, on the same samples.

Run from the repository root: ``.venv/bin/python bench/estimation.py [--quick] [--new-only | --only delay]``. The last line
is one JSON object.
"""
from __future__ import annotations

import json
import math
import os
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
for _p in ("quad_common", "quad_sim", "quad_reference", "quad_control", "quad_estimation"):
    sys.path.insert(0, os.path.join(ROOT, "src", _p))

import numpy as np  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

from quad_common.rotations import quat_angle_between, quat_mul  # noqa: E402
from quad_common.types import ImuSample, RefState, VisionSample  # noqa: E402
from quad_common.vehicle import VehicleParams  # noqa: E402
from quad_control.truth_loop import TruthLoop  # noqa: E402
from quad_estimation.ahrs_eskf import AhrsEskf  # noqa: E402
from quad_estimation.ekf_full import FullStateEkf  # noqa: E402
from quad_estimation.float_kernels import quat_step_exact_f  # noqa: E402
from quad_estimation.navigation import Navigation  # noqa: E402
from quad_estimation.observer_gains import PROFILES, TABLE_8_2, design_gains  # noqa: E402
from quad_estimation.position_observer import PositionObserver  # noqa: E402
from quad_reference.trajectories import HarmonicTrajectory, circle, lissajous  # noqa: E402
from quad_sim.simulator import Simulator  # noqa: E402

QUICK = "--quick" in sys.argv
NEW_ONLY = "--new-only" in sys.argv      # only the in-flight start, re-lock, calibrated-peer and node-wiring parts
#: ``--only SECTION`` (repeatable): run only these sections on the VICON flight; ``delay``: the online
#: vision delay (bench/vision_delay.py), last line {delay_est_abs_err_ms, delay_converge_s,
#: delay_unknown_vs_known_ratio, delay_cases}
ONLY_SECTIONS = ("delay",)
ONLY = [sys.argv[i + 1] for i, a in enumerate(sys.argv[:-1]) if a == "--only"]
if any(o not in ONLY_SECTIONS for o in ONLY):
    sys.exit(f"bench/estimation.py: --only takes one of {', '.join(ONLY_SECTIONS)} (got {', '.join(ONLY)})")
VP = VehicleParams()
T_EVAL = 4.0          # evaluation starts here (s); every estimator starts from the true state at t = 0
SEED = 0
#: a MEMS accelerometer's turn-on bias (m/s^2, body FRD; 0.05-0.2 per axis), with the simulator's random walk
#: (0.002 m/s^2/sqrt(s)) and axis misalignment on top; the seed's own draw (0.005, -0.027, 0.018) is small
REALISTIC_ACCEL_BIAS = (0.12, -0.09, 0.05)


# ---------------------------------------------------------------------------- flights
def fly(sim_params, traj, duration, seed=SEED, hover=2.0, events=(), accel_bias=None):
    """Closed-loop flight (the flight core on true states, ``TruthLoop``: b2 + L1 on the measured gyro);
    returns truth arrays (one row per 1 ms step) and per-step measurements. ``accel_bias``: the
    accelerometer's turn-on bias (m/s^2, body FRD) instead of the seed's draw (its random walk stays)."""
    sim = Simulator(VP, sim_params, seed=seed)
    sim.reset(r=traj.sample(0.0).r, landed=False)
    if accel_bias is not None:
        sim.imu.accel_bias = [float(x) for x in accel_bias]
    dt = sim.dt
    core = TruthLoop(VP, "b2", l1=True, rate_hz=1.0 / dt)
    core.reset(sim.nav_state())
    n = int(round(duration / dt))
    tr = {k: np.zeros((n, m)) for k, m in (("r", 3), ("v", 3), ("q", 4), ("acc", 3), ("f_b", 3))}
    tr["t"] = np.zeros(n)
    meas = []
    ref = RefState()
    gyro = np.zeros(3)
    pending = sorted(events)
    for k in range(n):
        t = sim.t
        while pending and pending[0][0] <= t + 1e-9:
            pending.pop(0)[1](sim)
        for m in sim.measurements:
            if hasattr(m, "gyro"):
                gyro = m.gyro
        traj.sample(max(0.0, t - hover), ref)
        sim.step(core.step(sim.nav_state(), ref, dt, omega=gyro))
        st = sim.state
        tr["t"][k] = st.t
        tr["r"][k], tr["v"][k], tr["q"][k], tr["acc"][k], tr["f_b"][k] = st.r, st.v, st.q, st.acc, st.f_b
        meas.append(list(sim.measurements))
    tr["sim"] = sim
    tr["meas"] = meas
    tr["gyro_cal"] = gyro_calibration(sim_params, seed)
    return tr


def gyro_calibration(sim_params, seed=SEED, duration=2.0, accel_bias=None, with_accel=False):
    """Thesis start-up calibration (§4.2.1): mean gyro output at rest on the ground, rotors off (and with
    ``with_accel`` the mean specific force, for the levelling of eq. 4.44).

    Same seed as the flight, so the simulator draws the same turn-on biases (``accel_bias``: as ``fly``)."""
    sim = Simulator(VP, sim_params, seed=seed)
    sim.reset(landed=True)
    if accel_bias is not None:
        sim.imu.accel_bias = [float(x) for x in accel_bias]
    g, a = [], []
    for _ in range(int(round(duration / sim.dt))):
        sim.step((0.0, 0.0, 0.0, 0.0))
        for m in sim.measurements:
            if hasattr(m, "gyro"):
                g.append(m.gyro)
                a.append(m.accel)
    return (np.mean(g, axis=0), np.mean(a, axis=0)) if with_accel else np.mean(g, axis=0)


def kinds(meas):
    imu, vis, gps, baro, mag = [], [], [], [], []
    for k, ms in enumerate(meas):
        for m in ms:
            if hasattr(m, "gyro"):
                imu.append((k, m))
            elif hasattr(m, "lat_deg"):
                gps.append((k, m))
            elif hasattr(m, "t_capture"):
                vis.append((k, m))
            elif hasattr(m, "pressure_pa"):
                baro.append((k, m))
            elif hasattr(m, "field_b"):
                mag.append((k, m))
    return imu, vis, gps, baro, mag


def att_rmse(Q, tr, tilt=False):
    k0 = int(T_EVAL / 1e-3)
    if tilt:   # angle between the estimated and true body z axes (roll/pitch only)
        zq = Rotation.from_quat(Q[k0:], scalar_first=True).apply([0, 0, 1.0])
        zt = Rotation.from_quat(tr["q"][k0:], scalar_first=True).apply([0, 0, 1.0])
        e = np.degrees(np.arccos(np.clip(np.sum(zq * zt, axis=1), -1, 1)))
    else:
        e = np.degrees([quat_angle_between(Q[k], tr["q"][k]) for k in range(k0, len(Q))])
    return float(np.sqrt(np.mean(e ** 2)))


def vec_rmse(X, Y):
    k0 = int(T_EVAL / 1e-3)
    return float(np.sqrt(np.mean(np.sum((X[k0:] - Y[k0:]) ** 2, axis=1))))


# ---------------------------------------------------------------------------- cascade
def run_cascade(tr, ahrs_p, obs_p, heading="vision", comp=True, decl_deg=0.0, q0=None):
    """AHRS + position observer in the thesis's cascade (§8.1.1); optional accel compensation. ``q0``: the
    initial attitude (default the true one)."""
    ap = dict(ahrs_p)
    if heading == "mag":
        ap["mag_declination_deg"] = decl_deg
    ah = AhrsEskf(ap, q0=tr["q"][0] if q0 is None else q0, t0=0.0, gyro_bias=tr["gyro_cal"])
    ob = PositionObserver(obs_p, r0=tr["r"][0], v0=tr["v"][0], t0=0.0)
    n = len(tr["t"])
    Q, R, V = np.zeros((n, 4)), np.zeros((n, 3)), np.zeros((n, 3))
    t_obs = 0.0
    n_imu = 0
    pc = time.perf_counter
    for k, ms in enumerate(tr["meas"]):
        for m in ms:
            if hasattr(m, "gyro"):
                ah.predict(m.t, m.gyro)
                t0 = pc()
                ba = ah.accel_bias        # the AHRS's horizontal accelerometer bias (nominal 0 without the state)
                ob.step(m.t, (m.accel[0] - ba[0], m.accel[1] - ba[1], m.accel[2]), ah.q_tuple)
                t_obs += pc() - t0
                n_imu += 1
                ah.update_accel(m.accel, ob.accel_world_if_aided if comp else None, ob.accel_world_bandwidth)
            elif hasattr(m, "t_capture") and hasattr(m, "yaw"):
                t0 = pc()
                ob.update_vision(m.t_capture, m.r)
                t_obs += pc() - t0
                if heading == "vision":
                    ah.update_heading(m.t_capture, m.yaw)
            elif hasattr(m, "field_b") and heading == "mag":
                ah.update_mag(m.t, m.field_b)
        Q[k] = ah.q_tuple
        x = ob.state_tuple
        R[k], V[k] = x[0:3], x[3:6]
    return {"Q": Q, "R": R, "V": V, "ahrs": ah, "obs": ob, "obs_us": 1e6 * t_obs / max(n_imu, 1)}


def run_observer(tr, Q_att, obs_p):
    """Position observer alone, fed by a recorded attitude (to compare delay modes in isolation)."""
    ob = PositionObserver(obs_p, r0=tr["r"][0], v0=tr["v"][0], t0=0.0)
    n = len(tr["t"])
    R, V = np.zeros((n, 3)), np.zeros((n, 3))
    q_prev = tuple(tr["q"][0])
    for k, ms in enumerate(tr["meas"]):
        for m in ms:
            if hasattr(m, "gyro"):
                ob.step(m.t, m.accel, q_prev)
            elif hasattr(m, "t_capture") and hasattr(m, "yaw"):
                ob.update_vision(m.t_capture, m.r)
        q_prev = tuple(Q_att[k])
        x = ob.state_tuple
        R[k], V[k] = x[0:3], x[3:6]
    return R, V, ob


# ---------------------------------------------------------------------------- third party
T_FLU = np.diag([1.0, -1.0, -1.0])        # FRD -> FLU and NED -> NWU (rotation by pi about x)
A_ENU_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])   # ENU -> NED


def imu_arrays(tr):
    imu, _, _, _, mag = kinds(tr["meas"])
    n = len(imu)
    G, A, M = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3))
    K = np.zeros(n, dtype=int)
    mi, last = 0, mag[0][1].field_b
    for j, (k, m) in enumerate(imu):
        while mi < len(mag) and mag[mi][1].t <= m.t + 1e-9:
            last = mag[mi][1].field_b
            mi += 1
        G[j], A[j], M[j], K[j] = m.gyro - tr["gyro_cal"], m.accel, last, k   # start-up calibrated gyro
    return G, A, M, K


def madgwick_q(G, A, M, gain, q0_ned, decl):
    """Madgwick MARG from the true initial attitude, sample by sample (``updateMARG``): ahrs 0.4.0's batch
    MARG mode ignores ``q0`` and starts from an e-compass solution of the first (moving) sample in NED, a
    start several degrees off that a low gain never corrects, which would handicap the peer."""
    from ahrs.filters import Madgwick
    f = Madgwick(frequency=1000.0, gain=gain)
    Gf, Af, Mf = G @ T_FLU, A @ T_FLU, M @ T_FLU
    Q = np.empty((len(G), 4))
    q = _nwu_from_ned(q0_ned, decl)
    Q[0] = q
    for j in range(1, len(G)):
        q = f.updateMARG(q, Gf[j], Af[j], Mf[j])
        Q[j] = q
    return _ned_from_nwu(Q, decl)


def _rotz(a):
    return np.array([math.cos(a / 2), 0.0, 0.0, math.sin(a / 2)])


def _nwu_from_ned(q_ned, decl):
    """q_NED<-FRD (true north) -> q_NWU_mag<-FLU (x = magnetic north)."""
    q = quat_mul(_rotz(-decl), q_ned)
    return np.array([q[0], q[1], -q[2], -q[3]])


def _ned_from_nwu(Q, decl):
    out = np.array([[q[0], q[1], -q[2], -q[3]] for q in Q])
    return np.array([quat_mul(_rotz(decl), q) for q in out])


def _enu_from_ned(q_ned, decl):
    Mn = Rotation.from_quat(quat_mul(_rotz(-decl), q_ned), scalar_first=True).as_matrix()
    return Rotation.from_matrix(A_ENU_NED.T @ Mn @ T_FLU).as_quat(scalar_first=True)


def _ned_from_enu(Q, decl):
    M = Rotation.from_quat(Q, scalar_first=True).as_matrix()
    Qn = Rotation.from_matrix(A_ENU_NED @ M @ T_FLU).as_quat(scalar_first=True)
    return np.array([quat_mul(_rotz(decl), q) for q in Qn])


def mahony_q(G, A, M, kp, ki, q0_ned, decl):
    from ahrs.filters import Mahony
    f = Mahony(gyr=G @ T_FLU, acc=A @ T_FLU, mag=M @ T_FLU, frequency=1000.0, k_P=kp, k_I=ki,
               q0=_enu_from_ned(q0_ned, decl))
    return _ned_from_enu(f.Q, decl)


def ahrs_ekf_q(G, A, M, noises, q0_ned, field):
    from ahrs.filters import EKF
    f = EKF(gyr=G, acc=-A, mag=M, frequency=1000.0, frame="NED", q0=np.asarray(q0_ned, float),
            magnetic_ref=np.asarray(field) / np.linalg.norm(field), noises=noises)
    return f.Q


def qerr_rmse(Qe, Qt, k0=0):
    return float(np.sqrt(np.mean(np.degrees([quat_angle_between(Qe[k], Qt[k]) for k in range(k0, len(Qe))]) ** 2)))


# ---------------------------------------------------------------------------- EKF
def run_ekf(tr, params, outage=None):
    sim = tr["sim"]
    field = sim.mag.field_ned
    p = {"origin": list(sim.gps.origin), "mag_declination_deg": math.degrees(math.atan2(field[1], field[0]))}
    p.update(params)
    ekf = FullStateEkf(p, r0=tr["r"][0], v0=tr["v"][0], q0=tr["q"][0], t0=0.0, gyro_bias=tr["gyro_cal"])
    n = len(tr["t"])
    Q, R = np.zeros((n, 4)), np.zeros((n, 3))
    jump = {"q_dr": None, "t_ret": None, "max": 0.0, "bias": None, "step_max": 0.0}
    t_pred = 0.0
    n_pred = 0
    pc = time.perf_counter
    for k, ms in enumerate(tr["meas"]):
        for m in ms:
            if hasattr(m, "gyro"):
                t0 = pc()
                ekf.predict(m.t, m.gyro, m.accel)
                t_pred += pc() - t0
                n_pred += 1
                if jump["q_dr"] is not None:
                    b = jump["bias"]
                    jump["q_dr"] = quat_step_exact_f(*jump["q_dr"], m.gyro[0] - b[0], m.gyro[1] - b[1],
                                                     m.gyro[2] - b[2], 1e-3)
            elif hasattr(m, "lat_deg"):
                if outage is not None and jump["t_ret"] is None and m.t_capture >= outage[1]:
                    # first fix after the outage: from here, compare the estimate with its own
                    # gyro-only propagation -> the attitude correction the updates inject
                    jump["t_ret"] = m.t_capture
                    jump["q_dr"] = ekf.q_tuple
                    jump["bias"] = tuple(ekf.gyro_bias)
                q_before = ekf.q_tuple
                ekf.update_gps(m.t_capture, m.lat_deg, m.lon_deg, m.alt_m, m.v_ned, m.h_acc_m, m.v_acc_m)
                if jump["t_ret"] is not None and m.t_capture < jump["t_ret"] + 1.0:
                    jump["step_max"] = max(jump["step_max"], math.degrees(quat_angle_between(q_before, ekf.q_tuple)))
            elif hasattr(m, "pressure_pa"):
                ekf.update_baro(m.t, m.pressure_pa)
            elif hasattr(m, "field_b"):
                ekf.update_mag(m.t, m.field_b)
        Q[k], R[k] = ekf.q_tuple, ekf.r
        if jump["q_dr"] is not None:
            if tr["t"][k] <= jump["t_ret"] + 1.0 + 0.1:   # + latency: within 1 s of the fix's arrival
                jump["max"] = max(jump["max"], math.degrees(quat_angle_between(ekf.q_tuple, jump["q_dr"])))
            else:
                jump["q_dr"] = None
    return {"Q": Q, "R": R, "ekf": ekf, "jump": jump["max"], "step_max": jump["step_max"],
            "us": 1e6 * t_pred / max(n_pred, 1)}


# ---------------------------------------------------------------------------- navigation core
#: the navigation parameters of config/hummingbird.yaml that concern the cascade (gyro-bias states on)
NAV_PARAMS = {"ahrs": {"ahrs": {"estimate_gyro_bias": True, "accel_compensation": "external",
                               "estimate_accel_bias": True}}}
#: a capture volume large enough for the fast circles (the real VICON room, 3 x 7 m, is not)
BIG_VOLUME = {"vicon_volume": [60.0, 60.0, 8.0]}


def run_navigation(tr, t_start, params=None, profile="vicon", gap=None, calib=False):
    """quad_estimation.navigation.Navigation (what the nodes run) on a recorded flight from ``t_start``;
    per step: (t, valid, position error m, attitude error deg). ``gap``: IMU samples in [a, b) dropped."""
    p = params if params is not None else NAV_PARAMS
    nav = Navigation(VP, p, profile)
    rows = []
    t_fix = None
    for k, ms in enumerate(tr["meas"]):
        t = tr["t"][k]
        if t < t_start:
            continue
        for m in ms:
            if type(m) is ImuSample and gap is not None and gap[0] <= m.t < gap[1]:
                continue
            if type(m) is VisionSample and t_fix is None:
                t_fix = m.t_delivery
            nav.push(m)
        e = nav.estimate()
        att = math.degrees(quat_angle_between(e.nav.q, tr["q"][k])) if nav.attitude.started else math.nan
        rows.append((t, float(e.valid), float(np.linalg.norm(e.nav.r - tr["r"][k])), att))
    return nav, t_fix, np.array(rows)


def inflight_starts():
    """Start the navigation in flight: circles at 2, 4 and 6 m/s (tilt 9 to 42 deg, heading turning at up
    to 92 deg/s), three start times each; worst error over 2..3 s after the first VICON fix."""
    cases = [(2.0, 2.0, False), (4.0, 2.5, True), (6.0, 4.0, True)]
    worst_p = worst_a = 0.0
    rows_out = []
    for speed, radius, follow in cases:
        traj = circle((0.0, 0.0, -2.0), radius, speed, laps=20, t_ramp=2.0, yaw_follow=follow)
        tr = fly(dict(BIG_VOLUME, vision_profile="vicon"), traj, 11.0)
        w = np.degrees(np.abs(np.diff(np.unwrap([math.atan2(2 * (q[0] * q[3] + q[1] * q[2]),
                                                            1 - 2 * (q[2] ** 2 + q[3] ** 2)) for q in tr["q"]])))) / 1e-3
        for t_s in (6.0, 7.1, 8.2):
            _, t_fix, rows = run_navigation(tr, t_s)
            sel = (rows[:, 0] >= t_fix + 2.0) & (rows[:, 0] <= t_fix + 3.0)
            ok = bool(np.all(rows[sel, 1] == 1.0))
            ep = float(rows[sel, 2].max()) if ok else math.inf
            ea = float(rows[sel, 3].max()) if ok else math.inf
            worst_p, worst_a = max(worst_p, ep), max(worst_a, ea)
            k = int(t_s / 1e-3)
            tilt = math.degrees(math.acos(min(1.0, abs(1 - 2 * (tr["q"][k][1] ** 2 + tr["q"][k][2] ** 2)))))
            rows_out.append((speed, follow, t_s, float(np.linalg.norm(tr["v"][k])), tilt, float(w[k - 50:k + 50].max()),
                             ep, ea))
    print("\nnavigation started in flight (VICON, 40 ms; error over 2..3 s after the first fix):")
    for speed, follow, t_s, v, tilt, wz, ep, ea in rows_out:
        print(f"  {speed:.0f} m/s circle{' heading following' if follow else ''}: start t={t_s:.1f} s at "
              f"{v:.2f} m/s, tilt {tilt:.1f} deg, yaw rate {wz:.0f} deg/s -> {100 * ep:.2f} cm, {ea:.3f} deg")
    return worst_p, worst_a


def reinit_lock():
    """A 0.5 s IMU gap in a 4 m/s circle: time from the end of the gap until the estimate is valid and stays
    within 5 cm / 1 deg (for the next 3 s)."""
    traj = circle((0.0, 0.0, -2.0), 2.5, 4.0, laps=20, t_ramp=2.0)
    tr = fly(dict(BIG_VOLUME, vision_profile="vicon"), traj, 12.0)
    gap = (7.0, 7.5)
    nav, _, rows = run_navigation(tr, 4.0, gap=gap)
    after = rows[(rows[:, 0] >= gap[1]) & (rows[:, 0] <= gap[1] + 3.0)]
    good = (after[:, 1] == 1.0) & (after[:, 2] < 0.05) & (after[:, 3] < 1.0)
    bad = np.nonzero(~good)[0]
    lock = 0.0 if len(bad) == 0 else (float(after[bad[-1], 0] - gap[1]) + 1e-3 if bad[-1] + 1 < len(after) else math.inf)
    st = nav.status()
    print(f"\nIMU gap of 0.5 s in a 4 m/s circle: locked again {lock:.3f} s after the gap (attitude re-alignments "
          f"{st['attitude']['realigns']}, observer {st['position']['realigns']}, lock-outs {st['position']['lockouts']})")
    return lock


def calibrated_peer(tv, decl, ahrs_params=None, accel_bias=None, start="rest"):
    """Our AHRS (the cascade with the stack's AHRS configuration, or ``ahrs_params``) against Madgwick MARG,
    both given the same 1 s at-rest calibration (same seed) and the same data; Madgwick's gain by a sweep
    over 5e-5..0.1 on the first 15 s (its best), evaluated on the whole flight. ``start``: the initial
    attitude of both, "rest" = the start-up at rest (roll/pitch levelled from the mean specific force at
    rest, eq. 4.44, with the same accelerometer bias; heading the true one) or "true" = the true attitude
    (an oracle no real filter has: a nearly pure gyro integration then keeps it). Returns (ours, madgwick,
    gain, ours tilt, madgwick tilt, our cascade)."""
    from quad_estimation.initial_alignment import initial_attitude
    from quad_common.rotations import yaw_from_quat
    cal1, f_rest = gyro_calibration({"vision_profile": "vicon"}, duration=1.0, accel_bias=accel_bias,
                                    with_accel=True)
    tr = dict(tv, gyro_cal=cal1)
    q0 = tr["q"][0] if start == "true" else np.asarray(initial_attitude(f_rest, float(yaw_from_quat(tr["q"][0])))[0])
    # ours: the cascade (AHRS + observer, the stack's AHRS configuration)
    n = len(tr["t"])
    casc = run_cascade(tr, NAV_PARAMS["ahrs"]["ahrs"] if ahrs_params is None else ahrs_params, {"profile": "vicon"},
                       q0=q0)
    Q = casc["Q"]
    ours, ours_tilt = att_rmse(Q, tr), att_rmse(Q, tr, tilt=True)
    G, A, M, K = imu_arrays(tr)
    Qt = tr["q"][K]
    k0 = int(T_EVAL / 1e-3)
    n_tune = int(15.0 / 1e-3)
    best = None
    for g in (5e-5, 0.0002, 0.0005, 0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1):
        e = qerr_rmse(madgwick_q(G[:n_tune], A[:n_tune], M[:n_tune], g, q0, decl), Qt[:n_tune], k0)
        if best is None or e < best[1]:
            best = (g, e)
    Qs = madgwick_q(G, A, M, best[0], q0, decl)
    Qf = np.zeros((n, 4))
    Qf[K] = Qs
    Qf[:K[0]] = q0
    mad, mad_tilt = att_rmse(Qf, tr), att_rmse(Qf, tr, tilt=True)
    print(f"same 1 s at-rest calibration for both, start {start} (attitude / tilt RMSE): ours {ours:.3f} / "
          f"{ours_tilt:.3f} deg, Madgwick MARG (best gain {best[0]} of 5e-5..0.1) {mad:.3f} / {mad_tilt:.3f} deg")
    return ours, mad, best[0], ours_tilt, mad_tilt, casc


def effective_accel_bias(tr):
    """The horizontal accelerometer bias a body-fixed estimate can see at the end of the flight: the bias
    (after its random walk) plus the axis misalignment and scale errors on the mean specific force of the
    last 5 s (m/s^2, body x, y)."""
    imu = tr["sim"].imu
    A = np.array(imu.accel_axes, dtype=float).reshape(3, 3)
    f = tr["f_b"][-5000:].mean(axis=0)
    return (np.array(imu.accel_bias, dtype=float) + (A - np.eye(3)) @ f)[:2]


def accel_bias_parts(decl) -> dict:
    """Horizontal accelerometer bias (quad_estimation.accel_bias) on VICON figure-eights with a realistic bias
    (REALISTIC_ACCEL_BIAS): maneuvering (heading following the path, 45 deg/s: the bias is observable) and at
    a constant heading (not observable: it must stay at its nominal value). Our AHRS with and without the
    bias state, and the calibrated Madgwick peer on the same data (``calibrated_peer``), both from the
    start-up at rest and, for comparison, both from the true attitude."""
    laps = 2 if QUICK else 5
    w = 2.0 * math.pi / 8.0
    out = {}
    off = dict(NAV_PARAMS["ahrs"]["ahrs"], estimate_accel_bias=False)
    for tag, follow in (("turn", True), ("const", False)):
        traj = HarmonicTrajectory((0.0, 0.0, -1.0), (1.2, 3.0, 0.0), (2.0, 1.0, 0.0), (0.0, 0.0, 0.0), w,
                                  8.0 * laps + 2.0, 2.0, 0.0, follow)
        T = 2.0 + traj.duration + 1.0
        print(f"\nflying VICON figure-eight with accelerometer bias {REALISTIC_ACCEL_BIAS} m/s^2, heading "
              f"{'following the path' if follow else 'constant'} ({T:.0f} s) ...", flush=True)
        tb = fly({"vision_profile": "vicon"}, traj, T, accel_bias=REALISTIC_ACCEL_BIAS)
        b_true = effective_accel_bias(tb)
        o = {}
        for start in ("rest", "true"):
            ours, mad, g, ours_tilt, mad_tilt, casc = calibrated_peer(tb, decl, accel_bias=REALISTIC_ACCEL_BIAS,
                                                                      start=start)
            o[start] = {"ours": ours, "mad": mad, "gain": g, "ours_tilt": ours_tilt, "mad_tilt": mad_tilt}
            if start == "rest":
                # without the bias state: the same calibration and start (the at-rest calibration is deterministic)
                tr = dict(tb, gyro_cal=gyro_calibration({"vision_profile": "vicon"}, duration=1.0))
                b_est = np.array(casc["ahrs"].accel_bias)
                q0 = casc["Q"][0]
                Q_off = run_cascade(tr, off, {"profile": "vicon"}, q0=q0)["Q"]
                o["off"], o["off_tilt"] = att_rmse(Q_off, tr), att_rmse(Q_off, tr, tilt=True)
                o["b_est"], o["b_true"] = b_est, b_true
                o["b_err"] = float(np.linalg.norm(b_est - b_true))
        out[tag] = o
        r = o["rest"]
        print(f"  horizontal accelerometer bias: true (effective) {np.round(b_true, 4).tolist()}, estimated "
              f"{np.round(o['b_est'], 4).tolist()} m/s^2 (error {o['b_err']:.4f}); our AHRS attitude / tilt RMSE "
              f"(start at rest) with the bias state {r['ours']:.3f} / {r['ours_tilt']:.3f} deg, without "
              f"{o['off']:.3f} / {o['off_tilt']:.3f} deg")
    t, c = out["turn"], out["const"]
    tr_, cr = t["rest"], c["rest"]
    return {"ahrs_vs_calibrated_madgwick_ratio": round(tr_["ours"] / tr_["mad"], 4),
            "ahrs_calibrated_att_rmse_deg": round(tr_["ours"], 4),
            "madgwick_calibrated_att_rmse_deg": round(tr_["mad"], 4),
            "madgwick_calibrated_gain": tr_["gain"],
            "ahrs_vs_calibrated_madgwick_tilt_ratio": round(tr_["ours_tilt"] / tr_["mad_tilt"], 4),
            "ahrs_vs_calibrated_madgwick_ratio_true_start": round(t["true"]["ours"] / t["true"]["mad"], 4),
            "ahrs_vs_calibrated_madgwick_tilt_ratio_true_start": round(t["true"]["ours_tilt"] / t["true"]["mad_tilt"], 4),
            "madgwick_calibrated_att_rmse_true_start_deg": round(t["true"]["mad"], 4),
            "madgwick_calibrated_gain_true_start": t["true"]["gain"],
            "accel_bias_est_err_mps2": round(t["b_err"], 4),
            "accel_bias_true_xy_mps2": [round(float(x), 4) for x in t["b_true"]],
            "accel_bias_est_xy_mps2": [round(float(x), 4) for x in t["b_est"]],
            "ahrs_tilt_rmse_with_bias_est_deg": round(tr_["ours_tilt"], 4),
            "ahrs_tilt_rmse_without_bias_est_deg": round(t["off_tilt"], 4),
            "ahrs_att_rmse_with_bias_est_deg": round(tr_["ours"], 4),
            "ahrs_att_rmse_without_bias_est_deg": round(t["off"], 4),
            "ahrs_vs_calibrated_madgwick_ratio_const_heading": round(cr["ours"] / cr["mad"], 4),
            "ahrs_vs_calibrated_madgwick_ratio_const_heading_true_start": round(c["true"]["ours"] / c["true"]["mad"], 4),
            "ahrs_calibrated_att_rmse_const_heading_deg": round(cr["ours"], 4),
            "madgwick_calibrated_att_rmse_const_heading_deg": round(cr["mad"], 4),
            "accel_bias_const_heading_est_xy_mps2": [round(float(x), 4) for x in c["b_est"]],
            "ahrs_tilt_rmse_const_heading_with_without_bias_est_deg": [round(cr["ours_tilt"], 4),
                                                                       round(c["off_tilt"], 4)]}


def node_vs_core(tv):
    """The observer as the nodes run it (AHRS output every publish_every = 2 samples, accelerometer update on
    the mean of 4, the observer stepped with every raw sample and the newest AHRS attitude) over the cores at
    1 kHz (every sample). Also the former node wiring (observer stepped on the AHRS output, 500 Hz)."""
    t_s = 0.0
    node = Navigation(VP, NAV_PARAMS, "vicon")
    full = Navigation(VP, {"ahrs": {"publish_every": 1, "accel_update_every": 1, "ahrs": NAV_PARAMS["ahrs"]["ahrs"]}},
                      "vicon")
    n = len(tv["t"])
    R = {"node": np.full((n, 3), np.nan), "core": np.full((n, 3), np.nan), "old": np.full((n, 3), np.nan)}
    old_att = Navigation(VP, NAV_PARAMS, "vicon").attitude
    old_obs = PositionObserver({"profile": "vicon"})
    old_started = False
    for k, ms in enumerate(tv["meas"]):
        for m in ms:
            node.push(m)
            full.push(m)
            if type(m) is ImuSample:
                if old_att.push_imu(m.t, m.gyro, m.accel):
                    if old_started:
                        old_obs.step(old_att.t, old_att.f_out, old_att.q)
                        old_att.set_accel_world(m.t, old_obs.accel_world_if_aided, old_obs.accel_world_bandwidth)
            elif type(m) is VisionSample:
                old_att.push_vision(m.t_capture, m.r, m.yaw)
                if old_att.started and not old_started:
                    old_obs.reset(m.r, np.zeros(3), t0=old_att.t)
                    old_started = True
                elif old_started:
                    old_obs.update_vision(m.t_capture, m.r)
        if node.position.valid:
            R["node"][k] = node.position.r
        if full.position.valid:
            R["core"][k] = full.position.r
        if old_started and old_obs.initialized:
            R["old"][k] = old_obs.r
    k0 = int(T_EVAL / 1e-3)
    err = {key: 1e3 * float(np.sqrt(np.nanmean(np.sum((X[k0:] - tv["r"][k0:]) ** 2, axis=1)))) for key, X in R.items()}
    print(f"\nobserver, VICON figure-eight, position RMSE: as the nodes run it {err['node']:.3f} mm, cores at 1 kHz "
          f"{err['core']:.3f} mm, former node wiring (observer on the 500 Hz AHRS output) {err['old']:.3f} mm")
    del t_s
    return err


# ---------------------------------------------------------------------------- timing
def time_calls(tr, n=3000):
    """us per call of our AHRS (predict + accel update), Madgwick/Mahony MARG and ahrs' EKF update."""
    from ahrs.filters import EKF, Madgwick, Mahony
    G, A, M, _ = imu_arrays(tr)
    G, A, M = G[:n], A[:n], M[:n]
    Gl, Al, Ml = G.tolist(), A.tolist(), M.tolist()
    out = {}
    ah = AhrsEskf({}, q0=tr["q"][0], t0=0.0)
    aw = (0.0, 0.0, 0.0)
    pc = time.perf_counter
    t0 = pc()
    for j in range(n):
        ah.predict((j + 1) * 1e-3, Gl[j])
        ah.update_accel(Al[j], aw)
    out["ahrs"] = 1e6 * (pc() - t0) / n
    Gf, Af, Mf = G @ T_FLU, A @ T_FLU, M @ T_FLU
    f = Madgwick(frequency=1000.0, gain=0.05)
    q = np.array([1.0, 0, 0, 0])
    t0 = pc()
    for j in range(n):
        q = f.updateMARG(q, Gf[j], Af[j], Mf[j])
    out["madgwick"] = 1e6 * (pc() - t0) / n
    f = Mahony(frequency=1000.0)
    q = np.array([1.0, 0, 0, 0])
    t0 = pc()
    for j in range(n):
        q = f.updateMARG(q, Gf[j], Af[j], Mf[j])
    out["mahony"] = 1e6 * (pc() - t0) / n
    f = EKF(frequency=1000.0, frame="NED", magnetic_ref=64.0)
    f.mag = M            # ahrs 0.4.0: the per-sample update needs .mag set (tool notes §2)
    q = np.array([1.0, 0, 0, 0])
    t0 = pc()
    for j in range(n):
        q = f.update(q, G[j], -A[j], M[j])
    out["ahrs_ekf"] = 1e6 * (pc() - t0) / n
    return out


def new_parts(tv, decl) -> dict:
    """Start in flight, re-lock after an IMU gap, the calibrated peer and the node wiring (their JSON keys)."""
    p_err, a_err = inflight_starts()
    lock = reinit_lock()
    bias = accel_bias_parts(decl)
    obs = node_vs_core(tv)
    # online vision delay (bench/vision_delay.py) on the same VICON flight: true delays 20-200 ms, the
    # configured value 50 % off
    from vision_delay import delay_metrics
    print("online vision delay on the VICON figure-eight:", flush=True)
    dly = delay_metrics(tv)
    return {**{k: dly[k] for k in ("delay_est_abs_err_ms", "delay_converge_s", "delay_unknown_vs_known_ratio",
                                   "delay_crlb_ms", "delay_ratio_at_crlb")},
            "inflight_start_pos_err_m": round(p_err, 4), "inflight_start_att_err_deg": round(a_err, 3),
            "inflight_reinit_lock_s": round(lock, 3),
            **bias,
            "node_vs_core_obs_ratio": round(obs["node"] / obs["core"], 4),
            "obs_node_pos_rmse_mm": round(obs["node"], 4), "obs_core_1khz_pos_rmse_mm": round(obs["core"], 4),
            "obs_former_node_wiring_pos_rmse_mm": round(obs["old"], 4)}


# ---------------------------------------------------------------------------- main
def main():
    t_start = time.perf_counter()
    laps = 2 if QUICK else 5
    fig8 = lissajous((0.0, 0.0, -1.0), (1.2, 3.0, 0.0), (2.0, 1.0, 0.0), (0.0, 0.0, 0.0), 8.0, laps=laps, t_ramp=2.0)
    T_v = 2.0 + fig8.duration + 1.0
    print(f"flying VICON figure-eight ({T_v:.0f} s) ...", flush=True)
    tv = fly({"vision_profile": "vicon"}, fig8, T_v)
    speed = np.linalg.norm(tv["v"], axis=1)
    acc = np.linalg.norm(tv["acc"], axis=1)
    fxy = np.linalg.norm(tv["f_b"][:, :2], axis=1) / np.linalg.norm(tv["f_b"], axis=1)
    print(f"  peak speed {speed.max():.2f} m/s, peak acceleration {acc.max():.2f} m/s^2, "
          f"max |f_xy|/|f| {100 * fxy.max():.1f} %")
    sim = tv["sim"]
    field = sim.mag.field_ned
    decl = math.atan2(field[1], field[0])
    if ONLY:
        from vision_delay import delay_metrics
        print("online vision delay on the VICON figure-eight:", flush=True)
        out = delay_metrics(tv)
        out["wall_s"] = round(time.perf_counter() - t_start, 1)
        print(json.dumps(out))
        return
    new = new_parts(tv, decl)
    if NEW_ONLY:
        new["wall_s"] = round(time.perf_counter() - t_start, 1)
        print(json.dumps(new))
        return

    # ---- AHRS variants (cascade with the observer)
    res = {}
    obs_v = {"profile": "vicon"}
    res["ours"] = run_cascade(tv, {}, obs_v)
    res["ours_bias"] = run_cascade(tv, {"estimate_gyro_bias": True}, obs_v)
    res["guard_only"] = run_cascade(tv, {"accel_compensation": "none"}, obs_v, comp=False)
    thesis = {}
    for s in (3.0, 10.0, 30.0, 100.0):
        r = run_cascade(tv, {"accel_compensation": "none", "accel_guard": False, "accel_std": s}, obs_v, comp=False)
        thesis[s] = (att_rmse(r["Q"], tv), r)
    s_best = min(thesis, key=lambda s: thesis[s][0])
    res["thesis"] = thesis[s_best][1]
    res["ours_mag"] = run_cascade(tv, {"accel_compensation": "none"}, obs_v, heading="mag", comp=False,
                                  decl_deg=math.degrees(decl))
    print("\nAHRS on the VICON figure-eight (attitude RMSE / tilt RMSE, deg, t >= %.0f s):" % T_EVAL)
    rows = [("ours: accel compensated by the observer + guard, vision heading", "ours"),
            ("ours + gyro-bias states", "ours_bias"),
            ("ours: guard only, no compensation", "guard_only"),
            (f"thesis accel update (4.15-4.19), best accel_std={s_best:g} of 3/10/30/100", "thesis"),
            ("ours with Madgwick's inputs (IMU + magnetometer, no compensation)", "ours_mag")]
    for label, key in rows:
        r = res[key]
        print(f"  {label:72s} {att_rmse(r['Q'], tv):6.3f} / {att_rmse(r['Q'], tv, tilt=True):6.3f}")

    # ---- third-party filters, tuned by grid search on 4..15 s
    G, A, M, K = imu_arrays(tv)
    n = len(tv["t"])
    q0 = tv["q"][0]
    Qt = tv["q"][K]
    k0 = int(T_EVAL / 1e-3)
    n_tune = int(15.0 / 1e-3)
    tp = {}

    def tune(name, fn, grid):
        best = None
        for g in grid:
            e = qerr_rmse(fn(G[:n_tune], A[:n_tune], M[:n_tune], g), Qt[:n_tune], k0)
            if best is None or e < best[1]:
                best = (g, e)
        Qs = fn(G, A, M, best[0])
        Qf = np.zeros((n, 4))
        Qf[K] = Qs
        Qf[:K[0]] = q0
        tp[name] = (best[0], att_rmse(Qf, tv), att_rmse(Qf, tv, tilt=True))

    print("\ntuning third-party filters (grid search on 4..15 s) ...", flush=True)
    tune("madgwick", lambda g, a, m, b: madgwick_q(g, a, m, b, q0, decl), [0.001, 0.003, 0.01, 0.03, 0.1])
    tune("mahony", lambda g, a, m, kp: mahony_q(g, a, m, kp, 0.1 * kp, q0, decl), [0.1, 0.3, 1.0, 3.0])
    tune("ahrs_ekf", lambda g, a, m, s: ahrs_ekf_q(g, a, m, [1e-6, s, 0.3 ** 2], q0, field), [0.3 ** 2, 1.0, 10.0])
    for name, (g, e, et) in tp.items():
        print(f"  {name:10s} best parameter {g!s:14s} attitude RMSE {e:6.3f} deg, tilt RMSE {et:6.3f} deg")

    # ---- timing in one run on the same samples
    tm = time_calls(tv, 2000 if QUICK else 4000)
    print("\nus per call (same run, same samples): " + ", ".join(f"{k} {v:.1f}" for k, v in tm.items()))

    # ---- position observer: VICON (delay modes, fed by our AHRS attitude)
    Qa = res["ours"]["Q"]
    obs_rm = {}
    for mode in ("none", "thesis", "replay"):
        R, V, _ = run_observer(tv, Qa, {"profile": "vicon", "delay_mode": mode})
        obs_rm[mode] = (1e3 * vec_rmse(R, tv["r"]), vec_rmse(V, tv["v"]))
    R, V, _ = run_observer(tv, Qa, {"profile": "vicon", "gains": "table"})
    obs_t82 = (1e3 * vec_rmse(R, tv["r"]), vec_rmse(V, tv["v"]))
    print("\nposition observer, VICON (pos mm / vel m/s), profile gains (sampled design "
          f"{np.round(res['ours']['obs'].K, 2)}):")
    for mode, (e, ev) in obs_rm.items():
        print(f"  delay_mode={mode:7s} {e:8.2f} mm  {ev:.4f} m/s")
    print(f"  replay, Table 8.2 gains {TABLE_8_2['vicon']}: {obs_t82[0]:8.2f} mm  {obs_t82[1]:.4f} m/s")
    print(f"  cascade (replay, AHRS compensated by it): {1e3 * vec_rmse(res['ours']['R'], tv['r']):.2f} mm, "
          f"{vec_rmse(res['ours']['V'], tv['v']):.4f} m/s; b_z = {res['ours']['obs'].b_z:+.3f} m/s^2 "
          f"(true accel bias z {sim.imu.accel_bias[2]:+.3f})")

    # ---- webcam flight
    small = lissajous((0.0, 0.0, -0.8), (0.3, 0.7, 0.0), (2.0, 1.0, 0.0), (0.0, 0.0, 0.0), 4.8, laps=3 if QUICK else 5,
                      t_ramp=2.0)
    T_w = 2.0 + small.duration + 1.0
    print(f"\nflying webcam figure-eight ({T_w:.0f} s) ...", flush=True)
    tw = fly({"vision_profile": "webcam"}, small, T_w)
    print(f"  peak speed {np.linalg.norm(tw['v'], axis=1).max():.2f} m/s; webcam samples captured "
          f"{tw['sim'].vision.captured}, lost {tw['sim'].vision.lost}")
    web = {}
    web_tuned = {"gains": "design", "w_a": 0.1, "w_b": 0.01, "v": 0.05}   # sweep on this flight, see report
    cases = [("Table 8.2 gains", "none", {}), ("Table 8.2 gains", "thesis", {}), ("Table 8.2 gains", "replay", {}),
             ("tuned (w_a, w_b, v) = (0.1, 0.01, 0.05)", "thesis", web_tuned),
             ("tuned (w_a, w_b, v) = (0.1, 0.01, 0.05)", "replay", web_tuned),
             ("sampled design (0.3 per IMU sample, 5 cm)", "replay", {"gains": "sampled"})]
    print("position observer, webcam cascade (pos mm / vel m/s / AHRS deg):")
    for label, mode, extra in cases:
        op = dict({"profile": "webcam", "delay_mode": mode}, **extra)
        r = run_cascade(tw, {"heading_std_vision": 0.03, "accel_comp_std": 3.0}, op)
        tag = "table" if not extra else extra["gains"]
        web[(tag, mode)] = (1e3 * vec_rmse(r["R"], tw["r"]), vec_rmse(r["V"], tw["v"]), att_rmse(r["Q"], tw))
        e, ev, ea = web[(tag, mode)]
        print(f"  {label:42s} delay_mode={mode:7s} {e:8.2f} mm  {ev:.4f} m/s  {ea:.3f} deg  K={np.round(r['obs'].K, 2)}")

    table_err = 0.0
    for prof in ("vicon", "webcam"):
        pp = PROFILES[prof]
        Kd, _ = design_gains(pp["w_a"], pp["w_b"], pp["v"])
        table_err = max(table_err, max(abs(a - b) / b for a, b in zip(Kd, TABLE_8_2[prof])))
        print(f"Table 8.2 {prof}: design {np.round(Kd, 2)} vs thesis {TABLE_8_2[prof]}")

    # ---- GPS flight with a 10 s outage
    laps_g = 4 if QUICK else 11
    fig8g = lissajous((0.0, 0.0, -5.0), (1.2, 3.0, 0.0), (2.0, 1.0, 0.0), (0.0, 0.0, 0.0), 8.0, laps=laps_g,
                      t_ramp=2.0)
    T_g = 2.0 + fig8g.duration + 1.0
    t_out = (T_g - 45.0, T_g - 35.0) if not QUICK else (20.0, 30.0)
    print(f"\nflying GPS figure-eight ({T_g:.0f} s, GPS outage {t_out[0]:.0f}..{t_out[1]:.0f} s) ...", flush=True)
    tg = fly({"vision_profile": "none", "gps_enabled": True}, fig8g, T_g, seed=1,
             events=[(t_out[0], lambda s: s.set_dropout("gps", t_out[1] - t_out[0]))])
    ekf_cfg = {"estimate_gyro_bias": True, "gps_error_states": True, "init_pos_std": 0.5}
    ek = run_ekf(tg, ekf_cfg, outage=t_out)
    ek_unknown = run_ekf(tg, dict(ekf_cfg, init_pos_std=5.0), outage=t_out)
    ek_nobound = run_ekf(tg, dict(ekf_cfg, max_att_step_deg=0.0, recovery_s=0.0, gate_prob=1.0 - 1e-12),
                         outage=t_out)
    ek_thesis = run_ekf(tg, {"gate_prob": 1.0 - 1e-12, "max_att_step_deg": 0.0, "recovery_s": 0.0}, outage=t_out)
    print("EKF, GPS flight (position RMSE m / attitude RMSE deg / attitude correction within 1 s of the "
          "first fix after the outage deg / largest single-fix step deg):")
    for label, r in (("ours: 15 states + GPS-error states, gating, bounded recovery", ek),
                     ("  same, unknown start position (5 m std)", ek_unknown),
                     ("  same, no gating / no bounded recovery", ek_nobound),
                     ("thesis: 12 states, white GPS noise, no gating", ek_thesis)):
        print(f"  {label:64s} {vec_rmse(r['R'], tg['r']):6.3f} / {att_rmse(r['Q'], tg):6.3f} / "
              f"{r['jump']:6.3f} / {r['step_max']:6.3f}")
    h = ek["ekf"].health
    print(f"  health {h.summary()}")
    print(f"  EKF predict {ek['us']:.1f} us (amortised covariance every "
          f"{ek['ekf'].params['cov_decimation']} samples), observer step {res['ours']['obs_us']:.1f} us "
          f"(incl. replays)")

    mad = tp["madgwick"][1]
    out = {
        "ahrs_att_rmse_deg": round(att_rmse(res["ours"]["Q"], tv), 4),
        "ahrs_tilt_rmse_deg": round(att_rmse(res["ours"]["Q"], tv, tilt=True), 4),
        "ahrs_vs_madgwick_ratio": round(att_rmse(res["ours"]["Q"], tv) / mad, 4),
        "ahrs_same_inputs_vs_madgwick_ratio": round(att_rmse(res["ours_mag"]["Q"], tv) / mad, 4),
        "ahrs_bias_att_rmse_deg": round(att_rmse(res["ours_bias"]["Q"], tv), 4),
        "ahrs_guard_only_att_rmse_deg": round(att_rmse(res["guard_only"]["Q"], tv), 4),
        "ahrs_thesis_variant_att_rmse_deg": round(att_rmse(res["thesis"]["Q"], tv), 4),
        "ahrs_mag_att_rmse_deg": round(att_rmse(res["ours_mag"]["Q"], tv), 4),
        "madgwick_att_rmse_deg": round(mad, 4),
        "madgwick_gain": tp["madgwick"][0],
        "mahony_att_rmse_deg": round(tp["mahony"][1], 4),
        "ahrs_ekf_att_rmse_deg": round(tp["ahrs_ekf"][1], 4),
        "obs_vicon_pos_rmse_mm": round(obs_rm["replay"][0], 4),
        "obs_vicon_vel_rmse_mps": round(obs_rm["replay"][1], 5),
        "obs_vicon_thesis_pos_rmse_mm": round(obs_rm["thesis"][0], 4),
        "obs_vicon_table82_pos_rmse_mm": round(obs_t82[0], 4),
        "obs_vicon_table82_vel_rmse_mps": round(obs_t82[1], 5),
        "obs_vicon_gains": [round(k, 3) for k in res["ours"]["obs"].K],
        "obs_webcam_pos_rmse_mm": round(web[("design", "replay")][0], 3),
        "obs_webcam_thesis_mode_pos_rmse_mm": round(web[("design", "thesis")][0], 3),
        "obs_webcam_table82_pos_rmse_mm": round(web[("table", "replay")][0], 3),
        "obs_webcam_sampled_pos_rmse_mm": round(web[("sampled", "replay")][0], 3),
        "obs_webcam_delay_comp_ratio": round(web[("table", "replay")][0] / web[("table", "none")][0], 4),
        "obs_delay_comp_ratio": round(obs_rm["replay"][0] / obs_rm["none"][0], 5),
        "obs_delay_comp_ratio_thesis": round(obs_rm["thesis"][0] / obs_rm["none"][0], 5),
        "obs_table82_max_rel_err": round(table_err, 5),
        "ekf_gps_pos_rmse_m": round(vec_rmse(ek["R"], tg["r"]), 4),
        "ekf_gps_pos_rmse_unknown_start_m": round(vec_rmse(ek_unknown["R"], tg["r"]), 4),
        "ekf_att_rmse_deg": round(att_rmse(ek["Q"], tg), 4),
        "ekf_outage_att_jump_deg": round(ek["jump"], 4),
        "ekf_outage_att_jump_unbounded_deg": round(ek_nobound["jump"], 4),
        "ekf_outage_max_fix_step_deg": round(ek["step_max"], 4),
        "ekf_outage_max_fix_step_unbounded_deg": round(ek_nobound["step_max"], 4),
        "ekf_thesis_outage_att_jump_deg": round(ek_thesis["jump"], 4),
        "ekf_thesis_pos_rmse_m": round(vec_rmse(ek_thesis["R"], tg["r"]), 4),
        "ekf_thesis_att_rmse_deg": round(att_rmse(ek_thesis["Q"], tg), 4),
        "us_per_update": {"ahrs_predict_update": round(tm["ahrs"], 2), "observer_step": round(res["ours"]["obs_us"], 2),
                          "ekf_predict": round(ek["us"], 2), "madgwick_marg": round(tm["madgwick"], 2),
                          "mahony_marg": round(tm["mahony"], 2), "ahrs_ekf": round(tm["ahrs_ekf"], 2)},
        "ahrs_us_ratio_vs_madgwick": round(tm["ahrs"] / tm["madgwick"], 4),
        **new,
        "flight": "closed loop quad_sim + quad_control b2 (RD3/RD1 on true state), seed 0/1",
        "wall_s": round(time.perf_counter() - t_start, 1),
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
