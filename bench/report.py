#!/usr/bin/env python3
"""Render docs/results.md (and the README's results table) from the saved benchmark results.

``./quad bench NAME`` saves the bench's last-line JSON, with the command line, the date and the
machine, to ``bench/out/NAME.json``; ``./quad bench report`` (this script, standard library only)
turns every such file into one section of ``docs/results.md``: the command, the date, the machine
(cores, CPU model, load average), every figure with its target and whether it is met, and the
plots the bench wrote to ``bench/out/NAME/``. The targets are the table ``TARGETS`` below, one
place for all of them. The README's results table (between ``<!-- results:start -->`` and
``<!-- results:end -->``) is rewritten from ``HEADLINE`` with the same values and links into
``docs/results.md``, so neither can drift from what was measured.

    python3 bench/report.py [--out docs/results.md] [--readme README.md] [--check]

``--check`` writes nothing and exits 1 when either file differs from what the results give.
"""
from __future__ import annotations

import argparse
import json
import math
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BENCH_OUT = ROOT / "bench" / "out"
RESULTS = ROOT / "docs" / "results.md"
README = ROOT / "README.md"

# title, what the bench measures (one line)
BENCHES: dict[str, tuple[str, str]] = {
    "tracking": ("Default controller", "design b2 + RD1 rate loop + L1 + allocation on our simulator, "
                 "AHRS and delayed-vision observer in the loop (VICON profile)"),
    "peer_rotorpy": ("Against rotorpy's SE3 controller", "our default stack and rotorpy's SE3Control, both "
                     "in rotorpy's Multirotor (Hummingbird, rotor drag on), same trajectories, wind and trimmed start"),
    "estimation": ("Estimation", "AHRS, position observer and EKF against the truth and against the PyPI "
                   "`ahrs` filters on the same recorded sensor data"),
    "thesis": ("The thesis's results re-measured", "every reproduction target R-nn of docs/thesis.md"),
    "reference": ("Reference model", "4th-order reference model on the Fig. 6.12 case, the 2nd-order "
                  "models of Figs. 6.9-6.10, cost per step"),
    "robustness": ("Robustness", "fuzzed inputs, every parameter's range, faults in flight, the MAVLink "
                   "link, the soak"),
    "ros_loop": ("Running stack", "the ROS stack measured by the simulator: IMU to rotor command, rate, "
                 "CPU, lockstep speed, per process layout"),
    "mavlink": ("MAVLink bridge", "round trip through the bridge and the rate loop, IMU throughput"),
    "dds_cost": ("Cost of a DDS message", "CPU per publication and delivery through rclpy and Fast DDS"),
    "margins": ("Stability margins", "linearised loops of every vehicle, checked against a closed-loop "
                "delay sweep"),
    "campaign": ("Monte-Carlo campaign", "dispersed flights on Dask, tails of the tracking error"),
    "vision_delay": ("Online vision delay", "the navigation core on the 36 s VICON figure-eight, true delays "
                     "20-200 ms, the configured value 50 % off; the Cramer-Rao bound from the IMU's noise; a "
                     "4-minute figure-eight, over which the estimator's evidence adds up; a figure-eight flown facing along "
                     "its path"),
    "sim": ("Simulator", "plant against rotorpy, speed, hover trim"),
    "campaign_delay": ("Online vision delay over a campaign", "dispersed lab flights with the VICON fixes stamped "
                       "at arrival, the latency (20-120 ms) unknown and configured at 40 ms: the same draws flown with "
                       "the delay estimated, with the configured 40 ms, with the true delay"),
}

# bench -> [(figure key, label, target)]; key "a.b" is a nested value; target: "<= x", ">= x",
# "< x", "> x", "== true|false", "in [a, b]", or None (reported, no target)
TARGETS: dict[str, list[tuple[str, str, str | None]]] = {
    "tracking": [
        ("hover_rms_m", "hover RMS position error (m)", "<= 0.005"),
        ("fig8_rmse_m", "figure-eight 3 m/s peak, RMSE (m)", "<= 0.05"),
        ("fig8_fast_rmse_m", "figure-eight 8 m/s peak, RMSE (m)", "<= 0.25"),
        ("wind_rmse_m", "figure-eight 3 m/s in 3 m/s wind + gusts, RMSE (m)", "<= 0.10"),
        ("fig8_12mps_rmse_m", "figure-eight 12 m/s, RMSE (m)", "< 0.06"),
        ("gust_sigma2_rmse_m", "turbulence sigma 2 m/s, RMSE (m)", None),
        ("gust_sigma3_rmse_m", "turbulence sigma 3 m/s, RMSE (m)", None),
        ("gust_saturation_pct", "turbulence: time in allocation saturation (%)", "< 2"),
        ("armmass_l1_ratio", "180 g at an arm tip: RMSE L1 on / off", "<= 0.5"),
        ("l1_settle_s", "L1 estimate settles after the mass is cut (s)", "<= 0.5"),
        ("rotor_nan", "rotor command NaN", "== false"),
        ("limits_exceeded", "rotor limits exceeded", "== false"),
        ("rate_step_us", "rate loop step (+L1 + allocation), median (us)", "<= 60"),
        ("position_step_us", "position loop step, median (us)", "<= 120"),
    ],
    "peer_rotorpy": [
        ("ratio_nominal_max", "RMSE ours / SE3, worst nominal case", "<= 0.5"),
        ("ratio_wind_max", "RMSE ours / SE3, worst case in wind", "<= 0.35"),
        ("ratio_gust_max", "RMSE ours / SE3, worst case in turbulence", "<= 0.3"),
        ("ours_us_per_step", "our controller per step (us)", None),
        ("se3_us_per_step", "SE3Control.update per step (us)", None),
    ],
    "estimation": [
        ("ahrs_att_rmse_deg", "AHRS attitude RMSE (deg)", "<= 0.5"),
        ("ahrs_vs_madgwick_ratio", "AHRS RMSE / Madgwick", "<= 0.7"),
        ("ahrs_vs_calibrated_madgwick_ratio", "AHRS RMSE / fairly calibrated Madgwick", "<= 0.5"),
        ("obs_vicon_pos_rmse_mm", "position observer, VICON: position RMSE (mm)", "<= 3"),
        ("obs_vicon_vel_rmse_mps", "position observer, VICON: velocity RMSE (m/s)", "<= 0.03"),
        ("obs_webcam_pos_rmse_mm", "position observer, webcam: position RMSE (mm)", "<= 30"),
        ("obs_delay_comp_ratio", "delay compensation: RMSE with / without", "<= 0.3"),
        ("obs_table82_max_rel_err", "designed observer gains vs Table 8.2, largest relative error", "<= 0.02"),
        ("ekf_gps_pos_rmse_m", "EKF with GPS, baro, magnetometer: position RMSE (m)", "<= 1.5"),
        ("ekf_att_rmse_deg", "EKF attitude RMSE (deg)", "<= 1.0"),
        ("ekf_outage_att_jump_deg", "attitude change within 1 s after a 10 s GPS outage (deg)", "<= 1.0"),
        ("ahrs_us_ratio_vs_madgwick", "AHRS time per call / Madgwick", "<= 1"),
        ("inflight_start_pos_err_m", "in-flight start: position error 2 s after the first fix (m)", "<= 0.05"),
        ("inflight_start_att_err_deg", "in-flight start: attitude error (deg)", "<= 1"),
        ("inflight_reinit_lock_s", "0.5 s IMU gap in a 4 m/s circle: lock regained (s)", "<= 1"),
        ("node_vs_core_obs_ratio", "observer as the node runs it / core", "<= 1.1"),
        ("delay_est_abs_err_ms", "vision delay estimate, largest error (ms)", "<= 3"),
        ("delay_converge_s", "vision delay estimate converges (s)", "<= 10"),
        ("delay_unknown_vs_known_ratio", "RMSE with estimated / with true delay", "<= 1.1"),
    ],
    "reference": [
        ("fig612_limits_ok", "Fig. 6.12 case: every limit kept", "== true"),
        ("fig612_max_abs.v", "Fig. 6.12 case: largest speed (m/s), limit 10", "<= 10"),
        ("fig612_max_abs.a", "Fig. 6.12 case: largest acceleration (m/s^2), limit 15", "<= 15"),
        ("fig612_max_abs.j", "Fig. 6.12 case: largest jerk (m/s^3), limit 60", "<= 60"),
        ("fig612_max_abs.s", "Fig. 6.12 case: largest snap (m/s^4), limit 400", "<= 400"),
        ("consistency_max_err_m", "integrated snap vs position (m)", "<= 1e-6"),
        ("naive_t_saturation_s", "naive 2nd-order model goes inconsistent at (s), thesis 1.05", None),
        ("us_per_step", "time per step with all nonlinear limits (us)", "<= 50"),
    ],
    "sim": [
        ("max_pos_err_vs_rotorpy_m", "open-loop position error vs rotorpy (m)", "<= 0.01"),
        ("speedup_vs_rotorpy", "speed-up vs rotorpy's step loop", ">= 10"),
        ("rtf_1khz", "real-time factor at 1 kHz with every sensor, drag, wind", ">= 10"),
        ("hover_trim_err_pct", "hover trim error vs analytic (%)", "< 0.1"),
    ],
    "ros_loop": [
        (f"{p}{k}", f"{lay}: {lab}", t)
        for p, lay in (("", "separate processes"), ("composed.", "composed"),
                       ("composed_with_sim.", "whole stack in one process"))
        for k, lab, t in (("realtime_flying", "flying through the real-time window", "== true"),
                          ("rate_loop_hz", "rate-loop answers per second (Hz)", ">= 995"),
                          ("imu_to_rotor_p50_ms", "IMU to rotor command p50 (ms)", "<= 0.5"),
                          ("imu_to_rotor_p99_ms", "IMU to rotor command p99 (ms)", "<= 2.0"),
                          ("cpu_cores", "CPU of the stack, real time (cores)", "<= 1.2"),
                          ("lockstep_rtf", "lockstep real-time factor", ">= 2"),
                          ("lockstep_cpu_s_per_sim_s", "lockstep CPU s per simulated s", None))
    ],
    "mavlink": [
        ("imu_msgs_per_s", "HIGHRES_IMU sustained (messages/s)", ">= 1000"),
        ("roundtrip_p50_ms", "round trip p50 (ms)", "<= 1.5"),
        ("roundtrip_p99_ms", "round trip p99 (ms)", "<= 5"),
        ("vehicle_fly_ardupilot_rmse_m", "emulated ArduPilot: circle RMSE (m)", "<= 0.05"),
        ("vehicle_fly_px4_rmse_m", "emulated PX4: circle RMSE (m)", "<= 0.05"),
        ("manual_steps", "manual steps to fly a real autopilot", "== 0"),
    ],
    "dds_cost": [
        ("pub_us_per_msg", "publication (us per message)", None),
        ("sub_us_per_msg", "delivery (us per message)", None),
        ("intra_us_per_msg", "intra-process delivery (us per message)", None),
        ("stack_floor_cores", "messaging alone at the stack's traffic (cores)", None),
    ],
    "vision_delay": [
        ("delay_est_abs_err_ms", "vision delay estimate, largest error (ms)", "<= 3"),
        ("delay_converge_s", "vision delay estimate converges (s)", "<= 10"),
        ("delay_unknown_vs_known_ratio", "RMSE with estimated / with true delay", "<= 1.1"),
        ("delay_crlb_ms", "Cramer-Rao bound of the delay, IMU noise alone (ms)", None),
        ("delay_ratio_at_crlb", "the RMSE ratio a delay error at the bound implies", None),
        ("delay_ratio_long_flight", "RMSE with estimated / with true delay, last minute of a 4-minute flight",
         "<= 1.1"),
        ("delay_long_err_ms", "4-minute flight: delay estimate error at the end (ms)", None),
        ("delay_long_crlb_ms", "4-minute flight: Cramer-Rao bound of the delay (ms)", None),
        ("delay_yaw_follow_err_ms", "figure-eight facing along its path: delay estimate error (ms)", "<= 3"),
        ("delay_yaw_follow_ratio", "figure-eight facing along its path: RMSE estimated / true delay", None),
    ],
    "margins": [
        ("min_phase_margin_deg", "smallest phase margin, every loop of every vehicle (deg)", ">= 45"),
        ("min_gain_margin_db", "smallest gain margin (dB)", ">= 6"),
        ("model_vs_sim_delay_margin_ratio", "delay margin: model / closed-loop simulation", "in [0.8, 1.25]"),
    ],
    "campaign": [
        ("runs", "flights", None),
        ("failures", "failed flights", None),
        ("failure_rate", "failure rate", None),
        ("rmse_p50_m", "tracking RMSE p50 (m)", None),
        ("rmse_p95_m", "tracking RMSE p95 (m)", None),
        ("rmse_p99_m", "tracking RMSE p99 (m)", None),
        ("flights_per_core_minute", "flights per core-minute", None),
        ("sim_rtf_per_core", "simulated s per CPU s, estimation in the loop", ">= 8"),
        ("worst_replay_matches", "replaying the worst run reproduces it", "== true"),
    ],
    "campaign_delay": [
        ("runs", "flights per variant", None),
        ("delay_err_p50_ms", "delay fused at the end, error p50 (ms)", None),
        ("delay_err_p95_ms", "delay fused at the end, error p95 (ms)", "<= 3"),
        ("delay_err_max_ms", "delay fused at the end, largest error (ms)", None),
        ("delay_in_use_share", "flights that ended with the estimate fused", None),
        ("estimated_rmse_p50_mm", "delay estimated: tracking RMSE p50 (mm)", None),
        ("configured_rmse_p50_mm", "configured 40 ms: tracking RMSE p50 (mm)", None),
        ("known_rmse_p50_mm", "true delay given: tracking RMSE p50 (mm)", None),
        ("estimated_vs_known_paired_p50", "RMSE estimated / true delay, same draw, p50", None),
        ("configured_vs_known_paired_p50", "RMSE configured / true delay, same draw, p50", None),
        ("estimated_failure_rate", "delay estimated: failure rate", None),
        ("configured_failure_rate", "configured 40 ms: failure rate", None),
    ],
    "robustness": [
        ("node_crashes", "node crashes under fuzzing", "== 0"),
        ("nan_outputs", "NaN or out-of-range outputs", "== 0"),
        ("vision_dropout_max_err_m", "2 s vision dropout on a 1 m/s circle: largest error (m)", "<= 0.3"),
        ("vision_recovery_jump_m", "jump when vision returns (m)", "<= 0.05"),
        ("gps_recovery_att_jump_deg", "attitude jump after a 10 s GPS outage (deg)", None),
        ("node_restart_survived", "every node killed mid-flight survived", "== true"),
        ("soak_rss_growth_pct", "soak: memory growth (%)", "< 5"),
    ],
    "thesis": [],
}
PLOT_DIRS = {"peer_rotorpy": ["peer_rotorpy", "peer"]}

# the README's results table: (bench, figure key, short label)
HEADLINE: list[tuple[str, str, str]] = [
    ("tracking", "hover_rms_m", "hover, RMS position error (m)"),
    ("tracking", "fig8_rmse_m", "figure-eight at 3 m/s, RMSE (m)"),
    ("tracking", "fig8_fast_rmse_m", "figure-eight at 8 m/s, RMSE (m)"),
    ("tracking", "wind_rmse_m", "figure-eight in wind and gusts, RMSE (m)"),
    ("tracking", "armmass_l1_ratio", "180 g at an arm tip, RMSE with / without L1"),
    ("peer_rotorpy", "ratio_nominal_max", "ours / rotorpy SE3, worst nominal case"),
    ("peer_rotorpy", "ratio_wind_max", "ours / rotorpy SE3, worst case in wind"),
    ("peer_rotorpy", "ratio_gust_max", "ours / rotorpy SE3 at its best gain, worst case in turbulence"),
    ("tracking", "fig8_12mps_rmse_m", "figure-eight at 12 m/s, RMSE (m)"),
    ("estimation", "ahrs_att_rmse_deg", "AHRS attitude RMSE (deg)"),
    ("estimation", "obs_vicon_pos_rmse_mm", "position observer with VICON, RMSE (mm)"),
    ("estimation", "obs_webcam_pos_rmse_mm", "position observer with a webcam, RMSE (mm)"),
    ("estimation", "ekf_gps_pos_rmse_m", "EKF with GPS, position RMSE (m)"),
    ("reference", "fig612_limits_ok", "reference model keeps every limit (Fig. 6.12)"),
    ("sim", "rtf_1khz", "simulator real-time factor at 1 kHz"),
    ("ros_loop", "composed_with_sim.imu_to_rotor_p50_ms", "whole stack in one process: IMU to rotor p50 (ms)"),
    ("ros_loop", "composed_with_sim.lockstep_rtf", "whole stack in one process: lockstep real-time factor"),
    ("mavlink", "roundtrip_p50_ms", "MAVLink round trip p50 (ms)"),
    ("margins", "min_phase_margin_deg", "smallest phase margin (deg)"),
    ("campaign", "rmse_p95_m", "Monte-Carlo campaign: RMSE p95 (m)"),
    ("campaign", "sim_rtf_per_core", "Monte-Carlo campaign: simulated s per CPU s, estimation in the loop"),
    ("vision_delay", "delay_est_abs_err_ms", "online vision delay: largest error of the estimate (ms)"),
    ("vision_delay", "delay_unknown_vs_known_ratio", "online vision delay: RMSE estimated / true delay, 36 s flight"),
    ("vision_delay", "delay_ratio_long_flight", "online vision delay: the same over the last minute of 4 minutes"),
    ("vision_delay", "delay_yaw_follow_err_ms", "online vision delay: error on a figure-eight facing along its path (ms)"),
    ("campaign_delay", "delay_err_p95_ms", "online vision delay over 60 dispersed flights: error p95 (ms)"),
    ("thesis", "holds", "thesis results reproduced"),
]

UNMEASURED = "not measured yet"
OPS = {"<=": lambda a, b: a <= b, ">=": lambda a, b: a >= b, "<": lambda a, b: a < b,
       ">": lambda a, b: a > b}


def get(d, key: str):
    for part in key.split("."):
        if not isinstance(d, dict) or part not in d:
            return None
        d = d[part]
    return d


def fmt(v) -> str:
    """One display form for every value (README and results.md use the same)."""
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            return str(v)
        if v == 0:
            return "0"
        if abs(v) >= 1e5 or abs(v) < 1e-3:
            return f"{v:.2e}"
        return f"{v:.4g}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(fmt(x) for x in v) + "]"
    if isinstance(v, str):
        return v.replace("|", "/").replace("\n", " ")
    return json.dumps(v, default=str)[:120]


def verdict(v, target: str | None) -> str:
    """'met', 'missed' or '' (no target, or nothing measured)."""
    if target is None or v is None:
        return ""
    t = target.strip()
    try:
        if t.startswith("=="):
            want = t[2:].strip()
            if want in ("true", "false"):
                return "met" if bool(v) == (want == "true") else "missed"
            return "met" if float(v) == float(want) else "missed"
        if t.startswith("in"):
            lo, hi = (float(x) for x in t[2:].strip(" []").split(","))
            return "met" if lo <= float(v) <= hi else "missed"
        for op in ("<=", ">=", "<", ">"):
            if t.startswith(op):
                return "met" if OPS[op](float(v), float(t[len(op):])) else "missed"
    except (TypeError, ValueError):
        return "missed"
    return ""


def show_target(t: str | None) -> str:
    """'<= 0.005' -> '≤ 0.005', '== true' -> 'yes'; no target -> '—'."""
    if not t:
        return "—"
    t = t.strip()
    if t.startswith("=="):
        v = t[2:].strip()
        return {"true": "yes", "false": "no"}.get(v, v)
    for a, b in (("<=", "≤ "), (">=", "≥ "), ("<", "< "), (">", "> ")):
        if t.startswith(a):
            return b + t[len(a):].strip()
    return t


def anchor(bench: str, key: str) -> str:
    return f"{bench}-{key.replace('.', '-')}"


def load() -> dict[str, dict]:
    out = {}
    for f in sorted(BENCH_OUT.glob("*.json")):
        try:
            rec = json.loads(f.read_text())
        except ValueError:
            continue
        if isinstance(rec, dict) and isinstance(rec.get("result"), dict):
            out[f.stem] = rec
    return out


def flat(d: dict, prefix: str = "", depth: int = 0):
    """(key, value) of every scalar (or short list of scalars) up to two levels deep."""
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            if depth < 1:
                yield from flat(v, key + ".", depth + 1)
        elif isinstance(v, list):
            if len(v) <= 8 and all(not isinstance(x, (dict, list)) for x in v):
                yield key, v
        else:
            yield key, v


def thesis_rows(res: dict):
    return {k: v for k, v in res.items() if isinstance(v, dict) and "holds" in v}


def headline_value(bench: str, key: str, recs: dict):
    rec = recs.get(bench)
    if rec is None:
        return None
    if bench == "thesis" and key == "holds":
        rows = thesis_rows(rec["result"])
        return f"{sum(1 for v in rows.values() if v.get('holds'))} of {len(rows)}" if rows else None
    return get(rec["result"], key)


def machine_line(m: dict) -> str:
    load = m.get("load_average") or []
    end = m.get("load_average_end") or []
    s = f"{m.get('cores', '?')} cores, {m.get('cpu_model', '?')}"
    if load:
        s += f"; load average {load[0]}" + (f" → {end[0]}" if end else "")
    if m.get("python"):
        s += f"; Python {m['python']}"
    return s


def section(name: str, rec: dict | None) -> list[str]:
    title, what = BENCHES.get(name, (name, ""))
    lines = [f'<a id="{name}"></a>', "", f"## {title} — `./quad bench {name}`", ""]
    if what:
        lines += [what[0].upper() + what[1:] + ".", ""]
    targets = TARGETS.get(name, [])
    if rec is None:
        lines += ["Not measured yet: run `./quad bench " + name + "`, then `./quad bench report`.", ""]
        if targets:
            lines += ["| figure | measured | target | |", "|---|---|---|---|"]
            lines += [f'| <a id="{anchor(name, k)}"></a>{lab} | {UNMEASURED} | {show_target(t)} | |'
                      for k, lab, t in targets]
            lines.append("")
        return lines
    res = rec["result"]
    lines += [f"- command: `{rec.get('command', './quad bench ' + name)}`",
              f"- date: {rec.get('date', '?')}, wall time {fmt(rec.get('wall_s'))} s"
              + (f", exit code {rec['exit_code']}" if rec.get("exit_code") else ""),
              f"- machine: {machine_line(rec.get('machine', {}))}"]
    m = rec.get("machine", {})
    if (m.get("load_average") or [0])[0] > (m.get("cores") or 1):
        lines.append("- the machine was shared (load average above its core count): time and rate figures "
                     "are pessimistic; accuracy figures of lockstep and single-process runs are not affected")
    lines.append("")
    if name == "thesis" or thesis_rows(res):
        rows = thesis_rows(res)
        lines += ["| id | claim | holds | measured |", "|---|---|---|---|"]
        for k in sorted(rows):
            v = rows[k]
            meas = json.dumps(v.get("measured"), default=str)
            meas = meas if len(meas) <= 160 else meas[:157] + "..."
            lines.append(f'| <a id="{anchor(name, k)}"></a>{k} | {fmt(v.get("claim"))} | '
                         f'{fmt(v.get("holds"))} | `{meas.replace("|", "/")}` |')
        lines.append("")
        shown = set(rows)
    else:
        lines += ["| figure | measured | target | |", "|---|---|---|---|"]
        shown = set()
        for k, lab, t in targets:
            v = get(res, k)
            if v is not None:
                shown.add(k)
            lines.append(f'| <a id="{anchor(name, k)}"></a>{lab} | {fmt(v) if v is not None else UNMEASURED} | '
                         f'{show_target(t)} | {verdict(v, t)} |')
        lines.append("")
    other = [(k, v) for k, v in flat(res) if k not in shown and not k.startswith(tuple(s + "." for s in shown))]
    if other:
        lines += ["<details><summary>every other figure of the result</summary>", "",
                  "| key | value |", "|---|---|"]
        lines += [f"| `{k}` | {fmt(v)} |" for k, v in other]
        lines += ["", "</details>", ""]
    plots = []
    for d in PLOT_DIRS.get(name, [name]):
        plots += sorted((BENCH_OUT / d).glob("*.png")) if (BENCH_OUT / d).is_dir() else []
    for p in plots:
        rel = Path("..") / p.relative_to(ROOT)
        lines += [f"![{p.stem}]({rel.as_posix()})", ""]
    return lines


def render_results(recs: dict) -> str:
    lines = ["# Results", "",
             "<!-- generated by `./quad bench report` (bench/report.py) from bench/out/*.json; do not edit -->", "",
             "Each benchmark prints one JSON object as its last line; `./quad bench NAME` saves it with the",
             "command, the date and the machine to `bench/out/NAME.json`, and `./quad bench report` renders",
             "this page. Targets come from the project's issues and the thesis (docs/thesis.md); a figure",
             "without a target is reported for comparison. Timing figures depend on the machine and its load,",
             "both stated per section.", "",
             "| benchmark | date | figures met |", "|---|---|---|"]
    order = list(BENCHES) + sorted(set(recs) - set(BENCHES))
    for name in order:
        rec = recs.get(name)
        title = BENCHES.get(name, (name, ""))[0]
        if rec is None:
            lines.append(f"| [{title}](#{name}) | not measured yet | |")
            continue
        res = rec["result"]
        if thesis_rows(res):
            rows = thesis_rows(res)
            met = f"{sum(1 for v in rows.values() if v.get('holds'))} of {len(rows)} hold"
        else:
            vs = [verdict(get(res, k), t) for k, _, t in TARGETS.get(name, [])]
            n = sum(1 for v in vs if v)
            met = f"{sum(1 for v in vs if v == 'met')} of {n}" if n else "no targets"
        lines.append(f"| [{title}](#{name}) | {rec.get('date', '?')} | {met} |")
    lines.append("")
    for name in order:
        lines += section(name, recs.get(name))
    return "\n".join(lines).rstrip() + "\n"


def render_headline(recs: dict) -> str:
    lines = ["| figure | measured | target |", "|---|---|---|"]
    for bench, key, label in HEADLINE:
        v = headline_value(bench, key, recs)
        t = next((t for k, _, t in TARGETS.get(bench, []) if k == key), None)
        if bench == "thesis":
            t = "all hold"
        shown = fmt(v) if v is not None else UNMEASURED
        target_anchor = anchor(bench, key) if bench != "thesis" else bench
        lines.append(f"| {label} | [{shown}](docs/results.md#{target_anchor}) | {show_target(t)} |")
    return "\n".join(lines)


START, END = "<!-- results:start -->", "<!-- results:end -->"


def update_readme(text: str, table: str) -> str:
    if START not in text or END not in text:
        return text
    head, rest = text.split(START, 1)
    _, tail = rest.split(END, 1)
    return f"{head}{START}\n{table}\n{END}{tail}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=str(RESULTS))
    ap.add_argument("--readme", default=str(README))
    ap.add_argument("--check", action="store_true", help="write nothing; exit 1 if a file is out of date")
    a = ap.parse_args(argv)
    recs = load()
    results = render_results(recs)
    readme_p = Path(a.readme)
    readme_old = readme_p.read_text(encoding="utf-8") if readme_p.exists() else ""
    readme_new = update_readme(readme_old, render_headline(recs))
    out = Path(a.out)
    old = out.read_text(encoding="utf-8") if out.exists() else ""
    if a.check:
        stale = [str(p) for p, o, n in ((out, old, results), (readme_p, readme_old, readme_new)) if o != n]
        print("report: out of date: " + ", ".join(stale) if stale else "report: up to date")
        return 1 if stale else 0
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(results, encoding="utf-8")
    if readme_new != readme_old:
        readme_p.write_text(readme_new, encoding="utf-8")
    print(f"report: {len(recs)} benchmark result(s) -> {out.relative_to(ROOT) if out.is_relative_to(ROOT) else out}"
          + (", README results table updated" if readme_new != readme_old else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
