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

from geometry_msgs.msg import PoseStamped, TwistStamped
from sensor_msgs.msg import FluidPressure, Imu, MagneticField, NavSatFix

from quad_common import msg_conv as C
from quad_common.node_base import QOS_CONTROL, QuadNode, run_node
from quad_common.params import ParamError, ParamSpec

from .ekf_full import EKF_PARAMS, gps_accuracy
from .navigation import GPS_NAV_PARAMS, GpsNavigation
from .status_msg import NavOutput, StatusTail
from .vision_delay import VISION_DELAY_PARAMS

NODE_PARAMS = GPS_NAV_PARAMS + [
    ParamSpec("rate_hz", 500.0, "odometry output rate (Hz)", 1.0, 2000.0),
    ParamSpec("status_rate", 10.0, "EstimatorStatus rate (Hz)", 0.1, 1000.0),
]


class EkfNode(QuadNode):
    def __init__(self, **kw):
        super().__init__("ekf", NODE_PARAMS, blocks={"ekf": EKF_PARAMS, "vision_delay": VISION_DELAY_PARAMS},
                         vehicle=False, **kw)
        try:
            self.est = GpsNavigation(dict(self.cfg, ekf=self.blocks["ekf"], vision_delay=self.blocks["vision_delay"]))
        except ValueError as e:
            raise ParamError(str(e)) from e
        self.core = self.est.core
        q = QOS_CONTROL
        self.out = NavOutput(self, self.cfg["rate_hz"])
        self.tail = StatusTail(self, "ekf", self.est, self.core, self.cfg["status_rate"], aiding=("gps",))
        self.create_subscription(Imu, "imu/data_raw", self._on_imu, q)
        self.create_subscription(NavSatFix, "gps/fix", self._on_fix, q)
        self.create_subscription(TwistStamped, "gps/vel", self._on_gvel, q)
        self.create_subscription(FluidPressure, "baro/pressure", self._on_baro, q)
        self.create_subscription(MagneticField, "mag/field", self.tail.on_mag, q)
        if self.cfg["use_vision"]:
            self.create_subscription(PoseStamped, "vision/pose", self._on_vision, q)

    @property
    def started(self) -> bool:
        return self.est.started

    def diagnostics(self) -> dict:
        d = self.tail.diagnostics()
        if self.cfg["use_vision"]:
            d.update(self.est.delay_est.status())
        return d

    def _on_imu(self, msg: Imu) -> None:
        s = self.tail.push_imu(msg)
        if s is None:
            return
        t, gyro, accel = s
        core, out = self.core, self.out
        if out.due(t):
            if out.refresh:
                P = core.P
                out.pos_cov, out.vel_cov = P[0:3, 0:3], P[3:6, 3:6]
                out.stds = self.est.stds()
            out.publish(t, core.r, core.v, core.q, gyro - core.gyro_bias, accel, core.accel_world)
        std = out.stds[0]
        self.tail.status(t, pos_std=math.nan if std is None else std)

    def _on_gvel(self, msg: TwistStamped) -> None:
        v = self.tail.vector(msg, msg.twist.linear, "gps/vel")
        if v is not None:
            self.est.push_gps_vel(*v)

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

    def _on_vision(self, msg: PoseStamped) -> None:
        p = self.tail.pose(msg)
        if p is not None:
            self.est.push_vision(p[0], p[1])


def main(args=None):
    raise SystemExit(run_node(EkfNode, args))


if __name__ == "__main__":
    main()
