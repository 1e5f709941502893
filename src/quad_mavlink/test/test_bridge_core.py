"""The bridge core against a scripted vehicle on UDP loopback, with an injected clock."""
import math
import random
import socket
import time

import pytest

from quad_common.types import MODE_ATTITUDE, MODE_RATES, InnerCommand
from quad_mavlink import mav
from quad_mavlink.bridge_core import BridgeCore, BridgeSink
from quad_mavlink.link import MavEndpoint, free_udp_port
from quad_mavlink.mav import mavlink as ML

T0_NS = 1_700_000_000_000_000_000


class Clock:
    def __init__(self):
        self.t = 100.0

    def mono(self):
        return self.t

    def now_ns(self):
        return T0_NS + int(round(self.t * 1e9))


class Sink(BridgeSink):
    def __init__(self):
        self.calls = {}
        self.rejects = []

    def _add(self, k, *a):
        self.calls.setdefault(k, []).append(a)

    def imu(self, t_ns, gyro, accel):
        self._add("imu", t_ns, gyro, accel)

    def attitude(self, t_ns, q, omega, accel):
        self._add("attitude", t_ns, q, omega, accel)

    def odom(self, t_ns, r, v, q, omega):
        self._add("odom", t_ns, r, v, q, omega)

    def baro(self, t_ns, p):
        self._add("baro", t_ns, p)

    def vehicle_state(self, link, armed, mode, info):
        self._add("state", link, armed, mode)

    def log(self, level, text):
        self._add("log", level, text)

    def reject(self, what, reason):
        self.rejects.append((what, reason))


@pytest.fixture
def rig():
    port = free_udp_port()
    veh = MavEndpoint(f"udpin:127.0.0.1:{port}", 1, 1)
    clk, sink = Clock(), Sink()

    def make(**params):
        params.setdefault("url", f"udpout:127.0.0.1:{port}")
        params.setdefault("timesync_rate", 0.0)
        return BridgeCore(params, thrust_max=14.0, sink=sink, now_ns=clk.now_ns, mono=clk.mono)

    yield veh, clk, sink, make
    veh.close()


def vehicle_rx(veh, seconds=0.3, until=None):
    out = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        veh.wait(0.01)
        out += veh.poll()
        if until is not None and until(out):
            break
    return out


def pump(core, seconds=0.3):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        core.receive(0.01)


def connect(core, veh, autopilot=mav.MAV_AUTOPILOT_GENERIC):
    core.service()                                  # our heartbeat teaches the vehicle our address
    vehicle_rx(veh, 1.0, until=lambda o: any(m.get_type() == "HEARTBEAT" for m in o))
    veh.send(ML.MAVLink_heartbeat_message(mav.MAV_TYPE_QUADROTOR, autopilot, 1, 1, 3, 3))
    end = time.monotonic() + 1.0
    while not core.link.connected and time.monotonic() < end:
        core.receive(0.01)
    assert core.link.connected


def of_type(msgs, name):
    return [m for m in msgs if m.get_type() == name]


def test_heartbeat_detection_and_motors_setpoints(rig):
    veh, clk, sink, make = rig
    core = make()
    assert core.link.state == "waiting"
    assert not core.submit_rotor([0.5] * 4, T0_NS)          # nothing before the vehicle is there
    connect(core, veh)
    assert core.mode_ok and core.autopilot == mav.MAV_AUTOPILOT_GENERIC
    assert sink.calls["state"][-1][0] == "connected"
    clk.t += 0.01
    assert core.submit_rotor([0.1, 0.2, 0.3, 1.5], T0_NS + 5)
    got = of_type(vehicle_rx(veh, 1.0, until=lambda o: of_type(o, "SET_ACTUATOR_CONTROL_TARGET")),
                  "SET_ACTUATOR_CONTROL_TARGET")
    assert got and got[0].controls[:5] == pytest.approx([0.1, 0.2, 0.3, 1.0, 0.0], abs=1e-6)
    assert (got[0].target_system, got[0].target_component, got[0].group_mlx) == (1, 1, 0)
    assert not core.submit_rotor([0.5, float("nan"), 0.5, 0.5], T0_NS)
    assert core.submit_rotor([0.9] * 4, T0_NS, armed=False)           # disarmed command: zeros
    got = of_type(vehicle_rx(veh, 1.0, until=lambda o: of_type(o, "SET_ACTUATOR_CONTROL_TARGET")),
                  "SET_ACTUATOR_CONTROL_TARGET")
    assert got and max(got[-1].controls) == 0.0
    assert core.counts["setpoints_rejected"] == 1


def test_min_rate_resend_then_stale_setpoints_stop(rig):
    veh, clk, sink, make = rig
    core = make(setpoint_timeout=0.2, setpoint_min_rate=20.0)
    connect(core, veh)
    core.submit_rotor([0.4] * 4, T0_NS)
    n0 = core.counts["setpoints_sent"]
    for _ in range(3):                  # 3 x 60 ms: re-sent at >= 20 Hz while fresh
        clk.t += 0.06
        veh.send(ML.MAVLink_heartbeat_message(2, 0, 1, 1, 3, 3))
        pump(core, 0.02)
        core.service()
    assert core.counts["setpoints_sent"] == n0 + 3
    clk.t += 0.1                         # now 0.28 s old: stale
    core.service()
    assert core.counts["setpoints_sent"] == n0 + 3 and core.setpoint_stale


def test_link_loss_stops_setpoints_and_no_stale_replay_after_reconnect(rig):
    veh, clk, sink, make = rig
    core = make(link_timeout=1.0, setpoint_timeout=5.0)
    connect(core, veh)
    core.submit_rotor([0.4] * 4, T0_NS)
    clk.t += 1.5
    core.service()
    assert core.link.state == "lost" and sink.calls["state"][-1][0] == "lost"
    assert any("link lost" in t for _lvl, t in sink.calls["log"])
    sent = core.counts["setpoints_sent"]
    assert not core.submit_rotor([0.4] * 4, T0_NS)
    assert core.counts["setpoints_blocked_link"] >= 1
    vehicle_rx(veh, 0.2)
    veh.send(ML.MAVLink_heartbeat_message(2, 0, 1, 1, 3, 3))       # the vehicle is back
    pump(core, 0.2)
    assert core.link.connected
    clk.t += 0.1
    core.service()                       # the setpoint from before the reconnect is not replayed
    assert core.counts["setpoints_sent"] == sent
    assert not of_type(vehicle_rx(veh, 0.2), "SET_ACTUATOR_CONTROL_TARGET")
    assert core.submit_rotor([0.45] * 4, T0_NS)
    assert of_type(vehicle_rx(veh, 1.0, until=lambda o: of_type(o, "SET_ACTUATOR_CONTROL_TARGET")),
                   "SET_ACTUATOR_CONTROL_TARGET")


def test_mode_refused_for_an_autopilot_that_cannot_do_it(rig):
    veh, clk, sink, make = rig
    core = make(command_mode="motors")
    connect(core, veh, autopilot=mav.MAV_AUTOPILOT_ARDUPILOTMEGA)
    assert not core.mode_ok and "ArduPilot" in core.mode_message
    assert any(lvl == "error" and "refused" in t for lvl, t in sink.calls["log"])
    assert not core.submit_rotor([0.5] * 4, T0_NS)
    assert core.counts["setpoints_blocked_mode"] == 1
    assert not of_type(vehicle_rx(veh, 0.2), "SET_ACTUATOR_CONTROL_TARGET")


@pytest.mark.parametrize("guid,accepted", [(0, False), (8, True)])
def test_ardupilot_rates_need_guid_options_thrust(rig, guid, accepted):
    veh, clk, sink, make = rig
    core = make(command_mode="rates")
    connect(core, veh, autopilot=mav.MAV_AUTOPILOT_ARDUPILOTMEGA)
    assert core.guid_state == "checking"
    core.service()
    req = of_type(vehicle_rx(veh, 1.0, until=lambda o: of_type(o, "PARAM_REQUEST_READ")), "PARAM_REQUEST_READ")
    assert req and req[0].param_id == "GUID_OPTIONS"
    veh.send(ML.MAVLink_param_value_message(b"GUID_OPTIONS", float(guid), 6, 1, 0))
    end = time.monotonic() + 1.0
    while core.guid_state == "checking" and time.monotonic() < end:
        core.receive(0.01)
    assert core.guid_state == ("ok" if accepted else "refused")
    cmd = InnerCommand(mode=MODE_RATES, rates=[0.1, 0.0, -0.2], thrust=7.0)
    assert core.submit_inner(cmd, T0_NS) is accepted
    if accepted:
        sat = of_type(vehicle_rx(veh, 1.0, until=lambda o: of_type(o, "SET_ATTITUDE_TARGET")), "SET_ATTITUDE_TARGET")
        assert sat[0].type_mask == 128 and sat[0].thrust == pytest.approx(0.5)
        assert (sat[0].body_roll_rate, sat[0].body_yaw_rate) == pytest.approx((0.1, -0.2))
    else:
        assert "GUID_OPTIONS" in core.mode_message


def test_attitude_mode_and_wrong_inner_modes(rig):
    veh, clk, sink, make = rig
    core = make(command_mode="attitude")
    connect(core, veh, autopilot=mav.MAV_AUTOPILOT_PX4)
    assert core.mode_ok
    s = math.sqrt(0.5)
    assert core.submit_inner(InnerCommand(mode=MODE_ATTITUDE, q=[s, s, 0.0, 0.0], thrust=3.5), T0_NS)
    sat = of_type(vehicle_rx(veh, 1.0, until=lambda o: of_type(o, "SET_ATTITUDE_TARGET")), "SET_ATTITUDE_TARGET")
    assert sat[0].type_mask == 7 and list(sat[0].q) == pytest.approx([s, s, 0, 0]) and sat[0].thrust == 0.25
    assert not core.submit_inner(InnerCommand(mode=MODE_RATES, thrust=3.0), T0_NS)
    assert not core.submit_inner(InnerCommand(mode=MODE_ATTITUDE, q=[float("nan"), 0, 0, 1], thrust=3.0), T0_NS)
    assert not core.submit_rotor([0.5] * 4, T0_NS)
    assert len(sink.rejects) >= 3


def test_commands_with_ack_and_retries(rig):
    veh, clk, sink, make = rig
    core = make(command_ack_timeout=0.5, command_retries=2)
    pc = core.arm(True)
    assert pc.done and not pc.accepted and "waiting" in pc.message         # no vehicle yet
    connect(core, veh)
    pc = core.arm(True)
    cl = of_type(vehicle_rx(veh, 1.0, until=lambda o: of_type(o, "COMMAND_LONG")), "COMMAND_LONG")
    assert (cl[0].command, cl[0].param1, cl[0].confirmation) == (400, 1.0, 0)
    veh.send(ML.MAVLink_command_ack_message(400, mav.MAV_RESULT_IN_PROGRESS, 0, 0, 0, 0))
    pump(core, 0.1)
    assert not pc.done
    veh.send(ML.MAVLink_command_ack_message(400, mav.MAV_RESULT_ACCEPTED, 0, 0, 0, 0))
    end = time.monotonic() + 1.0
    while not pc.done and time.monotonic() < end:
        core.receive(0.01)
    assert pc.accepted and pc.event.is_set()
    pc = core.set_mode("land")
    for i in range(3):                   # no answer: 2 re-sends with the confirmation counted up
        clk.t += 0.6
        veh.send(ML.MAVLink_heartbeat_message(2, 0, 1, 1, 3, 3))
        pump(core, 0.02)
        core.service()
    cl = of_type(vehicle_rx(veh, 0.5), "COMMAND_LONG")
    assert [m.confirmation for m in cl if m.command == 176] == [0, 1, 2]
    assert pc.done and not pc.accepted and "no COMMAND_ACK" in pc.message
    assert "unknown" in core.set_mode("hold").message                       # generic has no hold mode


def test_timesync_and_exact_imu_stamp_round_trip(rig):
    veh, clk, sink, make = rig
    core = make(timesync_rate=2.0)
    connect(core, veh)
    core.service()
    ts = of_type(vehicle_rx(veh, 1.0, until=lambda o: of_type(o, "TIMESYNC")), "TIMESYNC")
    assert ts and ts[0].tc1 == 0
    vehicle_ns = 42_000_000_000
    veh.send(ML.MAVLink_timesync_message(vehicle_ns, ts[0].ts1))            # answered at once
    pump(core, 0.2)
    assert core.tsync.synced and abs(core.tsync.offset_ns - (clk.now_ns() - vehicle_ns)) < 1e6
    veh.send(ML.MAVLink_timesync_message(0, 555))                            # the vehicle asks us
    pump(core, 0.1)
    ans = of_type(vehicle_rx(veh, 1.0, until=lambda o: of_type(o, "TIMESYNC")), "TIMESYNC")
    assert (ans[0].tc1, ans[0].ts1) == (clk.now_ns(), 555)
    veh.send(ML.MAVLink_highres_imu_message(42_001_000, 0, 0, -9.81, 0.1, 0, 0, 0, 0, 0, 0, 0, 0, 20, 0x3F, 0))
    end = time.monotonic() + 1.0
    while "imu" not in sink.calls and time.monotonic() < end:
        core.receive(0.01)
    t_ns, gyro, acc = sink.calls["imu"][0]
    assert abs(t_ns - (42_001_000_000 + core.tsync.offset_ns)) <= 1
    assert gyro == pytest.approx((0.1, 0.0, 0.0)) and acc[2] == pytest.approx(-9.81)
    core.submit_rotor([0.5] * 4, t_ns)                 # answers that IMU sample: its vehicle time comes back
    sat = of_type(vehicle_rx(veh, 1.0, until=lambda o: of_type(o, "SET_ACTUATOR_CONTROL_TARGET")),
                  "SET_ACTUATOR_CONTROL_TARGET")
    assert sat[0].time_usec == 42_001_000


def test_garbage_and_out_of_range_telemetry_are_counted(rig):
    veh, clk, sink, make = rig
    core = make()
    connect(core, veh)
    intr = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rng = random.Random(7)
    port = core.ep.local_address[1]
    for i in range(200):
        intr.sendto(bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 200))), ("127.0.0.1", port))
        if i % 40 == 39:
            pump(core, 0.02)
    veh.send(ML.MAVLink_attitude_quaternion_message(5, float("nan"), 0, 0, 1, 0, 0, 0, [0, 0, 0, 0]))
    veh.send(ML.MAVLink_highres_imu_message(1, 0, 0, 1e6, 0, 0, 0, 0, 0, 0, 0, 0, 0, 20, 0x3F, 0))
    veh.send(ML.MAVLink_scaled_pressure_message(1, 950.0, 0, 2000, 0))
    pump(core, 0.5)
    st = core.ep.stats
    assert st["garbage_bytes"] > 0 and core.link.connected
    assert ("ATTITUDE_QUATERNION", "out of range") in sink.rejects
    assert ("HIGHRES_IMU", "out of range") in sink.rejects
    assert sink.calls["baro"][0][1] == pytest.approx(95000.0), "valid telemetry still flows"
    intr.close()


def test_mocap_both_directions(rig):
    veh, clk, sink, make = rig
    got = []
    sink.vision = lambda t_ns, r, q: got.append((t_ns, r, q))
    core = make(vision_from_vehicle=True)
    connect(core, veh)
    veh.send(ML.MAVLink_att_pos_mocap_message(2_000_000, [1.0, 0, 0, 0], 1.0, 2.0, -1.5, [0.0] * 21))
    end = time.monotonic() + 1.0
    while not got and time.monotonic() < end:
        core.receive(0.01)
    assert got and got[0][1] == pytest.approx((1.0, 2.0, -1.5))
    assert abs(got[0][0] - (2_000_000_000 + core.tsync.offset_ns)) <= 1          # capture time mapped

    fwd = make(mocap_forward="att_pos_mocap", url=f"udpout:127.0.0.1:{veh.local_address[1]}")
    connect(fwd, veh)
    fwd.tsync.coarse(vehicle_ns=1_000_000_000, now_ns=clk.now_ns())
    t_cap = clk.now_ns() - 40_000_000                                             # 40 ms old (VICON latency)
    assert fwd.submit_vision(t_cap, (0.5, -0.5, -1.0), (1.0, 0.0, 0.0, 0.0))
    m = of_type(vehicle_rx(veh, 1.0, until=lambda o: of_type(o, "ATT_POS_MOCAP")), "ATT_POS_MOCAP")[0]
    assert m.time_usec == 960_000 and (m.x, m.y, m.z) == pytest.approx((0.5, -0.5, -1.0))
    assert not fwd.submit_vision(t_cap, (float("nan"), 0, 0), (1.0, 0.0, 0.0, 0.0))


def test_scaled_imu_source(rig):
    veh, clk, sink, make = rig
    core = make(imu_source="scaled_imu")
    connect(core, veh)
    veh.send(ML.MAVLink_highres_imu_message(1, 0, 0, -9.81, 0, 0, 0, 0, 0, 0, 0, 0, 0, 20, 0x3F, 0))   # not selected
    veh.send(ML.MAVLink_scaled_imu_message(5, 0, 0, -1000, 100, 0, 0, 0, 0, 0, 0))
    pump(core, 0.3)
    (t_ns, gyro, acc), = sink.calls["imu"]
    assert acc[2] == pytest.approx(-9.80665) and gyro[0] == pytest.approx(0.1)


def test_vehicle_time_source_publishes_the_vehicles_clock(rig):
    veh, clk, sink, make = rig
    ticks = []
    sink.clock = ticks.append
    core = make(time_source="vehicle", timesync_rate=2.0)
    connect(core, veh)
    core.service()
    assert not of_type(vehicle_rx(veh, 0.3), "TIMESYNC"), "no TIMESYNC: the vehicle's clock is ROS time"
    veh.send(ML.MAVLink_highres_imu_message(7_005_000, 0, 0, -9.81, 0, 0, 0, 0, 0, 0, 0, 0, 0, 20, 0x3F, 0))
    end = time.monotonic() + 1.0
    while "imu" not in sink.calls and time.monotonic() < end:
        core.receive(0.01)
    assert sink.calls["imu"][0][0] == 7_005_000_000 and ticks == [7_005_000_000]
    core.submit_rotor([0.5] * 4, 7_005_000_000)
    m = of_type(vehicle_rx(veh, 1.0, until=lambda o: of_type(o, "SET_ACTUATOR_CONTROL_TARGET")),
                "SET_ACTUATOR_CONTROL_TARGET")[0]
    assert m.time_usec == 7_005_000


def test_vehicle_clock_is_decimated_to_clock_rate(rig):
    veh, clk, sink, make = rig
    ticks = []
    sink.clock = ticks.append
    core = make(time_source="vehicle", clock_rate=200.0)
    connect(core, veh)
    for k in range(1, 21):                                   # 1 kHz IMU, 20 ms
        veh.send(ML.MAVLink_highres_imu_message(1_000_000 + 1000 * k, 0, 0, -9.81, 0, 0, 0, 0, 0, 0, 0, 0, 0, 20,
                                                0x3F, 0))
    end = time.monotonic() + 1.0
    while len(sink.calls.get("imu", ())) < 20 and time.monotonic() < end:
        core.receive(0.01)
    assert len(sink.calls["imu"]) == 20
    assert ticks == [1_001_000_000 + 5_000_000 * i for i in range(4)]      # every 5th sample: 200 Hz


def test_ros_side_round_trip_is_measured(rig):
    veh, clk, sink, make = rig
    core = make()
    connect(core, veh)
    veh.send(ML.MAVLink_highres_imu_message(5_000_000, 0, 0, -9.81, 0, 0, 0, 0, 0, 0, 0, 0, 0, 20, 0x3F, 0))
    end = time.monotonic() + 1.0
    while "imu" not in sink.calls and time.monotonic() < end:
        core.receive(0.01)
    stamp = sink.calls["imu"][0][0]
    core.trace = []
    clk.t += 0.0025                                          # the stack answers 2.5 ms later
    core.submit_rotor([0.5] * 4, stamp)
    core.submit_rotor([0.5] * 4, stamp)                      # a second answer to the same sample: not counted
    r = core.report()
    assert r["ros_rtt.n"] == 1 and r["ros_rtt.p50_ms"] == pytest.approx(2.5)
    (t_us, t_wake, t_pub, t_ans), = core.trace
    assert t_us == 5_000_000 and t_ans - t_pub == pytest.approx(0.0025)
