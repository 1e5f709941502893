"""./quad bag info|play (quad_bringup.cli.bag) on a bag written by the project's recorder.

What drives what: the AHRS node (quad_estimation ahrs, use_sim_time, heading aiding off) is fed a synthetic
IMU stream (rest for its gyro calibration, then a coning motion) with /clock; quad_bringup.recorder records
its input imu/data_raw and its output imu/data, as ./quad fly does (no /clock in the bag, as in a flight
bag). A fresh AHRS node is then driven only by ``./quad bag play`` (its /clock synthesised from the header
stamps) and must reproduce the recorded output: the same stamps and the same attitude (within tolerances stated in the test: a loaded machine drops samples)."""
from __future__ import annotations

import math
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
PARAMS_FILE = ROOT / "config" / "hummingbird.yaml"
AHRS_NODE_PARAMS = {"heading_source": "none", "calibration_time": 0.3, "use_sim_time": True}
RATE_HZ = 100.0          # sample stamps (sim time)
WALL_HZ = 40.0           # samples per wall-clock second: a node on a loaded 2-core machine keeps up
SECONDS = 2.5


def _imu_samples():
    from sensor_msgs.msg import Imu

    from quad_common.msg_conv import imu_to_msg

    out = []
    for i in range(int(SECONDS * RATE_HZ)):
        t = 1.0 + i / RATE_HZ
        moving = t > 1.6
        gyro = np.array([0.4 * math.sin(2.0 * t), 0.3 * math.cos(1.5 * t), 0.5]) if moving else np.zeros(3)
        accel = np.array([0.2 * math.sin(t), -0.1, -9.81])
        m = Imu()
        imu_to_msg(m, t, gyro, accel)
        out.append((t, m))
    return out


def _wait_sub(probe, pub, timeout=30.0):
    assert probe.spin_until(lambda: pub.get_subscription_count() > 0, timeout), "the AHRS never subscribed"


def _wait_spinning(probe, timeout=30.0):
    """Until the AHRS answers a parameter request: its executor runs, so no sample waits in a full queue
    while the node is still starting (a lost first sample would shift its calibration window)."""
    from rcl_interfaces.srv import GetParameters

    cli = probe.node.create_client(GetParameters, "/ahrs/get_parameters")
    assert probe.spin_until(cli.service_is_ready, timeout), "the AHRS offers no parameter service"
    fut = cli.call_async(GetParameters.Request(names=["calibration_time"]))
    assert probe.spin_until(fut.done, timeout), "the AHRS does not answer"
    probe.node.destroy_client(cli)


def test_bag_play_reproduces_recorded_ahrs_output(tmp_path, group, probe, ros_env):
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import Imu

    from quad_bringup.recorder import McapRecorder

    bag = tmp_path / "run" / "flight.mcap"
    bag.parent.mkdir()
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    pub_imu = probe.node.create_publisher(Imu, "imu/data_raw", qos)
    pub_clock = probe.node.create_publisher(Clock, "clock", 10)

    # ---- 1. record a live AHRS
    group.start("ahrs", "quad_estimation", "ahrs", params_file=str(PARAMS_FILE), params=AHRS_NODE_PARAMS)
    _wait_sub(probe, pub_imu)
    _wait_spinning(probe)
    rec = McapRecorder(probe.node, bag, [{"topic": "imu/data_raw", "type": "sensor_msgs/msg/Imu"},
                                         {"topic": "imu/data", "type": "sensor_msgs/msg/Imu"}], qos=qos)
    probe.spin_until(lambda: probe.node.count_publishers("/imu/data") > 0, 10.0)
    probe.spin_for(0.5)
    samples = _imu_samples()
    t_next = time.monotonic()
    for t, m in samples:
        c = Clock()
        c.clock.sec, c.clock.nanosec = m.header.stamp.sec, m.header.stamp.nanosec
        pub_clock.publish(c)
        pub_imu.publish(m)
        t_next += 1.0 / WALL_HZ
        probe.spin_until(lambda: time.monotonic() >= t_next, 1.0, step=0.002)
    n_out = int(len(samples) * 0.3)
    probe.spin_until(lambda: rec.counts["/imu/data"] >= n_out and rec.counts["/imu/data_raw"] == len(samples), 10.0)
    probe.spin_for(1.0)
    rec.close()
    rec.unsubscribe("imu/data_raw", "imu/data")
    group.stop("ahrs")
    assert rec.counts["/imu/data_raw"] == len(samples)
    assert rec.counts["/imu/data"] >= n_out, rec.counts

    # ---- 2. bag info
    r = subprocess.run([sys.executable, "-m", "quad_bringup.cli.bag", "info", str(bag.parent)], env=ros_env,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    counts = dict(re.findall(r"Topic: (\S+)\s*\| Type: sensor_msgs/msg/Imu\s*\| Count: (\d+)", r.stdout))
    assert counts == {"/imu/data_raw": str(len(samples)), "/imu/data": str(rec.counts["/imu/data"])}, r.stdout
    dur = float(re.search(r"Duration:\s+([0-9.]+)s", r.stdout).group(1))
    assert 0.8 * len(samples) / WALL_HZ < dur < 5.0 * len(samples) / WALL_HZ

    # ---- 3. a fresh AHRS driven by bag play alone
    from quad_bringup.recorder import read_bag

    recorded = {(m.header.stamp.sec, m.header.stamp.nanosec): m for topic, m in read_bag(bag, ["/imu/data"])}
    replayed = {}

    def on_out(m):
        replayed[(m.header.stamp.sec, m.header.stamp.nanosec)] = m
    probe.node.destroy_publisher(pub_imu)
    probe.node.destroy_publisher(pub_clock)
    probe.node.create_subscription(Imu, "imu/data", on_out, qos)
    group.start("ahrs", "quad_estimation", "ahrs", params_file=str(PARAMS_FILE), params=AHRS_NODE_PARAMS)
    assert probe.spin_until(lambda: probe.node.count_subscribers("/imu/data_raw") > 0, 30.0)
    _wait_spinning(probe)
    play = subprocess.Popen([sys.executable, "-m", "quad_bringup.cli.bag", "play", str(bag), "--topics",
                             "/imu/data_raw", "--wait-for-subscribers", "10"], env=ros_env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        probe.spin_until(lambda: play.poll() is not None, 120.0)
        probe.spin_until(lambda: len(replayed) >= len(recorded), 5.0)
    finally:
        if play.poll() is None:
            play.kill()
        out, err = play.communicate(timeout=10)
    assert play.returncode == 0, err
    assert f"{len(samples)} messages" in err, err

    # every recorded output has a replayed one within one sample period, with the same attitude. On a loaded
    # machine a node drops samples from its 10-deep queue when it stalls (either run), so the two outputs can
    # sit on alternate samples and differ by the effect of the lost samples: tolerances, stated here
    def sec(k):
        return k[0] + k[1] * 1e-9
    rep = sorted(replayed)
    rep_t = np.array([sec(k) for k in rep])
    matched, worst = 0, 0.0
    for k, m in recorded.items():
        i = int(np.argmin(np.abs(rep_t - sec(k))))
        if abs(rep_t[i] - sec(k)) > 1.5 / RATE_HZ:
            continue
        matched += 1
        a, b = m.orientation, replayed[rep[i]].orientation
        worst = max(worst, 2.0 * math.acos(min(1.0, abs(a.x * b.x + a.y * b.y + a.z * b.z + a.w * b.w))))
    assert matched >= 0.8 * len(recorded), (matched, len(recorded), len(replayed))
    assert worst < 0.05, worst
    # and the output moved: the comparison is not of two constant attitudes
    ks = sorted(recorded)
    q0, q1 = recorded[ks[0]].orientation, recorded[ks[-1]].orientation
    swing = 2.0 * math.acos(min(1.0, abs(q0.x * q1.x + q0.y * q1.y + q0.z * q1.z + q0.w * q1.w)))
    assert swing > 0.3, swing
