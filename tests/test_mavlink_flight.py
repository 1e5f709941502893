"""The stack flies through the MAVLink path: take-off, hover, a 2 m/s circle, land, with the vehicle
being ``sim_vehicle`` behind ``mavlink_bridge``, in ``motors`` mode (the stack's rate_controller on the
ROS side, SET_ACTUATOR_CONTROL_TARGET) and in ``rates`` mode (SET_ATTITUDE_TARGET, the vehicle's own
rate loop); each tracks within 2x the RMSE of the direct topic path (the ``simulator`` node).

Both paths fly on true states (no estimator nodes): the simulator's ``truth_estimate`` for the direct
path, and the vehicle's LOCAL_POSITION_NED + ATTITUDE_QUATERNION (the truth, SIH-like) published by the
bridge on ``odom`` / ``imu/data`` for the MAVLink path. The stack runs on sim time: the simulator's
/clock on the direct path, the vehicle's clock published by the bridge (``time_source: vehicle``) on the
MAVLink path.

Clocks. The direct path is the stack's reference setup, lockstep. ``motors`` mode runs the 1 kHz rotor
loop through two MAVLink hops and three Python processes: in real time on 2 shared cores its round trip
is milliseconds with tails of tens of ms (``./quad bench mavlink``), which the rate loop (designed for one
sample of delay) does not survive (measured before: 1.78 m RMSE). So the vehicle runs in lockstep like the
simulator node (``sim_vehicle --lockstep``: it steps on only when the rotor command answering the IMU
sample one period back has arrived, never faster than real time; PX4 SITL does the same), with the 1 kHz
IMU of the direct path. ``rates`` mode is real time: only the position loop crosses the link, the vehicle's
own rate loop runs inside it, so this flight also carries the real transport latency.
``QUAD_MAVLINK_FLIGHT_CLOCK=realtime`` / ``lockstep`` forces one clock for both MAVLink flights (for
measurements); ``QUAD_MAVLINK_FLIGHT=0`` skips the test. The three flights take 1-2 minutes.
"""
import json
import math
import os
import time

import pytest

from quad_mavlink.link import free_udp_port

pytestmark = pytest.mark.skipif(os.environ.get("QUAD_MAVLINK_FLIGHT") == "0",
                                reason="QUAD_MAVLINK_FLIGHT=0: the three flights (1-2 min) are skipped")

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


def _prioritise(fl) -> None:
    """The scheduling priority the stack gives its nodes (stack.yaml ``nice``), applied so that it holds
    across sessions (autogroup, see quad_mavlink.testing.set_priority); the vehicle and the bridge are the
    sensor source and the 1 kHz path, like the simulator node (-10)."""
    from quad_mavlink.testing import set_priority

    for name, p in fl.stack.group.nodes.items():
        nice = -10 if name in ("vehicle", "mavlink_bridge") else int(getattr(p, "nice", 0) or 0)
        if nice and p.pid:
            set_priority(p.pid, nice)


def fly(path: str, mode: str, out, env, vehicle_clock: str = "lockstep", imu_decimation: int | None = None):
    """One flight; returns the mission-window summary (rmse_m, max_err_m, ...) and the vehicle's stats."""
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
            package="quad_mavlink", executable="mavlink_bridge", ready_topics=["imu/data_raw", "nav_state"],
            params={"url": f"udpout:127.0.0.1:{port}", "command_mode": mode, "odom_topic": "odom", "nav_state_topic": "nav_state", "nice": -10,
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
        # the direct path is the stack's reference setup (lockstep); the MAVLink path's clock is the vehicle's
        clock = "lockstep" if path == "direct" else "realtime"
        args = parse_args(["--mission", "circle", "--speed", "2.0", "--clock", clock, "--no-plots"])
        fl = Flight(args, out, env=env, record=False)
    finally:
        S.load_stack = orig
    stats = out / "vehicle_stats.json"
    if path == "mavlink":
        vargs = ["--link", f"udpin:127.0.0.1:{port}", "--gcs", "none", "--status-period", "0", "--nice", "-10",
                 "--stats-file", str(stats), "--stats-samples", "--set", "telemetry_rate=250", "--set", "setpoint_timeout=0.3"]
        if vehicle_clock == "lockstep":
            # like the direct path's lockstep: motors mode waits for the rotor command answering each 1 kHz IMU
            # sample (one sample of actuation delay); rates mode for the position loop (at most 10 ms behind)
            dec = imu_decimation or (1 if mode == "motors" else 2)
            # (lag 2 IMU periods - 1 step: two samples in flight, the answer to the older one needed to go on)
            vargs += ["--lockstep", "--lockstep-max-lag", f"{0.001 * (2 * dec - 1):.3f}" if mode == "motors" else "0.01",
                      "--set", f"imu_decimation={dec}"]
        else:
            # real time: 500 Hz HIGHRES_IMU (a 1 kHz real-time Python rate loop falls behind on 2 shared cores)
            vargs += ["--set", f"imu_decimation={imu_decimation or 2}"]
        fl.stack.group.start("vehicle", "quad_mavlink", "sim_vehicle", args=vargs)
    with fl:
        _prioritise(fl)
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
        s = fl.summary(t0, t1)
    s["vehicle"] = json.loads(stats.read_text()) if stats.exists() else {}
    return s


def vehicle_clock(mode: str) -> str:
    forced = os.environ.get("QUAD_MAVLINK_FLIGHT_CLOCK", "")
    if forced in ("realtime", "lockstep"):
        return forced
    return "lockstep" if mode == "motors" else "realtime"


def test_stack_flies_a_circle_through_mavlink_in_motors_and_rates_modes(tmp_path, ros_env):
    missing = _missing_nodes()
    if missing:
        pytest.skip(f"the stack's nodes are not installed yet: {missing}")
    res = {}
    for path, mode in (("direct", "motors"), ("mavlink", "motors"), ("mavlink", "rates")):
        clock = "lockstep" if path == "direct" else vehicle_clock(mode)
        w0 = time.monotonic()
        s = fly(path, mode, tmp_path / f"{path}_{mode}", ros_env, vehicle_clock=clock)
        res[(path, mode)] = s
        v = s.get("vehicle") or {}
        print(f"{path:8s} {mode:7s} {clock:8s} RMSE {s['rmse_m']:.4f} m, max {s['max_err_m']:.4f} m, "
              f"{s['samples']} samples, {time.monotonic() - w0:.0f} s wall, sim/wall {s['rtf']}"
              + (f"; vehicle: round trip p50 {v.get('roundtrip_p50_ms') or float('nan'):.1f} ms, "
                 f"overruns {v.get('overruns')}, lockstep waits {v.get('lockstep_waits')}, "
                 f"timeouts {v.get('lockstep_timeouts')}" if v else ""), flush=True)
        assert s["rmse_m"] is not None and math.isfinite(s["rmse_m"]) and not s["rotor_nan"]
        time.sleep(1.0)
    direct = res[("direct", "motors")]["rmse_m"]
    for key in (("mavlink", "motors"), ("mavlink", "rates")):
        assert res[key]["rmse_m"] <= 2.0 * direct + 0.01, (key, res[key]["rmse_m"], direct)
