"""`ekf` node: full-state error-state EKF for GPS, barometer and magnetometer (thesis §4.2.3, §8.2).

Subscribes
    imu/data_raw   sensor_msgs/Imu             propagation (gyro + specific force)
    gps/fix        sensor_msgs/NavSatFix       position about the configured origin (capture stamp)
    gps/vel        geometry_msgs/TwistStamped  GPS velocity (map ENU), paired with the fix of its epoch
    baro/pressure  sensor_msgs/FluidPressure   altitude
    mag/field      sensor_msgs/MagneticField   heading
    vision/pose    geometry_msgs/PoseStamped   optional vision position (use_vision)
Publishes
    nav_state    quad_interfaces/NavigationState the estimate the stack's nodes read (at rate_hz)
    odom         nav_msgs/Odometry              the same estimate for tools: position, velocity, attitude, covariances
    accel/world  geometry_msgs/AccelStamped     world translational acceleration
    ekf/status   quad_interfaces/EstimatorStatus

Start-up (initial heading from the magnetometer, position and velocity from the first fix on a moving
vehicle), GPS pairing and routing are :class:`quad_estimation.navigation.GpsNavigation`; every update
is gated (chi-square) and re-converges in a bounded way after an outage (``ekf_full``).
"""
from __future__ import annotations

import math

from geometry_msgs.msg import AccelStamped, PoseStamped, TwistStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import FluidPressure, Imu, MagneticField, NavSatFix

from quad_common import msg_conv as C
from quad_common.node_base import QOS_CONTROL, QuadNode, new_message, run_node
from quad_common.params import ParamError, ParamSpec
from quad_common.timeutil import fill_stamp, stamp_to_sec
from quad_interfaces.msg import NavigationState

from .ekf_full import EKF_PARAMS, gps_accuracy
from .navigation import GPS_NAV_PARAMS, GpsNavigation
from .imu_stream import ImuStreamCounter
from .status_msg import StatusTail

NODE_PARAMS = GPS_NAV_PARAMS + [
    ParamSpec("rate_hz", 500.0, "odometry output rate (Hz)", 1.0, 2000.0),
    ParamSpec("status_rate", 10.0, "EstimatorStatus rate (Hz)", 0.1, 1000.0),
]


class EkfNode(QuadNode):
    def __init__(self, **kw):
        super().__init__("ekf", NODE_PARAMS, blocks={"ekf": EKF_PARAMS}, vehicle=False, **kw)
        try:
            self.est = GpsNavigation(dict(self.cfg, ekf=self.blocks["ekf"]))
        except ValueError as e:
            raise ParamError(str(e)) from e
        self.core = self.est.core
        q = QOS_CONTROL
        self.pub_nav = self.create_publisher(NavigationState, "nav_state", q)
        self.pub = self.create_publisher(Odometry, "odom", q)
        self.pub_acc = self.create_publisher(AccelStamped, "accel/world", q)
        self.imu_stream = ImuStreamCounter()       # raw IMU samples received / missing (/diagnostics)
        self.tail = StatusTail(self, "ekf", self.est, self.core, self.cfg["status_rate"], aiding=("gps",))
        self.create_subscription(Imu, "imu/data_raw", self._on_imu, q)
        self.create_subscription(NavSatFix, "gps/fix", self._on_fix, q)
        self.create_subscription(TwistStamped, "gps/vel", self._on_gvel, q)
        self.create_subscription(FluidPressure, "baro/pressure", self._on_baro, q)
        self.create_subscription(MagneticField, "mag/field", self._on_mag, q)
        if self.cfg["use_vision"]:
            self.create_subscription(PoseStamped, "vision/pose", self._on_vision, q)
        self.nav = new_message(NavigationState)
        self.odom = new_message(Odometry)
        self.acc = new_message(AccelStamped)
        self.acc.header.frame_id = "map"
        self.t_out = -math.inf
        self._n_out = 0
        self._pcov = self._vcov = None
        self._stds = (None, None)

    @property
    def started(self) -> bool:
        return self.est.started

    def _on_imu(self, msg: Imu) -> None:
        r = C.imu_from_msg(msg)
        if r is None:
            self.reject("imu/data_raw", "non-finite")
            return
        self.imu_stream.push(r[0])
        t, gyro, accel, _ = r
        est = self.est
        ok = est.push_imu(t, gyro, accel)
        self.tail.events()
        if not ok:
            return
        core = self.core
        if t - self.t_out >= 1.0 / self.cfg["rate_hz"] - 1e-6:
            self.t_out = t
            self._n_out += 1
            if self._n_out % 50 == 1:
                P = core.P
                self._pcov, self._vcov = P[0:3, 0:3], P[3:6, 3:6]
                self._stds = est.stds()
            w = gyro - core.gyro_bias
            C.nav_to_msg(self.nav, t, core.r, core.v, core.q, w, accel, a_ned=core.accel_world,
                         pos_std=self._stds[0], vel_std=self._stds[1])
            self.pub_nav.publish(self.nav)
            self.publish_tf(t, core.r, core.q)     # map -> base_link at tf_rate
            if self.has_readers(self.pub):       # odom is for tools: built only while one listens
                C.odom_to_msg(self.odom, t, core.r, core.v, core.q, w, pos_cov=self._pcov, vel_cov=self._vcov)
                self.pub.publish(self.odom)
            fill_stamp(self.acc.header.stamp, t)
            C.set_vector_enu(self.acc.accel.linear, core.accel_world)
            self.pub_acc.publish(self.acc)
        std = self._stds[0]
        self.tail.status(t, pos_std=math.nan if std is None else std)

    def _on_gvel(self, msg: TwistStamped) -> None:
        v = C.vector3_stamped_ned(msg.twist.linear)
        if v is None:
            self.reject("gps/vel", "non-finite")
            return
        self.est.push_gps_vel(stamp_to_sec(msg.header.stamp), v)

    def _on_fix(self, msg: NavSatFix) -> None:
        f = C.navsatfix_from_msg(msg)
        if f is None:
            self.reject("gps/fix", "invalid or no fix")
            return
        t, lat, lon, alt, cov = f
        h_acc, v_acc = gps_accuracy(cov)  # None for an unusable covariance (was: sqrt of a negative variance)
        self.est.push_gps_fix(t, lat, lon, alt, h_acc, v_acc)

    def _on_baro(self, msg: FluidPressure) -> None:
        b = C.pressure_from_msg(msg)
        if b is None:
            self.reject("baro/pressure", "invalid")
            return
        self.est.push_baro(b[0], b[1])

    def _on_mag(self, msg: MagneticField) -> None:
        m = C.magnetic_from_msg(msg)
        if m is None:
            self.reject("mag/field", "invalid")
            return
        self.est.push_mag(m[0], m[1])

    def _on_vision(self, msg: PoseStamped) -> None:
        p = C.pose_from_msg(msg)
        if p is None:
            self.reject("vision/pose", "invalid")
            return
        self.est.push_vision(p[0], p[1])

    def diagnostics(self) -> dict:
        return {**self.tail.diagnostics(), **self.imu_stream.diagnostics()}


def main(args=None):
    raise SystemExit(run_node(EkfNode, args))


if __name__ == "__main__":
    main()
