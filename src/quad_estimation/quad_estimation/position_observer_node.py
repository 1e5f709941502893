"""`position_observer` node: fixed-gain position observer with delayed vision (thesis §4.2.2, §8.1.1).

Subscribes
    imu/data_raw  sensor_msgs/Imu            raw specific force: the observer is stepped with every IMU
                                             sample (eq. 8.6 at the IMU rate)
    imu/data      sensor_msgs/Imu            AHRS attitude (rotates the specific force, eq. 4.22), rates and
                                             specific force for the published estimate
    vision/pose   geometry_msgs/PoseStamped  delayed vision position, stamped at the capture time
Publishes
    nav_state                quad_interfaces/NavigationState the estimate the stack's nodes read: position,
                                                            velocity, acceleration (W), AHRS attitude, rates,
                                                            specific force, stds (at rate_hz)
    odom                     nav_msgs/Odometry              the same estimate for tools, covariances
    accel/world              geometry_msgs/AccelStamped     world translational acceleration (while aided)
    position_observer/status quad_interfaces/EstimatorStatus

Start-up (calibration of b_z at rest, eq. 8.4, or r and v fitted over the first fixes on a moving
vehicle) and the re-alignment in flight are :class:`quad_estimation.navigation.PositionEstimation`.
"""
from __future__ import annotations

import math

from geometry_msgs.msg import AccelStamped, PoseStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import Imu

from quad_common import msg_conv as C
from quad_common.node_base import (IMU_QUEUE_PARAMS, QOS_CONTROL, QOS_LATEST, QuadNode, new_message, run_node,
                                   sample_qos)
from quad_common.params import ParamError, ParamSpec
from quad_common.resume import RESUME_PARAMS, ResumeRecord
from quad_common.timeutil import fill_stamp
from quad_interfaces.msg import NavigationState

from .navigation import POSITION_PARAMS, PositionEstimation
from .vision_delay import VISION_DELAY_PARAMS
from .position_observer import POSITION_OBSERVER_PARAMS
from .status_msg import StatusTail

NODE_PARAMS = POSITION_PARAMS + [
    ParamSpec("rate_hz", 500.0, "odometry output rate (Hz)", 1.0, 2000.0),
    ParamSpec("status_rate", 10.0, "EstimatorStatus rate (Hz)", 0.1, 1000.0),
] + IMU_QUEUE_PARAMS + RESUME_PARAMS


class PositionObserverNode(QuadNode):
    def __init__(self, **kw):
        super().__init__("position_observer", NODE_PARAMS,
                         blocks={"observer": POSITION_OBSERVER_PARAMS, "vision_delay": VISION_DELAY_PARAMS},
                         vehicle=False, **kw)
        rec = self.open_resume_record("b_z from the record, no calibration at rest", lambda: self.est.resume_fields())
        bz = ResumeRecord.vector(rec, "b_z", 1)
        try:
            # the profile parameter of the stack (observer.profile) selects the Table 8.2 gains
            self.est = PositionEstimation(dict(self.cfg, observer=self.blocks["observer"],
                                               vision_delay=self.blocks["vision_delay"]),
                                          self.blocks["observer"]["profile"],
                                          resume=None if bz is None else {"b_z": bz[0]})
        except ValueError as e:
            raise ParamError(str(e)) from e
        self.core = self.est.core
        self.pub_nav = self.create_publisher(NavigationState, "nav_state", QOS_CONTROL)
        self.pub = self.create_publisher(Odometry, "odom", QOS_CONTROL)
        self.pub_acc = self.create_publisher(AccelStamped, "accel/world", QOS_CONTROL)
        self.tail = StatusTail(self, "position_observer", self.est, self.core, self.cfg["status_rate"],
                               aiding=("vision",))
        self.create_subscription(Imu, "imu/data", self._on_att, QOS_LATEST)
        self.create_subscription(Imu, "imu/data_raw", self._on_imu, sample_qos(self.cfg["imu_queue_depth"]))
        self.create_subscription(PoseStamped, "vision/pose", self._on_vision, QOS_CONTROL)
        self.nav = new_message(NavigationState)
        self.odom = new_message(Odometry)
        self.acc = new_message(AccelStamped)
        self.acc.header.frame_id = "map"
        self.att = None                      # (gyro, accel, q) of the newest imu/data
        self.t_out = -math.inf
        self._n_out = 0
        self._pcov = self._vcov = None
        self._stds = (None, None)

    @property
    def started(self) -> bool:
        return self.est.started

    def _on_vision(self, msg: PoseStamped) -> None:
        p = C.pose_from_msg(msg)
        if p is None:
            self.reject("vision/pose", "invalid")
            return
        self.est.push_vision(p[0], p[1], self.now_s())

    def _on_att(self, msg: Imu) -> None:
        r = C.imu_from_msg(msg)
        if r is None or r[3] is None:
            self.reject("imu/data", "invalid or no orientation")
            return
        t, gyro, accel, q = r
        self.att = (gyro, accel, q)
        self.est.set_attitude(t, q, f_b=accel)     # f_b: bias-corrected, tells the AHRS's accelerometer bias

    def _on_imu(self, msg: Imu) -> None:
        r = C.imu_from_msg(msg)
        if r is None:
            self.reject("imu/data_raw", "non-finite")
            return
        t, gyro, accel, _ = r
        est = self.est
        ok = est.push_imu(t, gyro, accel)
        self.tail.events()
        if not ok:
            return           # not started, re-aligning, or a refused stamp: no estimate
        if t - self.t_out >= 1.0 / self.cfg["rate_hz"] - 1e-6:
            self.t_out = t
            self._n_out += 1
            core = self.core
            if self._n_out % 50 == 1:   # covariance changes slowly: refresh it at 1/50 of the output rate
                c = core.covariance
                self._pcov, self._vcov = c[0:3, 0:3], c[3:6, 3:6]
                self._stds = (math.sqrt(max(c[0, 0], 0.0)), math.sqrt(max(c[3, 3], 0.0)))   # isotropic per block
            w, f, q = self.att
            a = core.accel_world_if_aided
            C.nav_to_msg(self.nav, t, core.r, core.v, q, w, f, a_ned=a, pos_std=self._stds[0], vel_std=self._stds[1])
            self.pub_nav.publish(self.nav)
            self.publish_tf(t, core.r, q)          # map -> base_link at tf_rate
            if a is not None:
                fill_stamp(self.acc.header.stamp, t)
                C.set_vector_enu(self.acc.accel.linear, a)
                self.pub_acc.publish(self.acc)
            if self.has_readers(self.pub):       # odom is for tools: built only while one listens
                C.odom_to_msg(self.odom, t, core.r, core.v, q, w, pos_cov=self._pcov, vel_cov=self._vcov)
                self.pub.publish(self.odom)
        self.tail.status(t, pos_std=self.core.pos_std)

    def diagnostics(self) -> dict:
        d = self.tail.diagnostics()
        d.update(self.est.delay_est.status())
        return d


def main(args=None):
    raise SystemExit(run_node(PositionObserverNode, args))


if __name__ == "__main__":
    main()
