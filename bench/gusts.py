#!/usr/bin/env python3
"""Strong turbulence and aggressive flight: shared scenario definitions and their closed-loop runs.

Scenarios, each one flight on the flight core (``quad_bringup.sim_loop.fly``: Hummingbird with
config/hummingbird.yaml's margin-checked gains and accelerometer filter, VICON profile with the
estimators in the loop, take-off to 3 m, the trajectory built on the hover point, landing):

* ``gust_sigma{1,2,3}``: Dryden turbulence (``quad_sim.wind``, MIL-F-8785C forms at 1 kHz,
  horizontal intensity sigma, vertical sigma / 2, length scales 20 / 20 / 3 m (3 m altitude) at 5 m/s
  reference airspeed) on top of a 3 m/s mean wind from the north-east, on a figure-eight of 10 x 5 m at 5 m/s
  peak speed (the wind blows from the start; the error is evaluated over the mission window).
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
_ROOT = os.path.dirname(_HERE)
for _p in ("quad_common", "quad_sim", "quad_reference", "quad_control", "quad_estimation", "quad_bringup"):
    _d = os.path.join(_ROOT, "src", _p)
    if _d not in sys.path:
        sys.path.insert(0, _d)

import numpy as np  # noqa: E402

from quad_bringup.sim_loop import fly  # noqa: E402
from quad_reference.trajectories import figure_eight  # noqa: E402
from quad_sim.wind import turbulence_series  # noqa: E402

ALTITUDE = 3.0
MEAN_WIND = [3.0 / math.sqrt(2.0), 3.0 / math.sqrt(2.0), 0.0]
GUST_SIGMAS = (1.0, 2.0, 3.0)
# Dryden length scales at the flight altitude (MIL-F-8785C low altitude, h = 3 m: L_u = L_v = h /
# (0.177 + 0.000823 h)^1.2 ~ 20 m, L_w = h): time scales L / V of 4 s and 0.6 s at V = 5 m/s
TURB_LENGTH = (20.0, 20.0, 3.0)
# position-block parameters on top of the defaults: none (the defaults are the margin-checked accelerometer
# filter, complementary f_z through 60 rad/s, that bench/margins.py analyses); also what bench/peer_rotorpy.py
# gives the flight core on rotorpy's plant
POS_PARAMS: dict = {}
SIM_BASE = {"vicon_volume": [60.0, 60.0, 10.0], "vision_volume_center": [0.0, 0.0]}
# reference-model limits of bench/tracking.py, widened to 15 m/s for the 12 m/s figure-eight
REF_PARAMS = {"omega": 6.0, "v_max_xy": 10.0, "a_max_xy": 18.0, "j_max_xy": 80.0, "s_max_xy": 600.0,
              "tilt_max_deg": 65.0, "thrust_margin": 0.05, "speed_max": 12.0}
REF_FAST = dict(REF_PARAMS, v_max_xy=15.0, speed_max=15.0, a_max_xy=20.0)


def turbulence(sigma: float) -> dict:
    """Simulator wind parameters of a turbulence case (mean wind + Dryden at 1 kHz)."""
    return {"wind_mean": list(MEAN_WIND), "turbulence_sigma": [sigma, sigma, 0.5 * sigma],
            "turbulence_length": list(TURB_LENGTH), "turbulence_rate_hz": 1000.0}


def gust_trajectory(center, laps: float = 2.0):
    sx, sy, v = 10.0, 5.0, 5.0
    w = v / math.sqrt(0.25 * sx * sx + sy * sy)
    return figure_eight(center, sx, sy, 2.0 * math.pi / w, laps=laps, t_ramp=2.5)


def fig8_12mps(center, laps: float = 2.0):
    sx, sy, v = 24.0, 8.0, 12.0
    w = v / math.sqrt(0.25 * sx * sx + sy * sy)
    return figure_eight(center, sx, sy, 2.0 * math.pi / w, laps=laps, t_ramp=4.0)


def peak(traj, duration: float) -> tuple:
    ts = np.arange(0.0, duration, 0.005)
    v = max(float(np.linalg.norm(traj.sample(t).v)) for t in ts)
    a = max(float(np.linalg.norm(traj.sample(t).a)) for t in ts)
    return v, a


def fly_case(traj_factory, seed: int, sim_params: dict | None = None, ref_params: dict | None = None,
             pos_params: dict | None = None) -> dict:
    """One flight on the flight core (``quad_bringup.sim_loop.fly``: take-off, the trajectory built on the
    hover point, landing; VICON, estimators in the loop, config/hummingbird.yaml): rmse (vs the reference
    model's output), rmse_traj (vs the raw trajectory), saturation % (any rotor at 0 or 1), exception."""
    built = {}

    def make(hover):
        built["traj"] = traj_factory(hover)
        return built["traj"]
    ov = {"reference_model": dict(ref_params or REF_PARAMS)}
    if pos_params:
        ov["position_controller"] = {"position": dict(pos_params)}
    try:
        res = fly(trajectory=make, sensors="vicon", design="b2", l1=True, seed=seed, altitude=ALTITUDE,
                  sim_params=dict(SIM_BASE, **(sim_params or {})), overrides=ov, record_every=1)
    except Exception as e:  # noqa: BLE001 - the target is "no exception": report it
        return {"rmse": None, "max": None, "rmse_traj": None, "saturation_pct": None,
                "exception": f"{type(e).__name__}: {e}"}
    m = res.metrics
    t0, t1 = res.mission_window
    sel = (res.t >= t0) & (res.t <= t1)
    traj = built.get("traj")
    out = {"rmse": m["rmse_m"], "max": m["max_err_m"], "rmse_traj": None, "saturation_pct": None,
           "exception": (m["cause"] or "crashed") if m["crashed"] else None}
    if traj is not None and np.any(sel):
        r_traj = np.array([traj.sample(min(t - t0, traj.duration)).r for t in res.t[sel]])
        out["rmse_traj"] = float(math.sqrt(np.mean(np.sum((res.r[sel] - r_traj) ** 2, axis=1))))
        n = res.n[sel]
        out["saturation_pct"] = float(100.0 * np.mean(np.any((n <= 1e-6) | (n >= 1.0 - 1e-6), axis=1)))
    return out


def tracking_keys(seed: int = 1, quick: bool = False) -> dict:
    """Turbulence cases sigma 1, 2, 3 m/s and the 12 m/s figure-eight (module docstring)."""
    laps = 1.0 if quick else 2.0
    out, detail = {}, {}
    rnd = (lambda x: round(x, 5) if isinstance(x, float) else x)
    for s in GUST_SIGMAS:
        r = fly_case(lambda c: gust_trajectory(c, laps), seed, turbulence(s))
        detail[f"sigma{s:g}"] = {k: rnd(v) for k, v in r.items()}
    r = fly_case(lambda c: fig8_12mps(c, laps), seed, None, REF_FAST, {"speed_limit": 15.0, "drag_compensation": True})
    f8 = fig8_12mps((0.0, 0.0, -ALTITUDE), laps)
    v, a = peak(f8, f8.duration)
    detail["fig8_12mps"] = {k: rnd(x) for k, x in r.items()}
    detail["fig8_12mps"].update({"size_m": [24.0, 8.0], "peak_speed_m_s": round(v, 2), "peak_accel_m_s2": round(a, 2)})
    for s in GUST_SIGMAS:
        out[f"gust_sigma{s:g}_rmse_m"] = detail[f"sigma{s:g}"]["rmse"]
    sats = [detail[f"sigma{s:g}"]["saturation_pct"] for s in GUST_SIGMAS]
    out["gust_saturation_pct"] = None if None in sats else round(max(sats), 3)
    out["fig8_12mps_rmse_m"] = detail["fig8_12mps"]["rmse"]
    out["fig8_12mps_rmse_traj_m"] = detail["fig8_12mps"]["rmse_traj"]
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
           "turbulence_length": list(TURB_LENGTH), "turbulence_rate_hz": min(1000.0, 1.0 / dt)}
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
        print(f"{k:<12} RMSE {d['rmse']} m, max {d['max']} m, vs trajectory {d['rmse_traj']} m, "
              f"rotors at a limit {d['saturation_pct']} %, exception {d['exception']}")
    f = out["gust_detail"]["fig8_12mps"]
    print(f"fig8 12 m/s: size {f['size_m']} m, peak speed {f['peak_speed_m_s']} m/s, peak acceleration "
          f"{f['peak_accel_m_s2']} m/s^2; wall {time.time() - t0:.1f} s")
    print(json.dumps(out))
    return out


if __name__ == "__main__":
    main()
