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
import threading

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
    VICON's rate in Table 8.1, every ``decimation``-th sample, with its stamp) in the driver's own frame
    ``world``, on ``vision/pose``."""

    def __init__(self, decimation: int = 1):
        import rclpy
        from geometry_msgs.msg import PoseStamped
        from nav_msgs.msg import Odometry
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        from quad_common.node_base import QOS_CONTROL

        self.decimation, self.n, self.sent = decimation, 0, 0
        self.ctx = Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node("vicon_driver", context=self.ctx)
        self.pub = self.node.create_publisher(PoseStamped, "vision/pose", QOS_CONTROL)
        self.node.create_subscription(Odometry, "ground_truth/odom", self._on_truth, QOS_CONTROL)
        self.msg = PoseStamped()
        self.msg.header.frame_id = "world"
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._spin, daemon=True)

    def _on_truth(self, m) -> None:
        self.n += 1
        if self.n % self.decimation:
            return
        p, o = m.pose.pose.position, m.pose.pose.orientation
        p_w = R_MAP_WORLD.inv().apply(np.array([p.x, p.y, p.z]) - WORLD_T)
        q_w = (R_MAP_WORLD.inv() * Rotation.from_quat([o.x, o.y, o.z, o.w])).as_quat()
        out = self.msg
        out.header.stamp = m.header.stamp
        out.pose.position.x, out.pose.position.y, out.pose.position.z = map(float, p_w)
        (out.pose.orientation.x, out.pose.orientation.y, out.pose.orientation.z,
         out.pose.orientation.w) = map(float, q_w)
        self.pub.publish(out)
        self.sent += 1

    def _spin(self) -> None:
        while not self._stop.is_set():
            self.ex.spin_once(timeout_sec=0.05)

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        import rclpy

        self._stop.set()
        self.thread.join(10.0)
        self.ex.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.ctx)


def _t(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def _pose(p, o):
    return np.array([p.x, p.y, p.z]), Rotation.from_quat([o.x, o.y, o.z, o.w])


@pytest.mark.skipif(__import__("os").environ.get("QUAD_TF_FLIGHT") == "0", reason="QUAD_TF_FLIGHT=0")
def test_mocap_in_world_flies_the_circle_and_tf_is_in_the_bag(tmp_path, ros_env, capsys, monkeypatch):
    from quad_bringup import fly
    from quad_bringup.recorder import read_bag

    for k, v in ros_env.items():
        monkeypatch.setenv(k, v)
    mocap = {"mocap_frame": "world", "mocap_world_rpy_deg": [0.0, 0.0, WORLD_YAW_DEG],
             "mocap_world_xyz": WORLD_T.tolist()}
    overrides = {"simulator": {"vision_profile": "none"},          # the pose comes from the driver below
                 "position_observer": dict(mocap), "ahrs": dict(mocap)}
    out_dir = tmp_path / "run"
    with MocapDriver() as drv:
        rc = fly.main(["--mission", "circle", "--speed", "1.0", "--no-plots", "--out", str(out_dir),
                       "--timeout", "400"], overrides=overrides)
    out = capsys.readouterr().out
    verdict = [ln for ln in out.splitlines() if ln.startswith("verdict: ")]
    assert rc == 0 and verdict and verdict[-1].startswith("verdict: FLOWN"), out[-3000:]
    assert drv.sent > 1000, drv.sent                  # 100 Hz through the flight
    s = json.loads((out_dir / "summary.json").read_text())
    assert s["rmse_m"] < 0.05, s["rmse_m"]            # as with the pose in map (VICON: about 1-2 cm)
    logs = out_dir / "logs"
    for node in ("position_observer", "ahrs"):
        text = (logs / f"{node}.log").read_text(errors="replace") if (logs / f"{node}.log").exists() else ""
        assert "wrong frame_id" not in text and "arrived, expected" not in text, text[-2000:]

    # ---- the bag ------------------------------------------------------------------------------------
    tf, static, truth, odom = [], [], [], []
    for topic, m in read_bag(out_dir / "flight.mcap", topics=["/tf", "/tf_static", "/ground_truth/odom", "/odom"]):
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

    # map -> base_link on /tf at tf_rate (50 Hz by default) through the flight
    body = [ts for ts in tf if ts.header.frame_id == "map" and ts.child_frame_id == "base_link"]
    assert body and len(body) == len(tf), {(ts.header.frame_id, ts.child_frame_id) for ts in tf}
    t_tf = np.array([_t(ts.header.stamp) for ts in body])
    assert np.all(np.diff(t_tf) > 0.0)
    span = t_tf[-1] - t_tf[0]
    assert span > 15.0 and 30.0 < len(body) / span <= 50.5, (len(body), span)

    # ... the estimate itself: the odom message of the same stamp is the same pose (the bag keeps every
    # 5th odom, so only some stamps meet), the nearest one within 10 ms is within a centimetre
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
    assert same >= 3 and same + near > 0.5 * len(body), (same, near, len(body))
    # ... and where the vehicle was (the simulator's truth, 100 Hz, interpolated to the stamp; the attitude
    # of the nearest sample, at most 5 ms away): centimetres, a degree
    t_tr = np.array([_t(m.header.stamp) for m in truth])
    p_tr = np.array([_pose(m.pose.pose.position, m.pose.pose.orientation)[0] for m in truth])
    errs, angs = [], []
    for ts in body:
        t = _t(ts.header.stamp)
        k = int(np.argmin(np.abs(t_tr - t)))
        if t_tr[0] <= t <= t_tr[-1] and abs(t_tr[k] - t) <= 5e-3:
            p1, q1 = _pose(ts.transform.translation, ts.transform.rotation)
            p2 = np.array([np.interp(t, t_tr, p_tr[:, i]) for i in range(3)])
            q2 = _pose(truth[k].pose.pose.position, truth[k].pose.pose.orientation)[1]
            errs.append(float(np.linalg.norm(p1 - p2)))
            angs.append(math.degrees((q1.inv() * q2).magnitude()))
    print(f"tf vs truth: {len(errs)} of {len(body)} compared, position median {np.median(errs) * 100:.2f} cm, "
          f"max {max(errs) * 100:.2f} cm; attitude median {np.median(angs):.2f} deg, max {max(angs):.2f} deg; "
          f"{same} tf == odom; rmse {s['rmse_m'] * 100:.2f} cm; {drv.sent} poses sent")
    assert len(errs) > 0.8 * len(body), (len(errs), len(body))
    alt = max(ts.transform.translation.z for ts in body)
    assert alt > 0.8, alt                                               # it flew
    assert np.median(errs) < 0.02 and max(errs) < 0.10, (np.median(errs), max(errs))
    assert np.median(angs) < 1.0 and max(angs) < 5.0, (np.median(angs), max(angs))
