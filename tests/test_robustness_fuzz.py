"""Input fuzzing of every node: every subscribed topic gets generated bad messages (NaN, Inf, huge
values, zero / non-unit / NaN quaternions, negative / NaN covariances, stamps in the future, far in
the past, duplicated or out of order, wrong frame ids, extreme integers, broken sequences) interleaved
with a valid input stream that keeps the node in its operating state; a second publisher *process*
without ROS_PYTHON_CHECK_FIELDS sends wrong array lengths and integer overflows (which a checked
publisher refuses at the sender, see ``test_checked_publisher_refuses_wrong_lengths``).

Required (issue "Fuzzing"): no node crashes (``test_fuzz_no_node_crashes``); nothing non-finite or out
of range is ever published on any output (rotor_cmd n in [0, 1]; odom / imu/data / reference /
inner_cmd / accel / status finite, unit quaternions, non-negative covariance diagonals:
``test_fuzz_outputs_finite_and_in_range``); rejections are counted and visible in /diagnostics, per
fuzzed topic (``test_fuzz_rejections_counted_in_diagnostics``). Beyond that: no exception reaches the
spin loop, a wrong frame id is rejected (as msg_conv documents), the node works again once valid input
resumes, one far-future stamp does not stall it, and the rate controller never cuts the motors while
flying because of a bad IMU sample.

One campaign per node runs once per session (cached) and every test reads its result. The generator
is a seeded, deterministic equivalent of hypothesis strategies (every mutation kind that applies to a
message type occurs in every block; QUAD_FUZZ_SEED, QUAD_FUZZ_N override seed and count). The same
machinery runs 1000+ messages per topic in ``bench/robustness.py``. The module doubles as the
unchecked publisher process: ``python tests/test_robustness_fuzz.py --unchecked TOPIC ...``.
"""
from __future__ import annotations

import json
import math
import os
import random
import re
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
N_CI = int(os.environ.get("QUAD_FUZZ_N", "60"))      # fuzz messages per topic per node in CI
SEED = int(os.environ.get("QUAD_FUZZ_SEED", "1"))
G0 = 9.81
NAN, INF = float("nan"), float("inf")
HUGE = (1e300, -1e300, 1.7976931348623157e308, -1.7976931348623157e308, 1e19, -1e19, 3.4e38, 1e9)
BAD = (NAN, INF, -INF) + HUGE + (5e-324, -0.0, 0.0)
FRAMES = ("", "odom", "world", "map", "base_link", "base_footprint", "NED", "x" * 1000, "ünïcödé/frame", " map ")
INT_RANGES = {"uint8": (0, 255), "int8": (-128, 127), "uint16": (0, 65535), "int16": (-32768, 32767),
              "uint32": (0, 2 ** 32 - 1), "int32": (-2 ** 31, 2 ** 31 - 1), "uint64": (0, 2 ** 64 - 1),
              "int64": (-2 ** 63, 2 ** 63 - 1), "octet": (0, 255), "byte": (0, 255), "char": (0, 255)}
_ARRAY_RE = re.compile(r"^(double|float)\[(\d+)\]$")


# ================================================================================ introspection
def inventory(msg, path=(), inv=None) -> dict:
    """Paths into ``msg`` by kind: float leaves, ints (with type), bools, strings, quaternions,
    fixed float arrays (covariances, rotor speeds), headers, durations, sequences."""
    if inv is None:
        inv = {k: [] for k in ("float", "int", "bool", "str", "quat", "array", "header", "duration", "seq")}
    for name, typ in msg.get_fields_and_field_types().items():
        p = path + (name,)
        val = getattr(msg, name)
        if typ in ("double", "float"):
            inv["float"].append(p)
        elif typ in INT_RANGES:
            inv["int"].append((p, typ))
        elif typ == "boolean":
            inv["bool"].append(p)
        elif typ == "string":
            inv["str"].append(p)
        elif _ARRAY_RE.match(typ):
            inv["array"].append(p)
            inv["float"].extend(p + (i,) for i in range(len(val)))
        elif typ.startswith("sequence<"):
            inner = typ[len("sequence<"):-1].split(",")[0]
            inv["seq"].append((p, inner))
            for i, el in enumerate(val):
                if "/" in inner:
                    inventory(el, p + (i,), inv)
                elif inner in ("double", "float"):
                    inv["float"].append(p + (i,))
        elif typ == "std_msgs/Header":
            inv["header"].append(p)
            inv["str"].append(p + ("frame_id",))
        elif typ == "builtin_interfaces/Duration":
            inv["duration"].append(p)
        elif typ == "builtin_interfaces/Time":
            pass
        elif "/" in typ:
            if typ == "geometry_msgs/Quaternion":
                inv["quat"].append(p)
            inventory(val, p, inv)
    return inv


def get_at(msg, path):
    obj = msg
    for k in path:
        obj = obj[k] if isinstance(k, int) else getattr(obj, k)
    return obj


def set_at(msg, path, value) -> None:
    parent = get_at(msg, path[:-1])
    k = path[-1]
    if isinstance(k, int):
        parent[k] = value
    else:
        setattr(parent, k, value)


def fill_time(stamp, t: float) -> None:
    """Write any float (negative, huge) into a builtin_interfaces Time/Duration, clipped to int32 seconds."""
    if not math.isfinite(t):
        t = 0.0
    sec = math.floor(t)
    ns = int((t - sec) * 1e9)
    sec = max(-2 ** 31, min(2 ** 31 - 1, sec))
    stamp.sec, stamp.nanosec = int(sec), max(0, min(999_999_999, ns))


def stamp_of(msg) -> float | None:
    h = getattr(msg, "header", None)
    return None if h is None else h.stamp.sec + h.stamp.nanosec * 1e-9


def output_problems(msg, topic: str) -> list[str]:
    """What is wrong with one published message: non-finite floats anywhere, rotor speeds outside
    [0, 1], non-unit orientation quaternions, negative covariance diagonals."""
    inv = inventory(msg)
    out = []
    for p in inv["float"]:
        v = get_at(msg, p)
        if not math.isfinite(v):
            out.append(f"{topic}:{'.'.join(map(str, p))}={v}")
    if type(msg).__name__ == "RotorCommand":
        out += [f"{topic}:n[{i}]={x}" for i, x in enumerate(msg.n) if not (0.0 <= x <= 1.0)]
        if len(msg.n) != 4:
            out.append(f"{topic}:len(n)={len(msg.n)}")
    tn = type(msg).__name__
    if tn in ("Odometry", "Imu", "PoseStamped", "NavigationState"):
        quats = [p for p in inv["quat"]]
        if tn == "Imu" and msg.orientation_covariance[0] == -1.0:
            quats = []
        for p in quats:
            q = get_at(msg, p)
            n = math.sqrt(q.w * q.w + q.x * q.x + q.y * q.y + q.z * q.z)
            if not abs(n - 1.0) < 1e-3:
                out.append(f"{topic}:|{'.'.join(p)}|={n}")
        for p in inv["array"]:
            if "covariance" not in p[-1]:
                continue
            a = list(get_at(msg, p))
            if tn == "Imu" and a[0] == -1.0:
                continue
            k = int(round(math.sqrt(len(a))))
            if any(a[i * k + i] < 0.0 for i in range(k)):
                out.append(f"{topic}:{'.'.join(p)} diagonal {[a[i * k + i] for i in range(k)]}")
    return out


# ================================================================================ valid messages
def _stamp(m, t, frame):
    fill_time(m.header.stamp, t)
    m.header.frame_id = frame
    return m


def _noise(rng, s):
    return rng.gauss(0.0, s) if rng is not None else 0.0


def mk_imu_raw(t, rng=None):
    from sensor_msgs.msg import Imu
    m = _stamp(Imu(), t, "base_link")
    m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z = (_noise(rng, 0.003) for _ in range(3))
    m.linear_acceleration.x = _noise(rng, 0.05)
    m.linear_acceleration.y = _noise(rng, 0.05)
    m.linear_acceleration.z = G0 + _noise(rng, 0.05)
    m.orientation_covariance[0] = -1.0
    return m


def mk_imu_att(t, rng=None):
    m = mk_imu_raw(t, rng)
    m.orientation.w = 1.0
    m.orientation_covariance = [1e-4, 0.0, 0.0, 0.0, 1e-4, 0.0, 0.0, 0.0, 1e-4]
    return m


def mk_vision(t, rng=None):
    from geometry_msgs.msg import PoseStamped
    m = _stamp(PoseStamped(), t, "map")
    m.pose.position.x, m.pose.position.y = _noise(rng, 1e-3), _noise(rng, 1e-3)
    m.pose.orientation.w = 1.0
    return m


def mk_goal(t, rng=None):
    m = mk_vision(t, rng)
    m.pose.position.z = 1.0
    return m


def mk_mag(t, rng=None):
    from sensor_msgs.msg import MagneticField
    m = _stamp(MagneticField(), t, "base_link")
    # NED field (2.1e-5, 1.1e-6, 4.3e-5) T seen by a level vehicle heading east (ENU yaw 0)
    m.magnetic_field.x, m.magnetic_field.y, m.magnetic_field.z = 1.1e-6, 2.1e-5, -4.3e-5
    return m


def mk_accel_world(t, rng=None):
    from geometry_msgs.msg import AccelStamped
    return _stamp(AccelStamped(), t, "map")


def mk_vision_delay(t, rng=None):
    from std_msgs.msg import Float64
    return Float64(data=0.0)


def mk_gps_fix(t, rng=None):
    from sensor_msgs.msg import NavSatFix, NavSatStatus
    m = _stamp(NavSatFix(), t, "gps")
    m.status.status, m.status.service = NavSatStatus.STATUS_FIX, NavSatStatus.SERVICE_GPS
    m.latitude, m.longitude, m.altitude = 48.2656 + _noise(rng, 1e-6), 11.6708 + _noise(rng, 1e-6), 480.0
    m.position_covariance = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 4.0]
    m.position_covariance_type = NavSatFix.COVARIANCE_TYPE_DIAGONAL_KNOWN
    return m


def mk_gps_vel(t, rng=None):
    from geometry_msgs.msg import TwistStamped
    return _stamp(TwistStamped(), t, "map")


def mk_baro(t, rng=None):
    from sensor_msgs.msg import FluidPressure
    m = _stamp(FluidPressure(), t, "base_link")
    m.fluid_pressure = 101325.0 * (1.0 - 2.25577e-5 * 480.0) ** 5.25588 + _noise(rng, 1.0)
    return m


def mk_odom(t, rng=None):
    from nav_msgs.msg import Odometry
    m = _stamp(Odometry(), t, "map")
    m.child_frame_id = "base_link"
    m.pose.pose.position.z = 1.0
    m.pose.pose.orientation.w = 1.0
    for i in range(6):
        m.pose.covariance[i * 7] = 1e-4
        m.twist.covariance[i * 7] = 1e-4
    return m


def mk_nav_state(t, rng=None):
    from quad_interfaces.msg import NavigationState
    m = _stamp(NavigationState(), t, "map")
    m.child_frame_id = "base_link"
    m.position.z = 1.0
    m.orientation.w = 1.0
    m.specific_force.z = G0 + _noise(rng, 0.05)
    m.acceleration_valid = True
    m.position_std, m.velocity_std = 0.01, 0.01
    return m


def mk_reference(t, rng=None):
    from quad_interfaces.msg import ReferenceState
    m = _stamp(ReferenceState(), t, "map")
    m.position.z = 1.0
    return m


def mk_inner(t, rng=None):
    from quad_interfaces.msg import InnerLoopCommand
    m = _stamp(InnerLoopCommand(), t, "base_link")
    m.mode = 0
    m.thrust = 0.5 * G0
    m.orientation.w = 1.0
    return m


def mk_rotor(t, rng=None):
    from quad_interfaces.msg import RotorCommand
    m = _stamp(RotorCommand(), t, "base_link")
    m.n = [0.592] * 4
    m.thrust = 0.5 * G0
    m.armed = True
    return m


def mk_trajectory(t, rng=None):
    from geometry_msgs.msg import Transform, Twist
    from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint
    m = _stamp(MultiDOFJointTrajectory(), t, "map")
    m.joint_names = ["base_link"]
    pts = []
    for i in range(5):
        p = MultiDOFJointTrajectoryPoint()
        tr = Transform()
        tr.translation.x, tr.translation.z = 0.1 * i, 1.0
        tr.rotation.w = 1.0
        v = Twist()
        v.linear.x = 0.2
        p.transforms, p.velocities, p.accelerations = [tr], [v], [Twist()]
        fill_time(p.time_from_start, 0.5 * i)
        pts.append(p)
    m.points = pts
    return m


def mk_hedge(t, rng=None):
    from geometry_msgs.msg import Vector3Stamped
    return _stamp(Vector3Stamped(), t, "map")


def mk_armed(t, rng=None):
    from std_msgs.msg import Bool
    return Bool(data=True)


def mk_clock(t, rng=None):
    from rosgraph_msgs.msg import Clock
    m = Clock()
    fill_time(m.clock, t)
    return m


def _types():
    from diagnostic_msgs.msg import DiagnosticArray  # noqa: F401
    from geometry_msgs.msg import AccelStamped, PoseStamped, TwistStamped, Vector3Stamped
    from nav_msgs.msg import Odometry
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import FluidPressure, Imu, MagneticField, NavSatFix
    from std_msgs.msg import Bool, Float64
    from trajectory_msgs.msg import MultiDOFJointTrajectory

    from quad_interfaces.msg import (ControllerStatus, EstimatorStatus, InnerLoopCommand, NavigationState,
                                     ReferenceState, RotorCommand)
    return dict(Imu=Imu, PoseStamped=PoseStamped, MagneticField=MagneticField, AccelStamped=AccelStamped,
                NavSatFix=NavSatFix, TwistStamped=TwistStamped, FluidPressure=FluidPressure, Odometry=Odometry,
                ReferenceState=ReferenceState, InnerLoopCommand=InnerLoopCommand, RotorCommand=RotorCommand,
                MultiDOFJointTrajectory=MultiDOFJointTrajectory, Vector3Stamped=Vector3Stamped, Bool=Bool,
                ControllerStatus=ControllerStatus, EstimatorStatus=EstimatorStatus, Clock=Clock,
                NavigationState=NavigationState, Float64=Float64)


#: after a fuzz message on a depth-1 topic, the valid stream of that topic pauses this long (s)
DEPTH1_HOLD_S = 0.1


@dataclass
class TopicSpec:
    """One input topic: its type name, a factory of valid messages, the QoS, the fuzz pacing."""
    topic: str
    type_name: str
    make: object
    latched: bool = False
    interval: float = 0.004            # seconds between fuzz messages on this topic
    expect_rejections: bool = True     # the node validates this topic (NaN etc. must be counted)
    latest: bool = False               # a state topic, read with QOS_LATEST (depth 1): a newer message supersedes it

    @property
    def depth1(self) -> bool:
        """The node keeps one message of this topic: a newer one sent before it took it replaces it."""
        return self.latched or self.latest


TOPICS = {
    "imu/data_raw": TopicSpec("imu/data_raw", "Imu", mk_imu_raw),
    "imu/data": TopicSpec("imu/data", "Imu", mk_imu_att, latest=True),
    "vision/pose": TopicSpec("vision/pose", "PoseStamped", mk_vision),
    "mag/field": TopicSpec("mag/field", "MagneticField", mk_mag),
    "accel/world": TopicSpec("accel/world", "AccelStamped", mk_accel_world, latest=True),
    "vision/delay": TopicSpec("vision/delay", "Float64", mk_vision_delay, latest=True, interval=0.02),
    "gps/fix": TopicSpec("gps/fix", "NavSatFix", mk_gps_fix),
    "gps/vel": TopicSpec("gps/vel", "TwistStamped", mk_gps_vel),
    "baro/pressure": TopicSpec("baro/pressure", "FluidPressure", mk_baro),
    "odom": TopicSpec("odom", "Odometry", mk_odom),
    "nav_state": TopicSpec("nav_state", "NavigationState", mk_nav_state, latest=True),
    "reference": TopicSpec("reference", "ReferenceState", mk_reference, latest=True),
    "inner_cmd": TopicSpec("inner_cmd", "InnerLoopCommand", mk_inner, latest=True),
    "rotor_cmd": TopicSpec("rotor_cmd", "RotorCommand", mk_rotor),
    "goal_pose": TopicSpec("goal_pose", "PoseStamped", mk_goal, latched=True, interval=0.02),
    "trajectory": TopicSpec("trajectory", "MultiDOFJointTrajectory", mk_trajectory, latched=True, interval=0.03),
    "reference/hedge": TopicSpec("reference/hedge", "Vector3Stamped", mk_hedge),
    "armed": TopicSpec("armed", "Bool", mk_armed, latched=True, interval=0.02, expect_rejections=False),
}


# ================================================================================ the generator
class MessageFuzzer:
    """Seeded generator of bad messages from a valid one (an equivalent of hypothesis strategies).

    ``block(spec, n, now, last_stamp)`` returns ``n`` (msg, kind) pairs in which every applicable
    mutation kind occurs round-robin (then random combinations); kinds that move a stamp into the
    future come last, so the rest of the block reaches a node that is not waiting for its clock.
    """

    KINDS = ("nan", "inf", "huge", "all_bad", "random", "scaled", "quat_zero", "quat_scale", "quat_nan",
             "cov_neg", "cov_nan", "stamp_dup", "stamp_ooo", "stamp_past", "frame", "ints", "bool",
             "sequence", "combo", "stamp_future")

    def __init__(self, seed: int = 0):
        self.rng = random.Random(seed)

    def applicable(self, msg) -> list[str]:
        inv = inventory(msg)
        ok = []
        for k in self.KINDS:
            need = {"quat_zero": "quat", "quat_scale": "quat", "quat_nan": "quat", "cov_neg": "array",
                    "cov_nan": "array", "stamp_dup": "header", "stamp_ooo": "header", "stamp_past": "header",
                    "stamp_future": "header", "frame": "header", "ints": "int", "bool": "bool",
                    "sequence": "seq"}.get(k, "float")
            if inv[need]:
                ok.append(k)
        return ok

    def mutate(self, msg, kind: str, now: float, last_stamp: float | None) -> str:
        """Apply one mutation in place; returns a short description."""
        r = self.rng
        if kind not in self.applicable(msg):     # e.g. a combination after a sequence was emptied
            return f"{kind}(n/a)"
        inv = inventory(msg)
        fl = inv["float"]
        if kind == "nan":
            p = r.choice(fl)
            set_at(msg, p, NAN)
            return f"nan@{'.'.join(map(str, p))}"
        if kind == "inf":
            p = r.choice(fl)
            set_at(msg, p, r.choice((INF, -INF)))
            return f"inf@{'.'.join(map(str, p))}"
        if kind == "huge":
            for p in r.sample(fl, min(len(fl), r.randint(1, 3))):
                set_at(msg, p, r.choice(HUGE))
            return "huge"
        if kind == "all_bad":
            v = r.choice(BAD)
            for p in fl:
                set_at(msg, p, v)
            return f"all={v}"
        if kind == "random":
            s = r.choice((1.0, 10.0, 1e3, 1e6))
            for p in fl:
                set_at(msg, p, r.uniform(-s, s))
            return f"random x{s}"
        if kind == "scaled":       # plausible but unusual: every value scaled and jittered
            for p in fl:
                set_at(msg, p, float(get_at(msg, p)) * r.uniform(-3.0, 3.0) + r.gauss(0.0, 1.0))
            return "scaled"
        if kind.startswith("quat"):
            for p in inv["quat"]:
                q = get_at(msg, p)
                if kind == "quat_zero":
                    q.w = q.x = q.y = q.z = 0.0
                elif kind == "quat_nan":
                    setattr(q, r.choice("wxyz"), NAN)
                else:
                    f = r.choice((1e-12, 1e-3, 0.5, 0.95, 1.05, 2.0, 1e6))
                    if q.w == q.x == q.y == q.z == 0.0:
                        q.w = 1.0
                    q.w, q.x, q.y, q.z = q.w * f, q.x * f, q.y * f, q.z * f
            return kind
        if kind in ("cov_neg", "cov_nan"):
            for p in inv["array"]:
                a = get_at(msg, p)
                k = int(round(math.sqrt(len(a))))
                if kind == "cov_nan":
                    a[r.randrange(len(a))] = NAN
                elif k * k == len(a):
                    a[r.randrange(k) * (k + 1)] = -r.choice((1e-9, 1.0, 1e6))
                else:
                    a[r.randrange(len(a))] = -r.choice((1e-9, 0.5, 2.0))
            return kind
        if kind.startswith("stamp"):
            base = last_stamp if last_stamp is not None else now
            if kind == "stamp_dup":
                t = base
            elif kind == "stamp_ooo":
                t = base - r.uniform(1e-3, 0.05)
            elif kind == "stamp_past":
                t = r.choice((0.0, now - 10.0, now - 1e4, -1e6, now - 0.5))
            else:   # near future: a bounded glitch (far-future stamps are tested one at a time)
                t = now + r.choice((0.05, 0.2, 0.5))
            for p in inv["header"]:
                fill_time(get_at(msg, p).stamp, t)
            return f"{kind}:{t - now:+.3g}s"
        if kind == "frame":
            for p in inv["header"]:
                get_at(msg, p).frame_id = r.choice(FRAMES)
            if hasattr(msg, "child_frame_id"):
                msg.child_frame_id = r.choice(FRAMES)
            return "frame"
        if kind == "ints":
            for p, typ in inv["int"]:
                lo, hi = INT_RANGES[typ]
                set_at(msg, p, r.choice((lo, hi, r.randint(lo, hi), min(hi, 4), max(lo, -1))))
            return "ints"
        if kind == "bool":
            for p in inv["bool"]:
                set_at(msg, p, r.random() < 0.5)
            return "bool"
        if kind == "sequence":
            return self._sequence(msg, now)
        if kind == "combo":
            kinds = [k for k in self.applicable(msg) if k not in ("combo", "stamp_future")]
            return "+".join(self.mutate(msg, k, now, last_stamp) for k in r.sample(kinds, min(3, len(kinds))))
        raise ValueError(kind)

    def _sequence(self, msg, now: float) -> str:
        r = self.rng
        if not hasattr(msg, "points"):
            return "sequence(n/a)"
        choice = r.choice(("empty", "no_transform", "many", "nan_time", "negative_time", "reversed", "dup_time",
                           "extra_entries", "far_time"))
        pts = list(msg.points)
        if choice == "empty":
            msg.points = []
        elif choice == "no_transform":
            pts[r.randrange(len(pts))].transforms = []
            msg.points = pts
        elif choice == "many":
            base = pts[-1]
            for i in range(r.choice((50, 500, 2000))):
                from trajectory_msgs.msg import MultiDOFJointTrajectoryPoint
                p = MultiDOFJointTrajectoryPoint()
                p.transforms, p.velocities, p.accelerations = base.transforms, base.velocities, base.accelerations
                fill_time(p.time_from_start, 2.0 + 0.01 * i)
                pts.append(p)
            msg.points = pts
        elif choice == "negative_time":
            fill_time(pts[r.randrange(len(pts))].time_from_start, -r.uniform(0.1, 1e6))
            msg.points = pts
        elif choice == "far_time":
            fill_time(pts[-1].time_from_start, 2 ** 31 - 1)
            msg.points = pts
        elif choice == "nan_time":   # Duration cannot carry NaN: zero time for all points instead
            for p in pts:
                fill_time(p.time_from_start, 0.0)
            msg.points = pts
        elif choice == "reversed":
            times = [p.time_from_start.sec + p.time_from_start.nanosec * 1e-9 for p in pts]
            for p, t in zip(pts, reversed(times)):
                fill_time(p.time_from_start, t)
            msg.points = pts
        elif choice == "dup_time":
            for p in pts:
                fill_time(p.time_from_start, 1.0)
            msg.points = pts
        else:
            p = pts[r.randrange(len(pts))]
            p.transforms = list(p.transforms) * 3
            p.velocities = []
            msg.points = pts
        return f"sequence:{choice}"

    def block(self, spec: TopicSpec, n: int, now, last_stamp) -> list:
        """``n`` (message, kind, description) triples. With callables ``now()`` / ``last_stamp()`` each
        message is a factory that builds, stamps and mutates it when it is sent (description None):
        a block of 1000 messages takes seconds to send, and messages stamped when the block was made
        would reach the node as stale (rejected as out of order before their content is checked)."""
        lazy = callable(now)
        base = spec.make(now() if lazy else now, self.rng)
        kinds = self.applicable(base)
        order = [kinds[i % len(kinds)] if i < 2 * len(kinds) else self.rng.choice(kinds) for i in range(n)]
        order.sort(key=lambda k: k == "stamp_future")
        out = []
        for k in order:
            if lazy:
                def build(k=k):
                    t = now()
                    m = spec.make(t, self.rng)
                    self.mutate(m, k, t, last_stamp())
                    return m
                out.append((build, k, None))
                continue
            m = spec.make(now, self.rng)
            desc = self.mutate(m, k, now, last_stamp)
            out.append((m, k, desc))
        return out


# ================================================================================ node cases
@dataclass
class NodeCase:
    """One node under fuzz: its inputs (fuzzed), the valid drive keeping it operating, its outputs."""
    name: str
    package: str
    executable: str
    inputs: list
    drive: dict                      # topic -> period (s) of the valid stream
    outputs: list                    # (topic, type name)
    main_output: str                 # must flow before the fuzz and after it
    params: dict = field(default_factory=dict)
    ros_name: str | None = None
    arm: bool = False                # call the rate controller's arm service before fuzzing
    time_source: str = "wall"        # 'wall' (time.time()) or 'sim' (stamps of imu/data_raw from the node)
    respond: dict = field(default_factory=dict)   # lockstep: on output X publish valid inputs stamped like X
    latch_topics: tuple = ()         # stamped inputs checked with one far-future stamp (the primary last)
    stamp_only: tuple = ()           # inputs of which the node reads only the stamp (nothing to reject)

    def healthy(self, topic: str, msg) -> bool:
        """Is this main-output message the node working normally (not merely alive)?"""
        if output_problems(msg, topic):
            return False
        if topic == "rotor_cmd" and self.arm:
            return bool(msg.armed) and sum(msg.n) > 0.5
        return True


STATUS = "ControllerStatus", "EstimatorStatus"
CASES = {
    "simulator": NodeCase(
        "simulator", "quad_sim", "simulator", ["rotor_cmd", "inner_cmd"], {},
        [("imu/data_raw", "Imu"), ("vision/pose", "PoseStamped"), ("gps/fix", "NavSatFix"),
         ("gps/vel", "TwistStamped"), ("baro/pressure", "FluidPressure"), ("mag/field", "MagneticField"),
         ("ground_truth/odom", "Odometry"), ("/clock", "Clock")],
        "imu/data_raw", params={"clock_mode": "lockstep", "gps_enabled": True, "lockstep_timeout": 0.05,
                                "clock_rate": 200.0},
        time_source="sim", respond={"imu/data_raw": ("rotor_cmd", "inner_cmd")},
        latch_topics=("inner_cmd", "rotor_cmd"), stamp_only=("inner_cmd",)),
    "ahrs": NodeCase(
        "ahrs", "quad_estimation", "ahrs", ["accel/world", "vision/pose", "imu/data_raw", "vision/delay"],
        {"imu/data_raw": 0.004, "vision/pose": 0.02, "accel/world": 0.01, "vision/delay": 0.5},
        [("imu/data", "Imu"), ("ahrs/status", "EstimatorStatus")], "imu/data",
        params={"calibration_time": 0.3, "heading_source": "vision"},
        latch_topics=("accel/world", "vision/pose", "imu/data_raw")),
    "ahrs_mag": NodeCase(
        "ahrs_mag", "quad_estimation", "ahrs", ["mag/field"],
        {"imu/data_raw": 0.004, "mag/field": 0.02},
        [("imu/data", "Imu"), ("ahrs/status", "EstimatorStatus")], "imu/data",
        params={"calibration_time": 0.3, "heading_source": "magnetometer"}, ros_name="ahrs",
        latch_topics=("mag/field",)),
    "position_observer": NodeCase(
        "position_observer", "quad_estimation", "position_observer", ["vision/pose", "imu/data", "imu/data_raw"],
        {"imu/data": 0.004, "imu/data_raw": 0.004, "vision/pose": 0.02},
        [("nav_state", "NavigationState"), ("odom", "Odometry"), ("accel/world", "AccelStamped"),
         ("position_observer/status", "EstimatorStatus")],
        "odom", params={"bias_calibration_time": 0.3}, latch_topics=("vision/pose", "imu/data", "imu/data_raw")),
    "ekf": NodeCase(
        "ekf", "quad_estimation", "ekf",
        ["gps/vel", "gps/fix", "baro/pressure", "mag/field", "vision/pose", "imu/data_raw"],
        {"imu/data_raw": 0.004, "gps/fix": 0.2, "gps/vel": 0.2, "baro/pressure": 0.02, "mag/field": 0.02,
         "vision/pose": 0.02},
        [("nav_state", "NavigationState"), ("odom", "Odometry"), ("accel/world", "AccelStamped"),
         ("ekf/status", "EstimatorStatus")],
        "odom", params={"use_vision": True},
        latch_topics=("gps/fix", "baro/pressure", "mag/field", "vision/pose", "imu/data_raw")),
    "reference_model": NodeCase(
        "reference_model", "quad_reference", "reference_model",
        ["goal_pose", "trajectory", "reference/hedge", "nav_state"], {"nav_state": 0.005},
        [("reference", "ReferenceState")], "reference", latch_topics=("reference/hedge", "nav_state")),
    "position_controller": NodeCase(
        "position_controller", "quad_control", "position_controller", ["armed", "reference", "nav_state"],
        {"nav_state": 0.005, "reference": 0.01},
        [("inner_cmd", "InnerLoopCommand"), ("position_controller/status", "ControllerStatus"),
         ("reference/hedge", "Vector3Stamped")], "inner_cmd", latch_topics=("reference", "nav_state")),
    # the default design's rates mode reads the attitude from nav_state; imu/data only in the attitude modes
    "rate_controller": NodeCase(
        "rate_controller", "quad_control", "rate_controller", ["nav_state", "inner_cmd", "imu/data_raw"],
        {"imu/data_raw": 0.004, "inner_cmd": 0.01, "nav_state": 0.02},
        [("rotor_cmd", "RotorCommand"), ("rate_controller/status", "ControllerStatus")], "rotor_cmd",
        params={"supervisor.imu_timeout": 0.25, "supervisor.command_timeout": 0.3,
                "supervisor.estimate_timeout": 0.5, "supervisor.fallback_hover_time": 5.0},
        arm=True, latch_topics=("nav_state", "inner_cmd", "imu/data_raw")),
    "rate_controller_att": NodeCase(
        "rate_controller_att", "quad_control", "rate_controller", ["imu/data"],
        {"imu/data_raw": 0.004, "inner_cmd": 0.01, "imu/data": 0.01, "nav_state": 0.02},
        [("rotor_cmd", "RotorCommand"), ("rate_controller/status", "ControllerStatus")], "rotor_cmd",
        params={"design": "b1g", "supervisor.imu_timeout": 0.25, "supervisor.command_timeout": 0.3,
                "supervisor.estimate_timeout": 0.5, "supervisor.fallback_hover_time": 5.0},
        ros_name="rate_controller", arm=True, latch_topics=("imu/data",)),
}


# ================================================================================ the campaign
def ros_child_env() -> dict:
    """The environment for node processes (as tests/conftest.py's ``ros_env``)."""
    from quad_bringup.process_group import child_ros_env

    return child_ros_env(domain=os.environ.get("ROS_DOMAIN_ID", "42"))


def diag_summary(values: dict) -> int:
    """Rejections visible in one node's /diagnostics key/values: node-level ``rejected.<topic>:<reason>``
    plus the estimator cores' ``counts.rejected_*``."""
    n = 0
    for k, v in values.items():
        if k.startswith("rejected.") or k.startswith("counts.rejected_"):
            try:
                n += int(v)
            except ValueError:
                pass
    return n


#: message types whose numbers mean something only in their frame (map ENU / base_link FLU)
FRAMED_TYPES = ("Imu", "PoseStamped", "Odometry", "NavigationState", "AccelStamped", "TwistStamped", "MagneticField", "ReferenceState",
                "Vector3Stamped", "MultiDOFJointTrajectory", "InnerLoopCommand")


def node_rejections(values: dict, topics) -> int:
    """Node-level rejections of the given topics (``rejected.<topic>:<reason>``)."""
    n = 0
    for k, v in values.items():
        if k.startswith("rejected.") and k[len("rejected."):].rsplit(":", 1)[0] in topics:
            n += int(v)
    return n


@dataclass
class CampaignResult:
    case: str
    messages: dict = field(default_factory=dict)          # fuzz messages sent per topic (in process)
    unchecked: dict = field(default_factory=dict)         # the unchecked child's summary
    crashed: bool = False
    crash_log: str = ""
    outputs: dict = field(default_factory=dict)           # output topic -> messages received
    problems: list = field(default_factory=list)          # first bad outputs
    n_problems: int = 0
    rejections: dict = field(default_factory=dict)        # topic -> visible rejections during its block
    diag_keys: list = field(default_factory=list)
    diag_final: dict = field(default_factory=dict)
    exceptions: list = field(default_factory=list)        # 'callback failed' lines of the node log
    ready: bool = False
    works_after: bool | None = None                       # main output healthy once valid input resumes
    stalled_by_future_stamp: list = field(default_factory=list)
    motor_cuts: int = 0                                   # rotor_cmd armed=False or n = 0 while flying
    extreme_sent: int = 0                                 # +-DBL_MAX messages (one per float group)
    extreme_problems: int = 0                             # bad outputs that followed them
    extreme_recovered: bool | None = None                 # healthy output again on valid input
    frame_sent: int = 0                                   # valid messages with a wrong frame id
    frame_rejected: int = 0                               # rejections counted meanwhile
    frame_by_topic: dict = field(default_factory=dict)    # topic -> [sent, rejected]
    bad_imu_answer: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)
    wall_s: float = 0.0


class Campaign:
    """Drive one node with valid inputs, fuzz each input topic in turn, watch every output."""

    def __init__(self, case: NodeCase, probe, group, n: int, seed: int, params_file: str, log):
        from diagnostic_msgs.msg import DiagnosticArray

        from quad_common.node_base import QOS_CONTROL, QOS_LATCHED

        self.case, self.probe, self.group, self.n, self.seed = case, probe, group, n, seed
        self.params_file = params_file
        self.log = log
        self.types = _types()
        self.rng = random.Random(seed)
        self.fuzzer = MessageFuzzer(seed)
        self.res = CampaignResult(case.name)
        node = probe.node
        self.pubs = {}
        for t in set(case.inputs) | set(case.drive) | {x for v in case.respond.values() for x in v}:
            s = TOPICS[t]
            self.pubs[t] = node.create_publisher(self.types[s.type_name], t, QOS_LATCHED if s.latched else QOS_CONTROL)
        self.last_stamp: dict = {}
        self.t_sim = None
        self.healthy_at = []           # wall monotonic times of healthy main-output messages
        self.last_main = None
        for topic, tn in case.outputs:
            node.create_subscription(self.types[tn], topic, lambda m, topic=topic: self._on_output(topic, m),
                                     QOS_CONTROL if topic != "/clock" else 10)
        self.diag = {}
        self.diag_at = 0.0
        self.diag_name = "/" + (case.ros_name or case.name)
        node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, 50)
        self.next_drive = {t: 0.0 for t in case.drive}
        self.depth1_hold = 0.0     # _frames: pause a depth-1 topic's valid stream behind each fuzz message
        self.pending_stamp = {}      # topic -> stamp override for its next drive message
        self.drive_scale = 1.0       # > 1 stretches the valid stream's periods (the frame phase)
        self.answers = {}            # rotor_cmd answers by stamp (rate controller)
        self.flying = False          # rate controller: last status state ARMED / FALLBACK_HOVER / DESCENT
        self._cut_pending = 0        # zero rotor commands waiting for the next status to judge them

    # ------------------------------------------------------------------ callbacks
    def _on_output(self, topic, m) -> None:
        r = self.res
        r.outputs[topic] = r.outputs.get(topic, 0) + 1
        p = output_problems(m, topic)
        if p:
            r.n_problems += 1
            if len(r.problems) < 30:
                r.problems.append(p[:4])
        if topic == "rate_controller/status":
            self.flying = m.state in (1, 2, 3)
            # zero rotor commands since the last status are cuts only if the supervisor still says flying
            # now (with inputs driving it down, it may have landed in between: idle rotors, state 4 next)
            if self.flying:
                self.res.motor_cuts += self._cut_pending
            self._cut_pending = 0
        if topic == "imu/data_raw" and self.case.time_source == "sim":
            self.t_sim = stamp_of(m)
            for out in self.case.respond.get(topic, ()):
                self._publish_valid(out, stamp=self.t_sim)
        if topic == self.case.main_output:
            self.last_main = m
            if self.case.healthy(topic, m):
                self.healthy_at.append(time.monotonic())
            if topic == "rotor_cmd":
                if self.flying and not (m.armed and sum(m.n) > 0.0):
                    self._cut_pending += 1
                st = stamp_of(m)
                if len(self.answers) > 5000:
                    self.answers.clear()
                self.answers[round(st, 6)] = (bool(m.armed), list(m.n))

    def _on_diag(self, arr) -> None:
        for st in arr.status:
            if st.name == self.diag_name:
                self.diag = {kv.key: kv.value for kv in st.values}
                self.diag_at = time.monotonic()

    # ------------------------------------------------------------------ publishing
    def now(self) -> float:
        if self.case.time_source == "sim":
            return self.t_sim if self.t_sim is not None else 0.0
        return time.time()

    def _publish_valid(self, topic, stamp=None) -> None:
        t = self.now() if stamp is None else stamp
        t = self.pending_stamp.pop(topic, t)
        m = TOPICS[topic].make(t, self.rng)
        self.pubs[topic].publish(m)
        s = stamp_of(m)
        if s is not None:
            self.last_stamp[topic] = s

    def alive(self) -> bool:
        np_ = self.group.nodes[self.case.name]
        if np_.running():
            return True
        if not self.res.crashed:
            self.res.crashed = True
            self.res.crash_log = np_.log_text()[-3000:]
            self.log(f"[{self.case.name}] CRASHED (rc {np_.returncode()})")
        return False

    def drive(self, seconds: float, fuzz=None, until=None) -> bool:
        """Publish the valid stream (and the fuzz messages, paced) for ``seconds`` or until ``until()``."""
        ex = self.probe.executor
        end = time.monotonic() + seconds
        next_fuzz = time.monotonic()
        fuzz = list(fuzz or [])
        i = k = 0
        while time.monotonic() < end or (fuzz and i < len(fuzz)):
            mono = time.monotonic()
            if mono > end + 60.0:
                break
            for topic, period in self.case.drive.items():
                if mono >= self.next_drive[topic]:
                    self.next_drive[topic] = max(self.next_drive[topic] + period * self.drive_scale, mono)
                    self._publish_valid(topic)
            if i < len(fuzz) and mono >= next_fuzz:
                topic, msg = fuzz[i][0], fuzz[i][1]
                msg = msg() if callable(msg) else msg
                try:
                    self.pubs[topic].publish(msg)
                except Exception as e:  # noqa: BLE001 - a message the checked publisher refuses
                    self.res.notes.append(f"publish refused on {topic}: {type(e).__name__}: {e}"[:200])
                next_fuzz = mono + (fuzz[i][2] if len(fuzz[i]) > 2 else TOPICS[topic].interval)
                if self.depth1_hold and TOPICS[topic].depth1 and topic in self.next_drive:
                    # the node keeps one message of it: no valid one right behind to supersede the fuzz one
                    self.next_drive[topic] = max(self.next_drive[topic], mono + self.depth1_hold)
                i += 1
            ex.spin_once(timeout_sec=0.001)
            k += 1
            if k % 200 == 0 and not self.alive():
                return False
            if until is not None and until():
                return True
        return until() if until is not None else True

    def arm(self) -> bool:
        from std_srvs.srv import SetBool
        cli = getattr(self, "_cli_arm", None) or self.probe.node.create_client(SetBool, "arm")
        self._cli_arm = cli
        if not self.drive(10.0, until=cli.service_is_ready):
            return False
        for _ in range(5):
            fut = cli.call_async(SetBool.Request(data=True))
            self.drive(5.0, until=fut.done)
            if fut.done() and fut.result().success:
                self.drive(0.3)
                return True
            self.drive(0.5)
        self.res.notes.append(f"arming refused: {fut.result().message if fut.done() else 'no answer'}")
        return False

    def wait_diag(self, timeout: float = 10.0, settle: float = 0.25) -> dict:
        """The node's next /diagnostics published at least ``settle`` s from now (queued input processed).
        The timeout is generous: on the loaded shared machine a busy node publishes its 1 Hz
        diagnostics seconds late, and a stale copy would move one block's rejections into the next."""
        t0 = time.monotonic() + settle
        self.drive(timeout + settle, until=lambda: self.diag_at > t0)
        return dict(self.diag)

    def healthy_since(self, t_mono: float) -> int:
        return sum(1 for t in self.healthy_at if t >= t_mono)

    # ------------------------------------------------------------------ phases
    def start_node(self) -> bool:
        c = self.case
        self.group.start(c.name, c.package, c.executable, params_file=self.params_file, params=c.params,
                         ros_name=c.ros_name)
        t0 = time.monotonic()
        ok = self.drive(90.0, until=lambda: self.healthy_since(t0) > 20 if not c.arm else
                        self.res.outputs.get(c.main_output, 0) > 20)
        if ok and c.arm:
            ok = self.arm() and self.drive(5.0, until=lambda: self.healthy_since(time.monotonic() - 0.2) > 5)
        return ok

    def run(self, unchecked: bool = True, latch_all: bool = False) -> CampaignResult:
        child = spawn_unchecked(self.case.name, max(10, self.n // 2), self.seed, self.group.log_dir) \
            if unchecked else None
        try:
            return self._run(child, latch_all)
        finally:
            if child is not None and child.poll() is None:
                child.kill()
                child.wait(5)

    def _run(self, child, latch_all: bool) -> CampaignResult:
        c, r = self.case, self.res
        t_start = time.monotonic()
        if not self.start_node():
            r.notes.append("node did not come up: " + self.group.nodes[c.name].log_text()[-1500:])
            r.wall_s = time.monotonic() - t_start
            return r
        r.ready = True
        before = diag_summary(self.wait_diag())
        for topic in c.inputs:
            if not self.alive():
                break
            if c.arm:
                self._rearm_if_needed()
            blk = self.fuzzer.block(TOPICS[topic], self.n, self.now, lambda topic=topic: self.last_stamp.get(topic))
            r.messages[topic] = len(blk)
            self.drive(0.0, fuzz=[(topic, m) for m, _k, _d in blk])
            after = diag_summary(self.wait_diag())
            r.rejections[topic] = after - before
            before = after
        if child is not None:
            release_unchecked(child)
            r.unchecked = finish_unchecked(child, self.drive)
            after = diag_summary(self.wait_diag())
            r.rejections["unchecked"] = after - before
            before = after
        if self.alive():
            self._extremes()
        if self.alive():
            self._frames()
        if self.alive():
            self._works_after()
        if c.name == "rate_controller" and self.alive():
            self._bad_imu_answer()
        if self.alive():
            self._latch(self.case.latch_topics if latch_all else self.case.latch_topics[-1:])
        self.drive(0.3)
        if self.alive():
            r.diag_final = self.wait_diag()
            r.diag_keys = sorted(r.diag_final)
        r.exceptions = [ln for ln in self.group.nodes[c.name].log_text().splitlines() if "callback failed" in ln][:10]
        r.wall_s = time.monotonic() - t_start
        return r

    def _rearm_if_needed(self) -> None:
        if not self.healthy_at or time.monotonic() - self.healthy_at[-1] > 0.2:
            self.arm()

    def _works_after(self) -> None:
        """Valid input only: the main output must be healthy again within 2 s."""
        r = self.res
        if self.case.arm:
            self._rearm_if_needed()
        t0 = time.monotonic()
        self.drive(2.0, until=lambda: self.healthy_since(t0 + 0.3) > 10)
        r.works_after = self.healthy_since(t0 + 0.3) > 10
        if not r.works_after:
            r.notes.append(f"no healthy {self.case.main_output} after the fuzz; last: {self._last_main_str()}")

    def _last_main_str(self) -> str:
        m = self.last_main
        if m is None:
            return "none"
        if hasattr(m, "n"):
            return f"armed={m.armed} n={[round(float(x), 3) for x in m.n]}"
        return f"stamp={stamp_of(m)}"

    def _extremes(self) -> None:
        """Deterministic: for every input and every group of float fields (a vector, a quaternion, a
        covariance), one otherwise valid message with that group at +DBL_MAX and one at -DBL_MAX. Finite,
        so they pass a finiteness check, but any arithmetic on them overflows: the node must reject or
        saturate them and must not carry an inf/NaN into its state (valid input afterwards must give
        healthy output again)."""
        big = 1.7976931348623157e308
        fuzz = []
        for topic in self.case.inputs:
            base = TOPICS[topic].make(self.now(), self.rng)
            groups = sorted({p[:-1] for p in inventory(base)["float"]}, key=str)
            for g in groups:
                for sign in (1.0, -1.0):
                    def make(topic=topic, g=g, sign=sign):
                        m = TOPICS[topic].make(self.now(), self.rng)
                        for p in inventory(m)["float"]:
                            if p[:-1] == g:
                                set_at(m, p, sign * big)
                        return m
                    fuzz.append((topic, make))
        n0 = self.res.n_problems
        self.drive(0.0, fuzz=fuzz)
        self.drive(0.3)
        self.res.extreme_sent = len(fuzz)
        self.res.extreme_problems = self.res.n_problems - n0
        t0 = time.monotonic()
        if self.case.arm:
            self._rearm_if_needed()
        self.drive(2.0, until=lambda: self.healthy_since(t0 + 0.3) > 10)
        self.res.extreme_recovered = self.healthy_since(t0 + 0.3) > 10
        if self.res.extreme_problems:
            self.log(f"[{self.case.name}] {self.res.extreme_problems} bad outputs after +-DBL_MAX inputs; "
                     f"recovered: {self.res.extreme_recovered}")

    def _frames(self) -> None:
        """Valid messages with a wrong frame id ('NED', 'odom', ''): msg_conv documents that readers reject
        a wrong frame; count how many of them show up as rejections."""
        topics = [t for t in self.case.inputs if TOPICS[t].type_name in FRAMED_TYPES and t not in self.case.stamp_only]
        d0 = self.wait_diag()
        before = node_rejections(d0, topics)
        # every message must reach the callback to be counted: the valid stream runs at 1/4 of its rate
        # meanwhile, so a node stalled by the loaded machine does not overflow its depth-10 queues
        self.drive_scale = 4.0
        self.depth1_hold = DEPTH1_HOLD_S
        fuzz = []
        for topic in topics:
            for frame in ("NED", "odom", "world", "base_link_frd", "map_ned"):
                def make(topic=topic, frame=frame):      # stamped when sent: in order with the valid stream
                    m = TOPICS[topic].make(self.now(), self.rng)
                    m.header.frame_id = frame
                    return m
                # a latched or state topic keeps one message (depth 1): leave the node time to take each one
                fuzz.append((topic, make, 0.2 if TOPICS[topic].depth1 else 0.02))
        self.drive(0.0, fuzz=fuzz)
        self.res.frame_sent = len(fuzz)
        # a loaded node takes its queue late: wait (bounded) until every message is accounted for
        self.drive(10.0, until=lambda: node_rejections(self.diag, topics) - before >= len(fuzz))
        d1 = self.wait_diag()
        self.drive_scale = 1.0
        self.depth1_hold = 0.0
        self.res.frame_rejected = node_rejections(d1, topics) - before
        self.res.frame_by_topic = {t: [sum(1 for f in fuzz if f[0] == t),
                                       node_rejections(d1, [t]) - node_rejections(d0, [t])] for t in topics}

    def _latch(self, topics) -> None:
        """One valid message stamped 1e4 s in the future on each stamped input (the primary input last):
        afterwards the node must keep producing healthy output on the (correctly stamped) valid stream."""
        r = self.res
        for topic in topics:
            if not self.alive():
                return
            if self.case.arm:
                self._rearm_if_needed()
            self.pending_stamp[topic] = self.now() + 1e4
            if topic not in self.case.drive and topic not in {x for v in self.case.respond.values() for x in v}:
                self._publish_valid(topic)
            t0 = time.monotonic()
            self.drive(1.5, until=lambda: self.healthy_since(t0 + 0.5) > 10)
            if self.healthy_since(t0 + 0.5) <= 10:
                r.stalled_by_future_stamp.append(topic)
                self.log(f"[{self.case.name}] stalled by one future stamp on {topic}: {self._last_main_str()}")
                if topic != topics[-1]:
                    self._restart()

    def _restart(self) -> None:
        self.group.stop(self.case.name)
        self.healthy_at.clear()
        self.start_node()

    def _bad_imu_answer(self) -> None:
        """Rate controller: while armed and hovering, one NaN gyro sample arrives. The answer to it
        (the rotor_cmd with the same stamp) should hold the last command, not cut the motors."""
        self._rearm_if_needed()
        self.drive(0.3)
        prev = self.last_main
        t = self.now()
        m = mk_imu_raw(t)
        m.angular_velocity.x = NAN
        self.pubs["imu/data_raw"].publish(m)
        key = round(stamp_of(m), 6)
        self.drive(1.0, until=lambda: key in self.answers)
        ans = self.answers.get(key)
        self.res.bad_imu_answer = {"previous": None if prev is None else {"armed": bool(prev.armed),
                                                                          "n": [round(float(x), 4) for x in prev.n]},
                                   "answer": None if ans is None else {"armed": ans[0],
                                                                       "n": [round(float(x), 4) for x in ans[1]]}}


def run_campaign(name: str, n: int = N_CI, seed: int = SEED, log_dir=None, env=None, log=print,
                 unchecked: bool = True, latch_all: bool = False) -> CampaignResult:
    """Run one node's fuzz campaign in its own process group and probe; returns the result."""
    from quad_bringup.process_group import ProcessGroup
    from quad_bringup.testing import probe as make_probe

    case = CASES[name]
    log_dir = Path(log_dir or f"/tmp/quad_fuzz_{os.getpid()}") / name
    if log_dir.is_dir():             # node logs are appended to (restarts): a rerun must not count old lines
        for f in log_dir.glob("*.log"):
            f.unlink()
    with ProcessGroup(log_dir, env=env or ros_child_env()) as group, make_probe(f"fuzz_{name}") as probe:
        camp = Campaign(case, probe, group, n, seed, str(ROOT / "config" / "hummingbird.yaml"), log)
        res = camp.run(unchecked=unchecked, latch_all=latch_all)
        if not res.crashed:
            np_ = group.nodes[name]
            if not np_.running():
                res.crashed = True
                res.crash_log = np_.log_text()[-3000:]
    return res


# ================================================================================ unchecked publisher
UNCHECKED_TOPICS = ("imu/data_raw", "imu/data", "mag/field", "gps/fix", "rotor_cmd", "inner_cmd",
                    "trajectory")


def spawn_unchecked(case: str, count: int, seed: int, log_dir) -> subprocess.Popen | None:
    """A publisher process without ROS_PYTHON_CHECK_FIELDS: wrong array lengths, integer overflows.
    It starts (and discovers the node) at once but sends only once ``p._go`` exists (see ``release_unchecked``)."""
    topics = [t for t in CASES[case].inputs if t in UNCHECKED_TOPICS]
    if not topics:
        return None
    env = ros_child_env()
    env.pop("ROS_PYTHON_CHECK_FIELDS", None)
    out = open(Path(log_dir) / "unchecked_publisher.json", "wb")
    err = open(Path(log_dir) / "unchecked_publisher.log", "wb")
    go = Path(log_dir) / "unchecked_publisher.go"
    go.unlink(missing_ok=True)
    p = subprocess.Popen([sys.executable, str(Path(__file__).resolve()), "--unchecked", "--count", str(count),
                          "--seed", str(seed), "--time-source", CASES[case].time_source, "--go-file", str(go)]
                         + topics, env=env, stdout=out, stderr=err, start_new_session=True)
    p._out_path = Path(log_dir) / "unchecked_publisher.json"     # noqa: SLF001
    p._go = go                                                   # noqa: SLF001
    return p


def release_unchecked(p: subprocess.Popen | None) -> None:
    if p is not None:
        p._go.write_text("go")                                   # noqa: SLF001


def finish_unchecked(p: subprocess.Popen, drive) -> dict:
    drive(60.0, until=lambda: p.poll() is not None)
    if p.poll() is None:
        p.kill()
        p.wait(5)
        return {"error": "unchecked publisher did not finish"}
    try:
        lines = p._out_path.read_text().strip().splitlines()     # noqa: SLF001
        return json.loads(lines[-1]) if lines else {"error": f"no output (rc {p.returncode})"}
    except (OSError, json.JSONDecodeError) as e:
        return {"error": f"{type(e).__name__}: {e} (rc {p.returncode})"}


def unchecked_mutation(msg, rng: random.Random) -> str:
    """Wrong lengths of fixed arrays (rosidl copies the declared length from whatever buffer it gets),
    integer overflows and oversized sequences, which only an unchecked publisher can send."""
    inv = inventory(msg)
    opts = []
    if inv["array"]:
        opts.append("length")
    if inv["int"]:
        opts.append("overflow")
    if inv["seq"]:
        opts.append("seq")
    kind = rng.choice(opts)
    if kind == "length":
        p = rng.choice(inv["array"])
        n = len(get_at(msg, p))
        m = rng.choice((0, 1, 2, n - 1, n + 1, 2 * n, 1000))
        vals = [rng.choice((0.5, NAN, INF, 1e300, -1.0, rng.uniform(-10, 10))) for _ in range(m)]
        set_at(msg, p, vals)
        return f"length {'.'.join(p)}:{n}->{m}"
    if kind == "overflow":
        p, typ = rng.choice(inv["int"])
        lo, hi = INT_RANGES[typ]
        set_at(msg, p, rng.choice((hi + 1, hi + 45, lo - 1, 300, -300)))
        return f"overflow {'.'.join(p)}"
    p, inner = rng.choice(inv["seq"])
    seq = list(get_at(msg, p))
    set_at(msg, p, seq * rng.choice((0, 2, 50)))
    return f"seq {'.'.join(map(str, p))}"


def unchecked_main(argv) -> int:
    import argparse

    import rclpy

    from quad_common.node_base import QOS_CONTROL, QOS_LATCHED

    ap = argparse.ArgumentParser()
    ap.add_argument("--unchecked", action="store_true")
    ap.add_argument("--count", type=int, default=50)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--time-source", default="wall")
    ap.add_argument("--go-file", default=None)
    ap.add_argument("topics", nargs="+")
    a = ap.parse_args(argv)
    assert os.environ.get("ROS_PYTHON_CHECK_FIELDS") != "1"
    rng = random.Random(a.seed + 7)
    rclpy.init()
    node = rclpy.create_node("fuzz_unchecked_publisher")
    types = _types()
    summary = {"sent": {}, "publish_errors": {}, "matched": {}, "kinds": {}}
    t_sim = [None]
    if a.time_source == "sim":
        node.create_subscription(types["Imu"], "imu/data_raw", lambda m: t_sim.__setitem__(0, stamp_of(m)),
                                 QOS_CONTROL)
    pubs = {t: node.create_publisher(types[TOPICS[t].type_name], t, QOS_LATCHED if TOPICS[t].latched else QOS_CONTROL)
            for t in a.topics}
    end = time.monotonic() + 300.0           # discovery goes on meanwhile
    while a.go_file and not os.path.exists(a.go_file) and time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    end = time.monotonic() + 15.0
    while time.monotonic() < end and not all(p.get_subscription_count() > 0 for p in pubs.values()):
        rclpy.spin_once(node, timeout_sec=0.05)
    for t, pub in pubs.items():
        summary["matched"][t] = pub.get_subscription_count() > 0
        sent = errs = 0
        for _ in range(a.count):
            rclpy.spin_once(node, timeout_sec=0.0)
            now = time.time() if a.time_source == "wall" else (t_sim[0] or 0.0)
            m = TOPICS[t].make(now, rng)
            k = unchecked_mutation(m, rng).split(" ")[0]
            summary["kinds"][k] = summary["kinds"].get(k, 0) + 1
            try:
                pub.publish(m)
                sent += 1
            except Exception:  # noqa: BLE001 - the C conversion may refuse some values
                errs += 1
            time.sleep(max(0.004, TOPICS[t].interval))
        summary["sent"][t], summary["publish_errors"][t] = sent, errs
    time.sleep(0.3)
    print(json.dumps(summary), flush=True)
    node.destroy_node()
    rclpy.shutdown()
    return 0


# ================================================================================ tests
_RESULTS: dict = {}


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _result(name: str, tmp_root) -> CampaignResult:
    if name not in _RESULTS:
        _RESULTS[name] = run_campaign(name, N_CI, SEED, log_dir=tmp_root, log=_log)
        r = _RESULTS[name]
        _log(f"[{name}] {sum(r.messages.values())} fuzz messages, outputs {r.outputs}, rejections {r.rejections}, "
             f"unchecked {r.unchecked}, wall {r.wall_s:.1f} s")
    return _RESULTS[name]


@pytest.fixture(params=list(CASES))
def fuzzed(request, tmp_path_factory):
    r = _result(request.param, tmp_path_factory.getbasetemp() / "fuzz")
    assert r.ready, f"{request.param} did not come up: {r.notes}"
    return r


def test_fuzz_no_node_crashes(fuzzed):
    assert not fuzzed.crashed, f"{fuzzed.case} crashed under fuzz:\n{fuzzed.crash_log}"
    assert sum(fuzzed.messages.values()) >= N_CI * len(CASES[fuzzed.case].inputs)


def test_fuzz_outputs_finite_and_in_range(fuzzed):
    assert fuzzed.outputs.get(CASES[fuzzed.case].main_output, 0) > 50, fuzzed.outputs
    assert fuzzed.n_problems == 0, (f"{fuzzed.case}: {fuzzed.n_problems} published messages with non-finite / "
                                    f"out-of-range values, first: {fuzzed.problems[:5]}")


def test_fuzz_rejections_counted_in_diagnostics(fuzzed):
    case = CASES[fuzzed.case]
    assert fuzzed.diag_final, "no /diagnostics from the node"
    assert "rejected_total" in fuzzed.diag_final
    silent = [t for t in case.inputs if TOPICS[t].expect_rejections and t not in case.stamp_only
              and fuzzed.rejections.get(t, 0) <= 0]
    assert not silent, (f"{fuzzed.case}: fuzzing {silent} raised no rejection counter in /diagnostics "
                        f"(per-topic increments {fuzzed.rejections}; keys {fuzzed.diag_keys})")


def test_fuzz_unchecked_publisher_wrong_lengths(fuzzed):
    """The publisher process without ROS_PYTHON_CHECK_FIELDS (wrong fixed-array lengths: rosidl copies the
    declared length from whatever buffer it gets, integer overflows, oversized sequences) reached the node;
    it neither crashed nor published anything bad (test_fuzz_outputs_finite_and_in_range covers the whole
    campaign). Rejections show up where the node reads the garbled fields (``rejections['unchecked']``)."""
    if not any(t in UNCHECKED_TOPICS for t in CASES[fuzzed.case].inputs):
        pytest.skip("no input with arrays or integers")
    u = fuzzed.unchecked
    assert "error" not in u, u
    assert all(u["matched"].values()) and sum(u["sent"].values()) > 0, u
    assert not fuzzed.crashed


def test_fuzz_no_callback_exceptions(fuzzed):
    """Bad input is rejected by validation, not by an exception caught in the spin loop."""
    assert not fuzzed.exceptions, f"{fuzzed.case}: {fuzzed.exceptions} (diagnostics {fuzzed.diag_final})"


def test_wrong_frame_id_rejected(fuzzed):
    """msg_conv: 'readers return None for a message that must be rejected (non-finite values, zero
    quaternion, wrong frame)'. A valid message in frame 'NED' / 'odom' / 'world' must be counted as rejected."""
    if fuzzed.frame_sent == 0:
        pytest.skip("no input whose values depend on a frame")
    assert fuzzed.frame_rejected >= fuzzed.frame_sent, (
        f"{fuzzed.case}: {fuzzed.frame_sent} messages with a wrong frame id, {fuzzed.frame_rejected} rejections "
        f"(per topic [sent, rejected]: {fuzzed.frame_by_topic})")


def test_largest_finite_values_do_not_poison_the_node(fuzzed):
    """A vector (or quaternion, covariance) at +-DBL_MAX is finite, so it passes a finiteness check,
    but overflows in any arithmetic. The node must reject or saturate it: no inf/NaN published, and
    valid input afterwards must give healthy output again (no inf/NaN left in the state)."""
    assert fuzzed.extreme_sent > 0
    assert fuzzed.extreme_problems == 0 and fuzzed.extreme_recovered, (
        f"{fuzzed.case}: {fuzzed.extreme_problems} bad outputs after {fuzzed.extreme_sent} +-DBL_MAX messages, "
        f"healthy again on valid input: {fuzzed.extreme_recovered}; first bad outputs {fuzzed.problems[:3]}")


def test_fuzz_node_works_after_fuzz(fuzzed):
    assert fuzzed.works_after, f"{fuzzed.case}: {fuzzed.notes}"


def test_single_future_stamp_does_not_stall(fuzzed):
    """One message stamped 1e4 s ahead (a clock glitch) must be rejected, not adopted as the node's
    time: afterwards correctly stamped input must keep the main output flowing."""
    assert not fuzzed.stalled_by_future_stamp, (
        f"{fuzzed.case}: one far-future stamp on {fuzzed.stalled_by_future_stamp} stopped "
        f"{CASES[fuzzed.case].main_output}")


def test_rate_controller_bad_imu_sample_holds_motors(tmp_path_factory):
    """Armed and hovering, one NaN gyro sample arrives: the answer must not cut the motors
    (armed=False / n = 0 drops the vehicle for a sample); it should repeat the last command."""
    r = _result("rate_controller", tmp_path_factory.getbasetemp() / "fuzz")
    a = r.bad_imu_answer
    assert a.get("answer") is not None, a
    assert a["previous"]["armed"] and sum(a["previous"]["n"]) > 0.5, a
    assert a["answer"]["armed"] and sum(a["answer"]["n"]) > 0.5, f"motors cut by one bad IMU sample: {a}"


def test_rate_controller_never_cuts_motors_while_flying(tmp_path_factory):
    """Under the whole fuzz no rotor_cmd may stop the motors (armed=False or n = 0) while the
    supervisor reports ARMED / FALLBACK_HOVER / DESCENT: bad input must fall back, not drop the vehicle."""
    r = _result("rate_controller", tmp_path_factory.getbasetemp() / "fuzz")
    assert r.motor_cuts == 0, f"{r.motor_cuts} rotor commands cut the motors while flying"


def test_checked_publisher_refuses_wrong_lengths():
    """With ROS_PYTHON_CHECK_FIELDS=1 (as in ./quad test) a wrong fixed-array length or an out-of-range
    integer cannot even be assigned; the unchecked case is the publisher process of the campaign."""
    assert os.environ.get("ROS_PYTHON_CHECK_FIELDS") == "1"
    tried, accepted = 0, []
    for spec in TOPICS.values():
        m = spec.make(0.0)
        inv = inventory(m)
        for p in inv["array"]:
            n = len(get_at(m, p))
            for k in (0, 1, n - 1, n + 1, 2 * n):
                tried += 1
                try:
                    set_at(spec.make(0.0), p, [0.5] * k)
                    accepted.append((spec.topic, p, k))
                except AssertionError:
                    pass
        for p, typ in inv["int"]:
            lo, hi = INT_RANGES[typ]
            for v in (lo - 1, hi + 1):
                tried += 1
                try:
                    set_at(spec.make(0.0), p, v)
                    accepted.append((spec.topic, p, v))
                except AssertionError:
                    pass
    assert tried > 40 and not accepted, (tried, accepted)


if __name__ == "__main__":
    sys.exit(unchecked_main(sys.argv[1:]))
