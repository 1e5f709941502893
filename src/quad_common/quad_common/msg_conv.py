"""Message <-> core conversions at the node boundary (ENU/FLU topics, NED/FRD cores).

Every node converts through these functions, which use :mod:`quad_common.frames` for the
frame change, so the convention lives in one place. Readers return ``None`` for a message
that must be rejected (non-finite values, zero quaternion, wrong frame) and the node counts it.
"""
from __future__ import annotations

import math

import numpy as np

from . import frames as F
from .rotations import dcm_from_quat, quat_normalize
from .timeutil import fill_stamp, stamp_to_sec
from .types import InnerCommand, NavState, RefState

WORLD_FRAME = "map"
BODY_FRAME = "base_link"


def _v(msg_vec) -> tuple:
    return (msg_vec.x, msg_vec.y, msg_vec.z)


def _setv(msg_vec, v) -> None:
    msg_vec.x, msg_vec.y, msg_vec.z = float(v[0]), float(v[1]), float(v[2])


def _finite(seq) -> bool:
    return all(math.isfinite(x) for x in seq)


def _quat_in(q_msg):
    """geometry_msgs/Quaternion (ENU<-FLU) -> q_NED_FRD, or None if non-finite/zero."""
    q = (q_msg.w, q_msg.x, q_msg.y, q_msg.z)
    if not _finite(q):
        return None
    try:
        qn = quat_normalize(np.array(q))
    except ValueError:
        return None
    if abs(math.sqrt(sum(c * c for c in q)) - 1.0) > 0.1:
        return None
    return F.quat_enu_flu_to_ned_frd(qn)


def _quat_out(q_msg, q_ned_frd) -> None:
    q_msg.x, q_msg.y, q_msg.z, q_msg.w = F.xyzw(F.quat_ned_frd_to_enu_flu(q_ned_frd))


# ---- sensor_msgs/Imu -------------------------------------------------------------------------
def imu_to_msg(msg, t: float, gyro_frd, accel_frd, q_ned_frd=None, att_cov=None, frame=BODY_FRAME):
    """Fill a sensor_msgs/Imu: rates and specific force in FLU; orientation ENU<-FLU if given
    (else orientation_covariance[0] = -1, the REP-145 'no orientation' marker)."""
    fill_stamp(msg.header.stamp, t)
    msg.header.frame_id = frame
    _setv(msg.angular_velocity, F.frd_to_flu(gyro_frd))
    _setv(msg.linear_acceleration, F.frd_to_flu(accel_frd))
    if q_ned_frd is None:
        msg.orientation_covariance[0] = -1.0
    else:
        _quat_out(msg.orientation, q_ned_frd)
        if att_cov is not None:
            msg.orientation_covariance = [float(x) for x in F.cov3_body(att_cov).ravel()]
    return msg


def imu_from_msg(msg):
    """sensor_msgs/Imu -> (t, gyro_frd, accel_frd, q_ned_frd or None), or None if invalid."""
    g, a = _v(msg.angular_velocity), _v(msg.linear_acceleration)
    if not (_finite(g) and _finite(a)):
        return None
    q = None
    if msg.orientation_covariance[0] >= 0.0:
        q = _quat_in(msg.orientation)
        if q is None:
            return None
    return stamp_to_sec(msg.header.stamp), F.flu_to_frd(g), F.flu_to_frd(a), q


# ---- nav_msgs/Odometry -----------------------------------------------------------------------
def odom_to_msg(msg, t: float, r_ned, v_ned, q_ned_frd, omega_frd, pos_cov=None, vel_cov=None,
                frame=WORLD_FRAME, child=BODY_FRAME):
    """Fill nav_msgs/Odometry: pose in ``frame`` (ENU), twist in ``child`` (FLU, per the message
    definition), covariances converted (6x6 row-major; unknown blocks left zero)."""
    fill_stamp(msg.header.stamp, t)
    msg.header.frame_id = frame
    msg.child_frame_id = child
    _setv(msg.pose.pose.position, F.ned_to_enu(r_ned))
    _quat_out(msg.pose.pose.orientation, q_ned_frd)
    v_body = dcm_from_quat(q_ned_frd).T @ np.asarray(v_ned, dtype=float)
    _setv(msg.twist.twist.linear, F.frd_to_flu(v_body))
    _setv(msg.twist.twist.angular, F.frd_to_flu(omega_frd))
    if pos_cov is not None:
        c = np.zeros((6, 6))
        c[:3, :3] = F.cov3_world(pos_cov)
        msg.pose.covariance = [float(x) for x in c.ravel()]
    if vel_cov is not None:
        m = dcm_from_quat(q_ned_frd).T
        c = np.zeros((6, 6))
        c[:3, :3] = F.cov3_body(m @ np.asarray(vel_cov).reshape(3, 3) @ m.T)
        msg.twist.covariance = [float(x) for x in c.ravel()]
    return msg


def odom_from_msg(msg, nav: NavState | None = None):
    """nav_msgs/Odometry -> NavState (NED/FRD; world velocity), or None if invalid."""
    p, v, w = _v(msg.pose.pose.position), _v(msg.twist.twist.linear), _v(msg.twist.twist.angular)
    if not (_finite(p) and _finite(v) and _finite(w)):
        return None
    q = _quat_in(msg.pose.pose.orientation)
    if q is None:
        return None
    nav = nav or NavState()
    nav.r[:] = F.enu_to_ned(p)
    nav.q[:] = q
    nav.v[:] = dcm_from_quat(q) @ F.flu_to_frd(v)
    nav.omega[:] = F.flu_to_frd(w)
    nav.t = stamp_to_sec(msg.header.stamp)
    return nav


# ---- vision pose -----------------------------------------------------------------------------
def pose_to_msg(msg, t_capture: float, r_ned, q_ned_frd, frame=WORLD_FRAME):
    """geometry_msgs/PoseStamped stamped with the capture time."""
    fill_stamp(msg.header.stamp, t_capture)
    msg.header.frame_id = frame
    _setv(msg.pose.position, F.ned_to_enu(r_ned))
    _quat_out(msg.pose.orientation, q_ned_frd)
    return msg


def pose_from_msg(msg):
    """geometry_msgs/PoseStamped -> (t_capture, r_ned, q_ned_frd), or None if invalid."""
    p = _v(msg.pose.position)
    if not _finite(p):
        return None
    q = _quat_in(msg.pose.orientation)
    if q is None:
        return None
    return stamp_to_sec(msg.header.stamp), F.enu_to_ned(p), q


# ---- reference state -------------------------------------------------------------------------
def ref_to_msg(msg, ref: RefState, saturated=False, hedging=False):
    fill_stamp(msg.header.stamp, ref.t)
    msg.header.frame_id = WORLD_FRAME
    for name, vec in (("position", ref.r), ("velocity", ref.v), ("acceleration", ref.a), ("jerk", ref.j),
                      ("snap", ref.s)):
        _setv(getattr(msg, name), F.ned_to_enu(vec))
    msg.yaw = F.yaw_ned_to_enu(ref.yaw)
    msg.yaw_rate = -float(ref.yaw_rate)
    msg.yaw_acceleration = -float(ref.yaw_acc)
    msg.saturated, msg.hedging = bool(saturated), bool(hedging)
    return msg


def ref_from_msg(msg, ref: RefState | None = None):
    vecs = [_v(getattr(msg, n)) for n in ("position", "velocity", "acceleration", "jerk", "snap")]
    if not all(_finite(v) for v in vecs) or not _finite((msg.yaw, msg.yaw_rate, msg.yaw_acceleration)):
        return None
    ref = ref or RefState()
    for arr, v in zip((ref.r, ref.v, ref.a, ref.j, ref.s), vecs):
        arr[:] = F.enu_to_ned(v)
    ref.yaw = F.yaw_enu_to_ned(msg.yaw)
    ref.yaw_rate = -msg.yaw_rate
    ref.yaw_acc = -msg.yaw_acceleration
    ref.t = stamp_to_sec(msg.header.stamp)
    return ref


# ---- inner-loop command ----------------------------------------------------------------------
def inner_to_msg(msg, cmd: InnerCommand):
    fill_stamp(msg.header.stamp, cmd.t)
    msg.header.frame_id = BODY_FRAME
    msg.mode = int(cmd.mode)
    _setv(msg.body_rate, F.frd_to_flu(cmd.rates))
    _setv(msg.body_rate_dot, F.frd_to_flu(cmd.rates_dot))
    msg.thrust = float(cmd.thrust)
    msg.thrust_rate = float(cmd.thrust_rate)
    for name, v2 in (("gravity", cmd.g_xy), ("gravity_rate", cmd.g_xy_dot), ("gravity_accel", cmd.g_xy_ddot)):
        _setv(getattr(msg, name), F.frd_to_flu((v2[0], v2[1], 0.0)))
    msg.yaw_rate = -float(cmd.yaw_rate)
    _quat_out(msg.orientation, cmd.q)
    _setv(msg.angular_acceleration, F.frd_to_flu(cmd.ang_accel))
    return msg


def inner_from_msg(msg, cmd: InnerCommand | None = None):
    vecs = [_v(getattr(msg, n)) for n in ("body_rate", "body_rate_dot", "gravity", "gravity_rate",
                                          "gravity_accel", "angular_acceleration")]
    if not all(_finite(v) for v in vecs) or not _finite((msg.thrust, msg.thrust_rate, msg.yaw_rate)):
        return None
    if msg.mode > 3 or msg.thrust < 0.0:
        return None
    cmd = cmd or InnerCommand()
    cmd.mode = int(msg.mode)
    cmd.rates[:] = F.flu_to_frd(vecs[0])
    cmd.rates_dot[:] = F.flu_to_frd(vecs[1])
    for arr, v in zip((cmd.g_xy, cmd.g_xy_dot, cmd.g_xy_ddot), vecs[2:5]):
        arr[:] = F.flu_to_frd(v)[:2]
    cmd.ang_accel[:] = F.flu_to_frd(vecs[5])
    cmd.thrust, cmd.thrust_rate, cmd.yaw_rate = msg.thrust, msg.thrust_rate, -msg.yaw_rate
    if cmd.mode == 2:
        q = _quat_in(msg.orientation)
        if q is None:
            return None
        cmd.q[:] = q
    cmd.t = stamp_to_sec(msg.header.stamp)
    return cmd


# ---- GNSS, barometer, magnetometer -----------------------------------------------------------
def navsatfix_from_msg(msg):
    """sensor_msgs/NavSatFix -> (t, lat_deg, lon_deg, alt_m, cov3 ENU or None) or None if invalid/no fix."""
    if msg.status.status < 0 or not _finite((msg.latitude, msg.longitude, msg.altitude)):
        return None
    if not (-90.0 <= msg.latitude <= 90.0 and -180.0 <= msg.longitude <= 180.0):
        return None
    cov = None
    if msg.position_covariance_type > 0 and _finite(msg.position_covariance):
        cov = np.asarray(msg.position_covariance, dtype=float).reshape(3, 3)
    return stamp_to_sec(msg.header.stamp), msg.latitude, msg.longitude, msg.altitude, cov


def magnetic_to_msg(msg, t: float, field_frd):
    fill_stamp(msg.header.stamp, t)
    msg.header.frame_id = BODY_FRAME
    _setv(msg.magnetic_field, F.frd_to_flu(field_frd))
    return msg


def magnetic_from_msg(msg):
    m = _v(msg.magnetic_field)
    if not _finite(m) or sum(x * x for x in m) <= 0.0:
        return None
    return stamp_to_sec(msg.header.stamp), F.flu_to_frd(m)


def vector3_stamped_ned(msg_vec):
    """A world vector from a message (ENU) into NED, or None if non-finite."""
    v = _v(msg_vec)
    return F.enu_to_ned(v) if _finite(v) else None


def set_vector_enu(msg_vec, v_ned) -> None:
    _setv(msg_vec, F.ned_to_enu(v_ned))


def set_vector_flu(msg_vec, v_frd) -> None:
    _setv(msg_vec, F.frd_to_flu(v_frd))
