#!/usr/bin/env python3
"""Robustness campaign of the flight stack (the long version of tests/test_robustness_*.py).

1. Fuzz: every subscribed topic of every node gets >= 1000 generated bad messages (--quick: 100),
   interleaved with a valid input stream, plus wrong array lengths / integer overflows from a publisher
   process without ROS_PYTHON_CHECK_FIELDS, wrong frame ids, and one far-future stamp on every stamped
   input (the machinery is tests/test_robustness_fuzz.py). Counted: messages, crashes, non-finite or
   out-of-range outputs, rejections per topic, callback exceptions, stalls, motor cuts.
2. Parameter sweep: every declared parameter of every node (listed from the node itself, with its
   descriptor) gets its range / type / choice / length / non-finite violations, at start (the node
   class built in-process from a YAML file exactly as the executable does; ParamError = exit code 2,
   anything else = exit code 1 with a traceback, as ``quad_common.node_base.run_node``) and at run time
   (``set_parameters`` on a live instance). Plus the unknown-YAML-key warning.
3. Faults in flight (quad_bringup.fly.Flight, lockstep): a 2 s vision dropout on a 1 m/s circle,
   a 10 s GPS outage with the EKF, a gyro saturation episode, "setpoints stop" (the reference stream
   stops), "the estimate stops" (the position observer frozen 2 s, alive), and each stack node killed in
   turn mid-flight with restart (restart=True: the process group restarts dead nodes).
4. MAVLink: random bytes and forged frames at the bridge, intruders with a wrong signing key and
   unsigned, the vehicle silent for 1 s and 10 s (detected, nothing forwarded meanwhile, no replay).
5. Soak: 30 min of lockstep flight (figure-eights; or ``--soak-clock realtime``, 10 min, ``--soak-speed``);
   VmRSS of every node from /proc/<pid>/status, loop latency and unanswered samples per window.

    .venv/bin/python bench/robustness.py [--quick] [--only fuzz,params,faults,mavlink,soak] [--n N]

Prints figures as it goes; the last line is one JSON object. Outputs: bench/out/robustness/.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import random
import re
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

ROOT = Path(__file__).resolve().parents[1]
for p in sorted((ROOT / "src").glob("*")):
    if p.is_dir():
        sys.path.insert(0, str(p))
sys.path.insert(0, str(ROOT / "tests"))
OUT = ROOT / "bench" / "out" / "robustness"


def _ensure_env() -> None:
    """Re-run inside the set-up workspace (ament index, built interfaces) if needed."""
    try:
        from quad_bringup.process_group import resolve_executable
        resolve_executable("quad_control", "rate_controller")
        import quad_interfaces.msg  # noqa: F401
    except Exception:  # noqa: BLE001
        if os.environ.get("QUAD_BENCH_REEXEC") == "1":
            raise
        os.environ["QUAD_BENCH_REEXEC"] = "1"
        os.execv(str(ROOT / "quad"), [str(ROOT / "quad"), "env", "--", sys.executable, __file__] + sys.argv[1:])


def log(msg: str) -> None:
    print(msg, flush=True)


def bench_env() -> dict:
    """Child environment: loopback DDS, a private random domain (other work shares this machine)."""
    from quad_bringup.process_group import child_ros_env

    return child_ros_env()


# ================================================================================ 1. fuzz
def section_fuzz(a) -> dict:
    import test_robustness_fuzz as F

    n = a.n or (100 if a.quick else 1000)
    log(f"\n== fuzz: {n} messages per topic per node, seed {a.seed}")
    res = {}
    for name in F.CASES:
        t0 = time.monotonic()
        r = F.run_campaign(name, n, a.seed, log_dir=OUT / "fuzz", env=bench_env(), log=log, latch_all=True)
        res[name] = r
        sent_u = sum((r.unchecked or {}).get("sent", {}).values())
        log(f"  {name:<20} {sum(r.messages.values()):6d} fuzz + {sent_u:4d} unchecked msgs, outputs "
            f"{sum(r.outputs.values()):6d}, bad outputs {r.n_problems}, crashed {r.crashed}, "
            f"exceptions {len(r.exceptions)}, stalled by a future stamp on {r.stalled_by_future_stamp or '-'}, "
            f"frames rejected {r.frame_rejected}/{r.frame_sent} ({time.monotonic() - t0:.0f} s)")
        log(f"  {'':<20} rejections per topic {r.rejections}")
        if r.problems:
            log(f"  {'':<20} first bad outputs {r.problems[:3]}")
    msgs = sum(sum(r.messages.values()) + sum((r.unchecked or {}).get("sent", {}).values())
               + r.frame_sent for r in res.values())
    detail = {name: {"messages": r.messages, "unchecked": r.unchecked, "outputs": r.outputs, "crashed": r.crashed,
                     "bad_outputs": r.n_problems, "first_bad_outputs": r.problems[:5], "rejections": r.rejections,
                     "callback_exceptions": r.exceptions, "works_after": r.works_after,
                     "stalled_by_future_stamp": r.stalled_by_future_stamp, "frame_sent": r.frame_sent,
                     "frame_rejected": r.frame_rejected, "motor_cuts": r.motor_cuts, "bad_imu_answer": r.bad_imu_answer,
                     "diagnostics": r.diag_final, "notes": r.notes, "wall_s": round(r.wall_s, 1)}
              for name, r in res.items()}
    (OUT / "fuzz.json").write_text(json.dumps(detail, indent=1, default=str))
    return {
        "fuzz_messages": msgs,
        "fuzz_messages_per_topic": n,
        "node_crashes": sum(1 for r in res.values() if r.crashed),
        "nan_outputs": sum(r.n_problems for r in res.values()),
        "fuzz_callback_exceptions": {k: len(r.exceptions) for k, r in res.items() if r.exceptions},
        "fuzz_rejections_total": sum(sum(v for v in r.rejections.values() if v > 0) for r in res.values()),
        "fuzz_silent_topics": {k: [t for t in F.CASES[k].inputs if F.TOPICS[t].expect_rejections
                                   and t not in F.CASES[k].stamp_only and r.rejections.get(t, 0) <= 0]
                               for k, r in res.items()},
        "future_stamp_stalls": {k: r.stalled_by_future_stamp for k, r in res.items() if r.stalled_by_future_stamp},
        "wrong_frame_rejected": [sum(r.frame_rejected for r in res.values()), sum(r.frame_sent for r in res.values())],
        "rate_controller_motor_cuts": res["rate_controller"].motor_cuts,
        "works_after_fuzz": {k: r.works_after for k, r in res.items()},
    }


# ================================================================================ 2. parameter sweep
NODE_CLASSES = {
    "simulator": ("quad_sim.simulator_node", "SimulatorNode"),
    "ahrs": ("quad_estimation.ahrs_node", "AhrsNode"),
    "position_observer": ("quad_estimation.position_observer_node", "PositionObserverNode"),
    "ekf": ("quad_estimation.ekf_node", "EkfNode"),
    "reference_model": ("quad_reference.reference_node", "ReferenceNode"),
    "position_controller": ("quad_control.position_controller_node", "PositionControllerNode"),
    "rate_controller": ("quad_control.rate_controller_node", "RateControllerNode"),
}


def violations(name: str, value, desc) -> list:
    """(kind, bad value) for one parameter from its current value and descriptor."""
    import re
    out = []
    fr, ir, extra = list(desc.floating_point_range), list(desc.integer_range), desc.additional_constraints or ""
    if isinstance(value, bool):
        out += [("type", "maybe"), ("type", 1)]
    elif isinstance(value, float):
        out += [("type", "abc"), ("type", [1.0, 2.0])]
        if fr and fr[0].to_value < 1e299:
            hi = fr[0].to_value
            out.append(("range_hi", hi + max(1.0, abs(hi))))
        if fr and fr[0].from_value > -1e299:
            lo = fr[0].from_value
            out.append(("range_lo", lo - max(1.0, abs(lo))))
        out.append(("nan", math.nan))
        out.append(("int_literal", int(round(value)) if math.isfinite(value) and abs(value) < 1e15 else 1))
    elif isinstance(value, int):
        out += [("type", 1.5), ("type", "abc")]
        if ir and ir[0].to_value < 2 ** 62:
            out.append(("range_hi", ir[0].to_value + 1))
        if ir and ir[0].from_value > -2 ** 62:
            out.append(("range_lo", ir[0].from_value - 1))
    elif isinstance(value, str):
        out.append(("type", 7))
        if extra.startswith("one of"):
            out.append(("choice", "not_a_choice"))
    elif isinstance(value, (list, tuple)):
        v = [float(x) for x in value]
        out.append(("type", "abc"))
        if len(v) > 0:
            out.append(("length", v + [v[-1]]))
            out.append(("nan_element", [math.nan] + v[1:]))
        m = re.match(r"each element in \[(\S+), (\S+)\]", extra)
        if m and len(v) > 0:
            lo, hi = float(m.group(1)), float(m.group(2))
            out.append(("element_range", [hi + max(1.0, abs(hi))] + v[1:]))
            out.append(("element_range", [lo - max(1.0, abs(lo))] + v[1:]))
    if desc.read_only:
        out.append(("read_only", value if not isinstance(value, str) else value + "_x"))
    return out


def param_sweep_worker(out_json: str, quick: bool, only: str | None = None) -> int:
    """Runs in its own process (node logs go to its stderr): the sweep described in the module doc,
    of the node ``only`` (all nodes if None)."""
    import importlib

    import rclpy
    import yaml
    from rclpy.parameter import Parameter

    from quad_common.params import ParamError

    base = yaml.safe_load((ROOT / "config" / "hummingbird.yaml").read_text())
    tmp = OUT / "params"
    tmp.mkdir(parents=True, exist_ok=True)

    def build(cls, node: str, values: dict | None, tag: str):
        """(outcome, message, node or None): outcome 'rc2' | 'rc1' | 'accepted'."""
        doc = json.loads(json.dumps(base))
        sec = (doc.setdefault(node, {}) or {}).get("ros__parameters") or {}
        doc[node] = {"ros__parameters": sec}
        for k, v in (values or {}).items():
            d = sec
            *head, last = k.split(".")
            for h in head:
                d = d.setdefault(h, {})
            d[last] = v
        path = tmp / f"{node}_{tag}.yaml"
        path.write_text(yaml.safe_dump(doc))
        rclpy.init(args=["--ros-args", "--params-file", str(path)])
        try:
            n = cls()
        except ParamError as e:
            rclpy.shutdown()
            return "rc2", str(e), None
        except Exception as e:  # noqa: BLE001 - what run_node would let escape (exit code 1, traceback)
            rclpy.shutdown()
            return "rc1", f"{type(e).__name__}: {e}", None
        return "accepted", "", n

    def close(n):
        try:
            n.destroy_node()
        finally:
            rclpy.shutdown()

    result = {}
    for node, (mod, clsname) in NODE_CLASSES.items():
        if only is not None and node != only:
            continue
        cls = getattr(importlib.import_module(mod), clsname)
        outcome, msg, n = build(cls, node, {"robustness_unknown_key": 1.0}, "unknown")
        if n is None:
            result[node] = {"error": f"default start failed: {msg}"}
            continue
        unknown_reported = "robustness_unknown_key" in (getattr(n, "unknown_params", []) or [])
        # the node's own parameters (rclpy's built-ins use_sim_time, start_type_description_service are not)
        names = sorted(k for k in n._parameters                                # noqa: SLF001
                       if k not in ("use_sim_time", "start_type_description_service"))
        descs = {nm: d for nm, d in zip(names, n.describe_parameters(names))}
        values = {nm: n.get_parameter(nm).value for nm in names}
        cases = [(nm, kind, bad) for nm in names for kind, bad in violations(nm, values[nm], descs[nm])]
        runtime = []
        for nm, kind, bad in cases:
            try:
                r = n.set_parameters([Parameter(nm, value=bad)])[0]
                ok, reason = (not r.successful), r.reason
            except Exception as e:  # noqa: BLE001 - an exception is not a clean refusal
                ok, reason = False, f"raised {type(e).__name__}: {e}"
            after = n.get_parameter(nm).value
            same = after == values[nm] or (isinstance(after, float) and math.isnan(after) and math.isnan(values[nm]))
            if kind == "int_literal":
                ok = True       # either refused or applied as the same number is fine at run time
            runtime.append({"param": nm, "kind": kind, "refused": ok, "unchanged": same, "reason": reason[:200]})
            if not same:        # put the default back for the next case
                n.set_parameters([Parameter(nm, value=values[nm])])
        close(n)
        start = []
        start_cases = [c for c in cases if c[1] not in ("read_only", "nan", "nan_element")]
        if quick:
            rng = random.Random(1)
            start_cases = rng.sample(start_cases, min(len(start_cases), 25))
        for i, (nm, kind, bad) in enumerate(start_cases):
            outcome, msg, n2 = build(cls, node, {nm: bad}, f"s{i}")
            if n2 is not None:
                close(n2)
            named = nm.split(".")[-1] in msg
            ok = (outcome == "rc2" and named) or (kind == "int_literal" and outcome in ("rc2", "accepted"))
            start.append({"param": nm, "kind": kind, "outcome": outcome, "named": named, "ok": ok,
                          "message": msg[:200]})
        result[node] = {"parameters": len(names), "unknown_key_reported": unknown_reported,
                        "runtime": runtime, "start": start}
        print(f"[sweep] {node}: {len(names)} parameters, {len(runtime)} run-time and {len(start)} start cases",
              file=sys.stderr, flush=True)
    Path(out_json).write_text(json.dumps(result, indent=1, default=str))
    return 0


def section_params(a) -> dict:
    log("\n== parameter sweep (every declared parameter of every node)")
    out_json = OUT / "params.json"
    errlog = open(OUT / "params_nodes.log", "wb")
    env = bench_env()
    t0 = time.monotonic()
    res = {}
    for node in NODE_CLASSES:         # one worker per node: a hang or crash costs that node's cases only
        part = OUT / f"params_{node}.json"
        part.unlink(missing_ok=True)
        t_n = time.monotonic()
        try:
            r = subprocess.run([sys.executable, __file__, "--param-sweep-worker", str(part), "--param-sweep-node", node]
                               + (["--quick"] if a.quick else []),
                               env=env, stdout=subprocess.PIPE, stderr=errlog, timeout=600)
            rc = r.returncode
        except subprocess.TimeoutExpired:
            rc = "timeout (600 s)"
        if rc != 0 or not part.exists():
            res[node] = {"error": f"sweep worker failed ({rc}), see {OUT / 'params_nodes.log'}"}
        else:
            res.update(json.loads(part.read_text()))
        log(f"  {node}: swept in {time.monotonic() - t_n:.0f} s")
    out_json.write_text(json.dumps(res, indent=1, default=str))
    tot = {"parameters": 0, "start_cases": 0, "start_ok": 0, "start_rc1": 0, "start_accepted": 0,
           "runtime_cases": 0, "runtime_refused": 0}
    fails = {}
    for node, d in res.items():
        if "error" in d:
            log(f"  {node}: {d['error']}")
            tot.setdefault("nodes_not_swept", []).append(node)
            continue
        st, rt = d["start"], d["runtime"]
        tot["parameters"] += d["parameters"]
        tot["start_cases"] += len(st)
        tot["start_ok"] += sum(1 for c in st if c["ok"])
        tot["start_rc1"] += sum(1 for c in st if c["outcome"] == "rc1")
        tot["start_accepted"] += sum(1 for c in st if c["outcome"] == "accepted" and not c["ok"])
        tot["runtime_cases"] += len(rt)
        tot["runtime_refused"] += sum(1 for c in rt if c["refused"] and c["unchanged"])
        by_kind = {}
        for c in st:
            if not c["ok"]:
                by_kind.setdefault(f"start:{c['kind']}->{c['outcome']}", []).append(c["param"])
        for c in rt:
            if not (c["refused"] and c["unchanged"]):
                by_kind.setdefault(f"runtime:{c['kind']}", []).append(c["param"])
        fails[node] = {k: v[:6] + ([f"... {len(v)} in all"] if len(v) > 6 else []) for k, v in by_kind.items()}
        log(f"  {node:<20} {d['parameters']:3d} params; start: {sum(c['ok'] for c in st)}/{len(st)} clean exit 2, "
            f"{sum(c['outcome'] == 'rc1' for c in st)} traceback, "
            f"{sum(c['outcome'] == 'accepted' and not c['ok'] for c in st)} accepted; run time: "
            f"{sum(c['refused'] and c['unchanged'] for c in rt)}/{len(rt)} refused; unknown key warned: "
            f"{d['unknown_key_reported']}")
        for k, v in by_kind.items():
            log(f"  {'':<20}   {k}: {v[:5]}{' ...' if len(v) > 5 else ''}")
    log(f"  ({time.monotonic() - t0:.0f} s)")
    return {"param_sweep": tot, "param_failures": fails}


# ================================================================================ 3. faults in flight
def flight_opts(**kw):
    d = dict(mission="hover", sensors="vicon", design="b2", l1="on", disturbance="none", speed=None,
             clock="lockstep", vehicle="hummingbird", altitude=1.0, laps=1.0, seed=1, overrides={})
    d.update(kw)
    return SimpleNamespace(**d)


class OdomTap:
    """Every odom message (position and attitude) of a flight, for jump measurements."""

    def __init__(self, fl):
        from nav_msgs.msg import Odometry
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

        self.rows = []
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=2000, reliability=ReliabilityPolicy.RELIABLE)
        fl.node.create_subscription(Odometry, "odom", self._on, qos)     # deep queue: no sample dropped

    def _on(self, m):
        p, q = m.pose.pose.position, m.pose.pose.orientation
        self.rows.append((m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, p.x, p.y, p.z, q.w, q.x, q.y, q.z))

    def array(self):
        import numpy as np
        return np.array(self.rows) if self.rows else np.zeros((0, 8))


class AttTap:
    """Every ground-truth (angular rate, attitude) and AHRS attitude sample of a flight."""

    def __init__(self, fl):
        from nav_msgs.msg import Odometry
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import Imu

        self.truth, self.est = [], []
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=2000, reliability=ReliabilityPolicy.RELIABLE)
        fl.node.create_subscription(Odometry, "ground_truth/odom", self._on_truth, qos)
        fl.node.create_subscription(Imu, "imu/data", self._on_est, qos)

    @staticmethod
    def _t(m):
        return m.header.stamp.sec + m.header.stamp.nanosec * 1e-9

    def _on_truth(self, m):
        w, q = m.twist.twist.angular, m.pose.pose.orientation
        self.truth.append((self._t(m), w.x, w.y, w.z, q.w, q.x, q.y, q.z))

    def _on_est(self, m):
        q = m.orientation
        self.est.append((self._t(m), q.w, q.x, q.y, q.z))


def gyro_saturation(env) -> dict:
    """Hover, then an upward impulse at the right arm tip: the roll rate jumps past the gyro's range
    (vehicle.gyro_range_dps 400 deg/s) and the gyro saturates; the AHRS must not lose the attitude and
    the vehicle must come back to its hover point."""
    import numpy as np

    from quad_bringup.fly import Flight

    t_w = time.monotonic()
    with Flight(flight_opts(), OUT / "flight_gyro_saturation", env=env, record=False) as fl:
        tap = AttTap(fl)
        hover = fl.takeoff(1.0, timeout=10.0)
        fl.spin_sim(2.0)
        t_p = fl.now()
        fl.sim_command("poke", [0.0, 0.0, 0.22, 0.0, -0.17, 0.0])     # N s up, at the right arm tip (FLU)
        fl.spin_sim(5.0)
        back = bool(fl.near(hover, 0.1, 0.3))
        arr = fl.log.arrays()
        tr, est = np.array(tap.truth), np.array(tap.est)
    after = tr[tr[:, 0] >= t_p]
    rate = np.degrees(np.abs(after[:, 1:4]))
    sat = rate.max(axis=1) > 400.0
    dt = np.median(np.diff(after[:, 0])) if len(after) > 1 else 0.0
    # AHRS attitude error against the truth (interpolated at the estimate stamps) from 0.5 s after the hit
    e = est[est[:, 0] >= t_p]
    errs = []
    for row in e:
        k = int(np.searchsorted(tr[:, 0], row[0]))
        if 0 < k < len(tr) and tr[k, 0] - tr[k - 1, 0] < 0.05:
            errs.append((row[0], _quat_angle_deg(row[1:5], tr[k, 4:8])))
    errs = np.array(errs) if errs else np.zeros((0, 2))
    late = errs[errs[:, 0] >= t_p + 0.5, 1]
    w = arr["truth"][arr["truth"][:, 0] >= t_p]
    dev = np.linalg.norm(w[:, 1:4] - np.asarray(hover), axis=1) if len(w) else np.zeros(1)
    d = {"gyro_sat_peak_dps": round(float(rate.max()), 1), "gyro_sat_time_s": round(float(sat.sum() * dt), 3),
         "gyro_sat_att_err_max_deg": round(float(errs[:, 1].max()), 3) if len(errs) else None,
         "gyro_sat_att_err_after_0p5s_deg": round(float(late.max()), 3) if len(late) else None,
         "gyro_sat_att_err_at_s_deg": {f"{k:g}": round(float(np.interp(t_p + k, errs[:, 0], errs[:, 1])), 3)
                                       for k in (0.1, 0.25, 0.5, 1.0, 2.0, 4.0)} if len(errs) else None,
         "gyro_sat_max_dev_m": round(float(dev.max()), 3), "gyro_sat_recovered": back}
    log(f"  {d} ({time.monotonic() - t_w:.0f} s)")
    return d


def _quat_angle_deg(q1, q2) -> float:
    d = abs(sum(a * b for a, b in zip(q1, q2)))
    return math.degrees(2.0 * math.acos(min(1.0, d)))


def _truth_quat_at(truth, t):
    """Truth attitude at the times t: normalised linear interpolation of the 100 Hz quaternions."""
    import numpy as np
    q = truth[:, 7:11].copy()
    for k in range(1, len(q)):                 # one hemisphere, so interpolation is meaningful
        if float(q[k] @ q[k - 1]) < 0.0:
            q[k] = -q[k]
    qi = np.column_stack([np.interp(t, truth[:, 0], q[:, i]) for i in range(4)])
    return qi / np.linalg.norm(qi, axis=1)[:, None]


def estimate_jumps(odom, truth, t0: float, t1: float, max_gap: float = 0.012) -> tuple:
    """Largest step of the estimate error (estimate - truth) from one odom sample to the next (pairs at
    most ``max_gap`` apart, so a gap in the recording is not taken for a jump) in [t0, t1]: position (m)
    and attitude (deg); the truth is interpolated at the odom stamps."""
    import numpy as np
    sel = (odom[:, 0] >= t0) & (odom[:, 0] <= t1)
    o = odom[sel]
    if len(o) < 2 or len(truth) < 2:
        return None, None
    tp = np.column_stack([np.interp(o[:, 0], truth[:, 0], truth[:, i]) for i in (1, 2, 3)])
    near = np.diff(o[:, 0]) <= max_gap
    if not near.any():
        return None, None
    d_est = np.diff(o[:, 1:4] - tp, axis=0)[near]
    jump_pos = float(np.linalg.norm(d_est, axis=1).max())
    qt = _truth_quat_at(truth, o[:, 0])
    err = np.array([_quat_angle_deg(o[k, 4:8], qt[k]) for k in range(len(o))])
    jump_att = float(np.abs(np.diff(err))[near].max())
    return jump_pos, jump_att


def save_flight(fl, tap, name: str) -> None:
    """truth / reference / odom series of a flight for later analysis (bench/out/robustness/<name>.npz)."""
    import numpy as np
    d = fl.log.arrays()
    np.savez_compressed(OUT / f"{name}.npz", truth=d["truth"], ref=d["ref"], rotor=d["rotor"],
                        odom=tap.array() if tap is not None else d["odom"])


def section_faults(a) -> dict:
    import numpy as np

    from quad_bringup import missions
    from quad_bringup.fly import Flight
    from quad_common import frames as F

    out = {}
    env = bench_env()
    # ---- vision dropout on a 1 m/s circle (lockstep runs differ by the dropout's exact start: repeats)
    reps = 1 if a.quick else 3
    log(f"\n== vision dropout 2 s during a 1 m/s circle (VICON profile), {reps} run(s)")
    runs = []
    for rep in range(reps):
        t_w = time.monotonic()
        try:
            with Flight(flight_opts(seed=1 + rep), OUT / f"flight_vision_dropout{rep}", env=env, record=False) as fl:
                tap = OdomTap(fl)
                hover = fl.takeoff(1.0, timeout=10.0)
                fl.spin_sim(1.0)
                traj = missions.make_trajectory("circle", F.enu_to_ned(hover), speed=1.0, laps=1.5)
                t_drop = fl.now() + 0.3 + 2.0
                fl.schedule(t_drop, lambda: fl.sim_command("dropout", [2.0], target="vision"))
                t0, t1 = fl.fly_trajectory(traj, tail=1.0)
                truth, od = fl.log.arrays()["truth"], tap.array()
                save_flight(fl, tap, f"flight_vision_dropout{rep}")
        except Exception as e:  # noqa: BLE001
            log(f"  run {rep}: flight failed: {type(e).__name__}: {e}")
            continue
        _, err = fl.log.tracking_error(t_drop, t_drop + 5.0)
        _, err0 = fl.log.tracking_error(t0, t_drop)
        jump, _ = estimate_jumps(od, truth, t_drop + 1.9, t_drop + 5.0)
        jump0, _ = estimate_jumps(od, truth, t0, t_drop)
        # estimate error |odom - truth| over time: its peak and when it is back under 2 cm
        tp = np.column_stack([np.interp(od[:, 0], truth[:, 0], truth[:, i]) for i in (1, 2, 3)])
        ee = np.linalg.norm(od[:, 1:4] - tp, axis=1)
        w = (od[:, 0] >= t_drop) & (od[:, 0] <= t_drop + 5.0)
        k_peak = int(np.argmax(np.where(w, ee, -1.0)))
        back = np.nonzero((od[:, 0] > od[k_peak, 0]) & (ee < 0.02))[0]
        run = {"max_err_m": round(float(err.max()), 4) if len(err) else None,
               "baseline_max_err_m": round(float(err0.max()), 4) if len(err0) else None,
               "recovery_jump_m": round(jump, 4) if jump is not None else None,
               "baseline_step_m": round(jump0, 4) if jump0 is not None else None,
               "estimate_err_peak_m": round(float(ee[k_peak]), 4),
               "estimate_err_peak_after_vision_back_s": round(float(od[k_peak, 0] - t_drop - 2.0), 3),
               "estimate_back_under_2cm_after_vision_back_s":
                   round(float(od[back[0], 0] - t_drop - 2.0), 3) if len(back) else None}
        runs.append(run)
        log(f"  run {rep}: {run} ({time.monotonic() - t_w:.0f} s)")
    ok = [r for r in runs if r["max_err_m"] is not None]
    out["vision_dropout_max_err_m"] = max(r["max_err_m"] for r in ok) if ok else None
    out["vision_recovery_jump_m"] = max(r["recovery_jump_m"] for r in ok if r["recovery_jump_m"] is not None) \
        if ok else None
    out["vision_dropout_runs"] = runs

    # ---- GPS outage 10 s with the EKF
    if "gps" in a.faults:
        log("\n== GPS outage 10 s in hover (GPS profile, EKF)")
        t_w = time.monotonic()
        try:
            with Flight(flight_opts(sensors="gps"), OUT / "flight_gps_outage", env=env, record=False) as fl:
                tap = OdomTap(fl)
                hover = fl.takeoff(2.0, timeout=12.0)
                fl.spin_sim(3.0)
                t_out = fl.now()
                fl.sim_command("dropout", [10.0], target="gps")
                fl.spin_sim(10.0)
                t_rec = t_out + 10.0
                fl.spin_sim(9.0)        # past the EKF's recovery window (recovery_s = 5 s)
                truth, od = fl.log.arrays()["truth"], tap.array()
                jp, ja = estimate_jumps(od, truth, t_rec - 0.1, t_rec + 8.0)
                jp0, ja0 = estimate_jumps(od, truth, t_out - 2.5, t_out)
                save_flight(fl, tap, "flight_gps_outage")
                out["gps_outage_t_s"] = round(t_out, 3)
                sel = (truth[:, 0] >= t_out) & (truth[:, 0] <= t_rec + 8.0)
                dev = np.linalg.norm(truth[sel, 1:4] - np.asarray(hover), axis=1)
                tp = np.column_stack([np.interp(od[:, 0], truth[:, 0], truth[:, i]) for i in (1, 2, 3)])
                ee = np.linalg.norm(od[:, 1:4] - tp, axis=1)
                pre = ee[(od[:, 0] >= t_out - 3.0) & (od[:, 0] < t_out)]
                at = ee[(od[:, 0] >= t_rec - 0.2) & (od[:, 0] < t_rec)]
                out["gps_estimate_err_before_m"] = round(float(pre.mean()), 3) if len(pre) else None
                out["gps_estimate_err_at_recovery_m"] = round(float(at.mean()), 3) if len(at) else None
                out["gps_recovery_att_jump_deg"] = round(ja, 4) if ja is not None else None
                out["gps_recovery_pos_jump_m"] = round(jp, 4) if jp is not None else None
                out["gps_baseline_att_step_deg"] = round(ja0, 4) if ja0 is not None else None
                out["gps_outage_max_dev_m"] = round(float(dev.max()), 3) if len(dev) else None
                log(f"  attitude-estimate jump at recovery {out['gps_recovery_att_jump_deg']} deg (largest step "
                    f"before: {out['gps_baseline_att_step_deg']} deg), position jump {out['gps_recovery_pos_jump_m']} m, "
                    f"max deviation from hover {out['gps_outage_max_dev_m']} m; estimate error "
                    f"{out['gps_estimate_err_before_m']} m before, {out['gps_estimate_err_at_recovery_m']} m when GPS "
                    f"returns ({time.monotonic() - t_w:.0f} s)")
        except Exception as e:  # noqa: BLE001
            log(f"  GPS outage flight failed: {type(e).__name__}: {e}")
            out.setdefault("gps_recovery_att_jump_deg", None)
    else:
        out["gps_recovery_att_jump_deg"] = None

    # ---- setpoints stop, then each node killed in turn with restart
    if not a.kill:
        return out
    log("\n== gyro saturation: a hit at an arm tip spins the vehicle past the gyro range (VICON profile)")
    try:
        out.update(gyro_saturation(env))
    except Exception as e:  # noqa: BLE001
        log(f"  gyro saturation flight failed: {type(e).__name__}: {e}")
    log("\n== setpoints stop: the reference stream ends in hover (VICON profile)")
    out.update(setpoints_stop(env))
    log("\n== the estimate stops: the position observer frozen 2 s in hover (SIGSTOP, then SIGCONT)")
    try:
        out.update(estimate_stops(env))
    except Exception as e:  # noqa: BLE001
        log(f"  estimate-stops flight failed: {type(e).__name__}: {e}")
    log("\n== each node killed mid-flight with restart (VICON profile, one flight per node)")
    survived, details = {}, {}
    kill_order = [n for n in ("reference_model", "ahrs", "position_observer", "position_controller", "rate_controller")
                  if n in a.kill]
    t_w = time.monotonic()
    for i, name in enumerate(kill_order):
        try:
            with Flight(flight_opts(), OUT / f"flight_kill_{name}", env=env, record=False, restart=True) as fl:
                fl.allow_dead = True
                hover = fl.takeoff(1.0, timeout=10.0)
                fl.spin_sim(1.0)
                g = fl.stack.group
                t_k = fl.now()
                r0 = g.nodes[name].restarts
                g.kill(name)
                fl.spin_sim(10.0)
                d = kill_outcome(fl, name, r0, t_k, hover)
        except Exception as e:  # noqa: BLE001
            d = {"error": f"{type(e).__name__}: {e}", "survived": None}
        details[name], survived[name] = d, d["survived"]
        log(f"  kill {name:<20} {d}")
    log(f"  ({time.monotonic() - t_w:.0f} s)")
    out["node_restart_survived"] = survived
    # recovered: back at the hover point under normal control after the restart (the supervisor resumes
    # from its fallback once the restarted node's output is fresh); a restarted rate loop starts disarmed
    out["node_restart_recovered"] = {k: v.get("back_at_hover") for k, v in details.items()}
    out["node_restart_details"] = details
    return out


def setpoints_stop(env) -> dict:
    """Stop the reference model in hover: the position controller hovers at the last reference, lands
    after ``land_after`` (5 s) and asks the rate loop to disarm (quad_control.setpoint_watchdog)."""
    import numpy as np

    from quad_bringup.fly import Flight

    t_w = time.monotonic()
    with Flight(flight_opts(), OUT / "flight_setpoints_stop", env=env, record=False) as fl:
        fl.allow_dead = True
        hover = fl.takeoff(1.0, timeout=10.0)
        fl.spin_sim(1.0)
        t_s = fl.now()
        fl.stack.group.stop("reference_model")
        fl.spin_sim(14.0)
        arr = fl.log.arrays()
        end = fl.log.landing(t_s, hover)
        log_text = fl.stack.group.nodes["rate_controller"].log_text()
    tr = arr["truth"]
    hold = tr[(tr[:, 0] >= t_s) & (tr[:, 0] <= t_s + 5.0)]
    dev = np.linalg.norm(hold[:, 1:4] - np.asarray(hover), axis=1)
    r = (lambda x: None if x is None else round(x, 3))
    d = {"setpoints_stop_max_dev_m": round(float(dev.max()), 4) if len(dev) else None,
         "setpoints_stop_landed": end["landed"], "setpoints_stop_touchdown_mps": r(end["touchdown_mps"]),
         "setpoints_stop_land_xy_m": r(end["land_xy_m"]),
         "setpoints_stop_disarmed": end["rotors_stopped"] and "disarm" in log_text}
    log(f"  {d} ({time.monotonic() - t_w:.0f} s)")
    return d


def estimate_stops(env) -> dict:
    """The estimate stops while its node lives: the position observer frozen (SIGSTOP) for 2 s of sim time
    in hover, then continued (SIGCONT) with its subscriptions queued up. Expected: the rate loop's fallback
    hover (odom stale), the observer re-initialised after the IMU gap, recovery to the hover point."""
    import numpy as np

    from quad_bringup.fly import Flight

    t_w = time.monotonic()
    with Flight(flight_opts(), OUT / "flight_estimate_stops", env=env, record=False) as fl:
        hover = fl.takeoff(1.0, timeout=10.0)
        fl.spin_sim(1.0)
        g = fl.stack.group
        t_s = fl.now()
        g.freeze("position_observer")
        try:
            fl.spin_sim(2.0)
        finally:
            g.freeze("position_observer", False)
        t_c = fl.now()
        fl.spin_sim(8.0)
        back = bool(fl.near(hover, 0.1, 0.2))
        arr = fl.log.arrays()
        rc_log = g.nodes["rate_controller"].log_text()
        obs_log = g.nodes["position_observer"].log_text()
    tr = arr["truth"]
    w = tr[tr[:, 0] >= t_s]
    dev = np.linalg.norm(w[:, 1:4] - np.asarray(hover), axis=1)
    # the position loop stops publishing on a stale estimate, so the rate loop falls back on 'command'
    # (or on 'estimate' where it requires one itself): any input counts, the one named is reported
    fb = re.search(r"state -> 2: stale or invalid input\(s\) (\[[^\]]*\])", rc_log)
    d = {"estimate_stops_fell_back": fb is not None, "estimate_stops_fallback_on": fb.group(1) if fb else None,
         "estimate_stops_observer_reinitialised": "IMU input gap" in obs_log,
         "estimate_stops_max_dev_m": round(float(dev.max()), 3) if len(dev) else None,
         "estimate_stops_min_z_m": round(float(w[:, 3].min()), 3) if len(w) else None,
         "estimate_stops_frozen_sim_s": round(t_c - t_s, 3),
         "estimate_stops_recovered": back and "inputs recovered" in rc_log}
    log(f"  {d} ({time.monotonic() - t_w:.0f} s)")
    return d


def kill_outcome(fl, name: str, r0: int, t_k: float, hover) -> dict:
    """What happened after ``name`` was killed at sim time ``t_k`` (restart on)."""
    import numpy as np
    g = fl.stack.group
    arr = fl.log.arrays()
    w = arr["truth"][arr["truth"][:, 0] >= t_k]
    rot = arr["rotor"][arr["rotor"][:, 0] >= t_k]
    end = fl.log.landing(t_k, hover)
    restarted = g.nodes[name].restarts > r0 and g.nodes[name].running()
    d = {"restarted": restarted, "min_z_m": round(float(w[:, 3].min()), 3) if len(w) else None,
         "max_xy_dev_m": round(end["max_xy_dev_m"] or 0.0, 3), "impact_speed_mps": round(end["touchdown_mps"] or 0.0, 3),
         "rotor_nan": bool(np.isnan(rot[:, 1:]).any()) if len(rot) else False,
         "back_at_hover": bool(fl.near(hover, 0.3, 0.5))}
    # survived: back in the air under control, or put down by the supervisor no harder than
    # tests/test_stack_flight.py allows (1.5 m/s) and without drifting off (1.5 m)
    d["survived"] = bool(restarted and d["impact_speed_mps"] < 1.5 and d["max_xy_dev_m"] < 1.5
                         and not d["rotor_nan"])
    return d


# ================================================================================ 4. soak
def rss_kb(pid) -> int | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except (OSError, ValueError, TypeError):
        return None
    return None


def _median(xs):
    xs = sorted(x for x in xs if x is not None)
    return xs[len(xs) // 2] if xs else None


def section_soak(a) -> dict:
    """Figure-eights for ``--soak`` sim seconds, clock ``--soak-clock`` (the issue: 30 min lockstep or
    10 min real time). Every ~5 sim s: VmRSS of every node, the simulator's closed-loop latency window
    (IMU published -> answering RotorCommand back, p50/p99, answers per wall second, samples published
    and not answered: ``sim/command loop_stats``, reset each window), its lockstep timeouts and stale
    rotor-command events, and every node's rejection counters from /diagnostics. Growth is judged on
    the first vs the last quarter of the windows."""
    from diagnostic_msgs.msg import DiagnosticArray

    from quad_bringup import missions
    from quad_bringup.fly import Flight
    from quad_common import frames as F

    dur = a.soak
    log(f"\n== soak: {dur:.0f} s of {a.soak_clock} figure-eights; VmRSS, loop latency, unanswered samples, "
        f"rejections")
    t_w = time.monotonic()
    samples, windows, diags = [], [], {}
    try:
        over = {"simulator": {"speed": a.soak_speed}} if a.soak_clock == "realtime" else {}
        with Flight(flight_opts(clock=a.soak_clock, overrides=over), OUT / "flight_soak", env=bench_env(),
                    record=False) as fl:
            fl.node.create_subscription(
                DiagnosticArray, "/diagnostics",
                lambda arr: diags.update({st.name: {kv.key: kv.value for kv in st.values} for st in arr.status}), 50)
            hover = fl.takeoff(1.0, timeout=10.0)
            fl.spin_sim(3.0)          # warm-up: caches, histories and buffers fill
            nodes = fl.stack.group.nodes

            def loop_window():
                r = fl.sim_command("loop_stats", [1.0])        # the window since the last call, then reset
                try:
                    return json.loads(r.message) if r is not None and r.success else None
                except (ValueError, AttributeError):
                    return None

            def sample():
                sim = diags.get("/simulator", {})
                samples.append((fl.now(), {k: rss_kb(p.pid) for k, p in nodes.items()}))
                w = loop_window()
                if w is not None:
                    w["t"] = fl.now()
                    w["lockstep_timeouts"] = int(sim.get("lockstep_timeouts", 0) or 0)
                    w["stale_events"] = int(sim.get("stale_events", 0) or 0)
                    w["dropped"] = max(0, int(w.get("published", 0)) - int(w.get("answered", 0)))
                    w["rejected"] = {k.lstrip("/"): int(v.get("rejected_total", 0) or 0) for k, v in diags.items()}
                    windows.append(w)
            loop_window()
            sample()
            t_end = fl.now() + dur
            lap = missions.make_trajectory("figure8", F.enu_to_ned(hover), speed=2.0)
            while fl.now() < t_end:
                fl.pub_traj.publish(missions.to_msg(lap, t_start_s=fl.now() + 0.3))
                t_lap = fl.now() + 0.3 + lap.duration + 0.5
                while fl.now() < min(t_lap, t_end):
                    fl.spin_sim(min(5.0, t_end - fl.now()))
                    sample()
            sample()
            m = fl.log.metrics(samples[0][0], fl.now())
            import numpy as np
            np.savez_compressed(OUT / "soak_log.npz", **fl.log.arrays())
    except Exception as e:  # noqa: BLE001
        log(f"  soak flight failed: {type(e).__name__}: {e}")
        return {"soak_rss_growth_pct": None}
    first, last = samples[0][1], samples[-1][1]
    growth = {k: round(100.0 * (last[k] - first[k]) / first[k], 2) for k in first if first[k] and last.get(k)}
    # trend over the second half (first allocations excluded)
    half = [s for s in samples if s[0] >= samples[0][0] + 0.5 * dur]
    trend = {}
    if len(half) >= 2:
        for k in first:
            a0, a1 = half[0][1].get(k), half[-1][1].get(k)
            if a0 and a1:
                trend[k] = round(100.0 * (a1 - a0) / a0, 2)
    # latency and unanswered samples: first vs last quarter of the windows (the first window is the warm-up)
    ws = [w for w in windows if w.get("answered")]        # a window with no step (the last one) says nothing
    ws = ws[1:] if len(ws) > 4 else ws
    q = max(1, len(ws) // 4)
    head, tail = ws[:q], ws[-q:]
    lat = {}
    for key in ("p50_ms", "p99_ms", "answer_hz", "dropped"):
        h, t = _median(w.get(key) for w in head), _median(w.get(key) for w in tail)
        lat[key] = [h, t]
    p99h, p99t = lat["p99_ms"]
    lat_growth = round(100.0 * (p99t - p99h) / p99h, 1) if p99h and p99t is not None else None
    timeouts = (windows[-1]["lockstep_timeouts"] - windows[0]["lockstep_timeouts"]) if len(windows) >= 2 else None
    stale = (windows[-1]["stale_events"] - windows[0]["stale_events"]) if len(windows) >= 2 else None
    for prev, w in zip(windows, windows[1:]):
        w["timeouts_in_window"] = w["lockstep_timeouts"] - prev["lockstep_timeouts"]
    to_q = [sum(w.get("timeouts_in_window", 0) for w in head), sum(w.get("timeouts_in_window", 0) for w in tail)]
    rej = {}
    if len(windows) >= 2:
        r0, r1 = windows[0]["rejected"], windows[-1]["rejected"]
        rej = {k: r1[k] - r0.get(k, 0) for k in r1 if r1[k] - r0.get(k, 0)}
    (OUT / "soak_rss.json").write_text(json.dumps(samples))
    (OUT / "soak_loop.json").write_text(json.dumps(windows))
    log(f"  sim {dur:.0f} s in {time.monotonic() - t_w:.0f} s wall; RSS start (kB) {first}")
    log(f"  RSS growth % {growth}; second half % {trend}; tracking rmse {m['rmse_m']}, rotor NaN {m['rotor_nan']}")
    log(f"  loop latency first / last quarter: p50 {lat['p50_ms']} ms, p99 {lat['p99_ms']} ms, answers/s "
        f"{lat['answer_hz']}, unanswered samples per window {lat['dropped']}; lockstep timeouts {timeouts} "
        f"(first / last quarter {to_q}); stale-command events {stale}; rejections {rej}")
    return {"soak_rss_growth_pct": max(growth.values()) if growth else None, "soak_rss_growth_pct_by_node": growth,
            "soak_rss_growth_second_half_pct": trend, "soak_sim_s": dur, "soak_clock": a.soak_clock,
            "soak_wall_s": round(time.monotonic() - t_w, 1),
            "soak_latency_p50_ms_first_last": lat["p50_ms"], "soak_latency_p99_ms_first_last": lat["p99_ms"],
            "soak_latency_p99_growth_pct": lat_growth, "soak_answer_hz_first_last": lat["answer_hz"],
            "soak_unanswered_per_window_first_last": lat["dropped"], "soak_stale_command_events": stale,
            "soak_lockstep_timeouts": timeouts, "soak_lockstep_timeouts_first_last_quarter": to_q,
            "soak_rejections": rej,
            "soak_rmse_m": round(m["rmse_m"], 4) if m["rmse_m"] is not None else None}



# ================================================================================ 5. MAVLink link
def section_mavlink(a) -> dict:
    """The MAVLink side (loopback): random bytes and forged frames at the bridge's port; intruders
    with a wrong signing key and unsigned; the vehicle silent for 1 s and for 10 s while rotor commands
    keep coming (the bridge must report the loss, forward nothing meanwhile, replay nothing after).
    The machinery is the one of tests/test_mavlink_{garbage,signing,link_loss}.py, at larger counts."""
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import Imu

    from quad_bringup.process_group import ProcessGroup
    from quad_bringup.testing import probe as make_probe
    from quad_mavlink import mav
    from quad_mavlink.link import MavEndpoint, free_udp_port, load_signing_key
    from quad_mavlink.mav import mavlink as ML
    from quad_mavlink.testing import blast, diag_values, forged_frames, garbage_datagrams, link_loss_rig
    from quad_mavlink.testing import spin_publishing as publish_while_spinning
    from quad_mavlink.testing import start_vehicle_and_bridge

    out: dict = {}
    env = bench_env()
    n_junk = 2000 if a.quick else 20000
    log(f"\n== MAVLink: {n_junk} random datagrams + forged frames; wrong signing key; link loss 1 s and 10 s")
    work = OUT / "mavlink"
    work.mkdir(parents=True, exist_ok=True)
    # ---- garbage
    with ProcessGroup(work / "garbage", env=env) as g, make_probe("robust_mav") as pr:
        bport = free_udp_port()
        start_vehicle_and_bridge(g, bport)
        imu = pr.subscribe("imu/data_raw", Imu, keep=5000)
        diag = pr.subscribe("/diagnostics", DiagnosticArray, qos=10)
        if not pr.spin_until(lambda: diag_values(diag).get("link") == "connected" and len(imu) > 50, 40.0):
            raise RuntimeError("bridge never connected: " + g.nodes["mavlink_bridge"].log_text()[-1500:])
        junk = garbage_datagrams(n_junk, seed=a.seed) + forged_frames() * 200
        sent = sum(len(d) for d in junk)
        rx0 = int(diag_values(diag).get("rx.imu", 0))
        blast(bport, junk)
        pr.spin_for(3.0)
        d = diag_values(diag)
        nan_imu = sum(not all(math.isfinite(v) for v in (m.linear_acceleration.x, m.angular_velocity.x))
                      for m in list(imu))
        flowing = int(d.get("rx.imu", 0)) > rx0 + 1000
        out.update({"mavlink_garbage_bytes": int(d.get("link.garbage_bytes", 0)), "mavlink_garbage_sent_bytes": sent,
                    "mavlink_crc_errors": int(d.get("link.crc_errors", 0)),
                    "mavlink_garbage_survived": bool(g.nodes["mavlink_bridge"].running() and d.get("link") == "connected"
                                                     and flowing and nan_imu == 0)})
        log(f"  garbage: {sent} bytes sent, {out['mavlink_garbage_bytes']} counted as garbage, "
            f"{out['mavlink_crc_errors']} CRC errors; bridge up and connected, IMU flowing, NaN published "
            f"{nan_imu}: {out['mavlink_garbage_survived']}")
    # ---- signing: a wrong key and unsigned frames pretending to be the vehicle
    with ProcessGroup(work / "signing", env=env) as g, make_probe("robust_sign") as pr:
        key, wrong = work / "key", work / "wrong"
        key.write_text("aa" * 32 + "\n")
        wrong.write_text("a different passphrase\n")
        bport = free_udp_port()
        start_vehicle_and_bridge(g, bport, ["--signing-key", str(key)], {"signing_key_file": str(key)})
        imu = pr.subscribe("imu/data_raw", Imu, keep=50000)
        diag = pr.subscribe("/diagnostics", DiagnosticArray, qos=10)
        if not pr.spin_until(lambda: diag_values(diag).get("link") == "connected" and len(imu) > 50, 40.0):
            raise RuntimeError("signed bridge never connected: " + g.nodes["mavlink_bridge"].log_text()[-1500:])
        liars = [MavEndpoint(f"udpout:127.0.0.1:{bport}", 1, 1, signing_key=load_signing_key(str(wrong))),
                 MavEndpoint(f"udpout:127.0.0.1:{bport}", 1, 1)]
        n_forged = 0
        try:
            for _ in range(100 if a.quick else 500):
                for ep in liars:
                    ep.send(ML.MAVLink_heartbeat_message(2, mav.MAV_AUTOPILOT_PX4, 0, 0, 3, 3))
                    ep.send(ML.MAVLink_highres_imu_message(1, 123.0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 20, 0x3F, 0))
                    n_forged += 2
                time.sleep(0.002)
            pr.spin_for(3.0)
        finally:
            for ep in liars:
                ep.close()
        d = diag_values(diag)
        leaked = sum(abs(m.linear_acceleration.x - 123.0) < 1.0 for m in imu)
        out.update({"signing_rejected": int(d.get("link.signing_rejected", 0)), "signing_forged_sent": n_forged,
                    "signing_leaked": leaked, "signing_autopilot_unchanged": d.get("autopilot") == "MAV_AUTOPILOT_GENERIC"})
        log(f"  signing: {n_forged} forged frames (wrong key / unsigned), {out['signing_rejected']} rejected, "
            f"{leaked} forged IMU samples published, autopilot type unchanged: {out['signing_autopilot_unchanged']}")
    # ---- link loss 1 s and 10 s
    for outage in (1.0, 10.0):
        with ProcessGroup(work / f"link_loss_{outage:.0f}s", env=env) as g, make_probe("robust_link") as pr:
            veh, link, pub, msg = link_loss_rig(g, pr, free_udp_port())
            try:

                def spin_publishing(seconds, pred=None, pr=pr, pub=pub, msg=msg):
                    return publish_while_spinning(pr, pub, msg, seconds, pred)

                ok = spin_publishing(30.0, lambda: veh.count("SET_ACTUATOR_CONTROL_TARGET") > 20 and link
                                     and link[-1].data == "connected")
                veh.sending = False
                t_off = time.monotonic()
                lost = spin_publishing(outage, lambda: link[-1].data == "lost")
                t_lost = time.monotonic() if lost else None
                spin_publishing(max(0.0, outage - (time.monotonic() - t_off)))
                n_at_end = veh.count("SET_ACTUATOR_CONTROL_TARGET")
                n_lost = [t for t, _ in veh.received("SET_ACTUATOR_CONTROL_TARGET") if t_lost and t > t_lost + 0.05]
                veh.sending = True
                t_on = time.monotonic()
                back = spin_publishing(10.0, lambda: link[-1].data == "connected")
                t_back = time.monotonic() - t_on
                spin_publishing(10.0, lambda: veh.count("SET_ACTUATOR_CONTROL_TARGET") > n_at_end + 5)
                after = [m for t, m in veh.received("SET_ACTUATOR_CONTROL_TARGET") if t > t_on]
                stale = sum(m.time_usec < veh.boot_us(t_on) - 100_000 for m in after)
                key = f"link_loss_{outage:.0f}s"
                out[key] = {"started": bool(ok), "detected_s": round(t_lost - t_off, 3) if t_lost else None,
                            "forwarded_while_lost": len(n_lost), "reconnected_s": round(t_back, 3) if back else None,
                            "stale_replayed": stale, "bridge_alive": g.nodes["mavlink_bridge"].running()}
                log(f"  link loss {outage:.0f} s: {out[key]}")
            finally:
                veh.stop()
    ll = [out.get(f"link_loss_{o}s", {}) for o in ("1", "10")]
    out["mavlink_link_loss_ok"] = all(d.get("detected_s") is not None and d.get("forwarded_while_lost") == 0
                                      and d.get("reconnected_s") is not None and d.get("stale_replayed") == 0
                                      and d.get("bridge_alive") for d in ll)
    return out

# ================================================================================ main
def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="100 fuzz messages per topic, a sampled start sweep, "
                    "no GPS outage, two node kills, 20 s soak")
    ap.add_argument("--only", default="fuzz,params,faults,mavlink,soak")
    ap.add_argument("--n", type=int, default=None, help="fuzz messages per topic per node")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--soak", type=float, default=None,
                    help="soak duration (sim s; default 1800 lockstep, 600 real time, 20 with --quick)")
    ap.add_argument("--soak-clock", default="lockstep", choices=("lockstep", "realtime"),
                    help="soak clock (default lockstep: on 2 shared cores the separate-process stack at a 1 kHz "
                         "IMU does not keep up with real time, see --soak-speed)")
    ap.add_argument("--soak-speed", type=float, default=1.0, help="real-time soak: the simulator's speed factor")
    ap.add_argument("--kill", default=None, help="comma-separated nodes to kill in flight ('' = none)")
    ap.add_argument("--gps", default=None, choices=("on", "off"), help="fly the GPS outage (default: not in --quick)")
    ap.add_argument("--param-sweep-worker", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--param-sweep-node", default=None, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    _ensure_env()
    OUT.mkdir(parents=True, exist_ok=True)
    if a.param_sweep_worker:
        return param_sweep_worker(a.param_sweep_worker, a.quick, a.param_sweep_node)
    os.environ.setdefault("ROS_DOMAIN_ID", str(random.Random().randint(101, 200)))
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ["ROS_PYTHON_CHECK_FIELDS"] = "1"
    a.soak = a.soak if a.soak is not None else (20.0 if a.quick else 600.0 if a.soak_clock == "realtime" else 1800.0)
    a.faults = ("gps",) if (a.gps == "on" or (a.gps is None and not a.quick)) else ()
    if a.kill is not None:
        a.kill = tuple(k for k in a.kill.split(",") if k)
    else:
        a.kill = ("position_controller", "rate_controller") if a.quick else (
            "reference_model", "ahrs", "position_observer", "position_controller", "rate_controller")
    only = set(a.only.split(","))
    t0 = time.monotonic()
    log(f"robustness campaign ({'quick' if a.quick else 'full'}), ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']}, "
        f"outputs in {OUT}")
    res: dict = {"fuzz_messages": None, "node_crashes": None, "nan_outputs": None,
                 "vision_dropout_max_err_m": None, "vision_recovery_jump_m": None, "gps_recovery_att_jump_deg": None,
                 "node_restart_survived": None, "mavlink_garbage_bytes": None, "signing_rejected": None,
                 "soak_rss_growth_pct": None}
    for name, fn in (("fuzz", section_fuzz), ("params", section_params), ("faults", section_faults),
                     ("mavlink", section_mavlink), ("soak", section_soak)):
        if name in only:
            try:
                res.update(fn(a))
            except Exception as e:  # noqa: BLE001 - one section failing must not hide the others
                import traceback
                traceback.print_exc()
                res[f"{name}_error"] = f"{type(e).__name__}: {e}"
    res["quick"] = a.quick
    res["wall_s"] = round(time.monotonic() - t0, 1)
    # a partial campaign (--only) keeps its own summary next to the full one's
    full = {"fuzz", "params", "faults", "mavlink", "soak"}
    name = "summary.json" if only >= full else "summary_" + "_".join(sorted(only & full)) + ".json"
    (OUT / name).write_text(json.dumps(res, indent=1, default=str))
    res.pop("param_failures", None)           # in summary.json / params.json; the last line stays short
    res.pop("node_restart_details", None)
    print(json.dumps(res, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
