#!/usr/bin/env python3
"""MAVLink bridge benchmark (loopback only).

1. Round trip, motors mode: ``sim_vehicle`` (1 kHz HIGHRES_IMU) -> ``mavlink_bridge`` -> imu/data_raw ->
   rate loop -> rotor_cmd -> bridge -> SET_ACTUATOR_CONTROL_TARGET back at the vehicle, which matches
   each setpoint to the IMU message it answers (its time field) and measures the wall-clock round trip.
   The rate loop is the lead's ``quad_control rate_controller`` node when it is installed (armed, with a
   hover inner-loop command published here), else ``quad_mavlink mavlink_test_responder`` (the project's
   RateController core in a minimal node); the JSON says which. Run with the default executor and with
   QUAD_EXECUTOR=events (the EventsExecutor) for the bridge.
2. Round trip, rates mode: the responder answers every 2nd IMU sample with an InnerLoopCommand (a
   500 Hz position loop); SET_ATTITUDE_TARGET back at the vehicle.
3. Baseline: sim_vehicle <-> a pure-pymavlink echo process (no ROS, no bridge): the round-trip floor of
   the vehicle process, UDP and Python scheduling under the machine's current load.
4. Throughput: pre-packed HIGHRES_IMU frames blasted at the bridge at 1, 2 and 4 kHz; the rate the
   bridge publishes on imu/data_raw comes from its /diagnostics counter.

CPU: utime + stime of the bridge process over the measurement window (100 % = one core).
The last line is one JSON object.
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
from quad_bringup.testing import probe  # noqa: E402
from quad_common.node_base import QOS_CONTROL  # noqa: E402
from quad_common.vehicle import VehicleParams  # noqa: E402
from quad_interfaces.msg import InnerLoopCommand  # noqa: E402
from quad_mavlink.link import free_udp_port  # noqa: E402
from quad_mavlink.mav import mavlink as ML  # noqa: E402
from quad_mavlink.testing import diag_values  # noqa: E402

HUMMINGBIRD = ROOT / "config" / "hummingbird.yaml"


def cpu_s(pid: int) -> float:
    f = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
    return (int(f[11]) + int(f[12])) / os.sysconf("SC_CLK_TCK")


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


def roundtrip(env, logdir, mode: str, executor: str, seconds: float = 8.0) -> dict:
    port = free_udp_port()
    stats = logdir / f"vehicle_{mode}_{executor}.json"
    benv = dict(env)
    benv["QUAD_EXECUTOR"] = executor
    g = ProcessGroup(logdir / f"{mode}_{executor}", env=env)
    gb = ProcessGroup(logdir / f"{mode}_{executor}_bridge", env=benv)
    use_rc = mode == "motors" and have_rate_controller()
    vp = VehicleParams()
    try:
        g.start("vehicle", "quad_mavlink", "sim_vehicle",
                args=["--link", f"udpin:127.0.0.1:{port}", "--gcs", "none", "--stats-file", str(stats),
                      "--set", "setpoint_timeout=0.5", "--set", "telemetry_rate=200", "--status-period", "0"])
        bparams = {"url": f"udpout:127.0.0.1:{port}", "command_mode": mode}
        if use_rc:
            bparams.update(odom_topic="odom", attitude_topic="imu/data")
        gb.start("mavlink_bridge", "quad_mavlink", "mavlink_bridge", params=bparams,
                 params_file=str(HUMMINGBIRD) if HUMMINGBIRD.exists() else None)
        if use_rc:
            g.start("rate_controller", "quad_control", "rate_controller",
                    params_file=str(HUMMINGBIRD) if HUMMINGBIRD.exists() else None)
        else:
            g.start("responder", "quad_mavlink", "mavlink_test_responder",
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

            def spin(sec):
                pr.spin_for(sec)

            end = time.monotonic() + 30.0
            while time.monotonic() < end and int(diag_values(diag).get("rx.setpoints_sent", 0)) < 500:
                spin(0.2)
            if use_rc:
                r = call(pr, pr.node, "arm", SetBool.Request(data=True))
                print(f"  rate_controller arm: {r}", flush=True)
            r = call(pr, pr.node, "mavlink/arm", SetBool.Request(data=True))
            print(f"  vehicle arm: {r}", flush=True)
            spin(1.0)
            pid = gb.nodes["mavlink_bridge"].pid
            c0, t0 = cpu_s(pid), time.monotonic()
            spin(seconds)
            cpu = 100.0 * (cpu_s(pid) - c0) / (time.monotonic() - t0)
            d = diag_values(diag)
    finally:
        g.stop_all()
        gb.stop_all()
    s = json.loads(stats.read_text()) if stats.exists() else {}
    return {"mode": mode, "executor": executor, "loop": "quad_control rate_controller" if use_rc else
            "mavlink_test_responder (RateController core)" if mode == "motors" else
            "mavlink_test_responder (500 Hz InnerLoopCommand)",
            "p50_ms": s.get("roundtrip_p50_ms"), "p99_ms": s.get("roundtrip_p99_ms"), "n": s.get("roundtrip_n"),
            "vehicle_overruns": s.get("overruns"), "bridge_cpu_pct": round(cpu, 1),
            "imu_stamp_adjusted": d.get("rx.imu_stamp_adjusted"), "timesync_rtt_ms": d.get("timesync.rtt_ms")}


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


def baseline_echo(env, logdir, seconds: float = 8.0) -> dict:
    """The floor under the current machine load: sim_vehicle <-> a pure-pymavlink echo (no ROS, no bridge)."""
    import subprocess
    port = free_udp_port()
    stats = logdir / "vehicle_echo.json"
    g = ProcessGroup(logdir / "echo", env=env)
    try:
        g.start("vehicle", "quad_mavlink", "sim_vehicle",
                args=["--link", f"udpin:127.0.0.1:{port}", "--gcs", "none", "--stats-file", str(stats),
                      "--set", "arm_requires_setpoint=false", "--status-period", "0"])
        subprocess.run([sys.executable, "-c", ECHO, f"udpout:127.0.0.1:{port}", str(seconds)], env=env,
                       timeout=seconds + 30)
    finally:
        g.stop_all()
    s = json.loads(stats.read_text()) if stats.exists() else {}
    return {"p50_ms": s.get("roundtrip_p50_ms"), "p99_ms": s.get("roundtrip_p99_ms"), "n": s.get("roundtrip_n")}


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


def main() -> None:
    # our own DDS domain for the children *and* this process's probes
    os.environ.setdefault("ROS_DOMAIN_ID", str(random.Random().randint(1, 100)))
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env = dict(os.environ)
    logdir = Path(os.environ.get("QUAD_BENCH_DIR", f"/tmp/quad_bench_mavlink_{os.getpid()}"))
    logdir.mkdir(parents=True, exist_ok=True)
    load0 = os.getloadavg()[0]
    print(f"MAVLink bridge benchmark (logs in {logdir}); load average {load0:.2f} on {os.cpu_count()} cores",
          flush=True)
    rts = []
    for mode, ex in (("motors", "single"), ("motors", "events"), ("rates", "events")):
        print(f"round trip: {mode} mode, bridge executor {ex}", flush=True)
        r = roundtrip(env, logdir, mode, ex)
        print(f"  {r['loop']}: p50 {r['p50_ms']} ms, p99 {r['p99_ms']} ms over {r['n']} round trips, "
              f"bridge CPU {r['bridge_cpu_pct']} %", flush=True)
        rts.append(r)
    print("baseline: sim_vehicle <-> pure pymavlink echo (no ROS, no bridge)", flush=True)
    base = baseline_echo(env, logdir)
    print(f"  p50 {base['p50_ms']} ms, p99 {base['p99_ms']} ms over {base['n']} round trips", flush=True)
    print("throughput: HIGHRES_IMU blasted at the bridge", flush=True)
    tp = throughput(env, logdir)
    sustained = max((t["published_per_s"] for t in tp if t["published"] >= 0.98 * t["sent"]), default=0)
    best = min((r for r in rts if r["mode"] == "motors" and r["p50_ms"] is not None),
               key=lambda r: r["p50_ms"], default=rts[0])
    res = {"imu_msgs_per_s": sustained,
           "imu_msgs_per_s_max_published": max(t["published_per_s"] for t in tp),
           "roundtrip_p50_ms": round(best["p50_ms"], 3) if best["p50_ms"] is not None else None,
           "roundtrip_p99_ms": round(best["p99_ms"], 3) if best["p99_ms"] is not None else None,
           "roundtrip_executor": best["executor"], "roundtrip_loop": best["loop"],
           "bridge_cpu_pct": best["bridge_cpu_pct"],
           "roundtrips": rts, "baseline_echo_no_ros": base, "throughput": tp,
           "load_average_start": round(load0, 2), "load_average_end": round(os.getloadavg()[0], 2),
           "targets": {"imu_msgs_per_s": ">= 1000", "roundtrip_p50_ms": "<= 1.5", "roundtrip_p99_ms": "<= 5"}}
    print(json.dumps(res))


if __name__ == "__main__":
    main()
