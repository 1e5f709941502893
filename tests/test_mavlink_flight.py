"""The stack flies through the MAVLink path: take-off, hover, a 2 m/s circle, land, with the vehicle
being ``sim_vehicle`` behind ``mavlink_bridge``, in ``motors`` mode (the stack's rate_controller on the
ROS side, SET_ACTUATOR_CONTROL_TARGET) and in ``rates`` mode (SET_ATTITUDE_TARGET, the vehicle's own
rate loop); each tracks within 2x the RMSE of the direct topic path (the ``simulator`` node).

Both paths fly on true states (no estimator nodes yet): the simulator's ``truth_estimate`` for the
direct path, and the vehicle's LOCAL_POSITION_NED + ATTITUDE_QUATERNION (the truth, SIH-like) published
by the bridge on ``odom`` / ``imu/data`` for the MAVLink path. The stack runs on sim time: the
simulator's /clock on the direct path (lockstep, the stack's reference setup), the vehicle's clock
published by the bridge (``time_source: vehicle``) on the MAVLink path, which is real time
(sim_vehicle is wall-clock paced) and so also carries the real transport latency.

Three real-time flights take about two minutes: run with ``QUAD_MAVLINK_FLIGHT=1``.
"""
import math
import os
import time

import pytest

from quad_mavlink.link import free_udp_port

pytestmark = pytest.mark.skipif(os.environ.get("QUAD_MAVLINK_FLIGHT") != "1",
                                reason="three real-time flights (~2 min): set QUAD_MAVLINK_FLIGHT=1 to run them")

ESTIMATORS = ("ahrs", "position_observer", "ekf")


def _missing_nodes():
    from quad_bringup.process_group import resolve_executable

    missing = []
    for pkg, exe in (("quad_control", "rate_controller"), ("quad_control", "position_controller"),
                     ("quad_reference", "reference_model")):
        try:
            resolve_executable(pkg, exe)
        except FileNotFoundError:
            missing.append(f"{pkg}/{exe}")
    return missing


def fly(path: str, mode: str, out, env):
    """One flight; returns the mission-window summary (rmse_m, max_err_m, ...)."""
    from std_srvs.srv import SetBool

    from quad_bringup import missions
    from quad_bringup import stack as S
    from quad_bringup.fly import Flight, parse_args
    from quad_common import frames as F

    port = free_udp_port()
    orig = S.load_stack

    def load(opts):
        nodes = orig(opts)
        for k in ESTIMATORS:
            nodes.pop(k, None)
        if path == "direct":
            nodes["simulator"]["params"]["truth_estimate"] = True
            return nodes
        nodes.pop("simulator")
        if mode == "rates":
            nodes.pop("rate_controller")
        # a real-time link on shared cores delivers the estimate and the commands tens of ms late at times
        nodes["position_controller"]["params"]["estimate_timeout"] = 0.5
        if mode == "motors":
            nodes["rate_controller"]["params"]["supervisor.command_timeout"] = 0.3
        nodes["mavlink_bridge"] = dict(
            package="quad_mavlink", executable="mavlink_bridge", ready_topics=["imu/data_raw", "odom"],
            params={"url": f"udpout:127.0.0.1:{port}", "command_mode": mode, "odom_topic": "odom",
                    # the stack runs on sim time: the vehicle's clock is it (the bridge publishes /clock)
                    "time_source": "vehicle", "use_sim_time": True,
                    "odom_truth_topic": "ground_truth/odom", "attitude_topic": "imu/data",
                    "setpoint_timeout": 0.1,
                    # without a rate_controller the bridge owns 'arm' and 'armed' (the position controller's input)
                    "service_namespace": "/" if mode == "rates" else "mavlink",
                    "armed_topic": "armed" if mode == "rates" else "mavlink/armed"})
        return nodes

    S.load_stack = load
    try:
        # the direct path is the stack's reference setup (lockstep); sim_vehicle is real time
        clock = "lockstep" if path == "direct" else "realtime"
        args = parse_args(["--mission", "circle", "--speed", "2.0", "--clock", clock, "--no-plots"])
        fl = Flight(args, out, env=env, record=False)
    finally:
        S.load_stack = orig
    if path == "mavlink":
        fl.stack.group.start("vehicle", "quad_mavlink", "sim_vehicle",
                             args=["--link", f"udpin:127.0.0.1:{port}", "--gcs", "none", "--status-period", "0",
                                   "--set", "telemetry_rate=250", "--set", "setpoint_timeout=0.3",
                                   # 500 Hz HIGHRES_IMU: a 1 kHz real-time Python rate loop falls behind on 2 shared cores
                                   "--set", "imu_decimation=2"])
    with fl:
        if path == "mavlink" and mode == "motors":
            # the vehicle's own arming (COMMAND_LONG); the rate_controller's follows in takeoff()
            cli = fl.node.create_client(SetBool, "mavlink/arm")
            fl.spin_sim(30.0, wall_limit=60.0, until=lambda: fl.recorder.counts.get("/rotor_cmd", 0) > 200)
            assert fl.call(cli, SetBool.Request(data=True)).success
        if mode == "rates":
            # no rotor_cmd on ROS in rates mode: wait for the estimate and the inner-loop commands instead
            fl.spin_sim(60.0, wall_limit=90.0, until=lambda: fl.last_truth is not None and fl.last_odom is not None)
            fl.spin_sim(2.0)
            fl.recorder.counts["/rotor_cmd"] = fl.recorder.counts.get("/rotor_cmd", 0) + 11
        hover = fl.takeoff(1.0)
        traj = missions.make_trajectory("circle", F.enu_to_ned(hover), speed=2.0)
        t0, t1 = fl.fly_trajectory(traj)
        fl.land()
        fl.close()
        return fl.summary(t0, t1)


def test_stack_flies_a_circle_through_mavlink_in_motors_and_rates_modes(tmp_path, ros_env):
    missing = _missing_nodes()
    if missing:
        pytest.skip(f"the stack's nodes are not installed yet: {missing}")
    res = {}
    for path, mode in (("direct", "motors"), ("mavlink", "motors"), ("mavlink", "rates")):
        s = fly(path, mode, tmp_path / f"{path}_{mode}", ros_env)
        res[(path, mode)] = s
        print(f"{path:8s} {mode:7s} RMSE {s['rmse_m']:.4f} m, max {s['max_err_m']:.4f} m, "
              f"{s['samples']} samples", flush=True)
        assert s["rmse_m"] is not None and math.isfinite(s["rmse_m"]) and not s["rotor_nan"]
        time.sleep(1.0)
    direct = res[("direct", "motors")]["rmse_m"]
    for key in (("mavlink", "motors"), ("mavlink", "rates")):
        assert res[key]["rmse_m"] <= 2.0 * direct + 0.01, (key, res[key]["rmse_m"], direct)
