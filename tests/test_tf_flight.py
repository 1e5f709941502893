"""A motion-capture system in its own frame flies the stack, and the flight's /tf is in its MCAP bag.

The simulator's own vision is off; a motion-capture driver written in this test (a plain rclpy node, not
the project's simulator) publishes the vehicle's pose as ``geometry_msgs/PoseStamped`` in frame ``world``,
the frame the common mocap drivers use, whose origin and axes differ from the stack's ``map``
(``map -> world``: 90 deg about z, offset 1.5 m / -2 m). The estimators that read ``vision/pose`` are told
``mocap_frame: world`` and the alignment by parameter (docs/frames.md), and ``./quad fly`` flies the circle in
lockstep as it does with the pose in ``map``. From the run's MCAP bag: ``/tf`` carries ``map -> base_link``
at ``tf_rate`` that agrees with the estimate (``odom``) and with the simulator's truth, and ``/tf_static``
carries the configured ``map -> world`` (published by the nodes that read the pose, for viewers)."""
import json
import math
import os
import re
import signal
import subprocess
import sys

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

pytest.importorskip("tf2_msgs.msg")

#: map -> world (p_map = R p_world + t): what the mocap system's calibration gives
WORLD_YAW_DEG = 90.0
WORLD_T = np.array([1.5, -2.0, 0.0])
R_MAP_WORLD = Rotation.from_euler("z", WORLD_YAW_DEG, degrees=True)


class MocapDriver:
    """A foreign motion-capture driver: the vehicle's pose (here: the simulator's truth at its 100 Hz,
    VICON's rate in Table 8.1, with its stamp) in the driver's own frame ``world``, on ``vision/pose``.
    A process of its own, as a driver is (``python tests/test_tf_flight.py --mocap-driver``); it prints how
    many poses it sent when stopped."""

    def __init__(self, env):
        self.proc = subprocess.Popen([sys.executable, __file__, "--mocap-driver"], env=env, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, start_new_session=True, text=True)
        self.sent, self.out = 0, ""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGINT)
        try:
            self.out, _ = self.proc.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.out, _ = self.proc.communicate(timeout=10)
        m = re.search(r"sent (\d+) poses", self.out or "")
        self.sent = int(m.group(1)) if m else 0


def _run_mocap_driver() -> None:
    import rclpy
    import rclpy.executors
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Odometry

    from quad_common.node_base import QOS_CONTROL

    rclpy.init()
    node = rclpy.create_node("vicon_driver")
    pub = node.create_publisher(PoseStamped, "vision/pose", QOS_CONTROL)
    out = PoseStamped()
    out.header.frame_id = "world"
    sent = [0]

    def on_truth(m) -> None:
        p, o = m.pose.pose.position, m.pose.pose.orientation
        p_w = R_MAP_WORLD.inv().apply(np.array([p.x, p.y, p.z]) - WORLD_T)
        q_w = (R_MAP_WORLD.inv() * Rotation.from_quat([o.x, o.y, o.z, o.w])).as_quat()
        out.header.stamp = m.header.stamp
        out.pose.position.x, out.pose.position.y, out.pose.position.z = map(float, p_w)
        (out.pose.orientation.x, out.pose.orientation.y, out.pose.orientation.z,
         out.pose.orientation.w) = map(float, q_w)
        pub.publish(out)
        sent[0] += 1
    node.create_subscription(Odometry, "ground_truth/odom", on_truth, QOS_CONTROL)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass
    print(f"sent {sent[0]} poses", flush=True)


def _t(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def _pose(p, o):
    return np.array([p.x, p.y, p.z]), Rotation.from_quat([o.x, o.y, o.z, o.w])


@pytest.mark.skipif(os.environ.get("QUAD_TF_FLIGHT") == "0", reason="QUAD_TF_FLIGHT=0")
def test_mocap_in_world_flies_the_circle_and_tf_is_in_the_bag(tmp_path, ros_env, capsys, monkeypatch):
    from quad_bringup import fly

    for k, v in ros_env.items():
        monkeypatch.setenv(k, v)
    mocap = {"mocap_frame": "world", "mocap_world_rpy_deg": [0.0, 0.0, WORLD_YAW_DEG],
             "mocap_world_xyz": WORLD_T.tolist()}
    overrides = {"simulator": {"vision_profile": "none"},          # the pose comes from the driver below
                 "position_observer": dict(mocap), "ahrs": dict(mocap)}
    out_dir = tmp_path / "run"
    with MocapDriver(dict(os.environ)) as drv:
        rc = fly.main(["--mission", "circle", "--speed", "1.0", "--no-plots", "--out", str(out_dir),
                       "--timeout", "400"], overrides=overrides)
    out = capsys.readouterr().out
    verdict = [ln for ln in out.splitlines() if ln.startswith("verdict: ")]
    assert rc == 0 and verdict and verdict[-1].startswith("verdict: FLOWN"), out[-3000:]
    assert drv.sent > 1000, drv.out[-2000:]            # 100 Hz through the flight
    s = json.loads((out_dir / "summary.json").read_text())
    assert s["rmse_m"] < 0.05, s["rmse_m"]            # as with the pose in map (VICON: about 1-2 cm)
    logs = out_dir / "logs"
    for node in ("position_observer", "ahrs"):
        text = (logs / f"{node}.log").read_text(errors="replace") if (logs / f"{node}.log").exists() else ""
        assert "wrong frame_id" not in text and "arrived, expected" not in text, text[-2000:]

    stats = check_bag(out_dir / "flight.mcap")
    print(f"tf flight: rmse {s['rmse_m'] * 100:.2f} cm, {drv.sent} poses sent; bag: {stats}")


def check_bag(path) -> dict:
    """The flight's /tf and /tf_static read back from its MCAP bag (assertions); returns what was compared.
    The bag holds what the fly process's recorder received, which under load is a fraction of every topic
    (measured: 4-10 % of the 1 kHz IMU, 40 % of the 100 Hz truth, ~85 % of /tf), so the comparisons pair
    each transform with the samples that are there."""
    from quad_bringup.recorder import read_bag

    tf, static, truth, odom = [], [], [], []
    for topic, m in read_bag(path, topics=["/tf", "/tf_static", "/ground_truth/odom", "/odom"]):
        if topic == "/tf":
            tf.extend(m.transforms)
        elif topic == "/tf_static":
            static.extend(m.transforms)
        elif topic == "/ground_truth/odom":
            truth.append(m)
        else:
            odom.append(m)
    # map -> world on /tf_static, as configured
    edges = {(ts.header.frame_id, ts.child_frame_id): ts.transform for ts in static}
    assert ("map", "world") in edges, sorted(edges)
    w = edges[("map", "world")]
    p_w, q_w = _pose(w.translation, w.rotation)
    np.testing.assert_allclose(p_w, WORLD_T, atol=1e-9)
    assert (q_w.inv() * R_MAP_WORLD).magnitude() < 1e-9

    # map -> base_link on /tf at tf_rate (50 Hz by default) through the flight: consecutive stamps 20 ms
    # apart (or a multiple, where the recorder missed one), never closer
    body = [ts for ts in tf if ts.header.frame_id == "map" and ts.child_frame_id == "base_link"]
    assert body and len(body) == len(tf), {(ts.header.frame_id, ts.child_frame_id) for ts in tf}
    t_tf = np.array([_t(ts.header.stamp) for ts in body])
    d = np.diff(t_tf)
    span = t_tf[-1] - t_tf[0]
    assert span > 15.0 and d.min() > 0.0199 and np.median(d) < 0.0211, (span, d.min(), np.median(d))
    assert len(body) > 0.5 * 50.0 * span, (len(body), span)

    # ... the estimate itself: the odom message of the same stamp is the same pose (the bag keeps every
    # 5th odom received, so only some stamps meet), one within 10 ms is within 1.5 cm
    t_od = np.array([_t(m.header.stamp) for m in odom])
    same = near = 0
    for ts in body:
        k = int(np.argmin(np.abs(t_od - _t(ts.header.stamp))))
        dt = abs(t_od[k] - _t(ts.header.stamp))
        p1, q1 = _pose(ts.transform.translation, ts.transform.rotation)
        p2, q2 = _pose(odom[k].pose.pose.position, odom[k].pose.pose.orientation)
        if dt < 1e-6:
            assert np.abs(p1 - p2).max() < 1e-6 and (q1.inv() * q2).magnitude() < 1e-6
            same += 1
        elif dt < 0.01:
            assert np.linalg.norm(p1 - p2) < 0.015, (dt, p1, p2)
            near += 1
    assert same >= 3 and same + near >= 50, (same, near, len(body))
    # ... and where the vehicle was: the simulator's truth (100 Hz) interpolated to the stamp between two
    # samples at most 25 ms apart, the attitude of the nearer one (at most 15 ms away)
    t_tr = np.array([_t(m.header.stamp) for m in truth])
    p_tr = np.array([_pose(m.pose.pose.position, m.pose.pose.orientation)[0] for m in truth])
    errs, angs = [], []
    for ts in body:
        t = _t(ts.header.stamp)
        k = int(np.searchsorted(t_tr, t))
        if k == 0 or k >= len(t_tr) or t_tr[k] - t_tr[k - 1] > 0.025:
            continue
        w = (t - t_tr[k - 1]) / (t_tr[k] - t_tr[k - 1])
        p1, q1 = _pose(ts.transform.translation, ts.transform.rotation)
        p2 = (1.0 - w) * p_tr[k - 1] + w * p_tr[k]
        n = k if w >= 0.5 else k - 1
        q2 = _pose(truth[n].pose.pose.position, truth[n].pose.pose.orientation)[1]
        errs.append(float(np.linalg.norm(p1 - p2)))
        angs.append(math.degrees((q1.inv() * q2).magnitude()))
    stats = {"tf": len(body), "tf_span_s": round(span, 2), "tf_eq_odom": same, "tf_near_odom": near,
             "vs_truth": len(errs)}
    assert len(errs) >= 100, stats
    alt = max(ts.transform.translation.z for ts in body)
    assert alt > 0.8, alt                                               # it flew
    stats.update(pos_err_median_cm=round(float(np.median(errs)) * 100, 2), pos_err_max_cm=round(max(errs) * 100, 2),
                 att_err_median_deg=round(float(np.median(angs)), 2), att_err_max_deg=round(max(angs), 2))
    assert np.median(errs) < 0.02 and max(errs) < 0.10, stats
    assert np.median(angs) < 1.0 and max(angs) < 5.0, stats
    return stats


if __name__ == "__main__" and "--mocap-driver" in sys.argv:
    _run_mocap_driver()
