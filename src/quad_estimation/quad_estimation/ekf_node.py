"""`ekf` node: full-state error-state EKF for GPS, barometer and magnetometer (thesis §4.2.3, §8.2).

Subscribes
    imu/data_raw   sensor_msgs/Imu             propagation (gyro + specific force)
    gps/fix        sensor_msgs/NavSatFix       position about the configured origin (capture stamp)
    gps/vel        geometry_msgs/TwistStamped  GPS velocity (map ENU), paired with the last fix
    baro/pressure  sensor_msgs/FluidPressure   altitude
    mag/field      sensor_msgs/MagneticField   heading
    vision/pose    geometry_msgs/PoseStamped   optional vision position (use_vision)
Publishes
    nav_state    quad_interfaces/NavigationState the estimate the stack's nodes read (one message per step)
    odom         nav_msgs/Odometry              the same estimate for tools: position, velocity, attitude, covariances
    accel/world  geometry_msgs/AccelStamped     world translational acceleration
    ekf/status   quad_interfaces/EstimatorStatus
Every update is gated (chi-square) and re-converges in a bounded way after an outage.
"""
from __future__ import annotations

import math

import numpy as np
from geometry_msgs.msg import AccelStamped, PoseStamped, TwistStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import FluidPressure, Imu, MagneticField, NavSatFix

from quad_common import msg_conv as C
from quad_common.node_base import QOS_CONTROL, QuadNode, new_message, run_node
from quad_common.params import ParamError, ParamSpec
from quad_common.timeutil import fill_stamp, stamp_to_sec
from quad_interfaces.msg import EstimatorStatus, NavigationState

from .ekf_full import EKF_SPECS, FullStateEkf, gps_accuracy
from .gps_pairing import GpsPairer
from .initial_alignment import initial_attitude
from .status_msg import fill_status, health_diagnostics

NODE_SPECS = [
    ParamSpec("rate_hz", 500.0, "odometry output rate (Hz)", 1.0, 2000.0),
    ParamSpec("mag_wait", 2.0, "wait this long for a magnetometer sample to set the initial heading (s)", 0.0, 60.0),
    ParamSpec("use_vision", False, "fuse vision/pose positions as well"),
    ParamSpec("status_rate", 10.0, "EstimatorStatus rate (Hz)", 0.1, 1000.0),
    ParamSpec("gps_pair_wait", 0.02, "a GPS fix waits this long (filter time) for the velocity of its epoch "
              "before it is fused alone (s)", 0.0, 1.0),
]


class EkfNode(QuadNode):
    def __init__(self, **kw):
        super().__init__("ekf", NODE_SPECS, blocks={"ekf": EKF_SPECS}, vehicle=False, **kw)
        try:
            self.core = FullStateEkf(self.blocks["ekf"])
        except ValueError as e:
            raise ParamError(str(e)) from e
        q = QOS_CONTROL
        self.pub_nav = self.create_publisher(NavigationState, "nav_state", q)
        self.pub = self.create_publisher(Odometry, "odom", q)
        self.pub_acc = self.create_publisher(AccelStamped, "accel/world", q)
        self.pub_status = self.create_publisher(EstimatorStatus, "ekf/status", q)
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
        self.status = new_message(EstimatorStatus)
        self.started = False
        self.gps = GpsPairer(self.cfg["gps_pair_wait"])
        self.t_out = -math.inf
        self.t_status = -math.inf
        self._n_out = 0
        self._pcov = self._vcov = None
        self._stds = (None, None)
        self.first_mag = None
        self._t_first = None

    def _on_imu(self, msg: Imu) -> None:
        r = C.imu_from_msg(msg)
        if r is None:
            self.reject("imu/data_raw", "non-finite")
            return
        t, gyro, accel, _ = r
        if not self.started:
            if self._t_first is None:
                self._t_first = t
            if self.first_mag is None and t - self._t_first < self.cfg["mag_wait"]:
                return      # initial heading from the magnetometer: a 90 deg error would be gated out forever
            q0, (phi, theta, psi) = initial_attitude(accel, self.first_mag, self.blocks["ekf"]["mag_declination_deg"])
            self.core.reset(q0=q0, t0=t)
            self.started = True
            self.get_logger().info(f"EKF started: roll {math.degrees(phi):.1f}, pitch {math.degrees(theta):.1f}, "
                                   f"heading {math.degrees(psi):.1f} deg (NED)")
            return
        if not self.core.predict(t, gyro, accel):
            self.reject("imu/data_raw", "predict refused (stamp)")
            return
        if self.gps.waiting:
            self._fuse_gps(self.gps.poll(t))
        if t - self.t_out >= 1.0 / self.cfg["rate_hz"] - 1e-6:
            self.t_out = t
            self._n_out += 1
            if self._n_out % 50 == 1:
                P = self.core.P
                self._pcov, self._vcov = P[0:3, 0:3], P[3:6, 3:6]
                self._stds = (_max_std(self._pcov), _max_std(self._vcov))
            w = gyro - self.core.gyro_bias
            C.nav_to_msg(self.nav, t, self.core.r, self.core.v, self.core.q, w, accel, a_ned=self.core.accel_world,
                         pos_std=self._stds[0], vel_std=self._stds[1])
            self.pub_nav.publish(self.nav)
            if self.has_readers(self.pub):       # odom is for tools: built only while one listens
                C.odom_to_msg(self.odom, t, self.core.r, self.core.v, self.core.q, w, pos_cov=self._pcov,
                              vel_cov=self._vcov)
                self.pub.publish(self.odom)
            fill_stamp(self.acc.header.stamp, t)
            C.set_vector_enu(self.acc.accel.linear, self.core.accel_world)
            self.pub_acc.publish(self.acc)
        if t - self.t_status >= 1.0 / self.cfg["status_rate"]:
            self.t_status = t
            self.core.refresh_health()
            std = self._stds[0]
            fill_status(self.status, "ekf", self.core.health, t, pos_std=math.nan if std is None else std,
                        aiding=("gps",))
            self.pub_status.publish(self.status)

    def _on_gvel(self, msg: TwistStamped) -> None:
        v = C.vector3_stamped_ned(msg.twist.linear)
        if v is None:
            self.reject("gps/vel", "non-finite")
            return
        if self.started:
            self._fuse_gps(self.gps.offer_vel(stamp_to_sec(msg.header.stamp), v))

    def _on_fix(self, msg: NavSatFix) -> None:
        f = C.navsatfix_from_msg(msg)
        if f is None:
            self.reject("gps/fix", "invalid or no fix")
            return
        if not self.started:
            return
        self._fuse_gps(self.gps.offer_fix(f, self.core.t))     # core.t: NaN before the first IMU sample

    def _fuse_gps(self, ready: list) -> None:
        """Fuse fixes with the velocity of their epoch (or alone when it did not come, see gps_pairing)."""
        for (t, lat, lon, alt, cov), v in ready:
            h_acc, v_acc = gps_accuracy(cov)  # None for an unusable covariance (was: sqrt of a negative variance)
            self.core.update_gps(t, lat, lon, alt, v_ned=v, h_acc_m=h_acc, v_acc_m=v_acc)

    def _on_baro(self, msg: FluidPressure) -> None:
        b = C.pressure_from_msg(msg)
        if b is None:
            self.reject("baro/pressure", "invalid")
            return
        if self.started:
            self.core.update_baro(b[0], b[1])

    def _on_mag(self, msg: MagneticField) -> None:
        m = C.magnetic_from_msg(msg)
        if m is None:
            self.reject("mag/field", "invalid")
            return
        if self.started:
            self.core.update_mag(m[0], m[1])
        elif self.first_mag is None:
            self.first_mag = np.asarray(m[1])

    def _on_vision(self, msg: PoseStamped) -> None:
        p = C.pose_from_msg(msg)
        if p is None:
            self.reject("vision/pose", "invalid")
            return
        if self.started:
            self.core.update_vision(p[0], p[1])

    def diagnostics(self) -> dict:
        return health_diagnostics(self.core.health, self.started)


def _max_std(cov):
    """Largest standard deviation on the diagonal of a 3x3 covariance, None when negative or absent."""
    if cov is None:
        return None
    var = float(max(cov[0, 0], cov[1, 1], cov[2, 2]))
    return math.sqrt(var) if var >= 0.0 else None


def main(args=None):
    raise SystemExit(run_node(EkfNode, args))


if __name__ == "__main__":
    main()
