"""`ahrs` node: quaternion error-state AHRS (thesis §4.2.1) on topics (imu_filter_madgwick convention).

Subscribes
    imu/data_raw   sensor_msgs/Imu               gyro + accelerometer (propagation, roll/pitch update)
    vision/pose    geometry_msgs/PoseStamped     heading update indoors (heading_source: vision) and the
                                                 fixes of the alignment in motion, fused at the stamp minus
                                                 the vision delay in use
    vision/delay   std_msgs/Float64              that delay (s) from the position observer (0 until the
                                                 first): the heading is fused where the position was
    mag/field      sensor_msgs/MagneticField     heading update outdoors (heading_source: magnetometer)
    accel/world    geometry_msgs/AccelStamped    world translational acceleration from the position
                                                 observer / EKF: compensates the accelerometer update
Publishes
    imu/data       sensor_msgs/Imu               orientation + covariance, bias-corrected rates of the
                                                 newest sample, specific force averaged over the output
                                                 period (every `publish_every`-th IMU sample)
    ahrs/status    quad_interfaces/EstimatorStatus

The estimator, its start-up (gyro calibration at rest, thesis §4.2.1, or the alignment in motion) and
its re-alignment after an IMU gap are :class:`quad_estimation.navigation.AttitudeEstimation`; this node
converts messages and calls it.
"""
from __future__ import annotations


import math

from geometry_msgs.msg import AccelStamped, PoseStamped
from sensor_msgs.msg import Imu, MagneticField
from std_msgs.msg import Float64

from quad_common import msg_conv as C
from quad_common.node_base import (IMU_QUEUE_PARAMS, QOS_CONTROL, QOS_LATEST, QuadNode, new_message, run_node,
                                   sample_qos)
from quad_common.params import ParamError, ParamSpec
from quad_common.resume import RESUME_PARAMS, ResumeRecord
from quad_common.rotations import yaw_from_quat

from .ahrs_eskf import AHRS_PARAMS
from .navigation import ATTITUDE_PARAMS, AttitudeEstimation
from .status_msg import StatusTail
from .vision_delay import MAX_DELAY_S

NODE_PARAMS = ATTITUDE_PARAMS + [
    ParamSpec("status_rate", 10.0, "EstimatorStatus rate (Hz)", 0.1, 1000.0),
] + IMU_QUEUE_PARAMS + RESUME_PARAMS


class AhrsNode(QuadNode):
    def __init__(self, **kw):
        super().__init__("ahrs", NODE_PARAMS, blocks={"ahrs": AHRS_PARAMS}, vehicle=False, **kw)
        rec = self.open_resume_record("gyro bias from the record, no calibration at rest",
                                      lambda: self.est.resume_fields())
        resume = None
        bias = ResumeRecord.vector(rec, "gyro_bias")
        if bias is not None:
            resume = {"gyro_bias": bias, "yaw": ResumeRecord.number(rec, "yaw"),
                      "accel_bias": ResumeRecord.vector(rec, "accel_bias", 2)}
        try:
            self.est = AttitudeEstimation(dict(self.cfg, ahrs=self.blocks["ahrs"]), resume=resume)
        except ValueError as e:
            raise ParamError(str(e)) from e
        self.core = self.est.core
        self.pub = self.create_publisher(Imu, "imu/data", QOS_CONTROL)
        self.tail = StatusTail(self, "ahrs", self.est, self.core, self.cfg["status_rate"])
        self.create_subscription(Imu, "imu/data_raw", self._on_imu, sample_qos(self.cfg["imu_queue_depth"]))
        src = self.cfg["heading_source"]
        if src == "vision" or self.cfg["vision_profile"] != "none":
            self.create_subscription(PoseStamped, "vision/pose", self._on_vision, QOS_CONTROL)
            self.create_subscription(Float64, "vision/delay", self._on_vision_delay, QOS_LATEST)
        self._vision_delay = 0.0            # vision/delay: stamp minus capture time of the vision fixes (s)
        if src == "magnetometer":
            self.create_subscription(MagneticField, "mag/field", self.tail.on_mag, QOS_CONTROL)
        self.create_subscription(AccelStamped, "accel/world", self._on_accel_world, QOS_LATEST)
        self.out = new_message(Imu)
        self._n = 0
        self._cov = None

    @property
    def started(self) -> bool:
        return self.est.started

    def _on_accel_world(self, msg: AccelStamped) -> None:
        a = self.tail.vector(msg, msg.accel.linear, "accel/world")
        if a is not None:
            self.est.set_accel_world(*a)

    def _on_imu(self, msg: Imu) -> None:
        s = self.tail.push_imu(msg)
        if s is None:
            return
        est = self.est
        self._n += 1
        if self._n % 10 == 1:      # the covariance changes slowly: refresh it at 1/10 of the output rate
            self._cov = self.core.P[:3, :3]
        C.imu_to_msg(self.out, est.t, est.omega, est.f_out, q_ned_frd=est.q, att_cov=self._cov)
        self.out.angular_velocity_covariance[0] = 1e-6
        self.pub.publish(self.out)
        self.tail.status(s[0], aiding=est.heading_aiding, att_std=self.core.att_std)

    def _on_vision_delay(self, msg: Float64) -> None:
        d = float(msg.data)
        if not (math.isfinite(d) and 0.0 <= d <= MAX_DELAY_S):
            self.reject("vision/delay", "non-finite or out of range")
            return
        self._vision_delay = d

    def _on_vision(self, msg: PoseStamped) -> None:
        p = self.tail.pose(msg)
        if p is not None:
            self.est.push_vision(p[0] - self._vision_delay, p[1], yaw_from_quat(p[2]))

    def diagnostics(self) -> dict:
        d = self.tail.diagnostics()
        c = self.core
        d.update({"gyro_bias": [float(x) for x in c.gyro_bias],
                  "accel_bias": [float(x) for x in c.accel_bias], "accel_bias_learning": c.accel_bias_learning})
        return d


def main(args=None):
    raise SystemExit(run_node(AhrsNode, args))


if __name__ == "__main__":
    main()
