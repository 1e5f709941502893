#!/usr/bin/env python3
"""MAVLink bridge benchmark (loopback only).

1. Round trip, motors mode: ``sim_vehicle`` (1 kHz HIGHRES_IMU) -> ``mavlink_bridge`` -> imu/data_raw ->
   rate loop -> rotor_cmd -> bridge -> SET_ACTUATOR_CONTROL_TARGET back at the vehicle, which matches
   each setpoint to the IMU message it answers (its time field) and measures the wall-clock round trip.
   The rate loop is the stack's ``quad_control rate_controller`` node (armed, with a hover inner-loop
   command published here) and, for comparison, ``quad_mavlink mavlink_test_responder`` (the same
   RateController core in a node that answers only the newest IMU sample: a depth-1 queue).
2. Round trip, rates mode: the responder answers every 2nd IMU sample with an InnerLoopCommand (a
   500 Hz position loop); SET_ATTITUDE_TARGET back at the vehicle.
3. Baseline: sim_vehicle <-> a pure-pymavlink echo process (no ROS, no bridge): the round-trip floor of
   the vehicle process, UDP and Python scheduling under the machine's current load.
4. Throughput: pre-packed HIGHRES_IMU frames blasted at the bridge at 1, 2 and 4 kHz; the rate the
   bridge publishes on imu/data_raw comes from its /diagnostics counter.

Measurement window: the round trips of the ``--seconds`` after arming only (the vehicle writes every round
trip with its monotonic send time, ``sim_vehicle --stats-samples``), not the start-up. Where the time goes:
the bridge's latency trace (``latency_trace_file``) splits each round trip into vehicle -> bridge receive
thread awake, -> imu/data_raw published, -> the answering setpoint submitted (the ROS side: DDS, the rate
loop, DDS back) -> handled by the vehicle. ``answered`` is the share of the window's IMU samples that got an
answer (the rest were skipped by a loop that fell behind).

Priority (``--nice``, default -10; 0 = off): vehicle, bridge and rate loop get the niceness the stack gives
its simulator and rate loop, set so that it holds across sessions (``quad_mavlink.testing.set_priority``:
with autogroup scheduling a plain ``setpriority`` only orders threads inside one session). Needs root.
With ``QUAD_RT=1`` they also run SCHED_FIFO 50 / 49 / 48 (this bench's own order, vehicle first; the stack's
``config/stack.yaml`` gives only its rate controller an ``rt_priority``).

5. Vehicle flights: ``./quad fly --link ... --autopilot ardupilot`` and ``px4`` against the emulating
   ``sim_vehicle`` (quad_mavlink.testing.fly_emulated: lockstep, the stack on the vehicle's clock, so the
   figures do not depend on the machine's load), the circle mission on the vehicle's estimate: the tracking
   RMSE the flight prints (``vehicle_fly_<autopilot>_rmse_m``), its verdict, and the layout's CPU need per
   second of flight (the composed process's CPU seconds / flight seconds: the cores it needs in real time,
   ``vehicle_fly_<autopilot>_cpu_cores``; config/stack.yaml keeps it with the layout). ``manual_steps``:
   the flights that did not end FLOWN on their own (each would have needed a person), 0 when both did.

CPU: utime + stime of each process over the window (100 % = one core). ``--repeat N`` runs every case N times
(the machine is shared: the spread is part of the result). The last line is one JSON object.
"""
from __future__ import annotations

import json
import os
import random
import socket
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
for p in sorted((ROOT / "src").glob("*")):
    if p.is_dir():
        sys.path.insert(0, str(p))


def _ensure_env() -> None:
    """Re-run inside the set-up workspace (ament index, built interfaces) if needed."""
    try:
        from quad_bringup.process_group import resolve_executable
        resolve_executable("quad_mavlink", "mavlink_bridge")
        import quad_interfaces.msg  # noqa: F401
    except Exception:  # noqa: BLE001
        if os.environ.get("QUAD_BENCH_REEXEC") == "1":
            raise
        os.environ["QUAD_BENCH_REEXEC"] = "1"
        os.execv(str(ROOT / "quad"), [str(ROOT / "quad"), "env", "--", sys.executable, __file__] + sys.argv[1:])


_ensure_env()

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from std_srvs.srv import SetBool  # noqa: E402

from quad_bringup.process_group import ProcessGroup, resolve_executable  # noqa: E402
from quad_bringup.process_group import cpu_seconds as cpu_s  # noqa: E402
from quad_bringup.testing import probe  # noqa: E402
from quad_common.node_base import QOS_CONTROL  # noqa: E402
from quad_common.vehicle import VehicleParams  # noqa: E402
from quad_interfaces.msg import InnerLoopCommand  # noqa: E402
from quad_mavlink.link import free_udp_port  # noqa: E402
from quad_mavlink.mav import mavlink as ML  # noqa: E402
from quad_mavlink.testing import diag_values  # noqa: E402

HUMMINGBIRD = ROOT / "config" / "hummingbird.yaml"


def ctx_switches(pid: int) -> int:
    n = 0
    for tid in os.listdir(f"/proc/{pid}/task"):
        try:
            for line in open(f"/proc/{pid}/task/{tid}/status"):
                if "ctxt_switches" in line:
                    n += int(line.split()[1])
        except OSError:
            pass
    return n


def call(pr, node, srv, req, timeout=10.0):
    cli = node.create_client(SetBool, srv)
    if not cli.wait_for_service(timeout_sec=10.0):
        return None
    fut = cli.call_async(req)
    pr.spin_until(fut.done, timeout)
    return fut.result()


def have_rate_controller() -> bool:
    try:
        resolve_executable("quad_control", "rate_controller")
        return True
    except FileNotFoundError:
        return False


def pct(xs, p):
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(p / 100.0 * len(xs)))] if xs else None


def window(stats: dict, t0: float, t1: float, trace=None) -> dict:
    """Round-trip figures of the IMU samples sent in [t0, t1] (monotonic), and their legs from the trace."""
    rows = [(u, t, r) for u, t, r in stats.get("roundtrip_samples", ()) if t0 <= t <= t1]
    rt = [r for _, _, r in rows]
    out = {"n": len(rt), "p50_ms": pct(rt, 50), "p90_ms": pct(rt, 90), "p99_ms": pct(rt, 99),
           "max_ms": max(rt) if rt else None}
    if trace:
        tr = {u: (a, b, c) for u, a, b, c in trace}
        legs = {k: [] for k in ("vehicle_to_rx_wake", "rx_wake_to_published", "ros_side", "setpoint_to_vehicle")}
        for u, t, r in rows:
            if u in tr:
                a, b, c = tr[u]
                for k, x in zip(legs, (a - t, b - a, c - b, t + r * 1e-3 - c)):
                    legs[k].append(x * 1e3)
        out["legs_ms"] = {k: {"p50": _r(pct(v, 50)), "p90": _r(pct(v, 90)), "p99": _r(pct(v, 99))}
                          for k, v in legs.items() if v}
    return out


def _r(x, nd=3):
    return None if x is None else round(x, nd)


def prioritise(pids: dict, nice: int) -> str:
    """Every pid must lead its own session (ProcessGroup children do): the autogroup nice is per session."""
    if not nice:
        return "off"
    from quad_mavlink.testing import set_priority
    ok = [set_priority(p, nice) for p in pids.values()]
    prio = f"nice {nice} (autogroup)" if all(ok) else f"nice {nice} refused (needs root / CAP_SYS_NICE)"
    from quad_common.priority import realtime_enabled, set_realtime
    if realtime_enabled():
        # QUAD_RT=1: the vehicle first, then the bridge, then the loop
        rt = {"vehicle": 50, "bridge": 49, "loop": 48, "echo": 49}
        done = [set_realtime(p, rt.get(k, 48)) for k, p in pids.items()]
        prio += ", SCHED_FIFO 50/49/48" if all(done) else ", SCHED_FIFO refused (needs root / CAP_SYS_NICE)"
    return prio


def roundtrip(env, logdir, mode: str, loop: str, nice: int, seconds: float = 8.0, executor: str = "events",
              tag: str = "") -> dict:
    port = free_udp_port()
    tag = tag or f"{mode}_{loop}_{executor}_{nice}"
    stats = logdir / f"vehicle_{tag}.json"
    trace = logdir / f"trace_{tag}.json"
    benv = dict(env)
    benv["QUAD_EXECUTOR"] = executor
    g = ProcessGroup(logdir / tag, env=env)
    gb = ProcessGroup(logdir / f"{tag}_bridge", env=benv)
    use_rc = loop == "rate_controller"
    vp = VehicleParams()
    try:
        g.start("vehicle", "quad_mavlink", "sim_vehicle",
                args=["--link", f"udpin:127.0.0.1:{port}", "--gcs", "none", "--stats-file", str(stats),
                      "--stats-samples", "--set", "setpoint_timeout=0.5", "--set", "telemetry_rate=200",
                      "--status-period", "0"])
        bparams = {"url": f"udpout:127.0.0.1:{port}", "command_mode": mode, "latency_trace_file": str(trace)}
        if use_rc:
            bparams.update(odom_topic="odom", attitude_topic="imu/data", nav_state_topic="nav_state")
        gb.start("mavlink_bridge", "quad_mavlink", "mavlink_bridge", params=bparams,
                 params_file=str(HUMMINGBIRD) if HUMMINGBIRD.exists() else None)
        if use_rc:
            g.start("loop", "quad_control", "rate_controller", ros_name="rate_controller",
                    params_file=str(HUMMINGBIRD) if HUMMINGBIRD.exists() else None)
        else:
            g.start("loop", "quad_mavlink", "mavlink_test_responder", ros_name="mavlink_test_responder",
                    params={"mode": mode, "thrust": 0.9 * vp.hover_thrust, "decimation": 1 if mode == "motors" else 2})
        with probe("bench_probe") as pr:
            diag = pr.subscribe("/diagnostics", DiagnosticArray, qos=10)
            if use_rc:      # the hover inner-loop command a position controller would send (100 Hz timer)
                pub = pr.publisher("inner_cmd", InnerLoopCommand, QOS_CONTROL)
                cmd = InnerLoopCommand(mode=0, thrust=0.9 * vp.hover_thrust)

                def tick():
                    cmd.header.stamp = pr.node.get_clock().now().to_msg()
                    pub.publish(cmd)
                pr.node.create_timer(0.01, tick)
            end = time.monotonic() + 30.0
            while time.monotonic() < end and int(diag_values(diag).get("rx.setpoints_sent", 0)) < 500:
                pr.spin_for(0.2)
            if use_rc:
                r = call(pr, pr.node, "arm", SetBool.Request(data=True))
                print(f"  rate_controller arm: {r.success if r else None}", flush=True)
            r = call(pr, pr.node, "mavlink/arm", SetBool.Request(data=True))
            print(f"  vehicle arm: {r.success if r else None}", flush=True)
            pids = {"vehicle": g.nodes["vehicle"].pid, "bridge": gb.nodes["mavlink_bridge"].pid,
                    "loop": g.nodes["loop"].pid}
            prio = prioritise(pids, nice)
            pr.spin_for(1.0)
            c0 = {k: cpu_s(p) for k, p in pids.items()}
            x0 = {k: ctx_switches(p) for k, p in pids.items()}
            load0, t0 = os.getloadavg()[0], time.monotonic()
            pr.spin_for(seconds)
            t1 = time.monotonic()
            cpu = {k: round(100.0 * (cpu_s(p) - c0[k]) / (t1 - t0), 1) for k, p in pids.items()}
            csw = {k: round((ctx_switches(p) - x0[k]) / (t1 - t0)) for k, p in pids.items()}
            d = diag_values(diag)
    finally:
        g.stop_all()
        gb.stop_all()
    s = json.loads(stats.read_text()) if stats.exists() else {}
    tr = json.loads(trace.read_text()) if trace.exists() else None
    w = window(s, t0, t1, tr)
    imu_rate = 1000.0
    return {"mode": mode, "loop": ("quad_control rate_controller" if use_rc else
                                   "mavlink_test_responder (RateController core, newest sample only)" if mode == "motors"
                                   else "mavlink_test_responder (500 Hz InnerLoopCommand)"),
            "executor": executor, "priority": prio, **{k: _r(v) for k, v in w.items() if k != "legs_ms"},
            "answered": _r(w["n"] / (imu_rate * (t1 - t0) / (1 if mode == "motors" else 2)), 3),
            "legs_ms": w.get("legs_ms"), "vehicle_overruns": s.get("overruns"), "cpu_pct": cpu,
            "ctx_switches_per_s": csw, "load_average": round(load0, 2),
            "whole_run_p50_ms": _r(s.get("roundtrip_p50_ms")), "whole_run_p99_ms": _r(s.get("roundtrip_p99_ms")),
            "timesync_rtt_ms": d.get("timesync.rtt_ms")}


ECHO = r"""
import sys, time
from quad_mavlink.link import MavEndpoint
from quad_mavlink.mav import mavlink as ML
ep = MavEndpoint(sys.argv[1], 1, 191)
end = time.monotonic() + float(sys.argv[2]); hb = 0.0
while time.monotonic() < end:
    if time.monotonic() > hb:
        hb = time.monotonic() + 1.0
        ep.send(ML.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3))
    ep.wait(0.05)
    for m in ep.poll():
        if m.get_type() == "HIGHRES_IMU":
            ep.send(ML.MAVLink_set_actuator_control_target_message(m.time_usec, 0, 1, 1, [0.0] * 8))
"""


def baseline_echo(env, logdir, nice: int, seconds: float = 8.0) -> dict:
    """The floor under the current machine load: sim_vehicle <-> a pure-pymavlink echo (no ROS, no bridge)."""
    import subprocess
    port = free_udp_port()
    stats = logdir / "vehicle_echo.json"
    g = ProcessGroup(logdir / "echo", env=env)
    try:
        g.start("vehicle", "quad_mavlink", "sim_vehicle",
                args=["--link", f"udpin:127.0.0.1:{port}", "--gcs", "none", "--stats-file", str(stats),
                      "--stats-samples", "--set", "arm_requires_setpoint=false", "--status-period", "0"])
        # (own session: its priority must not become that of the bench's session, see prioritise)
        echo = subprocess.Popen([sys.executable, "-c", ECHO, f"udpout:127.0.0.1:{port}", str(seconds + 1.0)], env=env,
                                start_new_session=True)
        time.sleep(0.5)
        prio = prioritise({"vehicle": g.nodes["vehicle"].pid, "echo": echo.pid}, nice)
        t0 = time.monotonic() + 0.5
        echo.wait(timeout=seconds + 30)
        t1 = time.monotonic()
    finally:
        g.stop_all()
    s = json.loads(stats.read_text()) if stats.exists() else {}
    w = window(s, t0, t1)
    return {"priority": prio, **{k: _r(v) for k, v in w.items()}}


def throughput(env, logdir, rates=(1000, 2000, 4000), seconds: float = 3.0) -> list:
    port = free_udp_port()
    g = ProcessGroup(logdir / "throughput", env=env)
    out = []
    codec = ML.MAVLink(None, 1, 1)
    frames = [ML.MAVLink_highres_imu_message(1000 * k, 0.01, -0.02, -9.81, 0.001, 0.002, 0.003, 0, 0, 0, 0, 0, 0,
                                             20.0, 0x3F, 0).pack(codec) for k in range(1, 40001)]
    hb = ML.MAVLink_heartbeat_message(2, 0, 1, 1, 3, 3).pack(codec)
    try:
        g.start("mavlink_bridge", "quad_mavlink", "mavlink_bridge",
                params={"url": f"udpin:127.0.0.1:{port}", "timesync_rate": 0.0})
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        with probe("bench_tp") as pr:
            diag = pr.subscribe("/diagnostics", DiagnosticArray, qos=10)
            end = time.monotonic() + 30.0
            while time.monotonic() < end and diag_values(diag).get("link") != "connected":
                sock.sendto(hb, ("127.0.0.1", port))
                pr.spin_for(0.2)
            k = 0
            for rate in rates:
                pid = g.nodes["mavlink_bridge"].pid
                sock.sendto(hb, ("127.0.0.1", port))
                pr.spin_for(1.2)
                n0 = int(diag_values(diag).get("rx.imu", 0))
                c0, t0 = cpu_s(pid), time.monotonic()
                sent, next_hb = 0, t0
                while time.monotonic() - t0 < seconds:
                    now = time.monotonic()
                    due = int((now - t0) * rate)
                    while sent < due:
                        sock.sendto(frames[k % len(frames)], ("127.0.0.1", port))
                        sent += 1
                        k += 1
                    if now >= next_hb:
                        next_hb = now + 0.5
                        sock.sendto(hb, ("127.0.0.1", port))
                    time.sleep(0.0005)
                t1 = time.monotonic()
                cpu = 100.0 * (cpu_s(pid) - c0) / (t1 - t0)
                pr.spin_for(2.2)      # two diagnostics periods: the counter includes the whole burst
                n1 = int(diag_values(diag).get("rx.imu", 0))
                d = diag_values(diag)
                out.append({"offered_per_s": round(sent / (t1 - t0)), "published": n1 - n0, "sent": sent,
                            "published_per_s": round((n1 - n0) / (t1 - t0)), "bridge_cpu_pct": round(cpu, 1),
                            "rx_stamp_adjusted": d.get("rx.imu_stamp_adjusted")})
                print(f"  offered {out[-1]['offered_per_s']}/s -> published {out[-1]['published_per_s']}/s "
                      f"({n1 - n0}/{sent}), bridge CPU {cpu:.0f} %", flush=True)
        sock.close()
    finally:
        g.stop_all()
    return out


def vehicle_flights(env, logdir, mission: str = "circle") -> dict:
    """The two emulated-autopilot flights of ``./quad fly --link`` (see the module doc, item 5)."""
    from quad_mavlink.testing import fly_emulated

    res = {}
    manual = 0
    for ap_name, sets in (("ardupilot", ["guid_options=8"]), ("px4", [])):
        out = Path(logdir) / f"vehicle_fly_{ap_name}"
        w0 = time.monotonic()
        r = fly_emulated(ap_name, out, env, vehicle_sets=sets, fly_args=["--mission", mission])
        summ = {}
        sfile = out / "run" / "summary.json"
        if sfile.exists():
            summ = json.loads(sfile.read_text())
        verdict = next((ln for ln in r["out"].splitlines() if ln.startswith("verdict: ")), "no verdict line")
        flown = r["rc"] == 0 and verdict.startswith("verdict: FLOWN")
        manual += 0 if flown else 1
        rtf = summ.get("rtf") or 0.0
        cpu = summ.get("cpu_cores_total")
        res[f"vehicle_fly_{ap_name}_rmse_m"] = _r(summ.get("rmse_m"), 4) if flown else None
        res[f"vehicle_fly_{ap_name}_max_err_m"] = _r(summ.get("max_err_m"), 4) if flown else None
        res[f"vehicle_fly_{ap_name}_cpu_cores"] = _r(cpu / rtf, 3) if (cpu and rtf) else None
        res[f"vehicle_fly_{ap_name}_verdict"] = verdict
        print(f"  {ap_name}: rc {r['rc']}, {verdict}; RMSE {summ.get('rmse_m')}, wall {time.monotonic() - w0:.0f} s, "
              f"CPU {cpu} cores at RTF {rtf}", flush=True)
    res["manual_steps"] = manual
    return res


def main() -> None:
    import argparse
    ap = argparse.ArgumentParser(description="MAVLink bridge benchmark")
    ap.add_argument("--repeat", type=int, default=1, help="run every round-trip case this many times")
    ap.add_argument("--seconds", type=float, default=8.0, help="measurement window of each round-trip case")
    ap.add_argument("--nice", type=int, default=-10, help="niceness of vehicle, bridge and rate loop (0 = leave)")
    ap.add_argument("--cases", default="rc,responder,rates",
                    help="round-trip cases: rc (rate_controller), responder, rates, rc_nice0 (rc without priority), "
                         "rc_single (SingleThreadedExecutor bridge)")
    ap.add_argument("--no-throughput", action="store_true")
    ap.add_argument("--vehicle-flights", default="on", choices=("on", "off", "only"),
                    help="the ./quad fly --link flights against the emulated ArduPilot and PX4 (item 5)")
    opts = ap.parse_args()
    # our own DDS domain for the children *and* this process's probes
    os.environ.setdefault("ROS_DOMAIN_ID", str(random.Random().randint(1, 100)))
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env = dict(os.environ)
    logdir = Path(os.environ.get("QUAD_BENCH_DIR", f"/tmp/quad_bench_mavlink_{os.getpid()}"))
    logdir.mkdir(parents=True, exist_ok=True)
    load0 = os.getloadavg()[0]
    print(f"MAVLink bridge benchmark (logs in {logdir}); load average {load0:.2f} on {os.cpu_count()} cores",
          flush=True)
    if opts.vehicle_flights == "only":
        print("vehicle flights: ./quad fly --link against sim_vehicle --autopilot ardupilot | px4", flush=True)
        res = vehicle_flights(env, logdir)
        res["load_average_start"] = round(load0, 2)
        print(json.dumps(res))
        return
    loop_rc = "rate_controller" if have_rate_controller() else "responder"
    cases = {"rc": ("motors", loop_rc, opts.nice, "events"), "responder": ("motors", "responder", opts.nice, "events"),
             "rates": ("rates", "responder", opts.nice, "events"), "rc_nice0": ("motors", loop_rc, 0, "events"),
             "rc_single": ("motors", loop_rc, opts.nice, "single")}
    rts = {}
    for rep in range(opts.repeat):
        for name in [c.strip() for c in opts.cases.split(",") if c.strip()]:
            mode, loop, nice, ex = cases[name]
            print(f"round trip [{name} #{rep + 1}]: {mode} mode, {loop}, bridge executor {ex}, nice {nice}", flush=True)
            r = roundtrip(env, logdir, mode, loop, nice, opts.seconds, ex, tag=f"{name}_{rep}")
            print(f"  {r['loop']}: p50 {r['p50_ms']} ms, p90 {r['p90_ms']} ms, p99 {r['p99_ms']} ms over {r['n']} "
                  f"round trips (answered {r['answered']}), CPU {r['cpu_pct']}, load {r['load_average']}", flush=True)
            for k, v in (r.get("legs_ms") or {}).items():
                print(f"    {k:22s} p50 {v['p50']} p90 {v['p90']} p99 {v['p99']} ms", flush=True)
            rts.setdefault(name, []).append(r)
    print("baseline: sim_vehicle <-> pure pymavlink echo (no ROS, no bridge)", flush=True)
    base = baseline_echo(env, logdir, opts.nice)
    print(f"  p50 {base['p50_ms']} ms, p99 {base['p99_ms']} ms over {base['n']} round trips", flush=True)
    tp = []
    if not opts.no_throughput:
        print("throughput: HIGHRES_IMU blasted at the bridge", flush=True)
        tp = throughput(env, logdir)
    sustained = max((t["published_per_s"] for t in tp if t["published"] >= 0.98 * t["sent"]), default=None)

    def summary(runs):
        p50 = [r["p50_ms"] for r in runs if r["p50_ms"] is not None]
        p99 = [r["p99_ms"] for r in runs if r["p99_ms"] is not None]
        return {"p50_ms_median": _r(pct(p50, 50)), "p50_ms_range": [_r(min(p50)), _r(max(p50))] if p50 else None,
                "p99_ms_median": _r(pct(p99, 50)), "p99_ms_range": [_r(min(p99)), _r(max(p99))] if p99 else None,
                "answered_median": _r(pct([r["answered"] for r in runs], 50)),
                "bridge_cpu_pct_median": _r(pct([r["cpu_pct"]["bridge"] for r in runs], 50), 1),
                "load_average": [r["load_average"] for r in runs]}

    veh = {}
    if opts.vehicle_flights == "on":
        print("vehicle flights: ./quad fly --link against sim_vehicle --autopilot ardupilot | px4", flush=True)
        veh = vehicle_flights(env, logdir)
    summ = {k: summary(v) for k, v in rts.items()}
    head = summ.get("rc") or next(iter(summ.values()), {})
    res = {"imu_msgs_per_s": sustained,
           "imu_msgs_per_s_max_published": max((t["published_per_s"] for t in tp), default=None),
           "roundtrip_p50_ms": head.get("p50_ms_median"), "roundtrip_p99_ms": head.get("p99_ms_median"),
           "roundtrip_loop": (rts.get("rc") or next(iter(rts.values())))[0]["loop"],
           "roundtrip_priority": (rts.get("rc") or next(iter(rts.values())))[0]["priority"],
           "bridge_cpu_pct": head.get("bridge_cpu_pct_median"), **veh,
           "summary": summ, "roundtrips": rts, "baseline_echo_no_ros": base, "throughput": tp,
           "load_average_start": round(load0, 2), "load_average_end": round(os.getloadavg()[0], 2),
           "targets": {"imu_msgs_per_s": ">= 1000", "roundtrip_p50_ms": "<= 1.5", "roundtrip_p99_ms": "<= 5",
                       "vehicle_fly_ardupilot_rmse_m": "<= 0.05", "vehicle_fly_px4_rmse_m": "<= 0.05",
                       "manual_steps": "0"}}
    print(json.dumps(res))


if __name__ == "__main__":
    main()
