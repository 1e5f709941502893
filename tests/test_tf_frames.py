"""Standard drivers plug in: an IMU in its own frame (REP-145 imu_link), mounted by /tf_static or by
parameters, gives the AHRS the same attitude as one publishing in base_link; an unknown frame is
rejected with a message naming the parameter to set. The publishers are plain rclpy code of the test
(foreign publishers), not the project's simulator."""
import math
import time

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

pytest.importorskip("tf2_msgs.msg")

ROLL, PITCH = math.radians(10.0), math.radians(-5.0)


def _f_body_flu():
    """Specific force of a vehicle at rest, roll 10 deg / pitch -5 deg, in base_link (FLU)."""
    q_enu_flu = Rotation.from_euler("ZYX", [0.0, -PITCH, ROLL])     # FLU: pitch sign flips
    return q_enu_flu.inv().apply([0.0, 0.0, 9.81])


def _imu(frame, t, w, f):
    from sensor_msgs.msg import Imu

    from quad_common.timeutil import fill_stamp
    m = Imu()
    fill_stamp(m.header.stamp, t)
    m.header.frame_id = frame
    m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z = map(float, w)
    m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z = map(float, f)
    m.orientation_covariance[0] = -1.0
    return m


def _angle(a, b):
    qa = Rotation.from_quat([a.x, a.y, a.z, a.w])
    qb = Rotation.from_quat([b.x, b.y, b.z, b.w])
    return math.degrees((qa.inv() * qb).magnitude())


def test_imu_in_imu_link_mounted_by_tf_static_or_parameter_matches_base_link(group, probe):
    from geometry_msgs.msg import TransformStamped
    from sensor_msgs.msg import Imu
    from tf2_msgs.msg import TFMessage

    from quad_common.node_base import QOS_TF_STATIC
    s = math.sqrt(0.5)
    # /tf_static base_link -> imu_link: 90 deg about z, as a driver's static transform publisher sends it
    tfs = probe.publisher("/tf_static", TFMessage, QOS_TF_STATIC)
    ts = TransformStamped()
    ts.header.frame_id, ts.child_frame_id = "base_link", "imu_link"
    ts.transform.rotation.w, ts.transform.rotation.z = s, s
    tfs.publish(TFMessage(transforms=[ts]))

    nodes = {"a": {}, "b": {"imu_frame": "imu_link"},
             "c": {"imu_frame": "imu_mounted", "imu_mount_rpy_deg": [0.0, 0.0, 90.0]},
             "d": {}}
    for ns, params in nodes.items():
        group.start(f"ahrs_{ns}", "quad_estimation", "ahrs",
                    args=("--ros-args", "-r", f"imu/data_raw:=/{ns}/imu/data_raw", "-r", f"imu/data:=/{ns}/imu/data"),
                    params=params)
    pubs = {ns: probe.publisher(f"/{ns}/imu/data_raw", Imu) for ns in nodes}
    outs = {ns: probe.subscribe(f"/{ns}/imu/data", Imu) for ns in ("a", "b", "c")}
    for ns, p in pubs.items():
        assert probe.wait_for_subscriber(p, 30.0), group.nodes[f"ahrs_{ns}"].log_text()
    R_body_sensor = Rotation.from_euler("z", 90, degrees=True).as_matrix()
    f_body = _f_body_flu()
    f_sensor = R_body_sensor.T @ f_body
    rng = np.random.default_rng(0)
    t0 = time.time()
    for k in range(1500):                        # 3 s of samples at 500 Hz (stamps), sent in real time
        t = t0 + k * 0.002
        noise = rng.normal(0.0, 0.02, 3)
        pubs["a"].publish(_imu("base_link", t, (0, 0, 0), f_body + noise))
        pubs["b"].publish(_imu("imu_link", t, (0, 0, 0), f_sensor + R_body_sensor.T @ noise))
        pubs["c"].publish(_imu("imu_mounted", t, (0, 0, 0), f_sensor + R_body_sensor.T @ noise))
        pubs["d"].publish(_imu("imu_link", t, (0, 0, 0), f_sensor))
        probe.spin_for(0.001)
    probe.spin_until(lambda: all(len(outs[n]) > 50 for n in outs), 20.0)
    for ns in ("a", "b", "c"):
        assert len(outs[ns]) > 50, (ns, group.nodes[f"ahrs_{ns}"].log_text())
    qa, qb, qc = (outs[n][-1].orientation for n in ("a", "b", "c"))
    # the estimate is the tilted attitude (not trivially level) ...
    tilt = math.degrees(math.acos(min(1.0, abs(1 - 2 * (qa.x ** 2 + qa.y ** 2)))))
    assert tilt > 8.0
    # ... and the rotated IMU gives the same one, mounted by /tf_static or by parameters
    assert _angle(qa, qb) < 0.1
    assert _angle(qa, qc) < 0.1
    # an unknown frame: rejected, and the log names the frame, the expected one and the parameter
    log = group.nodes["ahrs_d"].log_text()
    assert "'imu_link' arrived, expected 'base_link'" in log and "imu_frame" in log
