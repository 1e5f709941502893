"""Transform tree of our own: static and latest dynamic transforms, lookups along the tree,
sensor mountings (REP-105 semantics, no rclpy).

A transform ``parent -> child`` (what ``geometry_msgs/TransformStamped`` carries with
``header.frame_id = parent``, ``child_frame_id = child``) gives the pose of the child frame in the
parent frame: ``p_parent = R(q) p_child + t``, with ``q`` scalar first (this module works in the
frames the transforms are published in, i.e. the ROS frames ENU/FLU of REP-103; the thesis's
NED/FRD appear only through :mod:`quad_common.frames`).

* :class:`Transform`: rotation ``q`` (scalar first) + translation ``t`` + stamp, composition and
  inverse, applied to points and vectors.
* :class:`TfTree`: ``set_transform(parent, child, q, t, stamp, static)``; ``lookup(target, source)``
  returns the transform ``target -> source`` (``p_target = T p_source``) through the common ancestor,
  or None when the frames are not connected. Static transforms never expire; a dynamic one is kept
  as its latest value (the stack only needs the latest mount or map alignment, not interpolation).
* :class:`SensorMount`: a sensor's rotation and lever arm relative to the body frame
  (``body -> sensor``), from the tree or from parameters (roll/pitch/yaw in degrees or a quaternion,
  lever arm in m, both in the body frame of the transforms, FLU), and the conversions of a sensor's
  readings into the body frame: :meth:`SensorMount.vector_to_body` (gyro, magnetometer) and
  :meth:`SensorMount.specific_force_to_body` (accelerometer with the lever-arm terms
  ``omega_dot x r + omega x (omega x r)`` removed: rigid-body kinematics).

Every rotation goes through :mod:`quad_common.rotations`.
"""
from __future__ import annotations

import math

import numpy as np

from .rotations import dcm_from_quat, quat_conj, quat_from_euler, quat_mul
from .imu_lever_arm import lever_arm_force

_IDENTITY = (1.0, 0.0, 0.0, 0.0)


def _unit_quat(q) -> np.ndarray | None:
    """``q`` normalised (scalar first, positive scalar part), or None if it is not a usable rotation."""
    try:
        a = np.asarray(q, dtype=float).reshape(4)
    except (TypeError, ValueError):
        return None
    n = float(np.linalg.norm(a))
    if not math.isfinite(n) or n < 1e-9:
        return None
    a = a / n
    return -a if a[0] < 0.0 else a


def _vec3(t) -> np.ndarray | None:
    try:
        a = np.asarray(t, dtype=float).reshape(3)
    except (TypeError, ValueError):
        return None
    return a if np.all(np.isfinite(a)) else None


class Transform:
    """``p_parent = R(q) p_child + t`` (parent -> child in ROS naming), with its stamp (s)."""

    __slots__ = ("q", "t", "stamp", "R")

    def __init__(self, q=_IDENTITY, t=(0.0, 0.0, 0.0), stamp: float = 0.0):
        qq, tt = _unit_quat(q), _vec3(t)
        if qq is None or tt is None:
            raise ValueError(f"invalid transform (q={q!r}, t={t!r}): need a finite, non-zero quaternion "
                             "and a finite translation")
        self.q, self.t, self.stamp = qq, tt, float(stamp)
        self.R = dcm_from_quat(self.q)

    @classmethod
    def identity(cls) -> "Transform":
        return cls()

    def __mul__(self, other: "Transform") -> "Transform":
        """``(A * B)``: first B, then A (``p_a = A (B p_c)``); the stamp is the older of the two."""
        return Transform(quat_mul(self.q, other.q), self.R @ other.t + self.t, min(self.stamp, other.stamp))

    def inverse(self) -> "Transform":
        return Transform(quat_conj(self.q), -(self.R.T @ self.t), self.stamp)

    def point(self, p) -> np.ndarray:
        return self.R @ np.asarray(p, dtype=float) + self.t

    def vector(self, v) -> np.ndarray:
        return self.R @ np.asarray(v, dtype=float)

    def is_identity(self, tol: float = 1e-12) -> bool:
        return abs(self.q[0] - 1.0) < tol and float(np.abs(self.t).max()) < tol

    def __repr__(self) -> str:
        return f"Transform(q={self.q.round(6).tolist()}, t={self.t.round(6).tolist()}, stamp={self.stamp:.3f})"


class TfTree:
    """Static and latest dynamic transforms, keyed by child frame (a frame has one parent, as in tf2)."""

    def __init__(self):
        self._parent: dict[str, tuple[str, Transform, bool]] = {}
        self.rejected = 0

    def set_transform(self, parent: str, child: str, q, t, stamp: float = 0.0, static: bool = False) -> bool:
        """Add or replace ``parent -> child``. Refused (False, counted) when a frame name is empty, the
        two are the same, the values are invalid, or the edge would close a loop."""
        if not parent or not child or parent == child:
            self.rejected += 1
            return False
        try:
            tf = Transform(q, t, stamp)
        except ValueError:
            self.rejected += 1
            return False
        if child in self._ancestors(parent):
            self.rejected += 1
            return False
        self._parent[child] = (parent, tf, bool(static))
        return True

    def frames(self) -> set:
        out = set(self._parent)
        out.update(p for p, _, _ in self._parent.values())
        return out

    def edges(self, static: bool | None = None) -> list:
        """[(parent, child, Transform, static)] (all, or only static / only dynamic ones)."""
        return [(p, c, tf, s) for c, (p, tf, s) in self._parent.items() if static is None or s == static]

    def _ancestors(self, frame: str) -> list:
        chain, seen = [frame], {frame}
        while chain[-1] in self._parent:
            p = self._parent[chain[-1]][0]
            if p in seen:           # cannot happen (loops are refused), kept as a guard
                break
            chain.append(p)
            seen.add(p)
        return chain

    def _to_ancestor(self, frame: str, ancestor: str) -> Transform:
        """ancestor -> frame, composed along the chain."""
        tf = Transform.identity()
        f = frame
        while f != ancestor:
            p, edge, _ = self._parent[f]
            tf = edge * tf
            f = p
        return tf

    def lookup(self, target: str, source: str) -> Transform | None:
        """``target -> source`` (``p_target = T p_source``), or None when the frames are not connected."""
        if target == source:
            return Transform.identity()
        up_s = self._ancestors(source)
        up_t = set(self._ancestors(target))
        common = next((f for f in up_s if f in up_t), None)
        if common is None:
            return None
        return self._to_ancestor(target, common).inverse() * self._to_ancestor(source, common)

    def can_transform(self, target: str, source: str) -> bool:
        return self.lookup(target, source) is not None


def quat_from_mount_params(rpy_deg=None, quat=None) -> np.ndarray:
    """A mounting rotation from parameters: a quaternion [w, x, y, z] when one is given (not all zero),
    else roll/pitch/yaw in degrees (Z-Y-X, the order of a static transform's yaw/pitch/roll)."""
    if quat is not None and any(abs(float(c)) > 0.0 for c in quat):
        q = _unit_quat(quat)
        if q is None:
            raise ValueError(f"mounting quaternion {list(quat)!r} is not a rotation")
        return q
    r, p, y = (math.radians(float(a)) for a in (rpy_deg if rpy_deg is not None else (0.0, 0.0, 0.0)))
    return quat_from_euler(r, p, y)


class SensorMount:
    """A sensor frame relative to the body frame: ``body -> sensor`` (rotation + lever arm, body axes).

    ``vector_to_body`` rotates a sensor-frame vector into the body frame. ``specific_force_to_body``
    also moves the accelerometer reading to the body origin: a point at lever arm ``r`` of a rigid
    body measures ``f_0 + omega_dot x r + omega x (omega x r)``, so those terms are removed with the
    body rates and their derivative (finite difference of successive rate samples, limited).
    """

    __slots__ = ("tf", "aligned", "lever", "_w_prev", "_t_prev", "_wdot")

    #: largest angular acceleration used for the lever-arm term (rad/s^2): a finite difference of two
    #: noisy rate samples can be huge; the limit keeps the correction bounded
    WDOT_MAX = 200.0

    def __init__(self, tf: Transform | None = None):
        self.tf = tf if tf is not None else Transform.identity()
        self.aligned = abs(self.tf.q[0] - 1.0) < 1e-12
        self.lever = self.tf.t.copy()
        self._w_prev = None
        self._t_prev = None
        self._wdot = np.zeros(3)

    @classmethod
    def from_params(cls, rpy_deg=None, quat=None, lever_arm=(0.0, 0.0, 0.0)) -> "SensorMount":
        return cls(Transform(quat_from_mount_params(rpy_deg, quat), lever_arm))

    def is_identity(self) -> bool:
        return self.tf.is_identity()

    def vector_to_body(self, v) -> np.ndarray:
        return np.asarray(v, dtype=float) if self.aligned else self.tf.R @ np.asarray(v, dtype=float)

    def specific_force_to_body(self, f_sensor, omega_body, t: float) -> np.ndarray:
        """Accelerometer reading (sensor frame) -> specific force at the body origin (body frame);
        ``omega_body``: the body rates of the same sample (body frame), ``t`` its time (s)."""
        f = self.vector_to_body(f_sensor)
        r = self.lever
        if not r.any():
            return f
        w = np.asarray(omega_body, dtype=float)
        if self._t_prev is not None:
            dt = t - self._t_prev
            if 1e-5 < dt < 0.1:
                self._wdot = np.clip((w - self._w_prev) / dt, -self.WDOT_MAX, self.WDOT_MAX)
        self._w_prev, self._t_prev = w.copy(), t
        return f - np.array(lever_arm_force(self._wdot.tolist(), w.tolist(), r.tolist()))
