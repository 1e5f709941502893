"""Helpers for the MAVLink tests and bench (no ROS imports): a scripted vehicle that runs in a
background thread, garbage / forged-frame generators, /diagnostics and log readers."""
from __future__ import annotations

import json
import random
import socket
import threading
import time
from collections import Counter

from . import mav
from .link import MavEndpoint
from .mav import mavlink as ML


class FakeVehicle:
    """A minimal MAVLink vehicle: HEARTBEAT at 1 Hz and HIGHRES_IMU at ``imu_rate`` while
    ``sending``; answers TIMESYNC and COMMAND_LONG; records what it receives (``counts``, ``last``,
    ``msgs[name]`` = [(arrival monotonic s, msg)], the last 5000 per type)."""

    def __init__(self, url: str, system_id: int = 1, component_id: int = 1, imu_rate: float = 200.0,
                 autopilot: int = mav.MAV_AUTOPILOT_GENERIC, signing_key: bytes | None = None):
        self.ep = MavEndpoint(url, system_id, component_id, signing_key=signing_key)
        self.imu_rate = float(imu_rate)
        self.autopilot = autopilot
        self.sending = True
        self.counts: Counter = Counter()
        self.last: dict = {}
        self.msgs: dict = {}
        self._lock = threading.Lock()
        self._stop = False
        self._t0 = time.monotonic()
        self._th = threading.Thread(target=self._run, daemon=True)

    def start(self) -> "FakeVehicle":
        self._th.start()
        return self

    def stop(self) -> None:
        self._stop = True
        self._th.join(2.0)
        self.ep.close()

    def count(self, name: str) -> int:
        with self._lock:
            return self.counts[name]

    def boot_us(self, at: float | None = None) -> int:
        """The vehicle's boot clock (us) now, or at monotonic time ``at``."""
        return int(((time.monotonic() if at is None else at) - self._t0) * 1e6)

    def received(self, name: str) -> list:
        with self._lock:
            return list(self.msgs.get(name, ()))

    def _run(self) -> None:
        ep = self.ep
        next_hb = next_imu = time.monotonic()
        while not self._stop:
            now = time.monotonic()
            if self.sending and now >= next_hb:
                next_hb = now + 1.0
                ep.send(ML.MAVLink_heartbeat_message(mav.MAV_TYPE_QUADROTOR, self.autopilot,
                                                     mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 1, 3, 3))
            if self.sending and now >= next_imu:
                next_imu = now + 1.0 / self.imu_rate
                ep.send(ML.MAVLink_highres_imu_message(self.boot_us(), 0.0, 0.0, -9.81, 0.0, 0.0, 0.0, 0, 0, 0,
                                                       0, 0, 0, 20.0, 0x3F, 0))
            ep.wait(max(0.0, min(next_hb, next_imu) - time.monotonic()) if self.sending else 0.01)
            for m in ep.poll():
                name = m.get_type()
                with self._lock:
                    self.counts[name] += 1
                    self.last[name] = m
                    lst = self.msgs.setdefault(name, [])
                    lst.append((time.monotonic(), m))
                    if len(lst) > 5000:
                        del lst[:1000]
                if name == "TIMESYNC" and m.tc1 == 0 and self.sending:
                    ep.send(ML.MAVLink_timesync_message(self.boot_us() * 1000, m.ts1))
                elif name == "COMMAND_LONG":
                    ep.send(ML.MAVLink_command_ack_message(m.command, mav.MAV_RESULT_ACCEPTED, 0, 0, 0, 0))


def garbage_datagrams(n: int, seed: int = 0, max_len: int = 300) -> list:
    rng = random.Random(seed)
    return [bytes(rng.getrandbits(8) for _ in range(rng.randint(1, max_len))) for _ in range(n)]


def forged_frames(system_id: int = 1, component_id: int = 1) -> list:
    """A CRC-broken HEARTBEAT, an unknown message id, and a valid HIGHRES_IMU with NaN values."""
    codec = ML.MAVLink(None, system_id, component_id)
    hb = bytearray(ML.MAVLink_heartbeat_message(2, 0, 0, 0, 3, 3).pack(codec))
    hb[-1] ^= 0xFF
    unknown = bytes([0xFD, 3, 0, 0, 0, system_id, component_id]) + (50000).to_bytes(3, "little") + b"abc\x00\x00"
    nan = float("nan")
    bad_imu = ML.MAVLink_highres_imu_message(1, nan, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 20.0, 0x3F, 0).pack(codec)
    return [bytes(hb), unknown, bad_imu]


def blast(port: int, datagrams, host: str = "127.0.0.1", pause_every: int = 50, pause_s: float = 0.005) -> None:
    """Send datagrams to host:port in bursts (the receiver's kernel queue is finite)."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        for i, d in enumerate(datagrams):
            s.sendto(d, (host, port))
            if pause_every and i % pause_every == pause_every - 1:
                time.sleep(pause_s)
    finally:
        s.close()


def diag_values(diag_msgs, node_substring: str = "mavlink_bridge") -> dict:
    """The key/values of the newest /diagnostics status whose name contains ``node_substring``."""
    for arr in reversed(diag_msgs):
        for st in arr.status:
            if node_substring in st.name and not st.name.endswith("_commands"):
                d = {kv.key: kv.value for kv in st.values}
                d["_message"] = st.message
                d["_level"] = st.level[0] if isinstance(st.level, (bytes, bytearray)) else int(st.level)
                return d
    return {}


def read_truth_log(path) -> list:
    out = []
    try:
        with open(path, encoding="utf-8") as f:
            for line in f:
                line = line.strip()
                if line:
                    try:
                        out.append(json.loads(line))
                    except json.JSONDecodeError:
                        break          # a line being written
    except FileNotFoundError:
        pass
    return out


def read_tlog(path) -> list:
    """All messages of a MAVProxy telemetry log (pymavlink, dialect common)."""
    from pymavlink import mavutil

    mlog = mavutil.mavlink_connection(str(path), dialect="common")
    out = []
    while True:
        m = mlog.recv_match()
        if m is None:
            break
        out.append(m)
    return out


# (re-exported for the tests and the bench)
from quad_common.priority import set_priority  # noqa: E402,F401


def start_vehicle_and_bridge(group, port: int, vehicle_args=(), bridge_params=None) -> None:
    """``sim_vehicle`` sending to 127.0.0.1:``port`` (no ground-station endpoint) and a ``mavlink_bridge``
    listening there, in a quad_bringup ProcessGroup."""
    group.start("vehicle", "quad_mavlink", "sim_vehicle",
                args=["--link", f"udpout:127.0.0.1:{port}", "--gcs", "none", "--status-period", "0",
                      *vehicle_args])
    group.start("mavlink_bridge", "quad_mavlink", "mavlink_bridge",
                params={"url": f"udpin:127.0.0.1:{port}", **(bridge_params or {})})


def spin_publishing(probe, pub, msg, seconds: float, pred=None) -> bool:
    """Publish ``msg`` (stamped now) every 20 ms while spinning ``probe`` for ``seconds`` or until
    ``pred()``; returns ``pred()`` (True without one)."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        msg.header.stamp = probe.node.get_clock().now().to_msg()
        pub.publish(msg)
        probe.spin_for(0.02)
        if pred is not None and pred():
            return True
    return pred() if pred is not None else True


def link_loss_rig(group, probe, port: int):
    """A FakeVehicle listening on 127.0.0.1:``port`` and a bridge sending to it with short link and setpoint
    timeouts (0.6 / 0.2 s), plus the probe's link-state subscription and a rotor_cmd publisher with an
    armed 0.3 command. Returns (vehicle, link states, publisher, message); the caller stops the vehicle."""
    from std_msgs.msg import String

    from quad_common.node_base import QOS_LATCHED
    from quad_interfaces.msg import RotorCommand

    veh = FakeVehicle(f"udpin:127.0.0.1:{port}", imu_rate=100.0).start()
    group.start("mavlink_bridge", "quad_mavlink", "mavlink_bridge",
                params={"url": f"udpout:127.0.0.1:{port}", "link_timeout": 0.6, "setpoint_timeout": 0.2})
    link = probe.subscribe("mavlink/link_state", String, qos=QOS_LATCHED)
    return veh, link, probe.publisher("rotor_cmd", RotorCommand), RotorCommand(n=[0.3, 0.3, 0.3, 0.3], armed=True)


def fly_emulated(autopilot: str, out, env: dict, vehicle_sets=(), fly_args=(), timeout: float = 600.0,
                 on_line=None, lockstep: bool = True) -> dict:
    """``./quad fly --link`` against ``sim_vehicle --autopilot <autopilot>`` (both as processes, loopback;
    ./quad fly starts once the vehicle reports that it is up): the vehicle in lockstep with the stack on its clock (``--vehicle-clock``; results do not depend on the
    machine's load), or in real time. ``on_line(proc, line)`` sees every output line of the fly process
    (e.g. to send it SIGINT). Returns {rc, out (text), vehicle (sim_vehicle stats), truth (its log)}."""
    import os
    import signal
    import subprocess
    import sys
    from pathlib import Path

    from quad_bringup.process_group import resolve_executable

    from .link import free_udp_port

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    port = free_udp_port()
    stats, truth = out / "vehicle_stats.json", out / "truth.jsonl"
    vargs = [resolve_executable("quad_mavlink", "sim_vehicle"), "--link", f"udpin:127.0.0.1:{port}", "--gcs", "none",
             "--status-period", "0", "--stats-file", str(stats), "--truth-log", str(truth), "--truth-rate", "20",
             "--set", f"autopilot={autopilot}", "--nice", "-10"]     # (the sensor source, as the stack's simulator)
    if lockstep:
        # the answered sample may lag: rates mode the position loop (10 ms), motors mode the 1 kHz rotor loop (1 ms)
        vargs += ["--lockstep", "--lockstep-max-lag", "0.001" if autopilot == "generic" else "0.01"]
    for s in vehicle_sets:
        vargs += ["--set", s]
    fargs = [sys.executable, "-u", "-m", "quad_bringup.fly", "--link", f"udpout:127.0.0.1:{port}", "--autopilot",
             autopilot, "--no-plots", "--out", str(out / "run")] + (["--vehicle-clock"] if lockstep else []) \
        + ([] if "--preflight-timeout" in fly_args else ["--preflight-timeout", "90"]) + list(fly_args)
    vlog = open(out / "vehicle.log", "w", encoding="utf-8")
    veh = subprocess.Popen(vargs, stdout=vlog, stderr=subprocess.STDOUT, env=env, start_new_session=True)
    lines = []
    fly = None
    try:
        # the vehicle is up before ./quad fly starts, as a powered vehicle is: measured on the loaded machine,
        # its start-up (imports) alone outlasted the stack's bring-up plus a short --preflight-timeout, and the
        # checklist then refused on "no heartbeat" instead of what the flight was testing
        up_end = time.monotonic() + 120.0
        while time.monotonic() < up_end and veh.poll() is None:
            vlog.flush()
            if "[sim_vehicle] up:" in (out / "vehicle.log").read_text(encoding="utf-8", errors="replace"):
                break
            time.sleep(0.2)
        fly = subprocess.Popen(fargs, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env, text=True,
                               start_new_session=True)
        end = time.monotonic() + timeout
        for line in fly.stdout:
            lines.append(line)
            if on_line is not None:
                on_line(fly, line)
            if time.monotonic() > end:
                fly.send_signal(signal.SIGINT)          # (once: the run then lands and ends)
                end = float("inf")
        rc = fly.wait(timeout=120)
    finally:
        for p in (fly, veh):
            if p is not None and p.poll() is None:
                p.send_signal(signal.SIGINT)
                try:
                    p.wait(timeout=15)
                except subprocess.TimeoutExpired:
                    os.killpg(p.pid, signal.SIGKILL)
                    p.wait(timeout=5)
        vlog.close()
    return {"rc": rc, "out": "".join(lines), "vehicle": json.loads(stats.read_text()) if stats.exists() else {},
            "truth": read_truth_log(truth) if truth.exists() else []}
