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


#: IMU sample period of the fed stream (100 Hz: four AHRS processes and the one probe that feeds them and
#: reads all their outputs share two cores with the rest of the machine; at 250 Hz the probe fell behind
#: and the outputs of the subscriptions it served last starved)
DT = 0.01
#: an output counts once its sample is this long after the first one (past the 1 s calibration at rest)
SETTLED_S = 2.5


def _stamp(m) -> float:
    return m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec


def _feed_until_settled(probe, outs, publish, min_s=3.0, max_s=90.0):
    """Publish ``publish(k, t)`` in real time (stamps ``t0 + k DT``) until every node in ``outs`` has
    answered at least 5 samples stamped ``SETTLED_S`` after the first one (at least ``min_s`` of
    samples, at most ``max_s``). Readiness goes by the stamps of what came back, not by a count: on a
    loaded machine a node drops raw samples (subscription depth) and the probe drops outputs, and
    neither changes the estimate a settled node gives. Returns ``(settled, t0)``."""
    t0 = time.time()

    def settled(ns):
        late = [m for m in outs[ns][-20:] if _stamp(m) >= t0 + SETTLED_S]
        return len(late) >= 5

    k = 0
    while True:
        t = t0 + k * DT
        if t - t0 >= min_s and all(settled(ns) for ns in outs):
            return True, t0
        if t - t0 > max_s:
            return False, t0
        publish(k, t)
        k += 1
        probe.spin_for(max(0.0005, t0 + k * DT - time.time()))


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
    # b and c read /tf_static (a and d do not subscribe): matched before the samples
    assert probe.spin_until(lambda: tfs.get_subscription_count() >= 2, 30.0), tfs.get_subscription_count()
    R_body_sensor = Rotation.from_euler("z", 90, degrees=True).as_matrix()
    f_body = _f_body_flu()
    f_sensor = R_body_sensor.T @ f_body
    rng = np.random.default_rng(0)

    def publish(k, t):
        noise = rng.normal(0.0, 0.02, 3)
        pubs["a"].publish(_imu("base_link", t, (0, 0, 0), f_body + noise))
        pubs["b"].publish(_imu("imu_link", t, (0, 0, 0), f_sensor + R_body_sensor.T @ noise))
        pubs["c"].publish(_imu("imu_mounted", t, (0, 0, 0), f_sensor + R_body_sensor.T @ noise))
        pubs["d"].publish(_imu("imu_link", t, (0, 0, 0), f_sensor))

    ok, t0 = _feed_until_settled(probe, outs, publish)
    assert ok, {ns: (len(outs[ns]), [round(_stamp(m) - t0, 3) for m in outs[ns][-3:]],
                     group.nodes[f"ahrs_{ns}"].log_text()[-300:]) for ns in outs}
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


def _yaw_enu(q) -> float:
    return math.degrees(math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y ** 2 + q.z ** 2)))


def _q_enu_flu(yaw_deg):
    """Attitude of the tilted vehicle (roll 10 deg, pitch -5 deg) at ``yaw_deg`` (ENU/FLU, scipy)."""
    return Rotation.from_euler("ZYX", [math.radians(yaw_deg), -PITCH, ROLL])


def test_mocap_in_world_and_magnetometer_in_mag_link_through_tf_static_give_the_same_heading(group, probe):
    """Heading aiding from a motion-capture pose in the mocap driver's frame ``world`` (``map -> world`` from
    a foreign /tf_static: 90 deg about z plus an offset), and from a magnetometer mounted upside down in
    ``mag_link`` (/tf_static ``base_link -> mag_link``: 180 deg about x), gives the AHRS the same heading as
    the pose in ``map`` / the field in ``base_link``."""
    from geometry_msgs.msg import PoseStamped, TransformStamped
    from sensor_msgs.msg import Imu, MagneticField
    from tf2_msgs.msg import TFMessage

    from quad_common.node_base import QOS_TF_STATIC
    from quad_common.timeutil import fill_stamp
    R_map_world = Rotation.from_euler("z", 90, degrees=True)
    t_map_world = np.array([1.5, -2.0, 0.0])
    R_body_mag = Rotation.from_euler("x", 180, degrees=True)
    tfs = probe.publisher("/tf_static", TFMessage, QOS_TF_STATIC)
    msg = TFMessage()
    for parent, child, rot, t in (("map", "world", R_map_world, t_map_world),
                                  ("base_link", "mag_link", R_body_mag, np.zeros(3))):
        ts = TransformStamped()
        ts.header.frame_id, ts.child_frame_id = parent, child
        x, y, z, w = rot.as_quat()
        r = ts.transform.rotation
        r.x, r.y, r.z, r.w = float(x), float(y), float(z), float(w)
        ts.transform.translation.x, ts.transform.translation.y, ts.transform.translation.z = map(float, t)
        msg.transforms.append(ts)
    tfs.publish(msg)

    vis = {"heading_source": "vision"}
    mag = {"heading_source": "magnetometer"}
    nodes = {"vm": vis, "vw": dict(vis, mocap_frame="world"), "mb": mag, "ml": dict(mag, mag_frame="mag_link")}
    for ns, params in nodes.items():
        group.start(f"ahrs_{ns}", "quad_estimation", "ahrs",
                    args=("--ros-args", "-r", f"imu/data_raw:=/{ns}/imu/data_raw", "-r", f"imu/data:=/{ns}/imu/data",
                          "-r", f"vision/pose:=/{ns}/vision/pose", "-r", f"mag/field:=/{ns}/mag/field"),
                    params=params)
    imu_pubs = {ns: probe.publisher(f"/{ns}/imu/data_raw", Imu) for ns in nodes}
    vis_pubs = {ns: probe.publisher(f"/{ns}/vision/pose", PoseStamped) for ns in ("vm", "vw")}
    mag_pubs = {ns: probe.publisher(f"/{ns}/mag/field", MagneticField) for ns in ("mb", "ml")}
    outs = {ns: probe.subscribe(f"/{ns}/imu/data", Imu) for ns in nodes}
    for ns, p in list(imu_pubs.items()) + list(vis_pubs.items()) + list(mag_pubs.items()):
        assert probe.wait_for_subscriber(p, 30.0), (ns, group.nodes[f"ahrs_{ns}"].log_text())
    # the two nodes in foreign frames read /tf_static (the others do not subscribe): matched before the samples
    assert probe.spin_until(lambda: tfs.get_subscription_count() >= 2, 30.0), tfs.get_subscription_count()

    f_body = _f_body_flu()
    # vision: the vehicle at heading 120 deg in map; the driver in world sees it at 30 deg
    q_map = _q_enu_flu(120.0)
    p_map = np.array([0.3, 0.4, 0.0])
    q_world = R_map_world.inv() * q_map
    p_world = R_map_world.inv().apply(p_map - t_map_world)
    # magnetometer: heading 40 deg, field 20 uT north, 40 uT down (ENU), declination 0
    b_body = _q_enu_flu(40.0).inv().apply([0.0, 2e-5, -4e-5])
    b_mag = R_body_mag.inv().apply(b_body)

    def pose(frame, p, q, t):
        m = PoseStamped()
        fill_stamp(m.header.stamp, t)
        m.header.frame_id = frame
        m.pose.position.x, m.pose.position.y, m.pose.position.z = map(float, p)
        x, y, z, w = q.as_quat()
        m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z, m.pose.orientation.w = \
            float(x), float(y), float(z), float(w)
        return m

    def field(frame, b, t):
        m = MagneticField()
        fill_stamp(m.header.stamp, t)
        m.header.frame_id = frame
        m.magnetic_field.x, m.magnetic_field.y, m.magnetic_field.z = map(float, b)
        return m

    def publish(k, t):
        for p in imu_pubs.values():
            p.publish(_imu("base_link", t, (0, 0, 0), f_body))
        if k % 2 == 0:                           # 50 Hz fixes and field samples
            vis_pubs["vm"].publish(pose("map", p_map, q_map, t))
            vis_pubs["vw"].publish(pose("world", p_world, q_world, t))
            mag_pubs["mb"].publish(field("base_link", b_body, t))
            mag_pubs["ml"].publish(field("mag_link", b_mag, t))

    # on a loaded machine a node may start late or run seconds behind its input; a sample in a frame
    # whose transform has not arrived yet is held back
    ok, t0 = _feed_until_settled(probe, outs, publish)
    assert ok, {ns: (len(outs[ns]), [round(_stamp(m) - t0, 3) for m in outs[ns][-3:]],
                     group.nodes[f"ahrs_{ns}"].log_text()[-300:]) for ns in outs}
    for ns in nodes:
        log = group.nodes[f"ahrs_{ns}"].log_text()
        assert "arrived, expected" not in log, (ns, log[-2000:])
    q = {ns: outs[ns][-1].orientation for ns in nodes}
    assert abs(_yaw_enu(q["vm"]) - 120.0) < 2.0, _yaw_enu(q["vm"])
    assert abs(_yaw_enu(q["mb"]) - 40.0) < 2.0, _yaw_enu(q["mb"])
    assert _angle(q["vm"], q["vw"]) < 0.1
    assert _angle(q["mb"], q["ml"]) < 0.1
