"""Performance of the running ROS stack (issue: the flying stack).

1. Real-time rate loop: simulator (real time, 1 kHz IMU) + rate_controller + the rest of the stack
   in hover; `rate_loop_hz` = RotorCommands answering an IMU sample per wall second and
   `imu_to_rotor_*_ms` = time from the IMU sample's publication to the arrival of the RotorCommand
   answering it (same stamp), both measured by the simulator (the plant) itself. `realtime_flying`
   says whether the vehicle was still at its hover point (within 0.25 m) through the window: a stack
   whose outer loop cannot keep up falls back, lands and disarms, and the loop figures are then those of
   a vehicle on the ground. `QUAD_RT=1` runs the nodes with a config/stack.yaml `rt_priority` (the
   rate controller) at SCHED_FIFO.
2. `cpu_cores`: CPU of every node of the stack over that window (from /proc/<pid>/stat).
3. `lockstep_rtf`: sim seconds per wall second of the whole stack in lockstep, hovering.
4. `composed`: the same figures with the six estimation and control nodes composed in one process
   (``quad_bringup.container``; ``--no-composed`` skips it): messages between them go over the
   intra-process bus (``quad_common.intra_process``), not DDS; in real time the rate loop and the AHRS
   read the raw IMU at depth 1 (``quad_bringup.stack``), with lockstep at 10.
5. `composed_with_sim`: the same with the simulator in that process as well (``--compose simulator all``).
6. `targets`: per layout (`separate` = the top-level figures, `composed`, `composed_with_sim`), which of
   the issue's five targets it met (rate >= 995 Hz, p50 <= 0.5 ms, p99 <= 2 ms, CPU <= 1.2 cores,
   lockstep RTF >= 2; none while the vehicle did not fly); `layouts_meeting_all` lists the layouts that
   met every one.

Last line: one JSON object. Usage: ./quad bench ros_loop [--seconds 10]
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace


ROOT = Path(__file__).resolve().parents[1]


def opts(clock, speed=1.0, compose=None):
    return SimpleNamespace(mission="hover", sensors="vicon", design="b2", l1="on", disturbance="none", speed=None,
                           clock=clock, vehicle="hummingbird", altitude=1.0, laps=1.0, seed=1,
                           overrides={"simulator": {"speed": speed}}, compose=compose)


#: the Flight's taps that the measurement window does without (ground truth at 100 Hz and status stay)
HIGH_RATE_TAPS = ("rotor_cmd", "odom", "reference")


def _flying(m: dict) -> bool:
    """The vehicle stayed within 0.25 m of its hover point through the window."""
    return m["hover_max_dev_m"] is not None and m["hover_max_dev_m"] < 0.25


def measure(clock: str, seconds: float, out: Path, compose=None, speed: float = 1.0) -> dict:
    """Hover the stack, then measure a window of ``seconds`` wall seconds. The loop figures come from
    the simulator itself (quad_sim.loop_monitor: IMU publication -> answering RotorCommand arrival),
    so no extra subscriber loads the 1 kHz topics; this process drops its high-rate taps before the
    window and keeps only the low-rate ones (ground truth at 100 Hz, status)."""
    from quad_bringup.fly import Flight
    from quad_bringup.process_group import cpu_seconds as cpu_of

    os.environ.setdefault("ROS_DOMAIN_ID", str(60 + os.getpid() % 30))   # this process and its children
    env = dict(os.environ)
    fl = Flight(opts(clock, speed=speed, compose=compose), out, env=env, record=False)
    with fl:
        try:
            fl.takeoff(1.0, timeout=8.0)
            hover = fl.hover
        except RuntimeError as e:      # the stack did not keep up: arming refused (stale inner command)
            print(f"  {clock}{' composed' if compose else ''}: take-off failed ({e}); the loop is measured on "
                  "the ground", file=sys.stderr)
            hover = None
        fl.spin_sim(1.0)
        # the bring-up's metric taps on the 500 Hz and 1 kHz topics are an extra reader each (every
        # message sent once more, and this process woken for it): drop them for the window
        fl.recorder.unsubscribe(*HIGH_RATE_TAPS)
        fl.spin_sim(0.2)
        fl.sim_command("loop_stats", [1.0])                       # start the window
        c0 = {k: cpu_of(p.pid) for k, p in fl.stack.group.nodes.items()}
        c0["bench"] = cpu_of(os.getpid())
        s0, w0 = fl.now(), time.monotonic()
        end = w0 + seconds
        dev = 0.0              # largest distance from the take-off target (the hover point) in the window
        while time.monotonic() < end:
            fl.ex.spin_once(timeout_sec=0.01)
            if hover is not None:
                p = fl.position_enu()
                dev = max(dev, sum((a - b) ** 2 for a, b in zip(p, hover)) ** 0.5)
        w1 = time.monotonic()
        s1 = fl.now()
        c1 = {k: cpu_of(p.pid) for k, p in fl.stack.group.nodes.items()}
        c1["bench"] = cpu_of(os.getpid())
        r = fl.sim_command("loop_stats", [0.0])
        stats = json.loads(r.message) if r is not None and r.success else {}
        cpu = {k: round((c1[k] - c0[k]) / (w1 - w0), 3) for k in c0}
    return {"rtf": (s1 - s0) / (w1 - w0), "rotor_hz": stats.get("answer_hz"), "cpu": cpu,
            "lat_p50": stats.get("p50_ms"), "lat_p99": stats.get("p99_ms"), "lat_max": stats.get("max_ms"),
            "lat_n": stats.get("answered", 0), "unmatched": stats.get("unmatched"),
            "hover_max_dev_m": round(dev, 4) if hover is not None else None}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--speed", type=float, default=1.0,
                    help="real-time windows: sim seconds per wall second (1 = a 1 kHz IMU in wall time)")
    ap.add_argument("--no-composed", action="store_true",
                    help="skip the measurements with the nodes composed in one process")
    a = ap.parse_args(argv)
    out = Path(tempfile.mkdtemp(prefix="ros_loop_"))
    rt = measure("realtime", a.seconds, out / "realtime", speed=a.speed)
    print(f"real time: rate loop {rt['rotor_hz']:.1f} Hz, RTF {rt['rtf']:.3f}, IMU->rotor p50 {rt['lat_p50']:.3f} ms "
          f"p99 {rt['lat_p99']:.3f} ms ({rt['lat_n']} samples), flying: {_flying(rt)} "
          f"(largest distance from the hover point {rt['hover_max_dev_m']} m)")
    print("  CPU (cores): " + ", ".join(f"{k} {v:.2f}" for k, v in rt["cpu"].items()))
    ls = measure("lockstep", a.seconds, out / "lockstep")
    print(f"lockstep: RTF {ls['rtf']:.3f}, rotor commands {ls['rotor_hz']:.0f} per wall s")
    print("  CPU (cores): " + ", ".join(f"{k} {v:.2f}" for k, v in ls["cpu"].items()))
    stack_cpu = sum(v for k, v in rt["cpu"].items() if k != "bench")
    res = {"rate_loop_hz": round(rt["rotor_hz"], 1), "imu_to_rotor_p50_ms": round(rt["lat_p50"], 3),
           "imu_to_rotor_p99_ms": round(rt["lat_p99"], 3), "imu_to_rotor_max_ms": rt["lat_max"],
           "loop_samples": rt["lat_n"], "cpu_cores": round(stack_cpu, 3),
           "cpu_per_node": rt["cpu"], "realtime_rtf": round(rt["rtf"], 3), "lockstep_rtf": round(ls["rtf"], 3),
           "lockstep_cpu_cores": round(sum(v for k, v in ls["cpu"].items() if k != "bench"), 3),
           "lockstep_cpu_per_node": ls["cpu"],
           # CPU seconds of the stack per simulated second in lockstep: the work the stack does for one
           # second of flight, independent of how the 2 cores were shared (the efficiency figure)
           "lockstep_cpu_s_per_sim_s": round(sum(v for k, v in ls["cpu"].items() if k != "bench") / ls["rtf"], 3),
           # the stack must fly while measured: largest distance from the hover point in the window; a
           # stack that cannot keep up falls back, lands and disarms, and its loop figures then describe a
           # vehicle on the ground (realtime_flying false)
           "hover_max_dev_m": rt["hover_max_dev_m"], "realtime_flying": _flying(rt),
           "lockstep_hover_max_dev_m": ls["hover_max_dev_m"], "lockstep_flying": _flying(ls),
           "realtime_priority": os.environ.get("QUAD_RT", "0") == "1", "realtime_speed": a.speed,
           "executor": os.environ.get("QUAD_EXECUTOR", "events"), "seconds": a.seconds}
    if not a.no_composed:
        # the same figures with the stack composed (quad_bringup.container): `composed` = ./quad fly
        # --compose all, one process and one executor for the six estimation/control nodes, the simulator
        # apart; `composed_with_sim` = --compose simulator all, the plant in that process too (the
        # fastest lockstep layout: no message of the loop enters DDS)
        for key, compose in (("composed", ["all"]), ("composed_with_sim", ["simulator", "all"])):
            crt = measure("realtime", a.seconds, out / f"{key}_realtime", compose=compose, speed=a.speed)
            cls = measure("lockstep", a.seconds, out / f"{key}_lockstep", compose=compose)
            print(f"{key}, real time: rate loop {crt['rotor_hz']:.1f} Hz, IMU->rotor p50 {crt['lat_p50']:.3f} ms "
                  f"p99 {crt['lat_p99']:.3f} ms; CPU " + ", ".join(f"{k} {v:.2f}" for k, v in crt["cpu"].items())
                  + f"; lockstep RTF {cls['rtf']:.3f}")
            res[key] = {"rate_loop_hz": round(crt["rotor_hz"], 1), "imu_to_rotor_p50_ms": round(crt["lat_p50"], 3),
                        "imu_to_rotor_p99_ms": round(crt["lat_p99"], 3),
                        "cpu_cores": round(sum(v for k, v in crt["cpu"].items() if k != "bench"), 3),
                        "cpu_per_process": crt["cpu"], "lockstep_rtf": round(cls["rtf"], 3),
                        "lockstep_cpu_s_per_sim_s": round(sum(v for k, v in cls["cpu"].items() if k != "bench")
                                                          / cls["rtf"], 3),
                        "realtime_flying": _flying(crt), "hover_max_dev_m": crt["hover_max_dev_m"],
                        "lockstep_flying": _flying(cls)}
    # the issue's five targets, judged per layout (the top-level keys are the separate processes);
    # `layouts_meeting_all` names those that meet every one while flying
    layouts = {"separate": res, **{k: res[k] for k in ("composed", "composed_with_sim") if k in res}}
    res["targets"] = {k: targets_met(v) for k, v in layouts.items()}
    res["layouts_meeting_all"] = [k for k, v in res["targets"].items() if all(v.values())]
    print(json.dumps(res))
    return 0


#: the issue's targets: (key, comparison, bound)
TARGETS = (("rate_loop_hz", ">=", 995.0), ("imu_to_rotor_p50_ms", "<=", 0.5), ("imu_to_rotor_p99_ms", "<=", 2.0),
           ("cpu_cores", "<=", 1.2), ("lockstep_rtf", ">=", 2.0))


def targets_met(fig: dict) -> dict:
    """{target key: met} for one layout's figures; a window in which the vehicle did not fly meets none."""
    flying = fig.get("realtime_flying") and fig.get("lockstep_flying")
    out = {}
    for key, op, bound in TARGETS:
        v = fig.get(key)
        out[key] = bool(flying and v is not None and (v >= bound if op == ">=" else v <= bound))
    return out


if __name__ == "__main__":
    sys.exit(main())
