"""The simulated vehicle's autopilot core, stepped as fast as possible (no sockets, no wall clock)."""
import math

import numpy as np
import pytest

from quad_common.rotations import G0, euler_from_quat, quat_from_euler
from quad_common.vehicle import VehicleParams
from quad_mavlink import mav
from quad_mavlink.mav import mavlink as ML
from quad_mavlink.vehicle_core import VehicleCore

VP = VehicleParams()
HOVER_N = float(VP.rotor_speed_for_force(VP.hover_thrust / 4.0))


def core(**kw):
    return VehicleCore(VP, {}, kw, seed=1)


def cmd(command, p1=0.0, p2=0.0, p3=0.0):
    return ML.MAVLink_command_long_message(1, 1, command, 0, p1, p2, p3, 0, 0, 0, 0)


def acks(out):
    return [(m.command, m.result) for _, m in out if m.get_type() == "COMMAND_ACK"]


def motors(c, n):
    return ML.MAVLink_set_actuator_control_target_message(int(c.t * 1e6), 0, 1, 1, list(n) + [0.0] * 4)


def rates(c, thrust_n, w=(0.0, 0.0, 0.0), thrust_norm=None):
    thr = thrust_n / VP.thrust_max if thrust_norm is None else thrust_norm
    return ML.MAVLink_set_attitude_target_message(int(c.t * 1e3), 1, 1, 128, [1, 0, 0, 0], *w, thr)


def attitude(c, q, thrust_n):
    return ML.MAVLink_set_attitude_target_message(int(c.t * 1e3), 1, 1, 7, [float(x) for x in q], 0, 0, 0,
                                                  thrust_n / VP.thrust_max)


def run(c, seconds, feed=None, every=0.01):
    out = []
    nxt = c.t
    for _ in range(int(round(seconds / c.dt))):
        if feed is not None and c.t >= nxt - 1e-9:
            nxt = c.t + every
            out += c.handle(feed(c))
        out += c.step()
    return out


def test_streams_come_from_the_sensor_models():
    c = core()
    out = run(c, 1.0)
    by = {}
    for dest, m in out:
        by.setdefault((dest, m.get_type()), []).append(m)
    imu = by[("link", "HIGHRES_IMU")]
    assert 990 <= len(imu) <= 1001
    assert np.mean([m.zacc for m in imu]) == pytest.approx(-9.81, abs=0.3)     # FRD specific force at rest
    assert 45 <= sum(1 for m in imu if m.fields_updated & 0x1C0 == 0x1C0) <= 51   # 50 Hz magnetometer
    assert 45 <= len(by[("all", "SCALED_PRESSURE")]) <= 51
    p = np.mean([m.press_abs for m in by[("all", "SCALED_PRESSURE")]]) * 100.0
    assert 94000 < p < 97500                                                      # ~480 m altitude
    assert 95 <= len(by[("link", "ATTITUDE_QUATERNION")]) <= 101
    assert 18 <= len(by[("gcs", "ATTITUDE")]) <= 21
    assert len(by[("all", "HEARTBEAT")]) >= 1 and len(by[("link", "ATT_POS_MOCAP")]) >= 90
    assert all(m.time_usec % 1000 == 0 for m in imu)


def test_arming_needs_a_setpoint_stream_and_motors_mode_flies():
    c = core()
    assert acks(c.handle(cmd(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1.0))) == [(400, mav.MAV_RESULT_DENIED)]
    n = float(VP.rotor_speed_for_force(1.2 * VP.hover_thrust / 4.0))
    run(c, 0.05, feed=lambda c: motors(c, [n] * 4))
    assert acks(c.handle(cmd(400, 1.0))) == [(400, mav.MAV_RESULT_ACCEPTED)] and c.armed
    run(c, 1.5, feed=lambda c: motors(c, [n] * 4))
    st = c.sim.state
    assert st.r[2] < -0.3 and c.state_name == "ARMED"
    assert c.counts["setpoints_motors"] >= 150


def _climb_rates(c, seconds=1.5, factor=1.15):
    run(c, 0.05, feed=lambda c: rates(c, factor * VP.hover_thrust))
    assert acks(c.handle(cmd(400, 1.0)))[0][1] == mav.MAV_RESULT_ACCEPTED
    run(c, seconds, feed=lambda c: rates(c, factor * VP.hover_thrust))


def test_rates_mode_then_setpoint_loss_fails_safe_hover_descend_disarm():
    c = core(setpoint_timeout=0.2, failsafe_hover_s=1.0)
    _climb_rates(c)
    st = c.sim.state
    assert st.r[2] < -0.3
    tilt = math.degrees(max(abs(a) for a in euler_from_quat(st.q)[:2]))
    assert tilt < 5.0, "the project's rate loop holds zero rates"
    alt0 = -st.r[2]
    run(c, 0.3)
    assert c.state_name == "FALLBACK_HOVER"
    run(c, 0.6)
    assert abs(c.sim.state.v[2]) < 0.4, "the failsafe hover stops the climb (from ~2 m/s)"
    assert abs(-c.sim.state.r[2] - alt0) < 1.5          # it was climbing at ~2 m/s
    run(c, 0.3)
    assert c.state_name == "DESCENT"
    for _ in range(30):
        run(c, 0.5)
        if c.state_name == "DISARMED":
            break
    assert c.state_name == "DISARMED" and c.sim.state.on_ground
    texts = " ".join(t for _, t in c.events)
    assert "failsafe" in texts and "disarmed" in texts
    assert c.counts["failsafe_events"] == 1


def test_setpoints_resuming_during_the_hover_recover():
    c = core(setpoint_timeout=0.1, failsafe_hover_s=2.0)
    _climb_rates(c, 1.0)
    run(c, 0.3)
    assert c.state_name == "FALLBACK_HOVER"
    run(c, 0.2, feed=lambda c: rates(c, VP.hover_thrust))
    assert c.state_name == "ARMED"


def test_attitude_mode_tracks_a_roll_command():
    c = core()
    _climb_rates(c, 1.0, factor=1.1)
    q = quat_from_euler(math.radians(10.0), 0.0, 0.0)
    run(c, 1.5, feed=lambda c: attitude(c, q, VP.hover_thrust / math.cos(math.radians(10.0))))
    phi = math.degrees(euler_from_quat(c.sim.state.q)[0])
    assert phi == pytest.approx(10.0, abs=2.0)
    assert c.counts["setpoints_attitude"] >= 100


def test_bad_setpoints_are_rejected_and_counted():
    c = core()
    nan = float("nan")
    for m in (rates(c, 0.0, thrust_norm=nan), rates(c, 0.0, w=(nan, 0.0, 0.0)), rates(c, 0.0, thrust_norm=1.5),
              motors(c, [0.5, nan, 0.5, 0.5]), motors(c, [0.5, 2.0, 0.5, 0.5]),
              ML.MAVLink_set_attitude_target_message(0, 1, 1, 7, [nan, 0, 0, 0], 0, 0, 0, 0.5)):
        c.handle(m)
    assert c.counts["setpoints_rejected"] == 6
    assert c._t_sp == -math.inf, "no rejected setpoint refreshes the setpoint timeout"
    c.handle(ML.MAVLink_set_actuator_control_target_message(0, 0, 7, 1, [0.5] * 8))    # other system
    assert c.counts["other_target"] == 1


def test_mode_commands_and_land_ignores_setpoints():
    c = core()
    out = c.handle(cmd(mav.MAV_CMD_DO_SET_MODE, 1.0, 2.0))
    assert acks(out) == [(176, mav.MAV_RESULT_ACCEPTED)] and c.mode == "LAND"
    hb = c.heartbeat()
    assert hb.custom_mode == 2 and hb.autopilot == mav.MAV_AUTOPILOT_GENERIC
    c.handle(rates(c, VP.hover_thrust))
    assert c.counts["setpoints_ignored_mode"] == 1
    assert acks(c.handle(cmd(176, 1.0, 99.0))) == [(176, mav.MAV_RESULT_DENIED)]
    c.handle(ML.MAVLink_set_mode_message(1, 1, 1))
    assert c.mode == "OFFBOARD"
    assert acks(c.handle(cmd(mav.MAV_CMD_NAV_LAND))) == [(21, mav.MAV_RESULT_ACCEPTED)] and c.mode == "LAND"
    assert acks(c.handle(cmd(31000))) == [(31000, mav.MAV_RESULT_UNSUPPORTED)]


def test_disarm_in_the_air_needs_force():
    c = core()
    _climb_rates(c, 1.0)
    assert acks(c.handle(cmd(400, 0.0))) == [(400, mav.MAV_RESULT_DENIED)] and c.armed
    assert acks(c.handle(cmd(400, 0.0, 21196.0))) == [(400, mav.MAV_RESULT_ACCEPTED)] and not c.armed


def _types(out, dest="link"):
    d = {}
    for de, m in out:
        if de in (dest, "all"):
            d[m.get_type()] = d.get(m.get_type(), 0) + 1
    return d


def _interval(msg: str, hz: float):
    return cmd(ML.MAV_CMD_SET_MESSAGE_INTERVAL, float(getattr(ML, f"MAVLINK_MSG_ID_{msg}")), 1e6 / hz)


def test_px4_emulation_offboard_needs_a_stream_and_streams_follow_requests():
    c = core(autopilot="px4")
    hb = c.heartbeat()
    assert hb.autopilot == mav.MAV_AUTOPILOT_PX4 and c.mode == "AUTO.LOITER"
    c.handle(motors(c, [0.5] * 4))
    assert c.counts["setpoints_unsupported"] == 1 and c.counts["setpoints_motors"] == 0
    assert acks(c.handle(cmd(176, 1.0, 6.0, 0.0))) == [(176, mav.MAV_RESULT_DENIED)]      # no setpoint stream
    n = _types(run(c, 1.0))
    assert 45 <= n["HIGHRES_IMU"] <= 51 and 45 <= n["ATTITUDE_QUATERNION"] <= 51 and n.get("ESTIMATOR_STATUS", 0) >= 4
    assert acks(c.handle(_interval("HIGHRES_IMU", 250.0))) == [(511, mav.MAV_RESULT_ACCEPTED)]
    assert 240 <= _types(run(c, 1.0))["HIGHRES_IMU"] <= 251
    thr = 0.5 * 1.0                                           # MPC_THR_HOVER-relative: weight / hover throttle
    run(c, 0.1, feed=lambda c: rates(c, 0.0, thrust_norm=thr))
    assert acks(c.handle(cmd(176, 1.0, 6.0, 0.0))) == [(176, mav.MAV_RESULT_ACCEPTED)] and c.mode == "OFFBOARD"
    assert acks(c.handle(cmd(176, 1.0, 4.0, 6.0)))[0][1] == mav.MAV_RESULT_ACCEPTED and c.mode == "AUTO.LAND"
    off = core(autopilot="px4", streams="on_request")
    assert "HIGHRES_IMU" not in _types(run(off, 0.5))


def test_px4_thrust_is_relative_to_the_hover_throttle_and_offboard_loss_leaves_offboard():
    c = core(autopilot="px4", hover_throttle=0.4, setpoint_timeout=0.3, failsafe_hover_s=0.5)
    assert c.handle(ML.MAVLink_param_request_read_message(1, 1, b"MPC_THR_HOVER", -1))[0][1].param_value == \
        pytest.approx(0.4)
    run(c, 0.1, feed=lambda c: rates(c, 0.0, thrust_norm=0.4))
    c.handle(cmd(176, 1.0, 6.0, 0.0))
    run(c, 0.05, feed=lambda c: rates(c, 0.0, thrust_norm=0.4))
    assert acks(c.handle(cmd(400, 1.0)))[0][1] == mav.MAV_RESULT_ACCEPTED
    run(c, 2.0, feed=lambda c: rates(c, 0.0, thrust_norm=0.4 * 1.1))
    assert c.sim.state.r[2] < -0.2, "10 % above the hover throttle climbs"
    run(c, 0.6)
    assert c.mode == "AUTO.LOITER" and c.counts["failsafe_events"] == 1


def test_ardupilot_emulation_streams_nothing_until_asked_in_its_units():
    a = core(autopilot="ardupilot", guid_options=8)
    assert a.heartbeat().custom_mode == 0 and a.mode == "STABILIZE"
    assert set(_types(run(a, 0.5))) <= {"HEARTBEAT", "STATUSTEXT"}
    assert acks(a.handle(_interval("HIGHRES_IMU", 100.0))) == [(511, mav.MAV_RESULT_DENIED)]
    assert acks(a.handle(_interval("SCALED_IMU", 100.0))) == [(511, mav.MAV_RESULT_ACCEPTED)]
    imu = [m for d, m in run(a, 1.0) if m.get_type() == "SCALED_IMU"]
    assert 95 <= len(imu) <= 101
    assert np.mean([m.zacc for m in imu]) == pytest.approx(-1000.0, abs=30.0)          # mG at rest
    out = a.handle(ML.MAVLink_param_request_read_message(1, 1, b"GUID_OPTIONS", -1))
    assert [(m.param_id, m.param_value) for _, m in out] == [("GUID_OPTIONS", 8.0)]
    h = a.handle(ML.MAVLink_param_request_read_message(1, 1, b"MOT_THST_HOVER", -1))[0][1].param_value
    assert h == pytest.approx(VP.mass * G0 / VP.thrust_max, rel=1e-3)
    a.handle(ML.MAVLink_param_set_message(1, 1, b"GUID_OPTIONS", 0.0, 6))
    assert a.params["GUID_OPTIONS"] == 0.0
    old = core(autopilot="ardupilot", message_interval_cmd=False, withhold="ATTITUDE_QUATERNION")
    assert acks(old.handle(_interval("SCALED_IMU", 50.0))) == [(511, mav.MAV_RESULT_UNSUPPORTED)]
    old.handle(ML.MAVLink_request_data_stream_message(1, 1, 1, 50, 1))          # RAW_SENSORS
    old.handle(ML.MAVLink_request_data_stream_message(1, 1, 10, 50, 1))         # EXTRA1
    n = _types(run(old, 1.0))
    assert n["SCALED_IMU"] >= 45 and n["ATTITUDE"] >= 45 and "ATTITUDE_QUATERNION" not in n


def test_ardupilot_refuses_disarm_while_thrust_is_commanded_and_land_disarms():
    a = core(autopilot="ardupilot", guid_options=8)
    hover = a.params["MOT_THST_HOVER"]
    a.handle(cmd(176, 1.0, 4.0))                                               # GUIDED
    run(a, 0.05, feed=lambda c: rates(c, 0.0, thrust_norm=0.9 * hover))
    assert acks(a.handle(cmd(400, 1.0)))[0][1] == mav.MAV_RESULT_ACCEPTED
    run(a, 0.5, feed=lambda c: rates(c, 0.0, thrust_norm=0.9 * hover))          # on the ground, thrust on
    assert acks(a.handle(cmd(400, 0.0))) == [(400, mav.MAV_RESULT_FAILED)] and a.armed
    a.handle(cmd(176, 1.0, 9.0))                                               # LAND
    run(a, 3.0, feed=lambda c: rates(c, 0.0, thrust_norm=0.9 * hover))
    assert not a.armed and a.mode == "LAND"
    # in the air: LAND descends, touches down and disarms
    b = core(autopilot="ardupilot", guid_options=8)
    b.handle(cmd(176, 1.0, 4.0))
    hv = b.params["MOT_THST_HOVER"]
    run(b, 0.05, feed=lambda c: rates(c, 0.0, thrust_norm=1.15 * hv))
    b.handle(cmd(400, 1.0))
    run(b, 1.5, feed=lambda c: rates(c, 0.0, thrust_norm=1.15 * hv))
    assert b.sim.state.r[2] < -0.3
    b.handle(cmd(176, 1.0, 9.0))
    run(b, 8.0, feed=lambda c: rates(c, 0.0, thrust_norm=1.15 * hv))
    assert not b.armed and b.sim.state.r[2] > -0.05


def test_ardupilot_without_guid_options_thrust_reads_a_climb_rate():
    a = core(autopilot="ardupilot", guid_options=0)
    a.handle(cmd(176, 1.0, 4.0))
    run(a, 0.05, feed=lambda c: rates(c, 0.0, thrust_norm=0.8))
    a.handle(cmd(400, 1.0))
    run(a, 1.5, feed=lambda c: rates(c, 0.0, thrust_norm=0.8))     # 0.8 = climb at 1.5 m/s
    assert -a.sim.state.v[2] == pytest.approx(1.5, abs=0.3)
    run(a, 1.5, feed=lambda c: rates(c, 0.0, thrust_norm=0.5))     # 0.5 = hold altitude
    assert abs(a.sim.state.v[2]) < 0.2


def test_timesync_is_answered():
    c = core()
    out = c.handle(ML.MAVLink_timesync_message(0, 123456), now_ns=5_000_000_000)
    (dest, m), = out
    assert dest == "reply" and (m.tc1, m.ts1) == (5_000_000_000, 123456)
    assert c.handle(ML.MAVLink_timesync_message(7, 123456)) == []


def test_sim_vehicle_understands_ros_style_arguments():
    from quad_mavlink.sim_vehicle import build_parser, ros_args_to_cli

    cli = ros_args_to_cli(["-r", "__node:=vehicle", "--params-file", "/x/hummingbird.yaml", "-p",
                           "link:=udpin:127.0.0.1:5000", "-p", "gps_enabled:=true", "-p", "set.autopilot:=px4",
                           "-p", "setpoint_timeout:=0.4", "-p", "use_sim_time:=false"])
    a = build_parser().parse_args(cli)
    assert a.vehicle == "/x/hummingbird.yaml" and a.link == "udpin:127.0.0.1:5000"
    assert a.sim == ["gps_enabled=true"] and a.set == ["autopilot=px4", "setpoint_timeout=0.4"]


def test_sim_vehicle_lockstep_waits_for_answers_and_falls_back_to_real_time():
    import threading
    import time

    from quad_mavlink.link import MavEndpoint, free_udp_port
    from quad_mavlink.sim_vehicle import SimVehicleProcess, build_parser

    port = free_udp_port()
    args = build_parser().parse_args(["--link", f"udpin:127.0.0.1:{port}", "--gcs", "none", "--lockstep",
                                      "--lockstep-timeout", "1.0", "--status-period", "0"])
    proc = SimVehicleProcess(args)
    th = threading.Thread(target=proc.run, daemon=True)
    th.start()
    ctl = MavEndpoint(f"udpout:127.0.0.1:{port}", 1, 191)
    imu = []
    answered = []

    def pump(seconds, answer, until=None):
        """Exchange messages for ``seconds`` (or, with ``until``, until it holds, at most ``seconds``: a loaded
        machine runs the vehicle's thread slowly)."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            ctl.send(ML.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3))
            ctl.wait(0.01)
            for m in ctl.poll():
                if m.get_type() == "HIGHRES_IMU":
                    imu.append(m.time_usec)
                    if answer:
                        answered.append(m.time_usec)
                        ctl.send(ML.MAVLink_set_actuator_control_target_message(m.time_usec, 0, 1, 1, [0.0] * 8))
            if until is not None and until():
                return

    try:
        pump(20.0, True, until=lambda: len(answered) > 100)    # answered: the vehicle runs (at most real time)
        assert len(answered) > 100
        pump(0.3, False)                  # no answer, shorter than the timeout: it waits
        assert max(imu) - max(answered) <= 2500          # one sample past the last answered one, then stop
        assert proc.lockstep_waits >= 1 and proc.lockstep_timeouts == 0
        # past the timeout: real time until the next setpoint
        pump(20.0, False, until=lambda: proc.lockstep_timeouts == 1 and max(imu) - max(answered) > 200_000)
        assert proc.lockstep_timeouts == 1 and max(imu) - max(answered) > 200_000
        n = len(answered)
        pump(20.0, True, until=lambda: len(answered) > n + 50)   # setpoints again: lockstep again
        assert len(answered) > n + 50 and proc.lockstep_timeouts == 1
    finally:
        proc.stop = True
        th.join(3.0)
        ctl.close()
    assert not th.is_alive()
