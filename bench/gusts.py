#!/usr/bin/env python3
"""Strong turbulence and aggressive flight: shared scenario definitions and their closed-loop runs.

Scenarios (Hummingbird, config/hummingbird.yaml's margin-checked gains and accelerometer filter,
VICON sensor profile with the estimators in the loop: AHRS ESKF + delayed-vision observer, as in
bench/tracking.py):

* ``gust_sigma{1,2,3}``: Dryden turbulence (``quad_sim.wind``, MIL-F-8785C forms at 1 kHz,
  horizontal intensity sigma, vertical sigma / 2, length scales 67 / 67 / 10 m at 5 m/s reference
  airspeed) on top of a 3 m/s mean wind from the north-east, on a figure-eight of 10 x 5 m at 5 m/s
  peak speed; 3 s trimmed hover in the wind first, error evaluated from the figure-eight's start.
* ``fig8_12mps``: figure-eight 24 x 8 m (x = 12 sin(w t), y = 4 sin(2 w t)) at 12 m/s peak speed,
  peak acceleration about 12 m/s^2 (tilt about 51 deg, thrust about 1.6 m g, inside the 14 N
  limit with the drag at 12 m/s), calm air; reference-model limits and the position loop's speed
  limit widened to 15 m/s, the vehicle's linear drag in the position loop's model.

Functions other benches call:

* :func:`tracking_keys` -> ``gust_sigma2_rmse_m``, ``gust_sigma3_rmse_m``, ``gust_saturation_pct``
  (rotors at a limit, % of the steps, worst gust case), ``fig8_12mps_rmse_m`` (+ detail);
* :func:`rotorpy_gust_sequence` -> the same turbulence (simulator's model, same seed) as an (n, 3)
  array in rotorpy's world frame, replayed to rotorpy's plant for both controllers.

Tracking error: |r_true - r_ref| with r_ref the reference-model output (as bench/tracking.py); the
error against the raw trajectory (``rmse_traj``, includes the reference model's lag) is reported too.

    ./quad bench gusts [--quick] [--seed N]

Last line: JSON with the keys of :func:`tracking_keys`.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time

_HERE = os.path.dirname(os.path.abspath(__file__))
if _HERE not in sys.path:
    sys.path.insert(0, _HERE)

import numpy as np  # noqa: E402

import tracking as _tr  # noqa: E402  (paths, estimators, ground calibration)
from quad_common.types import NavState, RefState  # noqa: E402
from quad_common.vehicle import VehicleParams  # noqa: E402
from quad_control.gains import design_b2  # noqa: E402
from quad_control.margins import loop_elements  # noqa: E402
from quad_control.position_rd3 import PositionControllerRD3  # noqa: E402
from quad_control.rate_rd1 import RateController  # noqa: E402
from quad_reference.reference_model4 import ReferenceModel4  # noqa: E402
from quad_reference.trajectories import figure_eight  # noqa: E402
from quad_sim.wind import turbulence_series  # noqa: E402

VP = VehicleParams()
Z0 = -3.0
MEAN_WIND = [3.0 / math.sqrt(2.0), 3.0 / math.sqrt(2.0), 0.0]
GUST_SIGMAS = (1.0, 2.0, 3.0)
# the flown gains and filters of config/hummingbird.yaml (bench/margins.py checks their margins)
POS_PARAMS = {"fz_source": "complementary", "accel_lpf_omega": 60.0}
RATE_GAINS = {"rate_omega_xy": 30.0, "l1_omega_c": 4.6}
POS_GAINS = {"pos_omega_xy": 3.0, "pos_omega_z": 3.0}
L1_PARAMS = {"omega_c": 4.6}
REF_FAST = dict(_tr.REF_PARAMS, v_max_xy=15.0, speed_max=15.0, a_max_xy=20.0)


def turbulence(sigma: float) -> dict:
    """Simulator wind parameters of a turbulence case (mean wind + Dryden at 1 kHz)."""
    return {"wind_mean": list(MEAN_WIND), "turbulence_sigma": [sigma, sigma, 0.5 * sigma],
            "turbulence_rate_hz": 1000.0}


def gust_trajectory(lead: float = 3.0, laps: float = 2.0):
    sx, sy, v = 10.0, 5.0, 5.0
    w = v / math.sqrt(0.25 * sx * sx + sy * sy)
    return figure_eight((0.0, 0.0, Z0), sx, sy, 2.0 * math.pi / w, laps=laps, t_ramp=2.5, t0=lead)


def fig8_12mps(laps: float = 2.0):
    sx, sy, v = 24.0, 8.0, 12.0
    w = v / math.sqrt(0.25 * sx * sx + sy * sy)
    return figure_eight((0.0, 0.0, Z0), sx, sy, 2.0 * math.pi / w, laps=laps, t_ramp=4.0)


def peak(traj, duration: float) -> tuple:
    ts = np.arange(0.0, duration, 0.005)
    v = max(float(np.linalg.norm(traj.sample(t).v)) for t in ts)
    a = max(float(np.linalg.norm(traj.sample(t).a)) for t in ts)
    return v, a


def controllers(vp: VehicleParams, pos_params: dict):
    el = loop_elements(vp.tau_motor, pos_params, L1_PARAMS)
    g_rate = design_b2(RATE_GAINS, vp.tau_motor, el)
    g_pos = design_b2(dict(POS_GAINS), vp.tau_motor, el)
    rc = RateController(vp, gains=g_rate, l1_params=L1_PARAMS)
    pc = PositionControllerRD3(vp, pos_params, gains=g_pos)
    return pc, rc


def fly(traj, duration: float, seed: int, sim_params: dict | None = None, t_eval: float = 0.0,
        pos_params: dict | None = None, ref_params: dict | None = None) -> dict:
    """One closed-loop run (estimators in the loop, VICON); rmse, max, saturation %, exception."""
    sp = dict(_tr.SIM_BASE, **(sim_params or {}))
    sim = _tr.Simulator(VP, sp, seed=seed)
    r0 = tuple(float(x) for x in traj.sample(0.0).r)
    sim.reset(r=r0, yaw=0.0, landed=False)
    pp = dict(POS_PARAMS, **(pos_params or {}))
    pc, rc = controllers(VP, pp)
    ref_model = ReferenceModel4(ref_params or _tr.REF_PARAMS, VP)
    ref_model.reset(r0)
    st = sim.state
    est = _tr.Estimation(st.r, st.v, st.q, _tr.ground_calibration(seed, sim_params))
    dt = sim.dt
    n_steps = int(round(duration / dt))
    err, err_traj, sat, thrust_sat = [], [], 0, 0
    exc = None
    try:
        for k in range(n_steps):
            t = k * dt
            meas = sim.measurements
            est.update(meas)
            nav = est.nav(t)
            smp = traj.sample(t)
            ref_model.set_trajectory_sample(smp.r, smp.v, smp.a, 0.0, 0.0, j_c=smp.j)
            ref = ref_model.step(dt)
            cmd = pc.step(nav, ref, dt)
            rc.set_command(cmd)
            res = rc.step(est.gyro, dt)
            pc.yaw_freeze = res.sat_yaw
            n = res.n
            if t >= t_eval:
                st = sim.state
                err.append(float(np.linalg.norm(st.r - ref.r)))
                err_traj.append(float(np.linalg.norm(st.r - smp.r)))
                if float(n.min()) <= 1e-6 or float(n.max()) >= 1.0 - 1e-6:
                    sat += 1
                if pc.sat_thrust:
                    thrust_sat += 1
            sim.step(n)
    except Exception as e:  # noqa: BLE001 - the target is "no exception": report it
        exc = f"{type(e).__name__}: {e}"
    e = np.array(err) if err else np.array([math.inf])
    m = max(len(err), 1)
    et = np.array(err_traj) if err_traj else np.array([math.inf])
    return {"rmse": float(math.sqrt(np.mean(e ** 2))), "max": float(e.max()),
            "rmse_traj": float(math.sqrt(np.mean(et ** 2))), "saturation_pct": 100.0 * sat / m,
            "thrust_limit_pct": 100.0 * thrust_sat / m, "exception": exc}


def tracking_keys(seed: int = 1, quick: bool = False) -> dict:
    """Turbulence cases sigma 1, 2, 3 m/s and the 12 m/s figure-eight (module docstring)."""
    laps = 1.0 if quick else 2.0
    lead = 3.0
    out, detail = {}, {}
    for s in GUST_SIGMAS:
        tr = gust_trajectory(lead, laps)
        r = fly(tr, tr.duration + 1.0, seed, turbulence(s), t_eval=lead)
        detail[f"sigma{s:g}"] = {k: (round(v, 5) if isinstance(v, float) else v) for k, v in r.items()}
    f8 = fig8_12mps(laps)
    r = fly(f8, f8.duration + 1.0, seed, None, pos_params={"speed_limit": 15.0, "drag_compensation": True},
            ref_params=REF_FAST)
    v, a = peak(f8, f8.duration)
    detail["fig8_12mps"] = {k: (round(x, 5) if isinstance(x, float) else x) for k, x in r.items()}
    detail["fig8_12mps"].update({"size_m": [24.0, 8.0], "peak_speed_m_s": round(v, 2), "peak_accel_m_s2": round(a, 2)})
    out["gust_sigma1_rmse_m"] = detail["sigma1"]["rmse"]
    out["gust_sigma2_rmse_m"] = detail["sigma2"]["rmse"]
    out["gust_sigma3_rmse_m"] = detail["sigma3"]["rmse"]
    out["gust_saturation_pct"] = round(max(detail[f"sigma{s:g}"]["saturation_pct"] for s in GUST_SIGMAS), 3)
    out["fig8_12mps_rmse_m"] = detail["fig8_12mps"]["rmse"]
    out["fig8_12mps_saturation_pct"] = round(detail["fig8_12mps"]["saturation_pct"], 3)
    out["gust_exception"] = any(d.get("exception") for d in detail.values())
    out["gust_detail"] = detail
    return out


def rotorpy_gust_sequence(sigma: float, n: int, dt: float, seed: int, mean_rp=(2.0, 0.0, 0.0)) -> np.ndarray:
    """(n, 3) wind in rotorpy's world frame (ENU-like, z up): the simulator's Dryden model at ``dt``
    (``quad_sim.wind.turbulence_series``, intensity sigma horizontal, sigma / 2 vertical) plus a mean
    wind ``mean_rp`` (rotorpy frame), mapped with P (x_rp = P x_ours, P = P^T = P^-1)."""
    from quad_sim.rotorpy_crosscheck import P
    mean_ned = P @ np.asarray(mean_rp, dtype=float)
    cfg = {"wind_mean": mean_ned.tolist(), "turbulence_sigma": [sigma, sigma, 0.5 * sigma],
           "turbulence_rate_hz": min(1000.0, 1.0 / dt)}
    w = turbulence_series(cfg, dt, n, seed=seed)
    return w @ P.T


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="one lap per case")
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args(argv)
    t0 = time.time()
    out = tracking_keys(a.seed, a.quick)
    for k, d in out["gust_detail"].items():
        print(f"{k:<12} RMSE {d['rmse']:.4f} m, max {d['max']:.4f} m, vs trajectory {d['rmse_traj']:.4f} m, rotors at a limit {d['saturation_pct']:.2f} %, "
              f"thrust at a limit {d['thrust_limit_pct']:.2f} %, exception {d['exception']}")
    f = out["gust_detail"]["fig8_12mps"]
    print(f"fig8 12 m/s: size {f['size_m']} m, peak speed {f['peak_speed_m_s']} m/s, peak acceleration "
          f"{f['peak_accel_m_s2']} m/s^2; wall {time.time() - t0:.1f} s")
    print(json.dumps(out))
    return out


if __name__ == "__main__":
    main()
