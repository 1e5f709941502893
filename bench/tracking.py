#!/usr/bin/env python3
"""Closed-loop tracking benchmark of the default flight controller (design b2 + L1), one process.

Simulator (quad_sim) + 4th-order reference model (quad_reference, trajectories fed with v, a, j
feed-forward) + RD3 position loop + RD1 rate loop with L1 and allocation (quad_control), all at
1 kHz (the thesis's T_s = 1 ms). Navigation:

* default: the estimators of quad_estimation (AHRS ESKF with external acceleration compensation
  + delayed-vision position observer, VICON profile), gyro and specific force from the simulated
  IMU (``sim.measurements``). The controller's specific force is the observer's acceleration
  estimate expressed as a specific force (``f_B = M_BW (a_hat - g_W)``), i.e. the accelerometer
  with the observer's bias correction. Falls back to true r, v, q (noted in the output) if the
  estimators are not importable.
* ``--truth``: the true states (r, v, q, omega, f_B) of the simulator.

Scenarios: hover (VICON), figure-eight 3 m/s peak, figure-eight 8 m/s peak, figure-eight 3 m/s in
3 m/s mean wind with turbulence and two 1-cosine gusts, circle with a 180 g mass attached under
the arm tip of rotor 2 (roll disturbance) and cut off (thesis §7.3, R-21), with L1 on and off.
The simulated capture volume is widened to cover the fast figure-eight (a simulation choice).

Tracking error = |r_true - r_ref| with r_ref the reference-model output (what the controller is
asked to track); the error against the raw trajectory is printed as well.

Estimator initialisation: a 2 s pre-flight ground calibration (same seed, motors off) gives the gyro
bias and the body-z accelerometer bias (thesis L1614: gyro bias zeroed at start-up); the AHRS also
estimates the gyro bias in flight. The hover error is evaluated after 5 s (estimator convergence).

limits_exceeded: any rotor command outside [0, 1], commanded p or q beyond the rate limit
(300 deg/s), thrust command outside [T_min, T_max] or a true body rate beyond the gyro range.

Last line: one JSON object with hover_rms_m, fig8_rmse_m, fig8_fast_rmse_m, wind_rmse_m,
armmass_l1_ratio, l1_settle_s, rotor_nan, limits_exceeded, rate_step_us, position_step_us (+ extras).

    .venv/bin/python bench/tracking.py [--truth] [--quick] [--seed N] [--hover-seeds 1,2,3]
                                       [--observer-gains profile|table|sampled]

Position observer (VICON profile): the profile's gains, i.e. since issue 5 the Kalman design (8.7) on
the sampled noise PSDs (``observer_gains.sampled_design``: [14.8 109.4 100]); ``--observer-gains
table`` flies Table 8.2's [7.8 30.3 1] for comparison. Hover residual with Table 8.2 gains:
5.5 / 4.6 / 4.2 mm for seeds 1 / 2 / 3, with the sampled design 3.1 / 2.5 / 2.5 mm.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import time

_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
for _p in ("quad_common", "quad_sim", "quad_reference", "quad_control", "quad_estimation"):
    _d = os.path.join(_ROOT, "src", _p)
    if _d not in sys.path:
        sys.path.insert(0, _d)

import numpy as np  # noqa: E402

from quad_common.rotations import G0, dcm_from_quat  # noqa: E402
from quad_common.types import NavState, RefState  # noqa: E402
from quad_common.vehicle import VehicleParams  # noqa: E402
from quad_control.gains import design_b2  # noqa: E402
from quad_control.position_rd3 import PositionControllerRD3  # noqa: E402
from quad_control.rate_rd1 import RateController  # noqa: E402
from quad_reference.reference_model4 import ReferenceModel4  # noqa: E402
from quad_reference.trajectories import circle, figure_eight  # noqa: E402
from quad_sim.simulator import Simulator  # noqa: E402

try:  # estimators are optional
    from quad_estimation.ahrs_eskf import AhrsEskf  # noqa: E402
    from quad_estimation.position_observer import PositionObserver  # noqa: E402
    HAVE_EST = True
except ImportError:  # pragma: no cover - depends on the tree
    HAVE_EST = False

VP = VehicleParams()
COMPENSATE = True
F_SOURCE = "observer"
POS_PARAMS: dict = {}
GAIN_PARAMS: dict = {}
OBS_PARAMS: dict = {}
AHRS_PARAMS = {"accel_compensation": "external", "estimate_gyro_bias": True}
Z0 = -1.5
SIM_BASE = {"vicon_volume": [40.0, 40.0, 10.0], "vision_volume_center": [0.0, 0.0]}
# reference-model limits wide enough for the fast figure-eight (tilt up to ~56 deg)
REF_PARAMS = {"omega": 6.0, "v_max_xy": 10.0, "a_max_xy": 18.0, "j_max_xy": 80.0, "s_max_xy": 600.0,
              "tilt_max_deg": 65.0, "thrust_margin": 0.05, "speed_max": 12.0}


def ground_calibration(seed, sim_params=None, duration=2.0):
    """Pre-flight calibration on the ground, motors off (thesis L1614: gyro bias zeroed at start-up).

    Averages the IMU of a simulator with the same seed (same constant sensor errors) resting level
    on the ground: gyro bias = mean gyro; body-z accelerometer bias b_z = -g - mean(f_z) (sign of the
    observer: true = measured + b_z). The x-y accelerometer bias is not separable from the tilt here.
    """
    sim = Simulator(VP, dict(SIM_BASE, **(sim_params or {})), seed=seed)
    sim.reset(r=(0.0, 0.0, 0.0), landed=True)
    g, a = [], []
    for _ in range(int(round(duration / sim.dt))):
        sim.step((0.0, 0.0, 0.0, 0.0))
        for m in sim.measurements:
            if hasattr(m, "gyro"):
                g.append(m.gyro)
                a.append(m.accel)
    g, a = np.mean(g, axis=0), np.mean(a, axis=0)
    return g, float(-G0 - a[2])


class Estimation:
    """AHRS + delayed-vision observer fed from the simulator's measurement records."""

    def __init__(self, r0, v0, q0, calib=None):
        gb, bz = calib if calib is not None else (np.zeros(3), 0.0)
        self.ahrs = AhrsEskf(dict(AHRS_PARAMS), q0=q0, t0=0.0)
        self.ahrs.reset(q0, 0.0, gyro_bias=gb)
        self.obs = PositionObserver(dict({"profile": "vicon"}, **OBS_PARAMS), r0=r0, v0=v0, t0=0.0)
        self.obs.reset(r0, v0, b_z=bz, t0=0.0)
        self.gyro = np.zeros(3)
        self.f_b = np.array([0.0, 0.0, -G0])

    def update(self, meas):
        for m in meas:
            if hasattr(m, "gyro"):
                acc = m.accel
                self.ahrs.predict(m.t, m.gyro)
                self.gyro = m.gyro - self.ahrs.gyro_bias
                self.obs.step(m.t, m.accel, self.ahrs.q)
                self.ahrs.update_accel(m.accel, self.obs.accel_world_if_aided if COMPENSATE else None)
                if F_SOURCE == "observer":
                    a_w = np.array(self.obs.accel_world)
                    self.f_b = dcm_from_quat(self.ahrs.q).T @ (a_w - np.array([0.0, 0.0, G0]))
                else:   # accelerometer with the observer's body-z bias
                    self.f_b = np.array((acc[0], acc[1], acc[2] + self.obs.b_z))
                self.acc_raw = acc
            elif hasattr(m, "t_capture") and hasattr(m, "yaw"):
                self.obs.update_vision(m.t_capture, m.r)
                self.ahrs.update_heading(m.t_capture, m.yaw)

    def nav(self, t):
        return NavState(r=self.obs.r, v=self.obs.v, q=self.ahrs.q, omega=self.gyro, f_b=self.f_b, t=t)


def run(name, traj, duration, truth, seed, sim_params=None, l1_on=True, events=(), t_eval=0.0, start=None):
    """One closed-loop run; returns a metrics dict."""
    sim = Simulator(VP, dict(SIM_BASE, **(sim_params or {})), seed=seed)
    s0 = traj.sample(0.0) if traj is not None else RefState(r=np.array(start))
    r0 = tuple(float(x) for x in s0.r)
    sim.reset(r=r0, yaw=0.0, landed=False)
    gains = design_b2(GAIN_PARAMS, VP.tau_motor)
    rc = RateController(VP, gains=gains, l1_params={"enabled": l1_on})
    pc = PositionControllerRD3(VP, POS_PARAMS, gains=gains)
    ref_model = ReferenceModel4(REF_PARAMS, VP)
    ref_model.reset(r0)
    if traj is None:
        ref_model.set_goal(r0, 0.0)
    est = None
    if not truth and HAVE_EST:
        st = sim.state
        est = Estimation(st.r, st.v, st.q, ground_calibration(seed, sim_params))
    dt = sim.dt
    n_steps = int(round(duration / dt))
    gyro, acc = np.zeros(3), np.array([0.0, 0.0, -G0])
    err, err_traj, t_pos, t_rate, adapt = [], [], [], [], []
    rotor_nan = False
    limits = {"rotor_cmd": False, "rate_cmd": False, "thrust_cmd": False, "gyro_range": False}
    rate_lim = pc.rate_limit + 1e-9
    gyro_lim = math.radians(VP.gyro_range_dps)
    ev = sorted(events)
    ei = 0
    perf = time.perf_counter_ns
    for k in range(n_steps):
        t = k * dt
        while ei < len(ev) and t >= ev[ei][0] - 1e-9:
            ev[ei][1](sim)
            ei += 1
        meas = sim.measurements
        for m in meas:
            if hasattr(m, "gyro"):
                gyro, acc = m.gyro, m.accel
        st = sim.state
        if truth:
            nav = NavState(r=st.r, v=st.v, q=st.q, omega=st.omega, f_b=st.f_b, t=t)
            w = st.omega
        elif est is not None:
            est.update(meas)
            nav = est.nav(t)
            w = est.gyro
        else:
            nav = NavState(r=st.r, v=st.v, q=st.q, omega=gyro, f_b=acc, t=t)
            w = gyro
        if traj is not None:
            smp = traj.sample(t)
            ref_model.set_trajectory_sample(smp.r, smp.v, smp.a, 0.0, 0.0, j_c=smp.j)
        ref = ref_model.step(dt)
        t0 = perf()
        cmd = pc.step(nav, ref, dt)
        t1 = perf()
        rc.set_command(cmd)
        res = rc.step(w, dt)
        t2 = perf()
        pc.yaw_freeze = res.sat_yaw
        t_pos.append(t1 - t0)
        t_rate.append(t2 - t1)
        n = res.n
        if not np.all(np.isfinite(n)):
            rotor_nan = True
        if np.any(n < 0.0) or np.any(n > 1.0):
            limits["rotor_cmd"] = True
        if abs(cmd.rates[0]) > rate_lim or abs(cmd.rates[1]) > rate_lim:
            limits["rate_cmd"] = True
        if not (VP.thrust_min - 1e-9 <= cmd.thrust <= VP.thrust_max + 1e-9):
            limits["thrust_cmd"] = True
        if np.any(np.abs(st.omega) > gyro_lim):
            limits["gyro_range"] = True
        if t >= t_eval:
            err.append(float(np.linalg.norm(st.r - ref.r)))
            if traj is not None:
                err_traj.append(float(np.linalg.norm(st.r - traj.sample(t).r)))
        adapt.append(rc.l1.adaptive[:])
        sim.step(n)
    e = np.array(err)
    out = {"name": name, "rmse": float(math.sqrt(np.mean(e ** 2))), "max": float(e.max()),
           "rmse_traj": float(math.sqrt(np.mean(np.array(err_traj) ** 2))) if err_traj else None,
           "rotor_nan": rotor_nan, "limits": limits, "t_pos_ns": t_pos, "t_rate_ns": t_rate,
           "adaptive": np.array(adapt), "err": e}
    return out


def settle_time(a, i_rel, dt, frac=0.1, tail_s=0.5):
    """Time after index i_rel until ``a`` stays within ``frac`` of the jump from its final value."""
    final = a[-int(tail_s / dt):].mean()
    jump = abs(a[i_rel - 1] - final)
    if jump < 1e-9:
        return 0.0
    bad = np.nonzero(np.abs(a[i_rel:] - final) > frac * jump)[0]
    return float((bad[-1] + 1) * dt) if len(bad) else 0.0


def peak_speed(traj, duration):
    return max(float(np.linalg.norm(traj.sample(t).v)) for t in np.arange(0.0, duration, 0.01))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--truth", action="store_true", help="use the simulator's true states")
    ap.add_argument("--quick", action="store_true", help="shorter runs (one lap)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--observer-gains", choices=("profile", "table", "sampled"), default="profile",
                    help="position observer gain set (default: the VICON profile's, see observer_gains)")
    ap.add_argument("--hover-seeds", default="1,2,3",
                    help="seeds of the extra hover runs reported as hover_rms_m_by_seed (the hover residual is "
                         "sensor noise, so its spread over seeds matters); '' for none")
    a = ap.parse_args(argv)
    OBS_PARAMS["gains"] = a.observer_gains
    truth = a.truth
    laps = 1 if a.quick else 2
    wall0 = time.time()
    center = (0.0, 0.0, Z0)
    nav_src = "truth" if truth else ("estimators (AHRS ESKF + position observer, VICON)" if HAVE_EST
                                     else "true r, v, q + IMU gyro/accel (quad_estimation not importable)")
    print(f"b2 tracking benchmark, navigation: {nav_src}, seed {a.seed}")
    results = {}

    # ---- hover (VICON profile)
    # (the first seconds are the estimators' convergence: AHRS gyro bias, tilt absorbing the x-y accel bias)
    hover_T = 10.0 if a.quick else 15.0
    results["hover"] = run("hover", None, hover_T, truth, a.seed, t_eval=5.0, start=(0.0, 0.0, Z0))
    hover_by_seed = {}
    for sd in [int(x) for x in a.hover_seeds.split(",") if x.strip()]:
        hover_by_seed[str(sd)] = (results["hover"]["rmse"] if sd == a.seed else
                                  run("hover", None, hover_T, truth, sd, t_eval=5.0, start=(0.0, 0.0, Z0))["rmse"])

    # ---- figure-eight 3 m/s peak: size 4 x 2 m, peak speed w sqrt(sx^2/4 + sy^2)
    w3 = 3.0 / math.sqrt(4.0 + 4.0)
    f8 = figure_eight(center, 4.0, 2.0, 2.0 * math.pi / w3, laps=laps, t_ramp=2.0)
    results["fig8"] = run("fig8 3 m/s", f8, f8.duration + 1.0, truth, a.seed)
    # ---- figure-eight 8 m/s peak: size 10 x 5 m
    w8 = 8.0 / math.sqrt(25.0 + 25.0)
    f8f = figure_eight(center, 10.0, 5.0, 2.0 * math.pi / w8, laps=laps, t_ramp=2.5)
    results["fig8_fast"] = run("fig8 8 m/s", f8f, f8f.duration + 1.0, truth, a.seed)
    # ---- wind: 3 m/s mean from the north-east + turbulence + two gusts
    wind = {"wind_mean": [3.0 / math.sqrt(2), 3.0 / math.sqrt(2), 0.0], "turbulence_sigma": [0.5, 0.5, 0.25]}
    gusts = [(4.0, lambda s: s.set_wind(gust=[0.0, 2.0, 0.0], gust_duration_s=1.0)),
             (8.0, lambda s: s.set_wind(gust=[2.0, 0.0, 0.5], gust_duration_s=1.5))]
    # 3 s hover in the wind first (trimmed), then the figure-eight; error evaluated from its start
    lead = 3.0
    f8w = figure_eight(center, 4.0, 2.0, 2.0 * math.pi / w3, laps=laps, t_ramp=2.0, t0=lead)
    gusts = [(lead + t, f) for t, f in gusts]
    results["wind"] = run("fig8 3 m/s + wind", f8w, lead + f8w.duration + 1.0, truth, a.seed, sim_params=wind,
                          events=gusts, t_eval=lead)
    # ---- 180 g at the arm tip under rotor 2 (roll), during a circle, L1 on / off
    t_att, t_rel = 3.0, (6.0 if a.quick else 8.0)
    T_mass = t_rel + (2.5 if a.quick else 4.0)
    circ = circle(center, 1.5, 2.0, laps=10, t_ramp=1.5)
    mass_ev = [(t_att, lambda s: s.attach_mass(0.18, rotor=2)), (t_rel, lambda s: s.release_mass())]
    on = run("armmass L1 on", circ, T_mass, truth, a.seed, l1_on=True, events=mass_ev)
    off = run("armmass L1 off", circ, T_mass, truth, a.seed, l1_on=False, events=mass_ev)
    results["armmass_on"], results["armmass_off"] = on, off
    dt = 0.001
    i_att, i_rel = int(t_att / dt), int(t_rel / dt)
    rm_on = float(math.sqrt(np.mean(on["err"][i_att:] ** 2)))
    rm_off = float(math.sqrt(np.mean(off["err"][i_att:] ** 2)))
    ad = on["adaptive"]
    axis = int(np.argmax(np.abs(ad[i_rel - 1])))
    settle = settle_time(ad[:, axis], i_rel, dt)
    est_attached = ad[i_rel - 200:i_rel, :].mean(axis=0)

    # ---- report
    print(f"{'scenario':<22}{'RMSE m':>10}{'max m':>10}{'RMSE vs traj':>14}")
    for k, r in results.items():
        rt = f"{r['rmse_traj']:.4f}" if r["rmse_traj"] is not None else "-"
        print(f"{r['name']:<22}{r['rmse']:>10.4f}{r['max']:>10.4f}{rt:>14}")
    print(f"peak speeds: fig8 {peak_speed(f8, f8.duration):.2f} m/s, fast {peak_speed(f8f, f8f.duration):.2f} m/s")
    print(f"arm mass (after attach): RMSE L1 on {rm_on:.4f} m, off {rm_off:.4f} m, ratio {rm_on / rm_off:.3f}")
    print(f"L1 adaptive term while attached (p, q, r): {np.round(est_attached, 2).tolist()} rad/s^2; "
          f"settles {settle:.3f} s after the release (10 % band, axis {'pqr'[axis]})")
    all_pos = [x for r in results.values() for x in r["t_pos_ns"]]
    all_rate = [x for r in results.values() for x in r["t_rate_ns"]]
    pos_us = statistics.median(all_pos) / 1e3
    rate_us = statistics.median(all_rate) / 1e3
    print(f"median step time: position {pos_us:.1f} us, rate (+L1 + allocation) {rate_us:.1f} us "
          f"(p99 {np.percentile(all_pos, 99) / 1e3:.1f} / {np.percentile(all_rate, 99) / 1e3:.1f} us)")
    lim = {k: any(r["limits"][k] for r in results.values()) for k in results["hover"]["limits"]}
    obs_k = None
    if not truth and HAVE_EST:
        obs_k = [round(k, 3) for k in PositionObserver(dict({"profile": "vicon"}, **OBS_PARAMS)).K]
    if hover_by_seed:
        print("hover RMS by seed: " + ", ".join(f"{k}: {1e3 * v:.2f} mm" for k, v in hover_by_seed.items())
              + (f" (observer gains {obs_k})" if obs_k else ""))
    print(f"limits exceeded: {lim}; wall {time.time() - wall0:.1f} s")
    out = {
        "hover_rms_m": round(results["hover"]["rmse"], 5),
        "hover_rms_m_by_seed": {k: round(v, 5) for k, v in hover_by_seed.items()},
        "fig8_rmse_m": round(results["fig8"]["rmse"], 5),
        "fig8_fast_rmse_m": round(results["fig8_fast"]["rmse"], 5),
        "wind_rmse_m": round(results["wind"]["rmse"], 5),
        "armmass_l1_ratio": round(rm_on / rm_off, 4),
        "armmass_rmse_l1_on_m": round(rm_on, 5),
        "armmass_rmse_l1_off_m": round(rm_off, 5),
        "l1_settle_s": round(settle, 3),
        "l1_adaptive_attached": [round(float(x), 3) for x in est_attached],
        "rotor_nan": any(r["rotor_nan"] for r in results.values()),
        "limits_exceeded": any(lim.values()),
        "rate_step_us": round(rate_us, 2),
        "position_step_us": round(pos_us, 2),
        "navigation": "truth" if truth else ("estimators" if HAVE_EST else "truth_rvq_imu"),
        "observer_gains": obs_k,
        "fig8_rmse_traj_m": round(results["fig8"]["rmse_traj"], 5),
        "fig8_fast_rmse_traj_m": round(results["fig8_fast"]["rmse_traj"], 5),
    }
    print(json.dumps(out))
    return out


if __name__ == "__main__":
    main()
