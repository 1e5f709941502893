#!/usr/bin/env python3
"""Online vision-delay estimation on a simulated flight (quad_estimation.vision_delay in the
navigation core): the vision fixes are stamped at delivery (capture + a true delay the estimator is
not told), the configured delay is wrong by 50 %, and the navigation core (AHRS + observer, VICON
profile) runs on the recorded IMU and vision samples.

Figures:
* ``delay_est_abs_err_ms``: largest |estimate - true| at the end of the flight over true delays of 20,
  40, 100 and 200 ms, each with the configured value 50 % low and 50 % high;
* ``delay_converge_s``: largest time from the first fix after which the estimate stays within 3 ms;
* ``delay_unknown_vs_known_ratio``: position RMSE (second half of the flight) with the delay estimated
  over the RMSE with the true delay given (estimation off), worst case.

``delay_metrics(tv)`` takes a flight of ``bench/estimation.py``'s ``fly`` (truth rows + per-step sensor
records); run alone (``./quad bench vision_delay``) it flies the VICON figure-eight itself.
"""
from __future__ import annotations

import json
import math
import os
import sys

_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
for _p in ("quad_common", "quad_sim", "quad_reference", "quad_control", "quad_estimation"):
    _d = os.path.join(_ROOT, "src", _p)
    if _d not in sys.path:
        sys.path.insert(0, _d)

import numpy as np  # noqa: E402

from quad_common.types import ImuSample, VisionSample  # noqa: E402
from quad_estimation.navigation import Navigation  # noqa: E402

TRUE_DELAYS = (0.02, 0.04, 0.1, 0.2)
TOL = 0.003


def _run(tv, d_true, delay_params):
    """Navigation on the flight's samples with vision stamped (and delivered) at capture + d_true."""
    nav = Navigation(None, {"position_observer": {"vision_delay": delay_params}}, "vicon")
    # the stack's start-up gyro calibration at rest (thesis L1614), as bench/estimation.py gives its filters
    gcal = np.asarray(tv.get("gyro_cal", np.zeros(3)), dtype=float)
    pending = []
    t_est, d_est, err = [], [], []
    t_first = None
    T = tv["t"]
    t_half = T[0] + 0.5 * (T[-1] - T[0])
    for k, step in enumerate(tv["meas"]):
        for m in step:
            if type(m) is VisionSample:
                ts = m.t_capture + d_true
                pending.append(VisionSample(ts, ts, m.r, m.yaw))
        for m in step:
            if type(m) is ImuSample:
                while pending and pending[0].t_delivery <= m.t + 1e-12:
                    v = pending.pop(0)
                    if t_first is None:
                        t_first = v.t_delivery
                    nav.push(v)
                nav.push(ImuSample(m.t, m.gyro - gcal, m.accel))
        pe = nav.position
        if pe is not None and pe.valid and k % 10 == 0:
            t_est.append(T[k])
            d_est.append(pe.delay_est.delay)
            if T[k] >= t_half:
                err.append(float(np.linalg.norm(pe.r - tv["r"][k])))
    d_est = np.asarray(d_est)
    bad = np.nonzero(np.abs(d_est - d_true) > TOL)[0]
    t_conv = (t_est[bad[-1] + 1] if bad[-1] + 1 < len(t_est) else math.inf) if bad.size else t_est[0]
    rmse = math.sqrt(float(np.mean(np.square(err)))) if err else math.inf
    return {"delay_end": float(d_est[-1]) if d_est.size else math.nan, "t_conv": t_conv - (t_first or 0.0),
            "rmse": rmse, "status": nav.position.delay_est.status()}


def delay_metrics(tv) -> dict:
    worst_err, worst_conv, worst_ratio, cases = 0.0, 0.0, 0.0, []
    for i, d in enumerate(TRUE_DELAYS):
        known = _run(tv, d, {"initial": d, "enabled": False})
        for f in (0.5, 1.5):
            r = _run(tv, d, {"initial": f * d, "apply": True})
            e = abs(r["delay_end"] - d)
            ratio = r["rmse"] / max(known["rmse"], 1e-9)
            worst_err, worst_conv, worst_ratio = max(worst_err, e), max(worst_conv, r["t_conv"]), max(worst_ratio, ratio)
            cases.append({"true_ms": d * 1e3, "configured_ms": f * d * 1e3, "estimate_ms": round(r["delay_end"] * 1e3, 3),
                          "converge_s": round(r["t_conv"], 2), "rmse_mm": round(r["rmse"] * 1e3, 3),
                          "known_rmse_mm": round(known["rmse"] * 1e3, 3)})
            print(f"  true {d * 1e3:5.0f} ms, configured {f * d * 1e3:5.0f} ms: estimate {r['delay_end'] * 1e3:7.2f} ms, "
                  f"within {TOL * 1e3:.0f} ms after {r['t_conv']:5.2f} s, position RMSE {r['rmse'] * 1e3:.3f} mm "
                  f"(true delay given: {known['rmse'] * 1e3:.3f} mm)", flush=True)
    return {"delay_est_abs_err_ms": round(worst_err * 1e3, 3), "delay_converge_s": round(worst_conv, 2),
            "delay_unknown_vs_known_ratio": round(worst_ratio, 3), "delay_cases": cases}


def main():
    from estimation import fly  # bench/estimation.py: the VICON figure-eight with the sensor records
    from quad_reference.trajectories import lissajous
    fig8 = lissajous((0.0, 0.0, -1.0), (1.2, 3.0, 0.0), (2.0, 1.0, 0.0), (0.0, 0.0, 0.0), 8.0, laps=4, t_ramp=2.0)
    print("flying the VICON figure-eight (36 s) ...", flush=True)
    cache = os.environ.get("QUAD_DELAY_FLIGHT_CACHE")
    if cache and os.path.exists(cache):
        import pickle
        with open(cache, "rb") as f:
            tv = pickle.load(f)
    else:
        tv = fly({"vision_profile": "vicon"}, fig8, 36.0)
        tv.pop("sim", None)
        if cache:
            import pickle
            with open(cache, "wb") as f:
                pickle.dump(tv, f)
    out = delay_metrics(tv)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
