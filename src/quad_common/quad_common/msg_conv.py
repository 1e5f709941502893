"""Message <-> core conversions at the node boundary (ENU/FLU topics, NED/FRD cores).

Every node converts through these functions, which use :mod:`quad_common.frames` for the
frame change, so the convention lives in one place. Readers return ``None`` for a message
that must be rejected and the node counts it (``QuadNode.reject``, which picks up the precise
reason the reader recorded, :func:`take_reason`). A message is rejected when

* a value is not finite, or beyond the plausible range of its quantity (``MAX_*`` below: far
  outside any sensor's range or any command the stack gives, yet small enough that the cores'
  arithmetic cannot overflow; +-DBL_MAX is finite but turns into inf/NaN in the first product);
* a quaternion is zero or far from unit norm (|q| outside 1 +- 0.1), a covariance the reader uses
  has a negative or non-finite variance;
* its ``header.frame_id`` (and ``child_frame_id`` of an Odometry) names a frame other than the one
  the topic is defined in (:data:`FRAMES`, REP-105: ``base_link`` FLU for IMU, magnetometer,
  barometer and the inner-loop command; ``map`` ENU for odometry, poses, the reference, world
  accelerations/velocities, trajectories; ``gps`` or ``base_link`` for a NavSatFix).
  An **empty** frame id is accepted as "the topic's documented frame": REP-103/105 leave it
  unspecified, CLI and GCS tools publish it empty, and only a *named* different frame is evidence
  of a mix-up (``odom`` vs ``map``, ``NED`` vs ENU). Frame ids are compared exactly (no leading
  ``/``, no tf prefix).

``QuadNode`` applies the same frame check (:func:`frame_error`) to every subscription before the
callback runs, so readers that see only a vector (:func:`vector3_stamped_ned`) are covered too.
"""
from __future__ import annotations

import math
import threading

import numpy as np

from . import frames as F
from .finite_check import seq_finite as _finite
from .rotations import dcm_from_quat
from .timeutil import fill_stamp, stamp_to_sec
from .types import InnerCommand, NavState, RefState

WORLD_FRAME = "map"
BODY_FRAME = "base_link"
GPS_FRAME = "gps"


class FrameNames:
    """The stack's world and body frame names (parameters ``world_frame`` / ``body_frame`` of
    :data:`quad_common.sensor_frames.FRAME_PARAMS`, one pair per process: the nodes of one stack share
    them). Writers fill these; readers accept them and the REP-105 defaults."""

    __slots__ = ("world", "body")

    def __init__(self):
        self.world, self.body = WORLD_FRAME, BODY_FRAME


NAMES = FrameNames()


def _frame_table(world: str, body: str) -> dict:
    w = tuple(dict.fromkeys((world, WORLD_FRAME)))
    b = tuple(dict.fromkeys((body, BODY_FRAME)))
    return {
        "sensor_msgs/Imu": (b, None),
        "sensor_msgs/MagneticField": (b, None),
        "sensor_msgs/FluidPressure": (b, None),
        "sensor_msgs/NavSatFix": ((GPS_FRAME,) + b, None),
        "geometry_msgs/PoseStamped": (w, None),
        "geometry_msgs/AccelStamped": (w, None),
        "geometry_msgs/TwistStamped": (w, None),      # gps/vel: the world velocity
        "geometry_msgs/Vector3Stamped": (w, None),    # reference/hedge
        "nav_msgs/Odometry": (w, b),
        "quad_interfaces/NavigationState": (w, b),
        "quad_interfaces/ReferenceState": (w, None),
        "quad_interfaces/InnerLoopCommand": (b, None),
        "trajectory_msgs/MultiDOFJointTrajectory": (w, None),
    }


#: accepted header.frame_id (and child_frame_id) per message type "package/Type"; types not listed
#: are not checked (e.g. RotorCommand: rotor speeds have no frame). Sensor inputs in their own
#: frames are routed by ``quad_common.sensor_frames`` before these checks.
FRAMES = _frame_table(WORLD_FRAME, BODY_FRAME)


def set_frame_names(world: str, body: str) -> None:
    """Use ``world`` / ``body`` as the stack's frame names in this process (writers and readers)."""
    NAMES.world, NAMES.body = world, body
    FRAMES.update(_frame_table(world, body))


WRONG_FRAME = "wrong frame_id"
WRONG_CHILD_FRAME = "wrong child_frame_id"

# plausible magnitudes (per component) of what the readers accept
MAX_POSITION = 1e5        # m: a local map of 100 km
MAX_VELOCITY = 1e3        # m/s
MAX_ACCEL = 1e4           # m/s^2 (1000 g; accelerometers, world accelerations, gravity vectors)
MAX_RATE = 100.0          # rad/s (5730 deg/s, beyond any MEMS gyro range; body and yaw rates)
MAX_DERIV = 1e6           # jerk, snap, rate and thrust derivatives, angular accelerations
MAX_THRUST = 1e4          # N
MAX_YAW = 1e3             # rad (any number of turns a wrapped or unwrapped yaw can carry)
MAX_FIELD = 1.0           # T (Earth: 5e-5 T; generous for drivers that publish gauss)
MAX_VECTOR = 1e4          # generic world vector (accel/world, gps/vel, reference/hedge)
MAX_VARIANCE = 1e12       # m^2
ALT_RANGE = (-2e3, 1e5)   # m above the ellipsoid
PRESSURE_RANGE = (100.0, 2e5)   # Pa (50 km altitude .. far above sea-level pressure)

NON_FINITE = "non-finite"
OUT_OF_RANGE = "out of range"
BAD_QUATERNION = "bad quaternion"
BAD_COVARIANCE = "invalid covariance"

_reason = threading.local()


def _bad(reason: str):
    """Record why the reader rejects the message (see :func:`take_reason`); returns None."""
    _reason.value = reason
    return None


def take_reason() -> str | None:
    """The reason of the last rejection by a reader in this thread (cleared on read)."""
    r = getattr(_reason, "value", None)
    _reason.value = None
    return r


def type_key(msg_type) -> str:
    """'package/Type' of a message class (or instance)."""
    cls = msg_type if isinstance(msg_type, type) else type(msg_type)
    return f"{cls.__module__.split('.', 1)[0]}/{cls.__name__}"


def frames_for(msg_type):
    """(accepted header frames, accepted child frames or None) of a message type, or None if unchecked."""
    return FRAMES.get(type_key(msg_type))


def frame_error(msg, frames=None) -> str | None:
    """Why ``msg``'s frame ids contradict its topic's frame (:data:`FRAMES`), or None. Empty ids pass.
    ``frames``: the entry of :data:`FRAMES` for its type (looked up when not given)."""
    if frames is None:
        frames = FRAMES.get(type_key(msg))
        if frames is None:
            return None
    f = msg.header.frame_id
    if f and f not in frames[0]:
        return WRONG_FRAME
    if frames[1] is not None:
        c = msg.child_frame_id
        if c and c not in frames[1]:
            return WRONG_CHILD_FRAME
    return None


def _v(msg_vec) -> tuple:
    return (msg_vec.x, msg_vec.y, msg_vec.z)


def _within(v, lim: float) -> bool:
    """Every component in [-lim, lim] (False for NaN and inf as well)."""
    for x in v:
        if not -lim <= x <= lim:
            return False
    return True


def _put3(arr, xyz) -> None:
    """Write three numbers into a float array in place (element by element: a slice assignment builds an
    array from the tuple first, 3x slower)."""
    arr[0], arr[1], arr[2] = xyz


def _range_reason(*seqs) -> str:
    return OUT_OF_RANGE if all(_finite(s) for s in seqs) else NON_FINITE


def _quat_in(q_msg):
    """geometry_msgs/Quaternion (ENU<-FLU) -> q_NED_FRD as a tuple (w, x, y, z), or None if
    non-finite/zero/not unit (records no reason: the readers below do, see :func:`_quat_or_reason`)."""
    w, x, y, z = q_msg.w, q_msg.x, q_msg.y, q_msg.z
    if not _within((w, x, y, z), 1.2):
        return None
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if abs(n - 1.0) > 0.1:
        return None
    return F.quat_enu_flu_to_ned_frd_wxyz((w / n, x / n, y / n, z / n))


def _quat_or_reason(q_msg):
    q = _quat_in(q_msg)
    if q is None:
        _bad(BAD_QUATERNION if _finite((q_msg.w, q_msg.x, q_msg.y, q_msg.z)) else NON_FINITE)
    return q


def _quat_out(q_msg, q_ned_frd) -> None:
    """Write q_NED_FRD as a unit ENU<-FLU quaternion. Normalised here: a core may carry a quaternion whose
    norm is only held near 1 (the thesis's norm feedback, eq. 4.5, drifted by 0.5 % under fuzzed rates),
    and every reader of a ROS orientation expects a unit one."""
    w, x, y, z = F.quat_ned_frd_to_enu_flu_wxyz(q_ned_frd)
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if n > 0.0 and math.isfinite(n):
        x, y, z, w = x / n, y / n, z / n, w / n
    q_msg.x, q_msg.y, q_msg.z, q_msg.w = x, y, z, w


# ---- sensor_msgs/Imu -------------------------------------------------------------------------
def imu_to_msg(msg, t: float, gyro_frd, accel_frd, q_ned_frd=None, att_cov=None, frame=None):
    """Fill a sensor_msgs/Imu: rates and specific force in FLU; orientation ENU<-FLU if given
    (else orientation_covariance[0] = -1, the REP-145 'no orientation' marker)."""
    fill_stamp(msg.header.stamp, t)
    msg.header.frame_id = frame or NAMES.body
    set_vector_flu(msg.angular_velocity, gyro_frd)
    set_vector_flu(msg.linear_acceleration, accel_frd)
    if q_ned_frd is None:
        msg.orientation_covariance[0] = -1.0
    else:
        _quat_out(msg.orientation, q_ned_frd)
        if att_cov is not None:
            msg.orientation_covariance = F.cov3_body(att_cov).ravel().tolist()
    return msg


def imu_from_msg(msg):
    """sensor_msgs/Imu -> (t, gyro_frd, accel_frd, q_ned_frd or None), or None if invalid."""
    g, a = _v(msg.angular_velocity), _v(msg.linear_acceleration)
    if not (_within(g, MAX_RATE) and _within(a, MAX_ACCEL)):
        return _bad(_range_reason(g, a))
    if frame_error(msg, FRAMES["sensor_msgs/Imu"]):
        return _bad(WRONG_FRAME)
    q = None
    if msg.orientation_covariance[0] >= 0.0:
        q = _quat_or_reason(msg.orientation)
        if q is None:
            return None
        q = np.array(q)
    return stamp_to_sec(msg.header.stamp), F.flu_to_frd(g), F.flu_to_frd(a), q


# ---- nav_msgs/Odometry -----------------------------------------------------------------------
def odom_to_msg(msg, t: float, r_ned, v_ned, q_ned_frd, omega_frd, pos_cov=None, vel_cov=None,
                frame=None, child=None):
    """Fill nav_msgs/Odometry: pose in ``frame`` (ENU), twist in ``child`` (FLU, per the message
    definition), covariances converted (6x6 row-major; unknown blocks left zero)."""
    fill_stamp(msg.header.stamp, t)
    msg.header.frame_id = frame or NAMES.world
    msg.child_frame_id = child or NAMES.body
    set_vector_enu(msg.pose.pose.position, r_ned)
    _quat_out(msg.pose.pose.orientation, q_ned_frd)
    v_body = dcm_from_quat(q_ned_frd).T @ np.asarray(v_ned, dtype=float)
    set_vector_flu(msg.twist.twist.linear, v_body)
    set_vector_flu(msg.twist.twist.angular, omega_frd)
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
    if not (_within(p, MAX_POSITION) and _within(v, MAX_VELOCITY) and _within(w, MAX_RATE)):
        return _bad(_range_reason(p, v, w))
    why = frame_error(msg, FRAMES["nav_msgs/Odometry"])
    if why:
        return _bad(why)
    q = _quat_or_reason(msg.pose.pose.orientation)
    if q is None:
        return None
    nav = nav or NavState()
    _put3(nav.r, F.enu_to_ned_xyz(p))
    nav.q[0], nav.q[1], nav.q[2], nav.q[3] = q
    nav.v[:] = dcm_from_quat(q) @ F.flu_to_frd(v)
    _put3(nav.omega, F.flu_to_frd_xyz(w))
    nav.t = stamp_to_sec(msg.header.stamp)
    return nav


# ---- quad_interfaces/NavigationState (the stack's estimate topic `nav_state`) --------------------
def nav_to_msg(msg, t: float, r_ned, v_ned, q_ned_frd, omega_frd, f_frd, a_ned=None, pos_std=None,
               vel_std=None, frame=None, child=None):
    """Fill a NavigationState: position, world velocity and acceleration in ``frame`` (ENU), rates and
    specific force in ``child`` (FLU). ``a_ned`` None: the estimator is not aided (acceleration_valid
    false). Stds None: unknown (-1)."""
    fill_stamp(msg.header.stamp, t)
    msg.header.frame_id = frame or NAMES.world
    msg.child_frame_id = child or NAMES.body
    set_vector_enu(msg.position, r_ned)
    set_vector_enu(msg.velocity, v_ned)
    _quat_out(msg.orientation, q_ned_frd)
    set_vector_flu(msg.angular_velocity, omega_frd)
    set_vector_flu(msg.specific_force, f_frd)
    msg.acceleration_valid = a_ned is not None
    if a_ned is not None:
        set_vector_enu(msg.acceleration, a_ned)
    msg.position_std = -1.0 if pos_std is None else float(pos_std)
    msg.velocity_std = -1.0 if vel_std is None else float(vel_std)
    return msg


def nav_from_msg(msg, nav: NavState | None = None):
    """NavigationState -> (NavState with the specific force as ``f_b``, world acceleration (NED) or None
    when not valid, largest position std or None when unknown), or None if invalid."""
    p, v, w, f = _v(msg.position), _v(msg.velocity), _v(msg.angular_velocity), _v(msg.specific_force)
    if not (_within(p, MAX_POSITION) and _within(v, MAX_VELOCITY) and _within(w, MAX_RATE)
            and _within(f, MAX_ACCEL)):
        return _bad(_range_reason(p, v, w, f))
    a = None
    if msg.acceleration_valid:
        a = _v(msg.acceleration)
        if not _within(a, MAX_ACCEL):
            return _bad(_range_reason(a))
        a = F.enu_to_ned(a)
    std = msg.position_std
    if not (std < MAX_POSITION):          # NaN or absurd (negative = unknown is fine)
        return _bad(BAD_COVARIANCE)
    why = frame_error(msg, FRAMES["quad_interfaces/NavigationState"])
    if why:
        return _bad(why)
    q = _quat_or_reason(msg.orientation)
    if q is None:
        return None
    nav = nav or NavState()
    _put3(nav.r, F.enu_to_ned_xyz(p))
    _put3(nav.v, F.enu_to_ned_xyz(v))
    nav.q[0], nav.q[1], nav.q[2], nav.q[3] = q
    _put3(nav.omega, F.flu_to_frd_xyz(w))
    _put3(nav.f_b, F.flu_to_frd_xyz(f))
    nav.t = stamp_to_sec(msg.header.stamp)
    return nav, a, (std if std >= 0.0 else None)


# ---- vision pose -----------------------------------------------------------------------------
def pose_to_msg(msg, t_capture: float, r_ned, q_ned_frd, frame=None):
    """geometry_msgs/PoseStamped stamped with the capture time."""
    fill_stamp(msg.header.stamp, t_capture)
    msg.header.frame_id = frame or NAMES.world
    set_vector_enu(msg.pose.position, r_ned)
    _quat_out(msg.pose.orientation, q_ned_frd)
    return msg


def pose_from_msg(msg):
    """geometry_msgs/PoseStamped -> (t_capture, r_ned, q_ned_frd), or None if invalid."""
    p = _v(msg.pose.position)
    if not _within(p, MAX_POSITION):
        return _bad(_range_reason(p))
    if frame_error(msg, FRAMES["geometry_msgs/PoseStamped"]):
        return _bad(WRONG_FRAME)
    q = _quat_or_reason(msg.pose.orientation)
    if q is None:
        return None
    return stamp_to_sec(msg.header.stamp), F.enu_to_ned(p), np.array(q)


# ---- reference state -------------------------------------------------------------------------
def ref_to_msg(msg, ref: RefState, saturated=False, hedging=False):
    fill_stamp(msg.header.stamp, ref.t)
    msg.header.frame_id = NAMES.world
    for name, vec in (("position", ref.r), ("velocity", ref.v), ("acceleration", ref.a), ("jerk", ref.j),
                      ("snap", ref.s)):
        set_vector_enu(getattr(msg, name), vec)
    msg.yaw = F.yaw_ned_to_enu(ref.yaw)
    msg.yaw_rate = -float(ref.yaw_rate)
    msg.yaw_acceleration = -float(ref.yaw_acc)
    msg.saturated, msg.hedging = bool(saturated), bool(hedging)
    return msg


_REF_LIMITS = (MAX_POSITION, MAX_VELOCITY, MAX_ACCEL, MAX_DERIV, MAX_DERIV)


def ref_from_msg(msg, ref: RefState | None = None):
    """quad_interfaces/ReferenceState -> RefState (NED), or None if invalid."""
    vecs = [_v(getattr(msg, n)) for n in ("position", "velocity", "acceleration", "jerk", "snap")]
    yaws = (msg.yaw, msg.yaw_rate, msg.yaw_acceleration)
    if not (all(_within(v, lim) for v, lim in zip(vecs, _REF_LIMITS)) and -MAX_YAW <= yaws[0] <= MAX_YAW
            and -MAX_RATE <= yaws[1] <= MAX_RATE and -MAX_DERIV <= yaws[2] <= MAX_DERIV):
        return _bad(_range_reason(yaws, *vecs))
    if frame_error(msg, FRAMES["quad_interfaces/ReferenceState"]):
        return _bad(WRONG_FRAME)
    ref = ref or RefState()
    for arr, v in zip((ref.r, ref.v, ref.a, ref.j, ref.s), vecs):
        _put3(arr, F.enu_to_ned_xyz(v))
    ref.yaw = F.yaw_enu_to_ned(msg.yaw)
    ref.yaw_rate = -msg.yaw_rate
    ref.yaw_acc = -msg.yaw_acceleration
    ref.t = stamp_to_sec(msg.header.stamp)
    return ref


# ---- inner-loop command ----------------------------------------------------------------------
def inner_to_msg(msg, cmd: InnerCommand):
    fill_stamp(msg.header.stamp, cmd.t)
    msg.header.frame_id = NAMES.body
    msg.mode = int(cmd.mode)
    set_vector_flu(msg.body_rate, cmd.rates)
    set_vector_flu(msg.body_rate_dot, cmd.rates_dot)
    msg.thrust = float(cmd.thrust)
    msg.thrust_rate = float(cmd.thrust_rate)
    for name, v2 in (("gravity", cmd.g_xy), ("gravity_rate", cmd.g_xy_dot), ("gravity_accel", cmd.g_xy_ddot)):
        set_vector_flu(getattr(msg, name), (v2[0], v2[1], 0.0))
    msg.yaw_rate = -float(cmd.yaw_rate)
    _quat_out(msg.orientation, cmd.q)
    set_vector_flu(msg.angular_acceleration, cmd.ang_accel)
    return msg


_INNER_LIMITS = (MAX_RATE, MAX_DERIV, MAX_ACCEL, MAX_DERIV, MAX_DERIV, MAX_DERIV)


def inner_from_msg(msg, cmd: InnerCommand | None = None):
    """quad_interfaces/InnerLoopCommand -> InnerCommand (FRD), or None if invalid."""
    vecs = [_v(getattr(msg, n)) for n in ("body_rate", "body_rate_dot", "gravity", "gravity_rate",
                                          "gravity_accel", "angular_acceleration")]
    sc = (msg.thrust, msg.thrust_rate, msg.yaw_rate)
    if not (all(_within(v, lim) for v, lim in zip(vecs, _INNER_LIMITS)) and 0.0 <= sc[0] <= MAX_THRUST
            and -MAX_DERIV <= sc[1] <= MAX_DERIV and -MAX_RATE <= sc[2] <= MAX_RATE):
        return _bad(_range_reason(sc, *vecs))
    if msg.mode > 3:
        return _bad(OUT_OF_RANGE)
    if frame_error(msg, FRAMES["quad_interfaces/InnerLoopCommand"]):
        return _bad(WRONG_FRAME)
    cmd = cmd or InnerCommand()
    cmd.mode = int(msg.mode)
    _put3(cmd.rates, F.flu_to_frd_xyz(vecs[0]))
    _put3(cmd.rates_dot, F.flu_to_frd_xyz(vecs[1]))
    for arr, v in zip((cmd.g_xy, cmd.g_xy_dot, cmd.g_xy_ddot), vecs[2:5]):
        arr[0], arr[1], _ = F.flu_to_frd_xyz(v)
    _put3(cmd.ang_accel, F.flu_to_frd_xyz(vecs[5]))
    cmd.thrust, cmd.thrust_rate, cmd.yaw_rate = msg.thrust, msg.thrust_rate, -msg.yaw_rate
    if cmd.mode == 2:
        q = _quat_or_reason(msg.orientation)
        if q is None:
            return None
        cmd.q[0], cmd.q[1], cmd.q[2], cmd.q[3] = q
    cmd.t = stamp_to_sec(msg.header.stamp)
    return cmd


# ---- GNSS, barometer, magnetometer -----------------------------------------------------------
def navsatfix_from_msg(msg):
    """sensor_msgs/NavSatFix -> (t, lat_deg, lon_deg, alt_m, cov3 ENU or None) or None if invalid/no fix.

    With ``position_covariance_type`` > 0 the covariance must be finite with variances in
    [0, MAX_VARIANCE] (a negative variance made the EKF node take the square root of it)."""
    if msg.status.status < 0:
        return _bad("no fix")
    lla = (msg.latitude, msg.longitude, msg.altitude)
    if not (-90.0 <= lla[0] <= 90.0 and -180.0 <= lla[1] <= 180.0 and ALT_RANGE[0] <= lla[2] <= ALT_RANGE[1]):
        return _bad(_range_reason(lla))
    if frame_error(msg, FRAMES["sensor_msgs/NavSatFix"]):
        return _bad(WRONG_FRAME)
    cov = None
    if msg.position_covariance_type > 0:
        c = msg.position_covariance
        if len(c) != 9 or not _finite(c) or not all(0.0 <= c[i] <= MAX_VARIANCE for i in (0, 4, 8)):
            return _bad(BAD_COVARIANCE)
        cov = np.asarray(c, dtype=float).reshape(3, 3)
    return stamp_to_sec(msg.header.stamp), lla[0], lla[1], lla[2], cov


def pressure_from_msg(msg):
    """sensor_msgs/FluidPressure -> (t, pressure_pa) or None if invalid (outside PRESSURE_RANGE)."""
    p = msg.fluid_pressure
    if not PRESSURE_RANGE[0] <= p <= PRESSURE_RANGE[1]:
        return _bad(_range_reason((p,)))
    if frame_error(msg, FRAMES["sensor_msgs/FluidPressure"]):
        return _bad(WRONG_FRAME)
    return stamp_to_sec(msg.header.stamp), float(p)


def magnetic_to_msg(msg, t: float, field_frd):
    fill_stamp(msg.header.stamp, t)
    msg.header.frame_id = NAMES.body
    set_vector_flu(msg.magnetic_field, field_frd)
    return msg


def magnetic_from_msg(msg):
    """sensor_msgs/MagneticField -> (t, field_frd), or None if invalid (zero, non-finite, beyond MAX_FIELD)."""
    m = _v(msg.magnetic_field)
    if not _within(m, MAX_FIELD):
        return _bad(_range_reason(m))
    if sum(x * x for x in m) <= 0.0:
        return _bad(OUT_OF_RANGE)
    if frame_error(msg, FRAMES["sensor_msgs/MagneticField"]):
        return _bad(WRONG_FRAME)
    return stamp_to_sec(msg.header.stamp), F.flu_to_frd(m)


def vector3_stamped_ned(msg_vec, limit: float = MAX_VECTOR):
    """A world vector from a message (ENU) into NED, or None if non-finite or beyond ``limit``.
    (Only the vector is passed: the frame of its message is checked by ``QuadNode`` on arrival.)"""
    v = _v(msg_vec)
    if not _within(v, limit):
        return _bad(_range_reason(v))
    return F.enu_to_ned(v)


def set_vector_enu(msg_vec, v_ned) -> None:
    """Write a world vector (NED) into a geometry_msgs/Vector3 or Point in ENU."""
    msg_vec.x, msg_vec.y, msg_vec.z = map(float, F.ned_to_enu_xyz(v_ned))


def set_vector_flu(msg_vec, v_frd) -> None:
    """Write a body vector (FRD) into a geometry_msgs/Vector3 in FLU."""
    msg_vec.x, msg_vec.y, msg_vec.z = map(float, F.frd_to_flu_xyz(v_frd))
