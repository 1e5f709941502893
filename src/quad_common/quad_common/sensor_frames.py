"""Which frame each input may arrive in, and how it is brought into the stack's frames (REP-105).

The stack's topics are defined in ``world_frame`` (ENU, default ``map``) and ``body_frame`` (FLU,
default ``base_link``). A sensor driver publishes in its own frame (REP-145: the IMU in ``imu_link``,
mounted on ``base_link`` by a static transform; a motion-capture system in ``world`` or its own
frame). :class:`FrameRouter` decides, per input and ``frame_id``:

* the topic's own frame (or empty): taken as it is;
* the input's configured frame (parameters ``imu_frame``, ``mag_frame``, ``baro_frame``,
  ``gps_frame``, ``mocap_frame``): converted with the transform between it and the stack's frame,
  from ``/tf_static`` (fed into :attr:`FrameRouter.tree`) or, where none is published, from the
  mounting parameters (``*_mount_rpy_deg`` / ``*_mount_quat``, ``imu_lever_arm``;
  ``mocap_world_rpy_deg`` / ``mocap_world_quat`` / ``mocap_world_xyz`` for
  ``world_frame -> mocap_frame``), all in the convention of a static transform (parent -> child, ROS
  axes). The parameters count as given when one of them is not zero (an aligned mounting without a
  transform: the quaternion ``[1, 0, 0, 0]``); with none given the input is held back (a *pending*
  route, :meth:`FrameRouter.why_pending`) until the transform arrives, as a tf2 message filter waits:
  a driver's ``/tf_static`` may arrive after its first samples, and an identity guessed meanwhile would
  start the estimators on a wrong attitude;
* anything else: rejected, with a message naming the frame that arrived, the one expected and the
  parameter to set (:meth:`FrameRouter.why`).

A transform published on ``/tf_static`` wins over the parameters. Body-frame sensors get a
:class:`~quad_common.tf_tree.SensorMount` (rotation and lever arm); the barometer and the GPS get
their frame accepted (their lever arm is not applied: centimetres against metres of GPS error).
Pure Python, no rclpy: the node base applies the route to the message (``quad_common.node_base``).
"""
from __future__ import annotations

import numpy as np

from .msg_conv import BODY_FRAME, GPS_FRAME, WORLD_FRAME
from .params import ParamSpec
from .rotations import quat_conj, quat_mul
from .tf_tree import SensorMount, TfTree, Transform, quat_from_mount_params

_ZERO3, _ZERO4 = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]

FRAME_PARAMS = [
    ParamSpec("world_frame", WORLD_FRAME, "the stack's world frame (ENU, REP-105) of every world-frame topic "
              "and of /tf"),
    ParamSpec("body_frame", BODY_FRAME, "the stack's body frame (FLU, REP-105) of every body-frame topic and "
              "of /tf"),
    ParamSpec("imu_frame", BODY_FRAME, "frame_id the raw IMU arrives in; another frame than body_frame is "
              "mounted by /tf_static body_frame -> imu_frame or by imu_mount_rpy_deg / imu_mount_quat / "
              "imu_lever_arm (with none of them given, samples wait for the transform)"),
    ParamSpec("imu_mount_rpy_deg", list(_ZERO3), "IMU mounting body_frame -> imu_frame: roll, pitch, yaw (deg, "
              "Z-Y-X as a static transform), used when no transform is published"),
    ParamSpec("imu_mount_quat", list(_ZERO4), "IMU mounting as a quaternion [w, x, y, z] (all zero: use "
              "imu_mount_rpy_deg)"),
    ParamSpec("imu_lever_arm", list(_ZERO3), "IMU position in body_frame (m, FLU): its accelerometer reading "
              "is moved to the body origin"),
    ParamSpec("mag_frame", BODY_FRAME, "frame_id the magnetometer arrives in (mounted like the IMU: /tf_static "
              "or mag_mount_rpy_deg / mag_mount_quat, else it waits for the transform)"),
    ParamSpec("mag_mount_rpy_deg", list(_ZERO3), "magnetometer mounting body_frame -> mag_frame: roll, pitch, "
              "yaw (deg)"),
    ParamSpec("mag_mount_quat", list(_ZERO4), "magnetometer mounting as a quaternion [w, x, y, z] (all zero: "
              "use mag_mount_rpy_deg)"),
    ParamSpec("baro_frame", BODY_FRAME, "frame_id the barometer arrives in (accepted; no lever arm)"),
    ParamSpec("gps_frame", GPS_FRAME, "frame_id the GPS fix arrives in (accepted besides body_frame; the "
              "antenna lever arm is not applied)"),
    ParamSpec("mocap_frame", WORLD_FRAME, "frame_id the motion-capture pose arrives in; another frame than "
              "world_frame is aligned by /tf_static world_frame -> mocap_frame or by mocap_world_rpy_deg / "
              "mocap_world_quat / mocap_world_xyz (with none of them given, poses wait for the transform)"),
    ParamSpec("mocap_world_rpy_deg", list(_ZERO3), "world_frame -> mocap_frame rotation: roll, pitch, yaw (deg)"),
    ParamSpec("mocap_world_quat", list(_ZERO4), "world_frame -> mocap_frame rotation as a quaternion [w, x, y, z] "
              "(all zero: use mocap_world_rpy_deg)"),
    ParamSpec("mocap_world_xyz", list(_ZERO3), "world_frame -> mocap_frame translation (m, ENU)"),
    ParamSpec("tf_rate", 50.0, "rate of world_frame -> body_frame on /tf from the node that owns the estimate "
              "(Hz; 0 = none)", 0.0, 1000.0),
]

#: input kind per message type ("package/Type"): body-frame sensors, world-frame poses, frame-only inputs
KIND = {
    "sensor_msgs/Imu": "imu",
    "sensor_msgs/MagneticField": "mag",
    "sensor_msgs/FluidPressure": "baro",
    "sensor_msgs/NavSatFix": "gps",
    "geometry_msgs/PoseStamped": "mocap",
}
#: the mounting parameters per input kind (given when one of them is not zero)
_MOUNT_PARAMS = {"imu": ("imu_mount_rpy_deg", "imu_mount_quat", "imu_lever_arm"),
                 "mag": ("mag_mount_rpy_deg", "mag_mount_quat"),
                 "mocap": ("mocap_world_rpy_deg", "mocap_world_quat", "mocap_world_xyz")}


class Route:
    """How an accepted message is brought into the stack's frame: ``mount`` (body sensors: sensor ->
    body), ``world`` (mocap: stack world <- mocap world), or neither (the frame is only renamed).
    ``source``: "frame" (the topic's own frame), "tf", "parameter", or "pending" (configured frame, no
    transform yet and no mounting parameter given: hold the message back)."""

    __slots__ = ("kind", "frame", "target", "mount", "world", "source")

    def __init__(self, kind, frame, target, mount=None, world=None, source="frame"):
        self.kind, self.frame, self.target = kind, frame, target
        self.mount, self.world, self.source = mount, world, source

    @property
    def pending(self) -> bool:
        return self.source == "pending"


class FrameRouter:
    """Per input kind: accepted frames and their conversion (module docstring). ``cfg``: the values of
    :data:`FRAME_PARAMS` (validated)."""

    def __init__(self, cfg: dict | None = None):
        c = {s.name: s.default for s in FRAME_PARAMS}
        c.update(cfg or {})
        self.cfg = c
        self.world, self.body = c["world_frame"], c["body_frame"]
        self.tree = TfTree()
        self._routes: dict = {}
        self._param_mounts = {
            "imu": SensorMount.from_params(c["imu_mount_rpy_deg"], c["imu_mount_quat"], c["imu_lever_arm"]),
            "mag": SensorMount.from_params(c["mag_mount_rpy_deg"], c["mag_mount_quat"]),
        }
        self._param_world = Transform(quat_from_mount_params(c["mocap_world_rpy_deg"], c["mocap_world_quat"]),
                                      c["mocap_world_xyz"])
        self._given = {k: any(float(x) != 0.0 for n in names for x in c[n]) for k, names in _MOUNT_PARAMS.items()}

    # ---- configuration ------------------------------------------------------------------------------
    def configured(self, kind: str) -> str:
        return self.cfg[f"{kind}_frame"]

    def own_frames(self, kind: str) -> tuple:
        """Frames an input of ``kind`` is taken in as it is."""
        if kind == "mocap":
            return (self.world, WORLD_FRAME)
        if kind == "gps":
            return (GPS_FRAME, self.body, BODY_FRAME)
        return (self.body, BODY_FRAME)

    def needs_tf(self) -> bool:
        """True when some input is configured in a frame that needs a transform (subscribe /tf_static)."""
        return any(self.configured(k) not in self.own_frames(k) for k in ("imu", "mag", "mocap"))

    def add_transform(self, parent: str, child: str, q, t, stamp: float = 0.0, static: bool = True) -> bool:
        """A transform from /tf_static or /tf (ROS frames, scalar-first q); routes are re-resolved."""
        ok = self.tree.set_transform(parent, child, q, t, stamp, static)
        if ok:
            self._routes.clear()
        return ok

    def mount_given(self, kind: str) -> bool:
        """True when a mounting parameter of ``kind`` is given (one of them not zero)."""
        return self._given.get(kind, False)

    def static_mounts(self) -> list:
        """[(parent, child, Transform)] of the mountings given by parameter (what a node publishes on
        /tf_static for the inputs it reads), only those configured away from the stack's frames and
        actually given (an input waiting for a driver's transform publishes nothing in its place)."""
        out = []
        for kind in ("imu", "mag"):
            f = self.configured(kind)
            if f not in self.own_frames(kind) and self._given[kind]:
                out.append((self.body, f, self._param_mounts[kind].tf))
        f = self.configured("mocap")
        if f not in self.own_frames("mocap") and self._given["mocap"]:
            out.append((self.world, f, self._param_world))
        return out

    # ---- routing ------------------------------------------------------------------------------------
    def route(self, type_key: str, frame_id: str) -> Route | None:
        """The route of a message of ``type_key`` in ``frame_id``, or None (rejected: :meth:`why`)."""
        key = (type_key, frame_id)
        r = self._routes.get(key)
        if r is None and key not in self._routes:
            r = self._resolve(type_key, frame_id)
            self._routes[key] = r
        return r

    def _resolve(self, type_key: str, frame_id: str) -> Route | None:
        kind = KIND.get(type_key)
        if kind is None:
            return None
        own = self.own_frames(kind)
        target = own[0]
        if not frame_id or frame_id in own:
            return Route(kind, frame_id, target)
        if frame_id != self.configured(kind):
            return None
        if kind in ("baro", "gps"):
            return Route(kind, frame_id, target)
        if kind == "mocap":
            tf = self.tree.lookup(self.world, frame_id)
            if tf is not None:
                return Route(kind, frame_id, target, world=tf, source="tf")
            if not self._given["mocap"]:
                return Route(kind, frame_id, target, source="pending")
            return Route(kind, frame_id, target, world=self._param_world, source="parameter")
        tf = self.tree.lookup(self.body, frame_id)
        if tf is not None:
            return Route(kind, frame_id, target, mount=SensorMount(tf), source="tf")
        if not self._given[kind]:
            return Route(kind, frame_id, target, source="pending")
        return Route(kind, frame_id, target, mount=self._param_mounts[kind], source="parameter")

    def why(self, type_key: str, frame_id: str, topic: str = "") -> str:
        """The rejection message: the frame that arrived, the one expected, the parameter to set."""
        kind = KIND.get(type_key)
        if kind is None:
            from .msg_conv import FRAMES
            exp = FRAMES.get(type_key, ((self.world,),))[0][0]
            return f"frame '{frame_id}' arrived, expected '{exp}' (or set world_frame / body_frame)"
        exp = self.own_frames(kind)[0]
        conf = self.configured(kind)
        extra = f" or '{conf}' (configured)" if conf != exp else ""
        fix = (f"set parameter {kind}_frame:={frame_id} and publish /tf_static "
               f"{self.world if kind == 'mocap' else self.body} -> {frame_id} (or give its mounting parameters)")
        return f"frame '{frame_id}' arrived, expected '{exp}'{extra}: {fix}"

    def why_pending(self, type_key: str, frame_id: str) -> str:
        """Why a message in its configured frame is held back: the transform it waits for and the
        parameters that would give the mounting instead."""
        kind = KIND.get(type_key, "")
        parent = self.world if kind == "mocap" else self.body
        names = " / ".join(_MOUNT_PARAMS.get(kind, ()))
        return (f"'{frame_id}' is {kind}_frame, waiting for /tf_static {parent} -> {frame_id} (or give the "
                f"mounting by parameter: {names}; aligned: a quaternion [1, 0, 0, 0])")


# ---- applying a route to a message (duck-typed: real messages and read-only views alike) ----------------
class _NS:
    """A read-only stand-in for a message field: the attributes given, the rest from ``base``."""

    __slots__ = ("_base", "_over")

    def __init__(self, base, **over):
        object.__setattr__(self, "_base", base)
        object.__setattr__(self, "_over", over)

    def __getattr__(self, name):
        over = object.__getattribute__(self, "_over")
        if name in over:
            return over[name]
        return getattr(object.__getattribute__(self, "_base"), name)


def _vec(x, y, z):
    return _NS(None, x=float(x), y=float(y), z=float(z))


def _xyz(v) -> tuple:
    return (v.x, v.y, v.z)


def _rot_cov(cov, R):
    """R C R^T of a row-major 3x3 covariance (unset, i.e. cov[0] == -1, stays as it is)."""
    c = np.asarray(cov, dtype=float).reshape(3, 3)
    if c[0, 0] == -1.0:
        return cov
    return (R @ c @ R.T).reshape(9).tolist()


def apply_route(msg, route: Route, t: float = 0.0):
    """``msg`` as if published in the stack's frame ``route.target``: header renamed, vectors rotated
    (and the IMU's accelerometer moved to the body origin), the mocap pose aligned with the stack's
    world. Returns the message itself when nothing changes, else a read-only stand-in with the same
    attribute paths (``t``: the message time, for the lever-arm rate derivative)."""
    header = msg.header if route.frame == route.target else _NS(msg.header, frame_id=route.target)
    m = route.mount
    if route.kind == "imu" and m is not None and not m.is_identity():
        w = m.vector_to_body(_xyz(msg.angular_velocity))
        f = m.specific_force_to_body(_xyz(msg.linear_acceleration), w, t)
        R = m.tf.R
        over = dict(header=header, angular_velocity=_vec(*w), linear_acceleration=_vec(*f),
                    angular_velocity_covariance=_rot_cov(msg.angular_velocity_covariance, R),
                    linear_acceleration_covariance=_rot_cov(msg.linear_acceleration_covariance, R))
        o = msg.orientation
        if msg.orientation_covariance[0] != -1.0 and (o.w or o.x or o.y or o.z):
            # q_world_body = q_world_sensor * q_sensor_body
            q = quat_mul((o.w, o.x, o.y, o.z), quat_conj(m.tf.q))
            over["orientation"] = _NS(None, w=float(q[0]), x=float(q[1]), y=float(q[2]), z=float(q[3]))
        return _NS(msg, **over)
    if route.kind == "mag" and m is not None and not m.is_identity():
        b = m.vector_to_body(_xyz(msg.magnetic_field))
        return _NS(msg, header=header, magnetic_field=_vec(*b),
                   magnetic_field_covariance=_rot_cov(msg.magnetic_field_covariance, m.tf.R))
    if route.kind == "mocap" and route.world is not None and not route.world.is_identity():
        T = route.world
        p = T.point(_xyz(msg.pose.position))
        o = msg.pose.orientation
        q = quat_mul(T.q, (o.w, o.x, o.y, o.z))
        pose = _NS(msg.pose, position=_NS(None, x=float(p[0]), y=float(p[1]), z=float(p[2])),
                   orientation=_NS(None, w=float(q[0]), x=float(q[1]), y=float(q[2]), z=float(q[3])))
        return _NS(msg, header=header, pose=pose)
    return msg if header is msg.header else _NS(msg, header=header)
