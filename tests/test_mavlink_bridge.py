"""mavlink_bridge + sim_vehicle on loopback: the simulator's topics come back from MAVLink in ENU/FLU
with TIMESYNC-mapped stamps, arming / mode services go through COMMAND_LONG + COMMAND_ACK, and
setpoints stamped with an IMU sample's time reach the vehicle naming that sample."""
import json
import math
import time

from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from sensor_msgs.msg import BatteryState, FluidPressure, Imu, MagneticField, NavSatFix
from std_msgs.msg import Bool, String
from std_srvs.srv import SetBool, Trigger

from quad_common.node_base import QOS_LATCHED
from quad_mavlink.link import free_udp_port
from quad_mavlink.testing import diag_values


def call(probe, client, req, timeout=10.0):
    assert client.wait_for_service(timeout_sec=10.0)
    fut = client.call_async(req)
    assert probe.spin_until(fut.done, timeout)
    return fut.result()


def _stamp(m):
    return m.header.stamp.sec + m.header.stamp.nanosec * 1e-9


def test_bridge_with_the_simulated_vehicle(group, probe, tmp_path):
    port = free_udp_port()
    stats = tmp_path / "vehicle_stats.json"
    group.start("vehicle", "quad_mavlink", "sim_vehicle",
                args=["--link", f"udpin:127.0.0.1:{port}", "--gcs", "none", "--stats-file", str(stats),
                      "--set", "setpoint_timeout=0.5", "--sim", "gps_enabled=true", "--status-period", "0"])
    group.start("mavlink_bridge", "quad_mavlink", "mavlink_bridge",
                params={"url": f"udpout:127.0.0.1:{port}", "odom_topic": "ground_truth/odom",
                        "attitude_topic": "mavlink/attitude"})
    imu = probe.subscribe("imu/data_raw", Imu, keep=2000)
    baro = probe.subscribe("baro/pressure", FluidPressure)
    mag = probe.subscribe("mag/field", MagneticField)
    odom = probe.subscribe("ground_truth/odom", Odometry)
    att = probe.subscribe("mavlink/attitude", Imu)
    bat = probe.subscribe("battery", BatteryState)
    fix = probe.subscribe("gps/fix", NavSatFix)
    link = probe.subscribe("mavlink/link_state", String, qos=QOS_LATCHED)
    armed = probe.subscribe("mavlink/armed", Bool, qos=QOS_LATCHED)
    mode = probe.subscribe("mavlink/mode", String, qos=QOS_LATCHED)
    diag = probe.subscribe("/diagnostics", DiagnosticArray, qos=10)
    log = group.nodes["mavlink_bridge"]
    assert probe.spin_until(lambda: len(imu) > 100 and odom and baro and mag and att, 40.0), log.log_text()
    assert probe.spin_until(lambda: link and link[-1].data == "connected", 10.0)

    # --- telemetry in ROS frames and ROS time
    probe.spin_for(1.5)
    now = probe.node.get_clock().now().nanoseconds * 1e-9
    recent = imu[-200:]
    az = sum(m.linear_acceleration.z for m in recent) / len(recent)
    assert 9.3 < az < 10.3, "landed: specific force points up in FLU"
    assert all(abs(m.angular_velocity.x) < 0.1 for m in recent)
    assert all(math.isfinite(m.linear_acceleration.x) for m in imu)
    assert abs(now - _stamp(imu[-1])) < 0.25, "vehicle time mapped to ROS time"
    stamps = [_stamp(m) for m in recent]
    assert all(b > a for a, b in zip(stamps, stamps[1:])), "IMU stamps strictly increase"
    assert 94000.0 < baro[-1].fluid_pressure < 97500.0
    b = mag[-1].magnetic_field
    assert 30e-6 < math.sqrt(b.x ** 2 + b.y ** 2 + b.z ** 2) < 70e-6
    assert abs(odom[-1].pose.pose.position.z - 0.05) < 0.02, "LOCAL_POSITION_NED (truth) -> ENU: up"
    assert abs(att[-1].orientation.w) > 0.5 or abs(att[-1].orientation.z) > 0.5
    assert bat and 10.0 < bat[-1].voltage < 13.0 and 0.0 < bat[-1].percentage <= 1.0
    assert probe.spin_until(lambda: fix, 5.0)
    f = fix[-1]
    assert f.status.status >= 0 and abs(f.latitude - 48.2656) < 2e-4 and abs(f.longitude - 11.6708) < 3e-4
    assert f.position_covariance_type == NavSatFix.COVARIANCE_TYPE_DIAGONAL_KNOWN
    assert probe.spin_until(lambda: diag_values(diag).get("timesync.source") == "timesync", 10.0)
    d = diag_values(diag)
    assert d["link"] == "connected" and d["command_mode_ok"] == "True"
    n0, t0 = int(d["rx.imu"]), time.monotonic()
    probe.spin_for(2.0)
    assert probe.spin_until(lambda: int(diag_values(diag)["rx.imu"]) > n0 + 1000, 5.0)
    rate = (int(diag_values(diag)["rx.imu"]) - n0) / (time.monotonic() - t0)
    assert rate > 500.0, f"bridge forwards the 1 kHz HIGHRES_IMU stream (measured {rate:.0f}/s)"

    # --- arming needs a setpoint stream (the vehicle answers DENIED through COMMAND_ACK)
    arm = probe.node.create_client(SetBool, "mavlink/arm")
    r = call(probe, arm, SetBool.Request(data=True))
    assert not r.success and "DENIED" in r.message

    # --- a rate loop answers every IMU sample with a RotorCommand stamped with its time
    group.start("responder", "quad_mavlink", "mavlink_test_responder", params={"mode": "motors", "thrust": 3.0})
    assert probe.spin_until(lambda: int(diag_values(diag).get("rx.setpoints_sent", 0)) > 200, 30.0)
    r = call(probe, arm, SetBool.Request(data=True))
    assert r.success, r.message
    assert probe.spin_until(lambda: armed and armed[-1].data, 5.0)

    land = probe.node.create_client(Trigger, "mavlink/mode_land")
    r = call(probe, land, Trigger.Request())
    assert r.success, r.message
    assert probe.spin_until(lambda: mode and mode[-1].data == "LAND", 5.0)
    hold = probe.node.create_client(Trigger, "mavlink/mode_hold")
    r = call(probe, hold, Trigger.Request())
    assert not r.success and "unknown" in r.message            # the generic vehicle has no hold mode

    group.stop("responder")
    group.stop("mavlink_bridge")
    assert group.stop("vehicle") == 0
    s = json.loads(stats.read_text())
    assert s["roundtrip_n"] > 100, "setpoints carry the vehicle time of the IMU sample they answer"
    assert s["vehicle"]["setpoints_rejected"] == 0
    assert s["vehicle"]["acks_accepted"] >= 2 and s["vehicle"]["acks_denied"] >= 1
