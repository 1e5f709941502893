"""`ahrs` node: quaternion error-state AHRS (thesis §4.2.1) on topics (imu_filter_madgwick convention).

Subscribes
    imu/data_raw   sensor_msgs/Imu               gyro + accelerometer (propagation, roll/pitch update)
    vision/pose    geometry_msgs/PoseStamped     heading update indoors (heading_source: vision), capture stamp
    mag/field      sensor_msgs/MagneticField     heading update outdoors (heading_source: magnetometer)
    accel/world    geometry_msgs/AccelStamped    world translational acceleration from the position
                                                 observer / EKF: compensates the accelerometer update
Publishes
    imu/data       sensor_msgs/Imu               orientation + covariance, bias-corrected rates of the
                                                 newest sample, specific force averaged over the output
                                                 period (every `publish_every`-th IMU sample)
    ahrs/status    quad_interfaces/EstimatorStatus
Start-up: the gyro bias is calibrated while the vehicle rests (thesis L1614), then estimated on.

Rates: the attitude is propagated with every raw sample (eq. 4.5); the accelerometer update runs on
the mean of `accel_update_every` samples (R scaled by 1/N, so the correction bandwidth is unchanged)
and the output on the mean of `publish_every` samples. Defaults 4 and 2 (250 Hz update, 500 Hz
output at a 1 kHz IMU): the position loop runs at 500 Hz (issue 5), and every 1 kHz output costs
each of its four subscribers a DDS delivery.
"""
from __future__ import annotations

import math

import numpy as np
from geometry_msgs.msg import AccelStamped, PoseStamped
from sensor_msgs.msg import Imu, MagneticField

from quad_common import msg_conv as C
from quad_common.node_base import (IMU_QUEUE_SPECS, QOS_CONTROL, QOS_LATEST, QuadNode, new_message, run_node,
                                   sample_qos)
from quad_common.params import ParamError, ParamSpec
from quad_common.resume import RESUME_SPECS, ResumeRecord
from quad_common.rotations import G0, yaw_from_quat
from quad_common.timeutil import stamp_to_sec
from quad_interfaces.msg import EstimatorStatus

from .ahrs_eskf import AHRS_SPECS, AhrsEskf
from .initial_alignment import initial_attitude
from .status_msg import fill_status, health_diagnostics

NODE_SPECS = [
    ParamSpec("heading_source", "vision", "heading aiding: vision (indoors) or magnetometer (outdoors)",
              choices=("vision", "magnetometer", "none")),
    ParamSpec("calibration_time", 1.0, "gyro-bias calibration at rest before the filter starts (s); 0 = none",
              0.0, 60.0),
    ParamSpec("accel_world_timeout", 0.05, "accel/world older than this is not used (s)", 0.001, 10.0),
    ParamSpec("status_rate", 10.0, "EstimatorStatus rate (Hz)", 0.1, 1000.0),
    ParamSpec("accel_update_every", 4, "accelerometer update on the mean of this many IMU samples", 1, 50,
              read_only=True),
    ParamSpec("publish_every", 2, "publish imu/data every N-th IMU sample (specific force averaged over them)",
              1, 50, read_only=True),
    ParamSpec("resume_samples", 20, "in-air restart: level from the mean specific force of this many samples "
              "(instead of the calibration at rest) and take the gyro bias from the resume record", 1, 1000),
] + IMU_QUEUE_SPECS + RESUME_SPECS


class AhrsNode(QuadNode):
    def __init__(self, **kw):
        super().__init__("ahrs", NODE_SPECS, blocks={"ahrs": AHRS_SPECS}, vehicle=False, **kw)
        try:
            self.core = AhrsEskf(self.blocks["ahrs"])
        except ValueError as e:
            raise ParamError(str(e)) from e
        self.pub = self.create_publisher(Imu, "imu/data", QOS_CONTROL)
        self.pub_status = self.create_publisher(EstimatorStatus, "ahrs/status", QOS_CONTROL)
        self.create_subscription(Imu, "imu/data_raw", self._on_imu, sample_qos(self.cfg["imu_queue_depth"]))
        src = self.cfg["heading_source"]
        if src == "vision":
            self.create_subscription(PoseStamped, "vision/pose", self._on_vision, QOS_CONTROL)
        elif src == "magnetometer":
            self.create_subscription(MagneticField, "mag/field", self._on_mag, QOS_CONTROL)
        self.create_subscription(AccelStamped, "accel/world", self._on_accel_world, QOS_LATEST)
        self.out = new_message(Imu)
        self.status = new_message(EstimatorStatus)
        self.a_w = None
        self.t_aw = -math.inf
        self.started = False
        self.cal = []
        self._t_first = None
        self._n = 0
        self._cov = None
        self.first_heading = None
        self.t_status = -math.inf
        self._acc_upd = [0.0, 0.0, 0.0, 0]     # running sum of the specific force for the update
        self._acc_pub = [0.0, 0.0, 0.0, 0]     # ... for the output
        self.heading_aiding = {"vision": ("vision_heading",), "magnetometer": ("mag",)}.get(src, ())
        rec = self.open_resume_record("gyro bias from the record, no calibration at rest", self._resume_fields)
        self._resume_bias = ResumeRecord.vector(rec, "gyro_bias")
        self._resume_yaw = ResumeRecord.number(rec, "yaw")

    def _resume_fields(self) -> dict | None:
        if not self.started:
            return None
        return {"gyro_bias": [float(x) for x in self.core.gyro_bias], "yaw": float(yaw_from_quat(self.core.q))}

    def _on_accel_world(self, msg: AccelStamped) -> None:
        a = C.vector3_stamped_ned(msg.accel.linear)
        if a is None:
            self.reject("accel/world", "non-finite")
            return
        self.a_w = a
        self.t_aw = stamp_to_sec(msg.header.stamp)

    def _start(self, t: float, accel, bias=None) -> None:
        """Initialise from the calibration window: gravity direction and mean gyro bias (or ``bias``)."""
        cal = np.array(self.cal)
        if bias is not None:
            bias = np.asarray(bias, dtype=float)
        else:
            bias = cal[:, 1:4].mean(axis=0) if len(cal) else np.zeros(3)
        f = cal[:, 4:7].mean(axis=0) if len(cal) else np.asarray(accel)
        q0, (phi, theta, psi) = initial_attitude(f, self.first_heading,
                                                  self.blocks["ahrs"].get("mag_declination_deg", 0.0))
        self.core.reset(q0, t, gyro_bias=bias)
        self.started = True
        self.get_logger().info(f"AHRS started: roll {math.degrees(phi):.2f} deg, pitch {math.degrees(theta):.2f} deg, "
                               f"heading {math.degrees(psi):.1f} deg, gyro bias {np.round(bias, 5).tolist()} rad/s")

    def _on_imu(self, msg: Imu) -> None:
        r = C.imu_from_msg(msg)
        if r is None:
            self.reject("imu/data_raw", "non-finite")
            return
        t, gyro, accel, _ = r
        if not self.started and self._resume_bias is not None:
            # in-air restart: the vehicle is flying (level hover of the rate loop's fallback), not at rest
            self.cal.append((t, *gyro, *accel))
            if len(self.cal) < self.cfg["resume_samples"]:
                return
            if self.first_heading is None and self._resume_yaw is not None:
                self.first_heading = self._resume_yaw
            self._start(t, accel, bias=self._resume_bias)
            return
        if not self.started:
            cal_t = self.cfg["calibration_time"]
            still = np.linalg.norm(gyro) < 0.1 and abs(np.linalg.norm(accel) - G0) < 1.0
            if self._t_first is None:
                self._t_first = t
            if still:
                self.cal.append((t, *gyro, *accel))
            else:
                self.cal.clear()     # moved: restart the calibration window
            span = self.cal[-1][0] - self.cal[0][0] if self.cal else 0.0
            if cal_t > 0.0 and span < cal_t and t - self._t_first < 3.0 * cal_t + 1.0:
                return
            self._start(t, accel)
            return
        if not self.core.predict(t, gyro):
            self.reject("imu/data_raw", "predict refused (stamp)")
            return
        f_upd = _accumulate(self._acc_upd, accel, self.cfg["accel_update_every"])
        if f_upd is not None:
            a_w = self.a_w if (self.a_w is not None and t - self.t_aw < self.cfg["accel_world_timeout"]) else None
            self.core.update_accel(f_upd, a_w, n_avg=self.cfg["accel_update_every"])
        f_pub = _accumulate(self._acc_pub, accel, self.cfg["publish_every"])
        if f_pub is None:
            return
        w = gyro - self.core.gyro_bias
        self._n += 1
        if self._n % 10 == 1:      # the covariance changes slowly: refresh it at 1/10 of the output rate
            self._cov = self.core.P[:3, :3]
        C.imu_to_msg(self.out, t, w, f_pub, q_ned_frd=self.core.q, att_cov=self._cov)
        self.out.angular_velocity_covariance[0] = 1e-6
        self.pub.publish(self.out)
        if t - self.t_status >= 1.0 / self.cfg["status_rate"]:
            self.t_status = t
            self.core.refresh_health()
            fill_status(self.status, "ahrs", self.core.health, t, att_std=self.core.att_std,
                        aiding=self.heading_aiding)
            self.pub_status.publish(self.status)

    def _on_vision(self, msg: PoseStamped) -> None:
        p = C.pose_from_msg(msg)
        if p is None:
            self.reject("vision/pose", "invalid")
            return
        if self.started:
            self.core.update_heading(p[0], yaw_from_quat(p[2]))
        elif self.first_heading is None:
            self.first_heading = float(yaw_from_quat(p[2]))

    def _on_mag(self, msg: MagneticField) -> None:
        m = C.magnetic_from_msg(msg)
        if m is None:
            self.reject("mag/field", "invalid")
            return
        if self.started:
            self.core.update_mag(m[0], m[1])
        elif self.first_heading is None:
            self.first_heading = np.asarray(m[1])

    def diagnostics(self) -> dict:
        return health_diagnostics(self.core.health, self.started)


def _accumulate(acc: list, f, every: int):
    """Add sample ``f`` to the running sum ``acc`` ([x, y, z, count]); every ``every``-th call return
    the mean (a tuple) and restart, else None."""
    if every <= 1:
        return f
    acc[0] += f[0]
    acc[1] += f[1]
    acc[2] += f[2]
    acc[3] += 1
    if acc[3] < every:
        return None
    k = 1.0 / acc[3]
    out = (acc[0] * k, acc[1] * k, acc[2] * k)
    acc[0] = acc[1] = acc[2] = 0.0
    acc[3] = 0
    return out


def main(args=None):
    raise SystemExit(run_node(AhrsNode, args))


if __name__ == "__main__":
    main()
