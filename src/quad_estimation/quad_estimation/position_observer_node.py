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
    vision/delay             std_msgs/Float64               a fix's stamp minus the capture time it was fused at
                                                            (the vision delay in use, s): the ahrs node fuses
                                                            the heading of the same sample there
    position_observer/status quad_interfaces/EstimatorStatus

Start-up (calibration of b_z at rest, eq. 8.4, or r and v fitted over the first fixes on a moving
vehicle) and the re-alignment in flight are :class:`quad_estimation.navigation.PositionEstimation`.
"""
from __future__ import annotations

import math

from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import Imu

from quad_common import msg_conv as C
from quad_common.node_base import IMU_QUEUE_PARAMS, QOS_CONTROL, QOS_LATEST, QuadNode, run_node, sample_qos
from quad_common.params import ParamError, ParamSpec
from quad_common.resume import RESUME_PARAMS, ResumeRecord

from .navigation import POSITION_PARAMS, PositionEstimation
from .vision_delay import VISION_DELAY_PARAMS
from .position_observer import POSITION_OBSERVER_PARAMS
from .status_msg import NavOutput, StatusTail, VisionDelayOut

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
        self.out = NavOutput(self, self.cfg["rate_hz"])
        self.tail = StatusTail(self, "position_observer", self.est, self.core, self.cfg["status_rate"],
                               aiding=("vision",))
        self.create_subscription(Imu, "imu/data", self._on_att, QOS_LATEST)
        self.create_subscription(Imu, "imu/data_raw", self._on_imu, sample_qos(self.cfg["imu_queue_depth"]))
        self.create_subscription(PoseStamped, "vision/pose", self._on_vision, QOS_CONTROL)
        self.delay_out = VisionDelayOut(self, QOS_LATEST)
        self.att = None                      # (gyro, accel, q) of the newest imu/data

    @property
    def started(self) -> bool:
        return self.est.started

    def _on_vision(self, msg: PoseStamped) -> None:
        p = self.tail.pose(msg)
        if p is not None:
            now = self.now_s()
            self.delay_out.update(now, p[0] - self.est.push_vision(p[0], p[1], now))

    def _on_att(self, msg: Imu) -> None:
        r = C.imu_from_msg(msg)
        if r is None or r[3] is None:
            self.reject("imu/data", "invalid or no orientation")
            return
        t, gyro, accel, q = r
        self.att = (gyro, accel, q)
        # the AHRS output's corrected rate and specific force: with the raw samples of the same window they
        # give the AHRS's gyro bias (the vision-delay estimator corrects every raw sample with it) and its
        # horizontal accelerometer bias (the observer steps with the corrected specific force), as in-process
        self.est.set_attitude(t, q, gyro, f_b=accel)

    def _on_imu(self, msg: Imu) -> None:
        s = self.tail.push_imu(msg)
        if s is None:
            return           # not started, re-aligning, or a refused stamp: no estimate
        t = s[0]
        core, out = self.core, self.out
        if out.due(t):
            if out.refresh:
                c = core.covariance
                out.pos_cov, out.vel_cov = c[0:3, 0:3], c[3:6, 3:6]
                out.stds = (math.sqrt(max(c[0, 0], 0.0)), math.sqrt(max(c[3, 3], 0.0)))   # isotropic per block
            w, f, q = self.att
            out.publish(t, core.r, core.v, q, w, f, core.accel_world_if_aided)
        self.tail.status(t, pos_std=core.pos_std)

    def diagnostics(self) -> dict:
        d = self.tail.diagnostics()
        d.update(self.est.delay_est.status())
        return d


def main(args=None):
    raise SystemExit(run_node(PositionObserverNode, args))


if __name__ == "__main__":
    main()
