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
  over the RMSE with the true delay given (estimation off), worst case;
* ``delay_crlb_ms``: the Cramer-Rao bound of the delay on this flight from the IMU's white noise alone
  (:func:`delay_bound`), and ``delay_ratio_at_crlb``: the ratio above that a delay error of exactly the
  bound implies (speed times error next to the known-delay RMSE). An estimator that only compares the IMU
  with the vision track cannot do much better than the bound (unbiased ones cannot beat it on
  average); a ratio target below ``delay_ratio_at_crlb`` is out of reach on that flight (longer,
  faster-turning flights and a quieter IMU lower it).

* ``delay_ratio_long_flight``: the same ratio over the last minute of a 4-minute VICON figure-eight
  (true delay 40 ms, the VICON latency of Table 8.1, configured 20 ms), where the estimator's evidence
  has added up over eight 30 s windows (``vision_delay.memory``), with ``delay_long_err_ms`` (the
  estimate's error at the end), ``delay_long_std_ms`` (its reported standard deviation) and
  ``delay_long_crlb_ms`` (the bound of that flight without forgetting). ``--no-long`` skips it.

* ``delay_yaw_follow_err_ms``: the estimate's error at the end of a 44 s figure-eight flown facing along
  its path (the heading follows the phase; true 40 ms, configured 20 ms), with
  ``delay_yaw_follow_ratio`` (the ratio over its second half): a yawing vehicle is where the gyro's
  misalignment tilts the frame G with the heading (``vision_delay.heading_terms``). ``--no-yaw`` skips it.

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


def _run(tv, d_true, delay_params, t_from=None):
    """Navigation on the flight's samples with vision stamped (and delivered) at capture + d_true; the
    position RMSE is over ``t >= t_from`` (default: the second half of the flight)."""
    nav = Navigation(None, {"position_observer": {"vision_delay": delay_params}}, "vicon")
    # the stack's start-up gyro calibration at rest (thesis §4.2.1), as bench/estimation.py gives its filters
    gcal = np.asarray(tv.get("gyro_cal", np.zeros(3)), dtype=float)
    pending = []
    t_est, d_est, err = [], [], []
    t_first = None
    T = tv["t"]
    t_half = T[0] + 0.5 * (T[-1] - T[0]) if t_from is None else t_from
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
    de = nav.position.delay_est
    return {"delay_end": float(d_est[-1]) if d_est.size else math.nan, "t_conv": t_conv - (t_first or 0.0),
            "rmse": rmse, "status": de.status(), "std_end": de.std}


def delay_bound(tv, window: float = 30.0, t_from: float = 0.0) -> dict:
    """Cramer-Rao bound of a time shift between the IMU and the vision track on this flight, IMU noise
    alone (a noise-free vision track, so the bound is optimistic): for a signal ``s(t)`` (here the
    specific force, whose derivative is the jerk) observed in white noise of variance ``sigma^2`` per
    sample, the information about a shift is ``sum_k |ds/dt(t_k)|^2 / sigma^2``; with the estimator's
    exponential forgetting (weights ``lam_k = exp(-(T - t_k) / window)``) the variance of the weighted
    fit is ``sum lam^2 |s'|^2 sigma^2 / (sum lam |s'|^2)^2``. ``sigma``: the white part of the recorded
    accelerometer minus the true specific force (first differences / sqrt 2, so that biases, scale
    errors and random walks do not count), per axis, the vibration included."""
    T = np.asarray(tv["t"])
    acc = np.asarray(tv["acc"])
    imu = {}
    for step in tv["meas"]:
        for m in step:
            if type(m) is ImuSample:
                imu[round(m.t * 1e6)] = m.accel
    idx = [k for k in range(T.size) if round(T[k] * 1e6) in imu]
    if len(idx) < 10:
        return {"delay_crlb_ms": math.nan}
    res = np.array([imu[round(T[k] * 1e6)] for k in idx]) - np.asarray(tv["f_b"])[idx]
    sig2 = float(np.mean(np.var(np.diff(res, axis=0), axis=0) / 2.0))      # per sample, mean over axes
    jerk = np.gradient(acc, T, axis=0)[idx]
    tk = T[idx]
    keep = tk >= t_from
    j2 = np.sum(jerk[keep] ** 2, axis=1)
    lam = np.exp(-(tk[keep][-1] - tk[keep]) / window)
    var = sig2 * float(np.sum(lam ** 2 * j2)) / max(float(np.sum(lam * j2)) ** 2, 1e-300)
    return {"delay_crlb_ms": math.sqrt(var) * 1e3, "imu_white_noise_mps2": math.sqrt(sig2),
            "jerk_rms_mps3": math.sqrt(float(np.mean(j2)))}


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
    # what the IMU's noise allows on this flight: the bound, and the ratio a delay error of that size
    # implies (position error ~ speed x delay error next to the known-delay RMSE, second half)
    bound = delay_bound(tv)
    T = np.asarray(tv["t"])
    half = T >= T[0] + 0.5 * (T[-1] - T[0])
    v_rms = math.sqrt(float(np.mean(np.sum(np.asarray(tv["v"])[half] ** 2, axis=1))))
    crlb = bound["delay_crlb_ms"] * 1e-3
    known_min = min(c["known_rmse_mm"] for c in cases) * 1e-3
    ratio_at_bound = math.sqrt(known_min ** 2 + (v_rms * crlb) ** 2) / max(known_min, 1e-12)
    print(f"  bound (IMU noise {bound.get('imu_white_noise_mps2', math.nan):.3f} m/s^2 per sample, jerk rms "
          f"{bound.get('jerk_rms_mps3', math.nan):.2f} m/s^3): {crlb * 1e3:.3f} ms; at speed rms {v_rms:.2f} m/s "
          f"that is a ratio of {ratio_at_bound:.3f} next to the known-delay RMSE", flush=True)
    return {"delay_est_abs_err_ms": round(worst_err * 1e3, 3), "delay_converge_s": round(worst_conv, 2),
            "delay_unknown_vs_known_ratio": round(worst_ratio, 3),
            "delay_crlb_ms": round(crlb * 1e3, 3), "delay_ratio_at_crlb": round(ratio_at_bound, 3),
            "delay_cases": cases}


LONG_S, LONG_TAIL_S, LONG_TRUE, LONG_CONFIGURED = 240.0, 60.0, 0.04, 0.02


def _estimated_vs_known(tv, t_from=None) -> tuple:
    """(run with the delay estimated from LONG_CONFIGURED, run with LONG_TRUE given, RMSE ratio)."""
    known = _run(tv, LONG_TRUE, {"initial": LONG_TRUE, "enabled": False}, t_from=t_from)
    r = _run(tv, LONG_TRUE, {"initial": LONG_CONFIGURED, "apply": True}, t_from=t_from)
    return r, known, r["rmse"] / max(known["rmse"], 1e-9)


def long_flight_metrics(tv) -> dict:
    """The ratio over the last ``LONG_TAIL_S`` of a long flight ``tv``: the estimator's evidence adds up
    over its windows (``vision_delay.memory``), so its error keeps falling with the flight time."""
    T = np.asarray(tv["t"])
    r, known, ratio = _estimated_vs_known(tv, t_from=T[-1] - LONG_TAIL_S)
    bound = delay_bound(tv, window=600.0)
    print(f"  {T[-1] - T[0]:.0f} s flight, true {LONG_TRUE * 1e3:.0f} ms, configured {LONG_CONFIGURED * 1e3:.0f} ms: "
          f"estimate {r['delay_end'] * 1e3:.3f} ms (std {r['std_end'] * 1e3:.3f} ms, bound "
          f"{bound['delay_crlb_ms']:.3f} ms), last {LONG_TAIL_S:.0f} s position RMSE {r['rmse'] * 1e3:.3f} mm "
          f"(true delay given: {known['rmse'] * 1e3:.3f} mm), ratio {ratio:.3f}", flush=True)
    return {"delay_ratio_long_flight": round(ratio, 3),
            "delay_long_err_ms": round(abs(r["delay_end"] - LONG_TRUE) * 1e3, 3),
            "delay_long_std_ms": round(r["std_end"] * 1e3, 3) if math.isfinite(r["std_end"]) else None,
            "delay_long_crlb_ms": round(bound["delay_crlb_ms"], 3), "long_flight_s": LONG_S,
            "long_rmse_mm": round(r["rmse"] * 1e3, 3), "long_known_rmse_mm": round(known["rmse"] * 1e3, 3)}


def yaw_follow_metrics(tv) -> dict:
    """The estimate on a flight whose heading follows its path (``tv``), true 40 ms, configured 20 ms."""
    r, known, ratio = _estimated_vs_known(tv)
    print(f"  figure-eight facing along its path: estimate {r['delay_end'] * 1e3:.3f} ms (std {r['std_end'] * 1e3:.3f} ms), "
          f"position RMSE {r['rmse'] * 1e3:.3f} mm (true delay given: {known['rmse'] * 1e3:.3f} mm), ratio {ratio:.3f}",
          flush=True)
    return {"delay_yaw_follow_err_ms": round(abs(r["delay_end"] - LONG_TRUE) * 1e3, 3),
            "delay_yaw_follow_ratio": round(ratio, 3)}


#: the bench's figure-eight: centre, amplitudes, multipliers, phases (NED, m), period 8 s, 2 s ramps
FIG8 = ((0.0, 0.0, -1.0), (1.2, 3.0, 0.0), (2.0, 1.0, 0.0), (0.0, 0.0, 0.0))
FIG8_PERIOD = 8.0


def _fig8(laps, yaw_follow=False):
    """The figure-eight for ``laps`` laps; ``yaw_follow``: the heading follows the phase (facing along the
    path, 5 laps + ramp)."""
    from quad_reference.trajectories import HarmonicTrajectory, lissajous
    if yaw_follow:
        return HarmonicTrajectory(*FIG8, 2.0 * math.pi / FIG8_PERIOD, FIG8_PERIOD * laps + 2.0, 2.0, 0.0, True)
    return lissajous(*FIG8, FIG8_PERIOD, laps=laps, t_ramp=2.0)


def main():
    import argparse
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--no-long", action="store_true", help="skip the 4-minute flight")
    ap.add_argument("--no-yaw", action="store_true", help="skip the figure-eight facing along its path")
    a = ap.parse_args()
    from estimation import fly  # bench/estimation.py: the VICON figure-eight with the sensor records
    fig8 = _fig8(4)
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
    if not a.no_yaw:
        print("flying the VICON figure-eight facing along its path (44 s) ...", flush=True)
        ty = fly({"vision_profile": "vicon"}, _fig8(5, yaw_follow=True), 44.0)
        ty.pop("sim", None)
        out.update(yaw_follow_metrics(ty))
    if not a.no_long:
        print(f"flying the VICON figure-eight for {LONG_S:.0f} s ...", flush=True)
        tl = fly({"vision_profile": "vicon"}, _fig8(int(LONG_S / FIG8_PERIOD)), LONG_S)
        tl.pop("sim", None)
        out.update(long_flight_metrics(tl))
    print(json.dumps(out))


if __name__ == "__main__":
    main()
