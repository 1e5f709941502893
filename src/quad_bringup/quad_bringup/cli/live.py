"""./quad live (and ./quad fly --live): serve a running stack's topics to Foxglove over its WebSocket protocol
with the foxglove-sdk (the role foxglove_bridge plays in a C++ install). Open the Foxglove app, "Open
connection", ``ws://127.0.0.1:8765``, and the layout docs/foxglove_layout.json (docs/live_view.md).

Channels (frame ``map``: ENU, as the stack's ROS topics):

* ``/tf`` foxglove.FrameTransform map -> base_link (the vehicle: ground truth if the simulator runs, else
  the estimate), ``/vehicle/pose`` and ``/estimate/pose`` foxglove.PoseInFrame;
* ``/scene`` foxglove.SceneUpdate: the vehicle (arms and rotors) and the reference, estimate and
  ground-truth paths as line strips (10 Hz);
* ``/plot/rotor_cmd`` (JSON: n[4], thrust, armed, at most ``--plot-hz``), ``/plot/rate_controller_status``
  and ``/plot/position_controller_status`` (JSON: state, saturation flags, thrust, L1 estimate, loop rate).

It listens on 127.0.0.1 unless ``--live-host`` says otherwise: anyone who can reach the port sees the
vehicle's data (the protocol has no authentication). :class:`LiveScene` holds the paths and builds the
Foxglove messages from plain numbers (no rclpy); ``main`` wires the ROS subscriptions into it.
"""
from __future__ import annotations

import math
import sys
import time
from collections import deque

from .args import Parser, check_host, check_port, check_range, run_main

PROG = "./quad live"
DEFAULT_PORT = 8765

ROTOR_SCHEMA = {"type": "object", "title": "quad.RotorCommand",
                "properties": {"timestamp": {"type": "number", "description": "header stamp (s)"},
                               "n": {"type": "array", "items": {"type": "number"},
                                     "description": "normalised rotor commands 1..4"},
                               "thrust": {"type": "number", "description": "total thrust demand (N)"},
                               "armed": {"type": "boolean"}},
                "required": ["timestamp", "n", "thrust", "armed"]}
STATUS_SCHEMA = {"type": "object", "title": "quad.ControllerStatus",
                 "properties": {"timestamp": {"type": "number"}, "node": {"type": "string"},
                                "design": {"type": "string"}, "state": {"type": "integer"},
                                "sat_roll_pitch": {"type": "boolean"}, "sat_thrust": {"type": "boolean"},
                                "sat_yaw": {"type": "boolean"}, "sat_rates": {"type": "boolean"},
                                "thrust": {"type": "number"}, "l1_enabled": {"type": "boolean"},
                                "l1_estimate": {"type": "array", "items": {"type": "number"}},
                                "rejected_inputs": {"type": "integer"}, "stale_events": {"type": "integer"},
                                "loop_rate_hz": {"type": "number"}, "message": {"type": "string"}},
                 "required": ["timestamp", "node", "state", "loop_rate_hz"]}


class LiveScene:
    """The paths and the vehicle of the 3-D view, as Foxglove messages. Positions in map ENU (m), quaternions
    (x, y, z, w) map <- base_link FLU, times in seconds. A path keeps its last ``max_points`` points, one per
    ``min_step`` metres moved."""

    COLORS = {"reference": (0.2, 0.6, 1.0, 1.0), "estimate": (1.0, 0.5, 0.1, 1.0), "truth": (0.3, 0.9, 0.3, 1.0)}

    def __init__(self, arm_length: float = 0.17, max_points: int = 3000, min_step: float = 0.01):
        self.arm = float(arm_length)
        self.min_step = float(min_step)
        self.paths = {k: deque(maxlen=int(max_points)) for k in self.COLORS}
        self.vehicle = None          # (t, (x, y, z), (qx, qy, qz, qw))

    def add(self, path: str, p) -> None:
        buf = self.paths[path]
        if not all(math.isfinite(v) for v in p):
            return
        if buf and math.dist(buf[-1], p) < self.min_step:
            return
        buf.append(tuple(float(v) for v in p))

    def set_vehicle(self, t: float, p, q) -> None:
        if all(math.isfinite(v) for v in (*p, *q)):
            self.vehicle = (t, tuple(p), tuple(q))

    @staticmethod
    def stamp(t: float):
        from foxglove.messages import Timestamp

        t = max(0.0, t) if math.isfinite(t) else 0.0
        sec = int(t)
        return Timestamp(sec, min(999_999_999, int(round((t - sec) * 1e9))))

    @staticmethod
    def pose(p, q):
        from foxglove.messages import Pose, Quaternion, Vector3

        return Pose(position=Vector3(x=p[0], y=p[1], z=p[2]), orientation=Quaternion(x=q[0], y=q[1], z=q[2], w=q[3]))

    def pose_in_frame(self, t: float, p, q):
        from foxglove.messages import PoseInFrame

        return PoseInFrame(timestamp=self.stamp(t), frame_id="map", pose=self.pose(p, q))

    def transform(self):
        from foxglove.messages import FrameTransform, Quaternion, Vector3

        t, p, q = self.vehicle
        return FrameTransform(timestamp=self.stamp(t), parent_frame_id="map", child_frame_id="base_link",
                              translation=Vector3(x=p[0], y=p[1], z=p[2]),
                              rotation=Quaternion(x=q[0], y=q[1], z=q[2], w=q[3]))

    def scene(self, t: float):
        from foxglove.messages import (Color, CubePrimitive, CylinderPrimitive, LinePrimitive, LinePrimitiveLineType,
                                       Point3, SceneEntity, SceneUpdate, Vector3)

        ents = []
        for name, buf in self.paths.items():
            if len(buf) < 2:
                continue
            c = self.COLORS[name]
            line = LinePrimitive(type=LinePrimitiveLineType.LineStrip, pose=self.pose((0, 0, 0), (0, 0, 0, 1)),
                                 thickness=0.02 if name == "reference" else 0.015, scale_invariant=False,
                                 points=[Point3(x=x, y=y, z=z) for x, y, z in buf],
                                 color=Color(r=c[0], g=c[1], b=c[2], a=c[3]))
            ents.append(SceneEntity(timestamp=self.stamp(t), frame_id="map", id=f"{name}_path", lines=[line]))
        if self.vehicle is not None:
            a = self.arm
            grey = Color(r=0.8, g=0.8, b=0.8, a=1.0)
            arms = [CubePrimitive(pose=self.pose((0, 0, 0), (0, 0, 0, 1)), size=Vector3(x=2 * a, y=0.02, z=0.02),
                                  color=grey),
                    CubePrimitive(pose=self.pose((0, 0, 0), (0, 0, 0, 1)), size=Vector3(x=0.02, y=2 * a, z=0.02),
                                  color=grey)]
            rotors = [CylinderPrimitive(pose=self.pose((x, y, 0.02), (0, 0, 0, 1)),
                                        size=Vector3(x=0.2, y=0.2, z=0.01), bottom_scale=1.0, top_scale=1.0,
                                        color=Color(r=1.0, g=0.2, b=0.2, a=0.8) if i == 0 else grey)
                      for i, (x, y) in enumerate(((a, 0.0), (0.0, -a), (-a, 0.0), (0.0, a)))]   # plus layout, 1 front
            ents.append(SceneEntity(timestamp=self.stamp(self.vehicle[0]), frame_id="base_link", id="vehicle",
                                    frame_locked=True, cubes=arms, cylinders=rotors))
        return SceneUpdate(entities=ents)


class LiveServer:
    """The Foxglove WebSocket server with the channels above; ``on_*`` take plain numbers."""

    def __init__(self, host: str = "127.0.0.1", port: int = DEFAULT_PORT, plot_hz: float = 50.0,
                 scene_hz: float = 10.0, arm_length: float = 0.17):
        import foxglove
        from foxglove.channels import FrameTransformChannel, PoseInFrameChannel, SceneUpdateChannel

        self.ctx = foxglove.Context()
        self.server = foxglove.start_server(name="quad", host=host, port=port, context=self.ctx)
        self.ch_tf = FrameTransformChannel("/tf", context=self.ctx)
        self.ch_vehicle = PoseInFrameChannel("/vehicle/pose", context=self.ctx)
        self.ch_est = PoseInFrameChannel("/estimate/pose", context=self.ctx)
        self.ch_scene = SceneUpdateChannel("/scene", context=self.ctx)
        self.ch_rotor = foxglove.Channel("/plot/rotor_cmd", schema=ROTOR_SCHEMA, context=self.ctx)
        self.ch_status = {n: foxglove.Channel(f"/plot/{n}_status", schema=STATUS_SCHEMA, context=self.ctx)
                          for n in ("rate_controller", "position_controller")}
        self.scene = LiveScene(arm_length=arm_length)
        self.plot_dt = 1.0 / plot_hz
        self.scene_dt = 1.0 / scene_hz
        self._t_plot = -math.inf
        self._t_scene = -math.inf
        self.truth_seen = False

    @property
    def port(self) -> int:
        return self.server.port

    def on_truth(self, t, p, q) -> None:
        self.truth_seen = True
        self.scene.add("truth", p)
        self.scene.set_vehicle(t, p, q)
        self.ch_vehicle.log(self.scene.pose_in_frame(t, p, q))
        self.ch_tf.log(self.scene.transform())

    def on_estimate(self, t, p, q) -> None:
        self.scene.add("estimate", p)
        self.ch_est.log(self.scene.pose_in_frame(t, p, q))
        if not self.truth_seen:                   # a real vehicle: the estimate is the vehicle
            self.scene.set_vehicle(t, p, q)
            self.ch_vehicle.log(self.scene.pose_in_frame(t, p, q))
            self.ch_tf.log(self.scene.transform())

    def on_reference(self, p) -> None:
        self.scene.add("reference", p)

    def on_rotor(self, t, n, thrust, armed) -> None:
        now = time.monotonic()
        if now - self._t_plot < self.plot_dt:
            return
        self._t_plot = now
        self.ch_rotor.log({"timestamp": t, "n": [float(x) for x in n], "thrust": float(thrust), "armed": bool(armed)})

    def on_status(self, node: str, data: dict) -> None:
        ch = self.ch_status.get(node)
        if ch is not None:
            ch.log(data)

    def tick(self, t: float) -> None:
        now = time.monotonic()
        if now - self._t_scene >= self.scene_dt:
            self._t_scene = now
            self.ch_scene.log(self.scene.scene(t))

    def stop(self) -> None:
        self.server.stop()


# ------------------------------------------------------------------------------------------------ ROS wiring
def _stamp(h) -> float:
    return h.stamp.sec + h.stamp.nanosec * 1e-9


def _pq(pose):
    p, q = pose.position, pose.orientation
    return (p.x, p.y, p.z), (q.x, q.y, q.z, q.w)


def serve(a) -> int:
    from nav_msgs.msg import Odometry
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from quad_interfaces.msg import ControllerStatus, ReferenceState, RotorCommand

    from .session import session

    live = LiveServer(a.live_host, a.live_port, plot_hz=a.plot_hz)
    exposed = "" if a.live_host in ("127.0.0.1", "::1", "localhost") else \
        "  (NOT loopback: anyone who can reach this port sees the vehicle's data)"
    print(f"[live] Foxglove WebSocket server on ws://{a.live_host}:{live.port}{exposed}", file=sys.stderr, flush=True)
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)   # a viewer never slows the stack

    try:
        with session(use_sim_time=False) as p:
            n = p.node
            n.create_subscription(Odometry, "ground_truth/odom",
                                  lambda m: live.on_truth(_stamp(m.header), *_pq(m.pose.pose)), qos)
            n.create_subscription(Odometry, "odom", lambda m: live.on_estimate(_stamp(m.header), *_pq(m.pose.pose)),
                                  qos)
            n.create_subscription(ReferenceState, "reference",
                                  lambda m: live.on_reference((m.position.x, m.position.y, m.position.z)), qos)
            n.create_subscription(RotorCommand, "rotor_cmd",
                                  lambda m: live.on_rotor(_stamp(m.header), m.n, m.thrust, m.armed), qos)
            for node in ("rate_controller", "position_controller"):
                n.create_subscription(ControllerStatus, f"{node}/status",
                                      lambda m, node=node: live.on_status(node, _status(m)), qos)
            t_end = None if a.duration is None else time.monotonic() + a.duration
            last_t = 0.0
            while t_end is None or time.monotonic() < t_end:
                p.executor.spin_once(timeout_sec=0.02)
                if live.scene.vehicle is not None:
                    last_t = live.scene.vehicle[0]
                live.tick(last_t)
    finally:
        live.stop()
    return 0


def _status(m) -> dict:
    return {"timestamp": _stamp(m.header), "node": m.node, "design": m.design, "state": int(m.state),
            "sat_roll_pitch": bool(m.sat_roll_pitch), "sat_thrust": bool(m.sat_thrust), "sat_yaw": bool(m.sat_yaw),
            "sat_rates": bool(m.sat_rates), "thrust": float(m.thrust), "l1_enabled": bool(m.l1_enabled),
            "l1_estimate": [m.l1_estimate.x, m.l1_estimate.y, m.l1_estimate.z],
            "rejected_inputs": int(m.rejected_inputs), "stale_events": int(m.stale_events),
            "loop_rate_hz": float(m.loop_rate_hz) if math.isfinite(m.loop_rate_hz) else 0.0, "message": m.message}


def add_live_args(p, prefix: str = "--live-") -> None:
    p.add_argument(f"{prefix}host", dest="live_host", default="127.0.0.1", metavar="HOST",
                   help="interface to listen on (default 127.0.0.1; any other exposes the vehicle's data to "
                        "whoever can reach it: the protocol has no authentication)")
    p.add_argument(f"{prefix}port", dest="live_port", type=int, default=DEFAULT_PORT, metavar="PORT",
                   help=f"port (default {DEFAULT_PORT}; 0 = any free port, printed at start)")


def parser() -> Parser:
    p = Parser(prog=PROG, description=__doc__)
    add_live_args(p)
    p.add_argument("--plot-hz", type=float, default=50.0, help="rate of the rotor-command plot channel (Hz)")
    p.add_argument("--duration", type=float, default=None, metavar="S", help="stop after S seconds")
    return p


def validate(a) -> None:
    check_host("--live-host", a.live_host)
    if a.live_port != 0:
        check_port("--live-port", a.live_port)
    check_range("--plot-hz", a.plot_hz, 0.0, 1000.0, lo_open=True, unit="Hz")
    if a.duration is not None:
        check_range("--duration", a.duration, 0.0, 10 ** 7, lo_open=True, unit="s")


def port_free(host: str, port: int) -> bool:
    import socket

    if port == 0:
        return True
    fam = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(fam, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError:
            return False
    return True


def _main(argv) -> int:
    from .args import UsageError

    a = parser().parse_args(argv)
    validate(a)
    if not port_free(a.live_host, a.live_port):
        raise UsageError("--live-port", a.live_port, f"already in use on {a.live_host} (another live server?)")
    return serve(a)


def spawn(host: str | None, port: int | None, env=None):
    """Start ``./quad live`` as a child process beside a flight (``./quad fly --live``); it is stopped (by its
    PID) when this process exits. Returns the Popen."""
    import atexit
    import subprocess

    cmd = [sys.executable, "-m", "quad_bringup.cli.live", "--live-host", host or "127.0.0.1",
           "--live-port", str(DEFAULT_PORT if port is None else port)]
    proc = subprocess.Popen(cmd, env=env)

    def stop():
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
    atexit.register(stop)
    return proc


def main(argv=None) -> int:
    return run_main(PROG, _main, sys.argv[1:] if argv is None else argv)


if __name__ == "__main__":
    sys.exit(main())
