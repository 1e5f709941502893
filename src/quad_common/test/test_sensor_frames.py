"""FrameRouter / apply_route: inputs in their own frames reach the stack's frames, or are refused with a
message that names the frame, the expected one and the parameter to set."""
import math
from types import SimpleNamespace as NS

import numpy as np
from scipy.spatial.transform import Rotation

from quad_common.sensor_frames import FRAME_PARAMS, FrameRouter, apply_route

IMU = "sensor_msgs/Imu"
POSE = "geometry_msgs/PoseStamped"


def _imu(frame, w, f, q=None):
    o = NS(w=q[0], x=q[1], y=q[2], z=q[3]) if q is not None else NS(w=0.0, x=0.0, y=0.0, z=0.0)
    return NS(header=NS(frame_id=frame, stamp=NS(sec=1, nanosec=0)),
              angular_velocity=NS(x=w[0], y=w[1], z=w[2]), linear_acceleration=NS(x=f[0], y=f[1], z=f[2]),
              orientation=o, orientation_covariance=[0.0] * 9 if q is not None else [-1.0] + [0.0] * 8,
              angular_velocity_covariance=[1e-4, 0, 0, 0, 2e-4, 0, 0, 0, 3e-4],
              linear_acceleration_covariance=[-1.0] + [0.0] * 8)


def _cfg(**kw):
    c = {s.name: s.default for s in FRAME_PARAMS}
    c.update(kw)
    return c


def test_default_frames_pass_unchanged_and_unknown_refused_with_parameter_named():
    r = FrameRouter(_cfg())
    assert not r.needs_tf()
    route = r.route(IMU, "base_link")
    m = _imu("base_link", (1, 2, 3), (0, 0, 9.81))
    assert apply_route(m, route) is m
    assert r.route(IMU, "imu_link") is None
    why = r.why(IMU, "imu_link", "imu/data_raw")
    assert "'imu_link' arrived" in why and "'base_link'" in why and "imu_frame" in why


def test_imu_rotated_90_yaw_by_tf_static_reads_as_body():
    r = FrameRouter(_cfg(imu_frame="imu_link"))
    assert r.needs_tf()
    s = math.sqrt(0.5)
    assert r.add_transform("base_link", "imu_link", (s, 0.0, 0.0, s), (0.0, 0.0, 0.0))
    w_body, f_body = np.array([0.3, -0.2, 0.1]), np.array([0.5, 0.2, 9.7])
    R = Rotation.from_euler("z", 90, degrees=True).as_matrix()      # body <- sensor
    m = _imu("imu_link", R.T @ w_body, R.T @ f_body)
    route = r.route(IMU, "imu_link")
    assert route is not None and route.source == "tf"
    out = apply_route(m, route, 1.0)
    assert out.header.frame_id == "base_link"
    np.testing.assert_allclose([out.angular_velocity.x, out.angular_velocity.y, out.angular_velocity.z], w_body,
                               atol=1e-12)
    np.testing.assert_allclose([out.linear_acceleration.x, out.linear_acceleration.y, out.linear_acceleration.z],
                               f_body, atol=1e-12)
    cov = np.array(out.angular_velocity_covariance).reshape(3, 3)
    np.testing.assert_allclose(np.diag(cov), [2e-4, 1e-4, 3e-4], atol=1e-12)     # x and y swap
    assert out.linear_acceleration_covariance[0] == -1.0                          # unset stays unset


def test_mount_by_parameter_and_tf_wins():
    r = FrameRouter(_cfg(imu_frame="imu_link", imu_mount_rpy_deg=[180.0, 0.0, 0.0]))
    route = r.route(IMU, "imu_link")
    assert route.source == "parameter"
    out = apply_route(_imu("imu_link", (0.0, 0.0, 1.0), (0.0, 0.0, -9.81)), route, 1.0)
    np.testing.assert_allclose([out.angular_velocity.z, out.linear_acceleration.z], [-1.0, 9.81], atol=1e-12)
    assert r.static_mounts()[0][:2] == ("base_link", "imu_link")
    r.add_transform("base_link", "imu_link", (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    assert r.route(IMU, "imu_link").source == "tf"


def test_imu_orientation_becomes_body_orientation():
    r = FrameRouter(_cfg(imu_frame="imu_link", imu_mount_rpy_deg=[0.0, 0.0, 90.0]))
    q_body = Rotation.from_euler("zyx", [30, 5, -10], degrees=True)
    q_sensor = q_body * Rotation.from_euler("z", 90, degrees=True)      # world <- sensor
    x = q_sensor.as_quat()
    out = apply_route(_imu("imu_link", (0, 0, 0), (0, 0, 9.81), (x[3], x[0], x[1], x[2])),
                      r.route(IMU, "imu_link"), 1.0)
    o = out.orientation
    got = Rotation.from_quat([o.x, o.y, o.z, o.w])
    assert (got.inv() * q_body).magnitude() < 1e-9


def test_mocap_in_world_frame_aligned_to_map():
    r = FrameRouter(_cfg(mocap_frame="world", mocap_world_rpy_deg=[0.0, 0.0, 90.0], mocap_world_xyz=[1.0, 2.0, 0.0]))
    pose = NS(header=NS(frame_id="world", stamp=NS(sec=0, nanosec=0)),
              pose=NS(position=NS(x=1.0, y=0.0, z=0.5), orientation=NS(w=1.0, x=0.0, y=0.0, z=0.0)))
    out = apply_route(pose, r.route(POSE, "world"))
    assert out.header.frame_id == "map"
    np.testing.assert_allclose([out.pose.position.x, out.pose.position.y, out.pose.position.z], [1.0, 3.0, 0.5],
                               atol=1e-12)
    yaw = 2.0 * math.atan2(out.pose.orientation.z, out.pose.orientation.w)
    assert abs(yaw - math.pi / 2) < 1e-12
    assert r.route(POSE, "vicon") is None


def test_configured_frame_without_transform_or_parameter_waits_for_tf_static():
    """No mounting parameter given: the input is held back (pending) until /tf_static brings the
    transform, and nothing is published in its place; an explicit identity quaternion is a mounting."""
    r = FrameRouter(_cfg(imu_frame="imu_link", mag_frame="mag_link", mocap_frame="world"))
    for key, frame in ((IMU, "imu_link"), ("sensor_msgs/MagneticField", "mag_link"), (POSE, "world")):
        route = r.route(key, frame)
        assert route is not None and route.pending, (key, route and route.source)
        why = r.why_pending(key, frame)
        assert "/tf_static" in why and frame in why and "quaternion [1, 0, 0, 0]" in why, why
    assert "imu_mount_rpy_deg" in r.why_pending(IMU, "imu_link")
    assert "map -> world" in r.why_pending(POSE, "world")
    assert r.static_mounts() == []
    s = math.sqrt(0.5)
    r.add_transform("base_link", "imu_link", (s, 0.0, 0.0, s), (0.0, 0.0, 0.0))
    assert r.route(IMU, "imu_link").source == "tf"
    assert r.route(POSE, "world").pending
    aligned = FrameRouter(_cfg(imu_frame="imu_link", imu_mount_quat=[1.0, 0.0, 0.0, 0.0],
                               mocap_frame="world", mocap_world_xyz=[0.0, 0.0, 0.5]))
    assert aligned.route(IMU, "imu_link").source == "parameter"
    m = _imu("imu_link", (0.1, 0.2, 0.3), (0.0, 0.0, 9.81))
    assert apply_route(m, aligned.route(IMU, "imu_link"), 1.0).angular_velocity.x == 0.1
    assert aligned.route(POSE, "world").source == "parameter"
    assert [(p, c) for p, c, _ in aligned.static_mounts()] == [("base_link", "imu_link"), ("map", "world")]
