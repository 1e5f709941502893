#!/usr/bin/env python3
"""Closed-loop tracking benchmark of the default flight controller (design b2 + L1) on the flight core.

Every run is ``quad_bringup.sim_loop.fly``: the plant (quad_sim, the simulator node's sensor models and
delays, VICON profile) and the flight stack (``quad_bringup.flight_stack.FlightStack``: navigation =
AHRS ESKF + delayed-vision position observer with their start-up calibration at rest, reference
generator with the 4th-order model, b2 RD3 position loop, supervisor + RD1 rate loop + L1 + allocation,
all as ``./quad fly`` configures the nodes) in one process at 1 kHz (the thesis's T_s = 1 ms). Each run
arms on the ground, takes off to 1.5 m, flies the scenario's trajectory (built on the hover point) and
lands; the bench builds no controller, estimator or reference pieces of its own. Stack options here: the
reference model's limits ``REF_PARAMS`` (wide enough for the fast figure-eight, tilt up to ~56 deg), the
observer gain set (``--observer-gains``), the plant's capture volume widened to cover the fast
figure-eight (``SIM_BASE``, a simulation choice).

Scenarios: hover, figure-eight 3 m/s peak, figure-eight 8 m/s peak, figure-eight 3 m/s in 3 m/s mean
wind with turbulence and two 1-cosine gusts, circle with a 180 g mass attached under the arm tip of
rotor 2 (roll disturbance) and cut off (thesis §7.3), with L1 on and off.

Tracking error = |r_true - r_ref| over the mission window (trajectory + 2 s), r_ref the reference-model
output (what the controller is asked to track); the error against the raw trajectory is printed too.

limits_exceeded: any rotor command outside [0, 1], commanded p or q beyond the position design's rate
limit, thrust command outside [T_min, T_max] or a true body rate beyond the gyro range.

Last line: one JSON object with hover_rms_m, fig8_rmse_m, fig8_fast_rmse_m, wind_rmse_m,
armmass_l1_ratio, l1_settle_s, rotor_nan, limits_exceeded, rate_step_us, position_step_us, and from
bench/gusts.py gust_sigma{1,2,3}_rmse_m, gust_saturation_pct, fig8_12mps_rmse_m (+ extras).
``rate_step_us`` = median time of ``InnerLoop.step``, ``position_step_us`` = of ``OuterLoop.step``
(reference model + position design, 500 Hz).

    .venv/bin/python bench/tracking.py [--quick] [--seed N] [--hover-seeds 1,2,3]
                                       [--observer-gains profile|table|sampled]

Position observer (VICON profile): the profile's gains (the Kalman design (8.7) on the sampled noise
PSDs, ``observer_gains.sampled_design``); ``--observer-gains table`` flies Table 8.2's [7.8 30.3 1].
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
for _p in ("quad_common", "quad_sim", "quad_reference", "quad_control", "quad_estimation", "quad_bringup"):
    _d = os.path.join(_ROOT, "src", _p)
    if _d not in sys.path:
        sys.path.insert(0, _d)

import numpy as np  # noqa: E402

from quad_bringup.sim_loop import Event, fly  # noqa: E402
from quad_common.vehicle import VehicleParams  # noqa: E402
from quad_reference.trajectories import StepCommand, circle, figure_eight  # noqa: E402

VP = VehicleParams()
POS_PARAMS: dict = {}
GAIN_PARAMS: dict = {}
OBS_PARAMS: dict = {}
ALTITUDE = 1.5
SIM_BASE = {"vicon_volume": [40.0, 40.0, 10.0], "vision_volume_center": [0.0, 0.0]}
# reference-model limits wide enough for the fast figure-eight (tilt up to ~56 deg)
REF_PARAMS = {"omega": 6.0, "v_max_xy": 10.0, "a_max_xy": 18.0, "j_max_xy": 80.0, "s_max_xy": 600.0,
              "tilt_max_deg": 65.0, "thrust_margin": 0.05, "speed_max": 12.0}


def _overrides() -> dict:
    ov = {"reference_model": dict(REF_PARAMS)}
    if OBS_PARAMS:
        ov["position_observer"] = {"observer": dict(OBS_PARAMS)}
    if GAIN_PARAMS or POS_PARAMS:
        ov["position_controller"] = {"gains": dict(GAIN_PARAMS), "position": dict(POS_PARAMS)}
        ov["rate_controller"] = {"gains": dict(GAIN_PARAMS)}
    return ov


def _instrument(timing: dict):
    """on_start hook: time InnerLoop.step / OuterLoop.step and probe the L1 term, commands and true rates."""
    perf = time.perf_counter_ns

    def on_start(loop):
        st = loop.stack
        inner_step, outer_step = st.inner.step, st.outer.step

        def timed_inner(imu):
            t0 = perf()
            out = inner_step(imu)
            timing["rate"].append(perf() - t0)
            return out

        def timed_outer(*a, **k):
            t0 = perf()
            out = outer_step(*a, **k)
            timing["pos"].append(perf() - t0)
            return out
        st.inner.step, st.outer.step = timed_inner, timed_outer

        def probe(lp):
            c = lp.stack.cmd
            ad = lp.stack.inner.ctrl.l1.adaptive
            w = lp.sim._dyn.s
            rates = (c.rates[0], c.rates[1], c.thrust) if c is not None else (0.0, 0.0, VP.hover_thrust)
            return (*ad, *rates, max(abs(w[10]), abs(w[11]), abs(w[12])))
        loop.probe = probe
    return on_start


def run(name, traj_factory, seed, sim_params=None, l1_on=True, events=(), record_every=10):
    """One flight of the scenario (take-off, ``traj_factory(hover_ned)``, landing); returns a metrics dict."""
    timing = {"rate": [], "pos": []}
    built = {}

    def make(hover):
        built["traj"] = traj_factory(hover)
        return built["traj"]
    res = fly(trajectory=make, sensors="vicon", design="b2", l1=l1_on, seed=seed, altitude=ALTITUDE,
              events=events, sim_params=dict(SIM_BASE, **(sim_params or {})), overrides=_overrides(),
              record_every=record_every, on_start=_instrument(timing))
    m = res.metrics
    if m["crashed"] or m["rmse_m"] is None:
        raise RuntimeError(f"{name}: {m['cause'] or 'no mission flown'}")
    t0, t1 = res.mission_window
    sel = (res.t >= t0) & (res.t <= t1)
    traj = built["traj"]
    r_traj = np.array([traj.sample(min(t - t0, traj.duration)).r for t in res.t[sel]])
    e_traj = np.linalg.norm(res.r[sel] - r_traj, axis=1)
    x = res.extra[sel]
    rate_lim = math.radians(300.0) + 1e-9
    limits = {"rotor_cmd": bool(np.any(res.n < 0.0) or np.any(res.n > 1.0)),
              "rate_cmd": bool(np.any(np.abs(x[:, 3:5]) > rate_lim)),
              "thrust_cmd": bool(np.any(x[:, 5] < VP.thrust_min - 1e-9) or np.any(x[:, 5] > VP.thrust_max + 1e-9)),
              "gyro_range": bool(np.any(x[:, 6] > math.radians(VP.gyro_range_dps)))}
    err = np.linalg.norm(res.r[sel] - res.r_ref[sel], axis=1)
    return {"name": name, "rmse": m["rmse_m"], "max": m["max_err_m"],
            "rmse_traj": float(math.sqrt(np.mean(e_traj ** 2))) if len(e_traj) else None,
            "rotor_nan": m["rotor_nan"], "limits": limits, "t_pos_ns": timing["pos"], "t_rate_ns": timing["rate"],
            "adaptive": x[:, 0:3], "err": err, "t_rel": res.t[sel] - t0, "dt": float(np.median(np.diff(res.t))),
            "traj": traj}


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
    ap.add_argument("--quick", action="store_true", help="shorter runs (one lap)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--observer-gains", choices=("profile", "table", "sampled"), default="profile",
                    help="position observer gain set (default: the VICON profile's, see observer_gains)")
    ap.add_argument("--hover-seeds", default="1,2,3",
                    help="seeds of the extra hover runs reported as hover_rms_m_by_seed (the hover residual is "
                         "sensor noise, so its spread over seeds matters); '' for none")
    ap.add_argument("--no-gusts", action="store_true", help="skip the turbulence / 12 m/s cases of bench/gusts.py")
    a = ap.parse_args(argv)
    if a.observer_gains != "profile":
        OBS_PARAMS["gains"] = a.observer_gains
    laps = 1 if a.quick else 2
    wall0 = time.time()
    print(f"b2 tracking benchmark on the flight core (quad_bringup.sim_loop.fly), navigation: estimators "
          f"(AHRS ESKF + position observer, VICON), seed {a.seed}")
    results = {}

    # ---- hover (VICON profile); the estimators converge on the ground before arming
    hover_T = 10.0 if a.quick else 15.0

    def hover(h):
        return StepCommand(h, h, 0.0, duration=hover_T)
    results["hover"] = run("hover", hover, a.seed)
    hover_by_seed = {}
    for sd in [int(x) for x in a.hover_seeds.split(",") if x.strip()]:
        hover_by_seed[str(sd)] = (results["hover"]["rmse"] if sd == a.seed else run("hover", hover, sd)["rmse"])

    # ---- figure-eight 3 m/s peak: size 4 x 2 m, peak speed w sqrt(sx^2/4 + sy^2)
    w3 = 3.0 / math.sqrt(4.0 + 4.0)
    results["fig8"] = run("fig8 3 m/s", lambda h: figure_eight(h, 4.0, 2.0, 2.0 * math.pi / w3, laps=laps, t_ramp=2.0),
                          a.seed)
    # ---- figure-eight 8 m/s peak: size 10 x 5 m
    w8 = 8.0 / math.sqrt(25.0 + 25.0)
    results["fig8_fast"] = run("fig8 8 m/s",
                               lambda h: figure_eight(h, 10.0, 5.0, 2.0 * math.pi / w8, laps=laps, t_ramp=2.5), a.seed)
    # ---- wind: 3 m/s mean from the north-east + turbulence (from take-off on) + two gusts during the figure-eight
    wind = {"wind_mean": [3.0 / math.sqrt(2), 3.0 / math.sqrt(2), 0.0], "turbulence_sigma": [0.5, 0.5, 0.25]}
    gusts = [Event(4.0, "wind", {"gust": [0.0, 2.0, 0.0], "gust_duration_s": 1.0}),
             Event(8.0, "wind", {"gust": [2.0, 0.0, 0.5], "gust_duration_s": 1.5})]
    results["wind"] = run("fig8 3 m/s + wind",
                          lambda h: figure_eight(h, 4.0, 2.0, 2.0 * math.pi / w3, laps=laps, t_ramp=2.0), a.seed,
                          sim_params=wind, events=gusts)
    # ---- 180 g at the arm tip under rotor 2 (roll), during a circle, L1 on / off
    t_att, t_rel = 3.0, (6.0 if a.quick else 8.0)
    T_mass = t_rel + (2.5 if a.quick else 4.0)
    mass_ev = [Event(t_att, "attach_mass", {"mass_kg": 0.18, "rotor": 2}), Event(t_rel, "release_mass")]

    def circ(h):
        c = circle(h - np.array([0.0, 1.5, 0.0]), 1.5, 2.0, laps=10, t_ramp=1.5, start_angle=0.5 * math.pi)
        c.duration = T_mass                    # circling until T_mass (the analysis below ends there)
        return c
    on = run("armmass L1 on", circ, a.seed, l1_on=True, events=mass_ev, record_every=1)
    off = run("armmass L1 off", circ, a.seed, l1_on=False, events=mass_ev, record_every=1)
    results["armmass_on"], results["armmass_off"] = on, off
    dt = on["dt"]
    for r in (on, off):                        # the circle from the attachment to T_mass
        keep = r["t_rel"] <= T_mass
        r["err_mass"] = r["err"][keep & (r["t_rel"] >= t_att)]
        r["adaptive"] = r["adaptive"][keep]
    rm_on = float(math.sqrt(np.mean(on["err_mass"] ** 2)))
    rm_off = float(math.sqrt(np.mean(off["err_mass"] ** 2)))
    ad = on["adaptive"]
    i_rel = int(np.searchsorted(on["t_rel"], t_rel))
    axis = int(np.argmax(np.abs(ad[i_rel - 1])))
    settle = settle_time(ad[:, axis], i_rel, dt)
    est_attached = ad[i_rel - 200:i_rel, :].mean(axis=0)
    f8, f8f = results["fig8"]["traj"], results["fig8_fast"]["traj"]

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
    from quad_estimation.position_observer import PositionObserver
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
        "navigation": "estimators",
        "observer_gains": obs_k,
        "fig8_rmse_traj_m": round(results["fig8"]["rmse_traj"], 5),
        "fig8_fast_rmse_traj_m": round(results["fig8_fast"]["rmse_traj"], 5),
    }
    if not a.no_gusts:   # turbulence sigma 1-3 m/s and the 12 m/s figure-eight (bench/gusts.py)
        import gusts
        gk = gusts.tracking_keys(a.seed, a.quick)
        for k, d in gk["gust_detail"].items():
            print(f"{k:<12} RMSE {d['rmse']} m (vs trajectory {d['rmse_traj']} m), rotors at a limit "
                  f"{d['saturation_pct']} %, exception {d['exception']}")
        out.update(gk)
    print(json.dumps(out))
    return out


if __name__ == "__main__":
    main()
