"""./quad live (quad_bringup.cli.live): a Foxglove WebSocket client (a minimal one, stdlib only: the
`websockets` package is not installed) connects, reads the advertised channels, subscribes to the vehicle
pose (foxglove.PoseInFrame, protobuf) and the rotor-command plot (JSON schema) and checks that the
messages it receives decode with the advertised schema and carry what the test published on the ROS side."""
from __future__ import annotations

import base64
import json
import os
import re
import socket
import struct
import subprocess
import sys
import threading
import time

import pytest


class WsClient:
    """RFC 6455 client: handshake with the Foxglove subprotocols, masked text frames out, frames in."""

    def __init__(self, host: str, port: int, timeout: float = 10.0):
        self.s = socket.create_connection((host, port), timeout=timeout)
        key = base64.b64encode(os.urandom(16)).decode()
        self.s.sendall((f"GET / HTTP/1.1\r\nHost: {host}:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                        f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
                        f"Sec-WebSocket-Protocol: foxglove.sdk.v1, foxglove.websocket.v1\r\n\r\n").encode())
        head = b""
        while b"\r\n\r\n" not in head:
            chunk = self.s.recv(1)
            assert chunk, "connection closed during the handshake"
            head += chunk
        text = head.decode()
        assert text.startswith("HTTP/1.1 101"), text
        self.protocol = re.search(r"(?i)sec-websocket-protocol:\s*(\S+)", text).group(1)

    def _read(self, n: int) -> bytes:
        buf = b""
        while len(buf) < n:
            chunk = self.s.recv(n - len(buf))
            assert chunk, "connection closed"
            buf += chunk
        return buf

    def recv(self):
        """(opcode, payload) of the next complete message (fragments joined)."""
        data, op0 = b"", None
        while True:
            b0, b1 = self._read(2)
            op, fin = b0 & 0x0F, b0 & 0x80
            n = b1 & 0x7F
            if n == 126:
                n = struct.unpack(">H", self._read(2))[0]
            elif n == 127:
                n = struct.unpack(">Q", self._read(8))[0]
            mask = self._read(4) if b1 & 0x80 else None
            payload = self._read(n)
            if mask:
                payload = bytes(c ^ mask[i % 4] for i, c in enumerate(payload))
            if op == 9:                       # ping -> pong
                self._send(10, payload)
                continue
            if op in (1, 2):
                op0 = op
            data += payload
            if fin:
                return op0 if op0 is not None else op, data

    def _send(self, op: int, payload: bytes) -> None:
        mask = os.urandom(4)
        n = len(payload)
        head = bytes([0x80 | op])
        if n < 126:
            head += bytes([0x80 | n])
        elif n < 65536:
            head += bytes([0x80 | 126]) + struct.pack(">H", n)
        else:
            head += bytes([0x80 | 127]) + struct.pack(">Q", n)
        self.s.sendall(head + mask + bytes(c ^ mask[i % 4] for i, c in enumerate(payload)))

    def send_json(self, obj) -> None:
        self._send(1, json.dumps(obj).encode())

    def close(self) -> None:
        try:
            self._send(8, b"")
        finally:
            self.s.close()


def pb_fields(buf: bytes) -> dict:
    """Protobuf wire format -> {field number: [values]} (varint, 64-bit, length-delimited, 32-bit); raises on
    malformed input, so a payload that is not protobuf fails the test."""
    out, i = {}, 0
    while i < len(buf):
        key, i = _varint(buf, i)
        num, wt = key >> 3, key & 7
        if wt == 0:
            v, i = _varint(buf, i)
        elif wt == 1:
            v, i = struct.unpack_from("<d", buf, i)[0], i + 8
        elif wt == 2:
            n, i = _varint(buf, i)
            v, i = buf[i:i + n], i + n
            assert i <= len(buf), "truncated field"
        elif wt == 5:
            v, i = struct.unpack_from("<f", buf, i)[0], i + 4
        else:
            raise AssertionError(f"wire type {wt}")
        out.setdefault(num, []).append(v)
    return out


def _varint(buf, i):
    shift = v = 0
    while True:
        b = buf[i]
        i += 1
        v |= (b & 0x7F) << shift
        if not b & 0x80:
            return v, i
        shift += 7


@pytest.fixture
def live(ros_env):
    p = subprocess.Popen([sys.executable, "-m", "quad_bringup.cli.live", "--live-port", "0"], env=ros_env,
                         stderr=subprocess.PIPE, text=True)
    lines = []
    t = threading.Thread(target=lambda: [lines.append(x) for x in p.stderr], daemon=True)
    t.start()
    port = None
    end = time.monotonic() + 60.0
    while port is None and time.monotonic() < end and p.poll() is None:
        for x in list(lines):
            m = re.search(r"ws://127\.0\.0\.1:(\d+)", x)
            if m:
                port = int(m.group(1))
        time.sleep(0.1)
    try:
        assert port, "".join(lines)
        yield port
    finally:
        p.terminate()
        try:
            p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def test_live_serves_pose_and_rotor_plot(probe, live):
    from nav_msgs.msg import Odometry

    from quad_interfaces.msg import RotorCommand

    pub_odom = probe.node.create_publisher(Odometry, "ground_truth/odom", 10)
    pub_rotor = probe.node.create_publisher(RotorCommand, "rotor_cmd", 10)
    stop = threading.Event()

    def feed():
        k = 0
        while not stop.is_set():
            k += 1
            o = Odometry()
            o.header.frame_id, o.child_frame_id = "map", "base_link"
            o.header.stamp.sec, o.header.stamp.nanosec = divmod(k * 50_000_000, 1_000_000_000)
            o.pose.pose.position.x, o.pose.pose.position.y, o.pose.pose.position.z = 0.01 * k, -0.5, 1.25
            o.pose.pose.orientation.w = 1.0
            pub_odom.publish(o)
            r = RotorCommand()
            r.header = o.header
            r.n = [0.1, 0.2, 0.3, 0.4]
            r.thrust, r.armed = 4.9, True
            pub_rotor.publish(r)
            probe.executor.spin_once(timeout_sec=0.0)
            time.sleep(0.05)

    th = threading.Thread(target=feed, daemon=True)
    th.start()
    ws = WsClient("127.0.0.1", live)
    try:
        channels = {}
        end = time.monotonic() + 30.0
        while time.monotonic() < end and not {"/vehicle/pose", "/plot/rotor_cmd", "/scene"} <= set(channels):
            op, data = ws.recv()
            if op == 1:
                msg = json.loads(data)
                if msg.get("op") == "advertise":
                    channels.update({c["topic"]: c for c in msg["channels"]})
        pose_ch, rotor_ch = channels["/vehicle/pose"], channels["/plot/rotor_cmd"]
        assert pose_ch["schemaName"] == "foxglove.PoseInFrame" and pose_ch["encoding"] == "protobuf"
        assert channels["/scene"]["schemaName"] == "foxglove.SceneUpdate"
        assert rotor_ch["encoding"] == "json"
        rotor_schema = json.loads(rotor_ch["schema"])
        ws.send_json({"op": "subscribe", "subscriptions": [{"id": 1, "channelId": pose_ch["id"]},
                                                           {"id": 2, "channelId": rotor_ch["id"]}]})
        got = {1: [], 2: []}
        end = time.monotonic() + 30.0
        while time.monotonic() < end and (len(got[1]) < 3 or len(got[2]) < 3):
            op, data = ws.recv()
            if op == 2 and data[0] == 0x01:
                sub_id, _log_time = struct.unpack_from("<IQ", data, 1)
                got.setdefault(sub_id, []).append(data[13:])
        assert len(got[1]) >= 3 and len(got[2]) >= 3, {k: len(v) for k, v in got.items()}
        for payload in got[1]:
            f = pb_fields(payload)                       # PoseInFrame: 1 timestamp, 2 frame_id, 3 pose
            assert f[2] == [b"map"]
            pos = pb_fields(pb_fields(f[3][0])[1][0])    # Pose: 1 position (Vector3: 1 x, 2 y, 3 z)
            assert pos[2] == [-0.5] and pos[3] == [1.25], pos
            assert 0.0 < pos[1][0] < 1e3
        for payload in got[2]:
            m = json.loads(payload)
            assert set(rotor_schema["required"]) <= set(m) <= set(rotor_schema["properties"])
            assert m["n"] == [0.1, 0.2, 0.3, 0.4] and m["thrust"] == 4.9 and m["armed"] is True
            assert isinstance(m["timestamp"], float)
    finally:
        stop.set()
        th.join(timeout=2)
        ws.close()


def test_fly_live_hook_serves_on_the_requested_port(ros_env, monkeypatch):
    """``./quad fly --live`` starts the live server through ``quad_bringup.cli.live.spawn`` (the flight itself is
    covered elsewhere): a client reaches it on the requested loopback port and gets the advertised channels."""
    from quad_bringup.cli.live import spawn
    from quad_bringup.fly import parse_args

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    a = parse_args(["--live", "--live-port", str(port), "--mission", "hover"])
    for k, v in ros_env.items():
        monkeypatch.setenv(k, v)
    proc = spawn(a.live_host, a.live_port)
    try:
        ws = None
        end = time.monotonic() + 60.0
        while ws is None and time.monotonic() < end:
            try:
                ws = WsClient("127.0.0.1", port)
            except OSError:
                assert proc.poll() is None, "the live server exited"
                time.sleep(0.2)
        assert ws is not None
        topics = set()
        while "/scene" not in topics or "/plot/rotor_cmd" not in topics:
            op, data = ws.recv()
            if op == 1 and json.loads(data).get("op") == "advertise":
                topics |= {c["topic"] for c in json.loads(data)["channels"]}
        assert {"/tf", "/vehicle/pose", "/estimate/pose"} <= topics
        ws.close()
    finally:
        proc.terminate()
        proc.wait(timeout=10)
