"""./quad replay (quad_bringup.replay): the recorded raw sensor samples through the navigation core again.

* In-process lockstep flight (quad_bringup.sim_loop): the replay of its samples, through an MCAP bag
  and back, reproduces the in-flight estimate to 1e-9 m / 1e-9 rad (same code, same inputs, same order).
* ``./quad fly`` runs (VICON, GPS; marked slow): the simulator's raw-sensor log holds every raw IMU
  sample, replay writes the MCAP, the plot and the summary, the estimator nodes' own counts of missed raw
  samples are reported, the no-override replay stays close to the recorded estimate when the nodes missed
  none (the nodes run the same cores in separate processes: which AHRS output and which observer
  acceleration reach the other node at a given raw sample is set by the transport), and an override
  (Table 8.2's gains instead of the VICON profile's sampled design) changes the result.
"""
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from quad_common.types import ImuSample


def _angle(qa, qb):
    d = np.abs(np.sum(np.asarray(qa) * np.asarray(qb), axis=1)).clip(0.0, 1.0)
    return 2.0 * np.arccos(d)


def test_lockstep_flight_replays_to_1e9(tmp_path):
    from quad_bringup import replay as R
    from quad_bringup.flight_stack import load_params
    from quad_bringup.sim_loop import fly

    samples, est = [], []

    def on_start(loop):
        nav = loop.stack.nav
        push = nav.push

        def recording_push(s):
            samples.append(s)
            push(s)
            if type(s) is ImuSample:
                e = nav.estimate()
                if e.valid:
                    n = e.nav
                    est.append((s.t, n.r.copy(), n.v.copy(), np.asarray(n.q, float).copy()))
        nav.push = recording_push

    # a short hover (2 s): arming at rest, take-off, hover and landing, every start-up rule of the cores
    res = fly("hover", "vicon", seed=3, altitude=1.0, laps=0.2, on_start=on_start)
    assert not res.metrics["crashed"]
    rec = R.Series.of(est)
    assert rec.t.size > 5000
    _, params = load_params("vicon", "b2", True, "hummingbird", seed=3)

    # straight from the samples
    rep = R.replay(samples, params, "vicon")
    c = R.compare(rep, rec)
    assert c["n"] == rec.t.size
    assert c["pos_max_m"] < 1e-9 and math.radians(c["att_max_deg"]) < 1e-9, c

    # through a bag, as ./quad replay reads a run: the bag carries the samples losslessly but for the stamps,
    # which a message holds in whole nanoseconds (the in-process flight's k * dt floats move by up to 4e-15 s,
    # enough for a start-up threshold at an exact multiple of dt to flip by one sample); the nodes of a
    # ./quad fly run see the stamps as the bag holds them
    from builtin_interfaces.msg import Time

    from quad_common.timeutil import fill_stamp, stamp_to_sec
    from quad_common.types import MagSample, VisionSample

    def ns(t):
        m = Time()
        fill_stamp(m, t)
        return stamp_to_sec(m)

    bag = tmp_path / "flight.mcap"
    R.write_samples(bag, samples, estimate=rec)
    got, rec2, _, counts = R.read_flight(bag)
    assert counts["/imu/data_raw"] == sum(type(s) is ImuSample for s in samples)
    assert R.imu_gaps(got)["missing"] == 0
    stamped = []
    for s in samples:
        if type(s) is ImuSample:
            stamped.append(ImuSample(ns(s.t), s.gyro, s.accel))
        elif type(s) is VisionSample:
            stamped.append(VisionSample(ns(s.t_capture), ns(s.t_capture), s.r, s.yaw))
        elif type(s) is MagSample:
            stamped.append(MagSample(ns(s.t), s.field_b))
    c2 = R.compare(R.replay(got, params, "vicon"), R.replay(stamped, params, "vicon"))
    assert c2["n"] >= rec.t.size - 2, c2
    assert c2["pos_max_m"] < 1e-9 and math.radians(c2["att_max_deg"]) < 1e-9, c2


def test_raw_sensor_log_is_the_replay_input(tmp_path):
    """The simulator node's raw-sensor log (quad_common.mcap_log.McapLog, written where the samples are
    published) is what replay feeds the navigation core when the run folder has one: every sample, while
    the bag of a subscriber in another process may have missed some; the estimator nodes' own counts of
    received / missed raw IMU samples come from the bag's /diagnostics."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import Imu

    from quad_bringup import replay as R
    from quad_common import msg_conv as C
    from quad_common.mcap_log import McapLog
    from quad_sim.simulator_node import RAW_LOG_TYPES

    n = 2000
    raw = McapLog(tmp_path / R.RAW_LOG, RAW_LOG_TYPES)
    bag = McapLog(tmp_path / "flight.mcap", {"/imu/data_raw": "sensor_msgs/msg/Imu", "/odom": "nav_msgs/msg/Odometry",
                                             "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray"})
    m, o = Imu(), Odometry()
    for k in range(n):
        t = 1.0 + k * 0.001
        C.imu_to_msg(m, t, (0.01, 0.0, 0.0), (0.0, 0.0, -9.81))
        raw.write("/imu/data_raw", m, int(t * 1e9))           # the message is reused right after: serialised here
        if k % 10:                                             # the subscriber's bag misses every 10th sample
            bag.write("/imu/data_raw", m, int(t * 1e9))
        if k % 5 == 0:
            C.odom_to_msg(o, t, np.zeros(3), np.zeros(3), (1.0, 0.0, 0.0, 0.0), np.zeros(3))
            bag.write("/odom", o, int(t * 1e9) + 1)
    d = DiagnosticArray()
    st = DiagnosticStatus(name="/position_observer")
    st.values = [KeyValue(key="imu_received", value="1990"), KeyValue(key="imu_missing", value="10"),
                 KeyValue(key="imu_gaps", value="3")]
    d.status = [st, DiagnosticStatus(name="/rate_controller")]
    bag.write("/diagnostics", d, int(3.5e9))
    raw.close()
    bag.close()
    assert raw.counts["/imu/data_raw"] == n

    samples, est, _, counts = R.read_flight(tmp_path / "flight.mcap", tmp_path / R.RAW_LOG)
    assert counts["/imu/data_raw"] == n and est.t.size == n // 5
    assert [s.t for s in samples] == sorted(s.t for s in samples)
    assert R.imu_gaps(samples)["missing"] == 0
    bag_only = R.read_flight(tmp_path / "flight.mcap")[0]
    assert R.imu_gaps(bag_only)["missing"] == n // 10 - 1
    assert R.node_imu_counts(tmp_path / "flight.mcap") == {
        "position_observer": {"imu_received": 1990, "imu_missing": 10, "imu_gaps": 3}}


def test_imu_gaps_count_missing_samples():
    from quad_bringup.replay import imu_gaps
    z = np.zeros(3)
    t = [k * 0.001 for k in range(100) if k not in (10, 11, 50)]
    g = imu_gaps([ImuSample(x, z, z) for x in t])
    assert g["missing"] == 3 and g["gaps"] == 2 and g["nominal_dt_s"] == pytest.approx(0.001)


def test_set_parses_nested_values():
    from quad_bringup.replay import _parse_set
    assert _parse_set(["position_observer.observer.gains=table", "ahrs.publish_every=1"]) == {
        "position_observer": {"observer.gains": "table"}, "ahrs": {"publish_every": 1}}
    with pytest.raises(ValueError):
        _parse_set(["gains=table"])


def _quad_fly(root, out, sensors, env, mission, clock="lockstep"):
    cmd = [str(root / "quad"), "fly", "--mission", mission, "--sensors", sensors, "--out", str(out),
           "--no-plots", "--laps", "1", "--timeout", "900", "--clock", clock]
    r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=1000)
    from quad_bringup.verdict import EXIT_ABORTED, EXIT_FLOWN
    # a real-time flight on a loaded machine may end in the supervisor's fall-back (stale commands): it is
    # still a recorded flight with estimates, which is what the replay needs
    ok = (EXIT_FLOWN, EXIT_ABORTED) if clock == "realtime" else (EXIT_FLOWN,)
    assert r.returncode in ok, r.stdout[-3000:] + r.stderr[-3000:]
    assert (out / "flight.mcap").exists()


@pytest.mark.slow
@pytest.mark.parametrize("sensors,clock", [("vicon", "lockstep"), ("gps", "lockstep"), ("vicon", "realtime")])
def test_quad_fly_run_replays(tmp_path, ros_env, sensors, clock):
    from pathlib import Path

    from quad_bringup import replay as R

    root = Path(__file__).resolve().parents[1]
    run = tmp_path / "run"
    _quad_fly(root, run, sensors, ros_env, "circle" if sensors == "vicon" else "hover", clock)
    r = subprocess.run([str(root / "quad"), "replay", str(run)], env=ros_env, capture_output=True, text=True,
                       timeout=900)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    out = run / "replay"
    s = json.loads((out / "replay_summary.json").read_text())
    assert (out / "replay.mcap").exists() and (out / "replay_position.png").exists()
    print(json.dumps({k: s[k] for k in ("raw_source", "imu_gaps", "node_imu", "counts", "vs_recorded", "vs_truth",
                                        "recorded_vs_truth")}))
    # the simulator's raw-sensor log holds every raw IMU sample (written where they are published)
    g = s["imu_gaps"]
    assert s["raw_source"].endswith(R.RAW_LOG) and (run / R.RAW_LOG).exists()
    assert g["imu"] == s["counts"]["/imu/data_raw"] and g["missing"] == 0, g
    # the estimator nodes' own counts of received / missed raw IMU samples (their /diagnostics in the bag)
    nodes = s["node_imu"]
    est_node = "position_observer" if sensors == "vicon" else "ekf"
    assert est_node in nodes and nodes[est_node]["imu_received"] > 0, nodes
    rep = R.read_flight(out / "replay.mcap")[2]          # nothing raw in it: the replayed estimate only
    assert rep.t.size == 0
    if sensors == "vicon":
        # an override changes the replayed estimate (both replays see the same recorded samples)
        t82 = R.run(run, overrides={"position_observer": {"observer.gains": "table"}}, out=tmp_path / "t82",
                    plots=False)
        a, b = t82["vs_recorded"], s["vs_recorded"]
        assert a["n"] == b["n"] and abs(a["pos_rmse_m"] - b["pos_rmse_m"]) > 1e-6, (a, b)
    missed = sum(n.get("imu_missing", 0) for n in nodes.values())
    if missed:
        pytest.skip(f"the estimator nodes missed raw IMU samples ({nodes}; a starved process on a loaded machine): "
                    "their estimate is that of fewer samples than the replay's, no reproduction bound")
    vr = s["vs_recorded"]
    assert vr["n"] > 10
    # same cores, same inputs; the cross-process order of the AHRS output / observer acceleration only
    assert vr["pos_rmse_m"] < 0.01 and vr["att_rmse_deg"] < 0.5, vr
