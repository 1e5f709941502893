"""`position_observer` node: fixed-gain position observer with delayed vision (thesis §4.2.2, §8.1.1).

Subscribes
    imu/data      sensor_msgs/Imu            AHRS attitude + specific force, drives the observer (eq. 8.6)
    vision/pose   geometry_msgs/PoseStamped  delayed vision position, stamped at the capture time
Publishes
    nav_state                quad_interfaces/NavigationState the estimate the stack's nodes read: position,
                                                            velocity, acceleration (W), AHRS attitude, rates,
                                                            specific force, stds (one message per step)
    odom                     nav_msgs/Odometry              the same estimate for tools, covariances
    accel/world              geometry_msgs/AccelStamped     world translational acceleration (while aided)
    position_observer/status quad_interfaces/EstimatorStatus
The observer starts at the first vision fix; the accelerometer z bias is calibrated at rest first.
"""
from __future__ import annotations

import math

import numpy as np
from geometry_msgs.msg import AccelStamped, PoseStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import Imu

from quad_common import msg_conv as C
from quad_common.node_base import QOS_CONTROL, QOS_LATEST, QuadNode, new_message, run_node
from quad_common.params import ParamError, ParamSpec
from quad_common.resume import RESUME_SPECS, ResumeRecord
from quad_common.rotations import G0, dcm_from_quat
from quad_common.timeutil import fill_stamp
from quad_interfaces.msg import EstimatorStatus, NavigationState

from .position_observer import POSITION_OBSERVER_SPECS, PositionObserver
from .status_msg import fill_status, health_diagnostics

NODE_SPECS = [
    ParamSpec("rate_hz", 500.0, "odometry output rate (Hz)", 1.0, 2000.0),
    ParamSpec("bias_calibration_time", 1.0, "accelerometer z-bias calibration at rest before take-off (s)", 0.0, 60.0),
    ParamSpec("status_rate", 10.0, "EstimatorStatus rate (Hz)", 0.1, 1000.0),
] + RESUME_SPECS


class PositionObserverNode(QuadNode):
    def __init__(self, **kw):
        super().__init__("position_observer", NODE_SPECS, blocks={"observer": POSITION_OBSERVER_SPECS},
                         vehicle=False, **kw)
        # the profile parameter of the stack selects the Table 8.2 gains
        try:
            self.core = PositionObserver(self.blocks["observer"])
        except ValueError as e:
            raise ParamError(str(e)) from e
        self.pub_nav = self.create_publisher(NavigationState, "nav_state", QOS_CONTROL)
        self.pub = self.create_publisher(Odometry, "odom", QOS_CONTROL)
        self.pub_acc = self.create_publisher(AccelStamped, "accel/world", QOS_CONTROL)
        self.pub_status = self.create_publisher(EstimatorStatus, "position_observer/status", QOS_CONTROL)
        self.create_subscription(Imu, "imu/data", self._on_imu, QOS_LATEST)
        self.create_subscription(PoseStamped, "vision/pose", self._on_vision, QOS_CONTROL)
        self.nav = new_message(NavigationState)
        self.odom = new_message(Odometry)
        self.acc = new_message(AccelStamped)
        self.acc.header.frame_id = "map"
        self.status = new_message(EstimatorStatus)
        self.started = False
        self.first_fix = None
        self._gap_reinits_logged = 0
        self.bz_samples = []
        self.t_out = -math.inf
        self.t_status = -math.inf
        self._n_out = 0
        self._pcov = self._vcov = None
        self._stds = (None, None)
        rec = self.open_resume_record("b_z from the record, no calibration at rest",
                                      lambda: {"b_z": [float(self.core.b_z)]} if self.started else None)
        self._resume_bz = ResumeRecord.vector(rec, "b_z", 1)

    def _on_vision(self, msg: PoseStamped) -> None:
        p = C.pose_from_msg(msg)
        if p is None:
            self.reject("vision/pose", "invalid")
            return
        t, r, _ = p
        if not self.started:
            self.first_fix = (t, r)
            return
        self.core.update_vision(t, r)

    def _on_imu(self, msg: Imu) -> None:
        r = C.imu_from_msg(msg)
        if r is None or r[3] is None:
            self.reject("imu/data", "invalid or no orientation")
            return
        t, gyro, accel, q = r
        if not self.started:
            if self.first_fix is None:
                return
            if self._resume_bz is not None:          # in-air restart: flying, not at rest
                b_z = self._resume_bz[0]
            else:
                # at rest: the world-z specific force tells the body-z accelerometer bias (thesis eq. 8.4)
                a_z = (dcm_from_quat(q) @ accel)[2] + G0
                if np.linalg.norm(gyro) < 0.05:
                    self.bz_samples.append((t, a_z))
                if self.bz_samples and (self.bz_samples[-1][0] - self.bz_samples[0][0]
                                        < self.cfg["bias_calibration_time"]):
                    return
                b_z = -float(np.mean([a for _, a in self.bz_samples])) if self.bz_samples else 0.0
            self.core.reset(self.first_fix[1], np.zeros(3), b_z=b_z, t0=t)
            self.started = True
            self.get_logger().info(f"observer started at r_ned={np.round(self.first_fix[1], 3).tolist()}, "
                                   f"b_z={b_z:.4f} m/s^2")
        if not self.core.step(t, accel, q):
            self.reject("imu/data", "step refused (stamp)")
            return
        if self.core.gap_reinits != self._gap_reinits_logged:
            self._gap_reinits_logged = self.core.gap_reinits
            self.get_logger().warn(f"IMU input gap over {self.core.params['reinit_gap_s']} s at t={t:.3f}: "
                                   f"re-initialising at the next vision fix ({self.core.gap_reinits} so far)")
        if not self.core.initialized:
            return           # re-initialising after an IMU gap: no estimate until the next vision fix
        if t - self.t_out >= 1.0 / self.cfg["rate_hz"] - 1e-6:
            self.t_out = t
            self._n_out += 1
            if self._n_out % 50 == 1:   # covariance changes slowly: refresh it at 1/50 of the output rate
                c = self.core.covariance
                self._pcov, self._vcov = c[0:3, 0:3], c[3:6, 3:6]
                self._stds = (math.sqrt(c[0, 0]), math.sqrt(c[3, 3]))     # isotropic per block
            a = self.core.accel_world_if_aided
            C.nav_to_msg(self.nav, t, self.core.r, self.core.v, q, gyro, accel, a_ned=a,
                         pos_std=self._stds[0], vel_std=self._stds[1])
            self.pub_nav.publish(self.nav)
            if a is not None:
                fill_stamp(self.acc.header.stamp, t)
                C.set_vector_enu(self.acc.accel.linear, a)
                self.pub_acc.publish(self.acc)
            if self.has_readers(self.pub):       # odom is for tools: built only while one listens
                C.odom_to_msg(self.odom, t, self.core.r, self.core.v, q, gyro, pos_cov=self._pcov,
                              vel_cov=self._vcov)
                self.pub.publish(self.odom)
        if t - self.t_status >= 1.0 / self.cfg["status_rate"]:
            self.t_status = t
            self.core.refresh_health()
            fill_status(self.status, "position_observer", self.core.health, t, pos_std=self.core.pos_std,
                        aiding=("vision",))
            self.pub_status.publish(self.status)

    def diagnostics(self) -> dict:
        return health_diagnostics(self.core.health, self.started)


def main(args=None):
    raise SystemExit(run_node(PositionObserverNode, args))


if __name__ == "__main__":
    main()
