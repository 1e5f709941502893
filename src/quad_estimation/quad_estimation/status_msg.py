"""What the three estimator nodes (``ahrs``, ``position_observer``, ``ekf``) share on the ROS side, in one
place: the EstimatorStatus filled from a core's EstimatorHealth, the sample tail of every callback
(:class:`StatusTail`: conversion with rejection, the core's events, the status at its rate) and the
estimate's publication (:class:`NavOutput`: ``nav_state``, ``odom``, ``accel/world``, tf at ``rate_hz``), and
the vision delay in use (:class:`VisionDelayOut`, ``vision/delay``: the ``ahrs`` node fuses the heading of a
vision sample at the capture time the position was fused at)."""
from __future__ import annotations

import math

from std_msgs.msg import Float64

from quad_common import msg_conv as C
from quad_common.timeutil import fill_stamp, stamp_to_sec
from quad_interfaces.msg import EstimatorStatus, NavigationState

from .health import HEALTH_CODES
from .imu_stream import ImuStreamCounter
from .vision_delay import MAX_DELAY_S


def fill_status(msg: EstimatorStatus, name: str, health, t: float, pos_std: float = 0.0, att_std: float = 0.0,
                aiding=()) -> EstimatorStatus:
    fill_stamp(msg.header.stamp, max(t, 0.0))
    msg.estimator = name
    msg.health = HEALTH_CODES.get(health.status, 3)
    names, innov, nis = [], [], []
    for sensor, vals in health.innovation.items():
        for i, v in enumerate(vals):
            names.append(f"{sensor}_{i}")
            innov.append(float(v) if math.isfinite(v) else 0.0)
            n = health.nis.get(sensor, float("nan"))
            nis.append(float(n) if math.isfinite(n) else -1.0)
    msg.innovation_names, msg.innovations, msg.normalized_innovations = names, innov, nis
    for k, v in health.msg_counts().items():
        setattr(msg, k, int(v))
    msg.position_std = float(pos_std) if math.isfinite(pos_std) else -1.0
    msg.attitude_std = float(att_std) if math.isfinite(att_std) else -1.0
    ages = [health.age(s, t) for s in aiding]
    age = min(ages) if ages else 0.0
    msg.last_aiding_age = float(age) if math.isfinite(age) else -1.0
    return msg


def health_diagnostics(health, started: bool) -> dict:
    """/diagnostics key/values of an estimator node (level, message, counters)."""
    return {"_level": 0 if health.status == "OK" else 1, "_message": health.status, "started": started,
            **{f"counts.{k}": v for k, v in health.msg_counts().items()}}


class StatusTail:
    """What every estimator node does after a sample: log the core's start-up / re-alignment events and
    publish its EstimatorStatus at ``status_rate``, and its /diagnostics (with the raw IMU stream's
    received / missing counts, :class:`~quad_estimation.imu_stream.ImuStreamCounter`). ``node``: the QuadNode (its logger,
    ``reject``, ``create_publisher``); ``est``: the navigation core (``events``, ``take_events``,
    ``started``); ``core``: its filter (``health``, ``refresh_health``)."""

    def __init__(self, node, name: str, est, core, status_rate: float, aiding=()):
        from quad_common.node_base import QOS_CONTROL, new_message

        self.node, self.name, self.est, self.core, self.aiding = node, name, est, core, tuple(aiding)
        self.pub = node.create_publisher(EstimatorStatus, f"{name}/status", QOS_CONTROL)
        self.msg = new_message(EstimatorStatus)
        self.period = 1.0 / status_rate          # status_rate >= 0.1 Hz (its ParamSpec)
        self.t_last = -math.inf
        self.imu_stream = ImuStreamCounter()     # raw IMU samples received / missing (/diagnostics)

    def push_imu(self, msg, topic: str = "imu/data_raw"):
        """An IMU message into the navigation core (``est.push_imu``), its events logged: ``(t, gyro, accel)``
        when the core produced an output for it, else None (a non-finite message is rejected and counted)."""
        r = C.imu_from_msg(msg)
        if r is None:
            self.node.reject(topic, "non-finite")
            return None
        t, gyro, accel, _ = r
        self.imu_stream.push(t)
        ok = self.est.push_imu(t, gyro, accel)
        self.events()
        return (t, gyro, accel) if ok else None

    def pose(self, msg, topic: str = "vision/pose"):
        """A vision pose message as ``(t_capture, r_ned, q_ned_frd)``, or None (rejected and counted)."""
        p = C.pose_from_msg(msg)
        if p is None:
            self.node.reject(topic, "invalid")
        return p

    def vector(self, msg, vec, topic: str):
        """A stamped vector message (ENU/FLU ``vec`` of ``msg``) as ``(t, v_ned)``, or None (rejected, counted)."""
        v = C.vector3_stamped_ned(vec)
        if v is None:
            self.node.reject(topic, "non-finite")
            return None
        return stamp_to_sec(msg.header.stamp), v

    def on_mag(self, msg) -> None:
        """mag/field callback: the field (body FRD) into the core (``est.push_mag``)."""
        m = C.magnetic_from_msg(msg)
        if m is None:
            self.node.reject("mag/field", "invalid")
            return
        self.est.push_mag(m[0], m[1])

    def events(self) -> None:
        """Log the core's events (start-up, calibration, re-alignment) as they happen."""
        est = self.est
        if est.events:
            for ev in est.take_events():
                self.node.get_logger().info(ev)

    def status(self, t: float, aiding=None, **fields) -> None:
        """Publish the EstimatorStatus at ``t`` if one is due (``fields``: pos_std, att_std; ``aiding``: the
        aiding sensors now, default the constructor's)."""
        if t - self.t_last < self.period:
            return
        self.t_last = t
        self.core.refresh_health()
        fill_status(self.msg, self.name, self.core.health, t, aiding=self.aiding if aiding is None else aiding,
                    **fields)
        self.pub.publish(self.msg)

    def diagnostics(self) -> dict:
        return {**health_diagnostics(self.core.health, self.est.started), **self.imu_stream.diagnostics()}


class NavOutput:
    """The estimate of a position estimator node on its topics: ``nav_state`` (what the stack reads),
    ``odom`` (for tools, built only while one listens), ``accel/world`` (while there is one) and the
    ``map -> base_link`` transform, at most at ``rate_hz`` (>= 1 Hz, its ParamSpec)."""

    COV_EVERY = 50     # the covariance changes slowly: the caller refreshes it every COV_EVERY-th output

    def __init__(self, node, rate_hz: float):
        from nav_msgs.msg import Odometry
        from geometry_msgs.msg import AccelStamped
        from quad_common.node_base import QOS_CONTROL, new_message

        self.node = node
        self.pub_nav = node.create_publisher(NavigationState, "nav_state", QOS_CONTROL)
        self.pub_odom = node.create_publisher(Odometry, "odom", QOS_CONTROL)
        self.pub_acc = node.create_publisher(AccelStamped, "accel/world", QOS_CONTROL)
        self.nav = new_message(NavigationState)
        self.odom = new_message(Odometry)
        self.acc = new_message(AccelStamped)
        self.acc.header.frame_id = "map"
        self.period = 1.0 / rate_hz - 1e-6
        self.t_out = -math.inf
        self.n_out = 0
        self.pos_cov = self.vel_cov = None
        self.stds = (None, None)

    def due(self, t: float) -> bool:
        """True (and counted) if an output is due at ``t``; ``refresh`` then says whether the caller should
        update ``pos_cov``, ``vel_cov`` and ``stds``."""
        if t - self.t_out < self.period:
            return False
        self.t_out = t
        self.n_out += 1
        return True

    @property
    def refresh(self) -> bool:
        return self.n_out % self.COV_EVERY == 1

    def publish(self, t: float, r, v, q, w, f, a_ned) -> None:
        """One estimate (NED / FRD, SI): nav_state, tf, accel/world (if ``a_ned`` is not None), odom."""
        node = self.node
        C.nav_to_msg(self.nav, t, r, v, q, w, f, a_ned=a_ned, pos_std=self.stds[0], vel_std=self.stds[1])
        self.pub_nav.publish(self.nav)
        node.publish_tf(t, r, q)                 # map -> base_link at tf_rate
        if a_ned is not None:
            fill_stamp(self.acc.header.stamp, t)
            C.set_vector_enu(self.acc.accel.linear, a_ned)
            self.pub_acc.publish(self.acc)
        if node.has_readers(self.pub_odom):
            C.odom_to_msg(self.odom, t, r, v, q, w, pos_cov=self.pos_cov, vel_cov=self.vel_cov)
            self.pub_odom.publish(self.odom)


class VisionDelayOut:
    """``vision/delay`` (std_msgs/Float64, s): a fix's stamp minus the capture time it was fused at (the
    configured or estimated vision delay in use, quad_estimation.vision_delay), published when it changes
    and at least once a second, so the ``ahrs`` node fuses the same sample's heading at the same time."""

    PERIOD_S = 1.0

    def __init__(self, node, qos):
        self.pub = node.create_publisher(Float64, "vision/delay", qos)
        self.msg = Float64()
        self.last = None
        self.t_last = -math.inf

    def update(self, t: float, delay_s: float) -> None:
        """The delay in use after the fix received at ``t`` (s)."""
        d = float(delay_s)
        if not math.isfinite(d):
            return
        d = min(max(d, 0.0), MAX_DELAY_S)     # a stamp after its capture time would be jitter
        if d != self.last or t - self.t_last >= self.PERIOD_S:
            self.msg.data = d
            self.pub.publish(self.msg)
            self.last, self.t_last = d, t
