"""MAVLink 2 signing: bridge and simulated vehicle share a key file and talk; frames signed with a
wrong key, and unsigned frames, are rejected and counted and change nothing."""
import time

from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import Imu

from quad_mavlink import mav
from quad_mavlink.link import MavEndpoint, free_udp_port
from quad_mavlink.mav import mavlink as ML
from quad_mavlink.testing import diag_values, start_vehicle_and_bridge


def test_signing_rejects_wrong_key_and_unsigned(group, probe, tmp_path):
    key, wrong = tmp_path / "key", tmp_path / "wrong"
    key.write_text("aa" * 32 + "\n")
    wrong.write_text("correct horse battery staple\n")       # a passphrase key: a different secret
    bport = free_udp_port()
    start_vehicle_and_bridge(group, bport, ["--signing-key", str(key)], {"signing_key_file": str(key)})
    imu = probe.subscribe("imu/data_raw", Imu, keep=20000)
    diag = probe.subscribe("/diagnostics", DiagnosticArray, qos=10)
    assert probe.spin_until(lambda: diag_values(diag).get("link") == "connected" and len(imu) > 50, 40.0), \
        group.nodes["mavlink_bridge"].log_text()
    assert int(diag_values(diag)["link.signing_good"]) > 100

    # intruders pretend to be the vehicle (system 1): a PX4 heartbeat and a recognisable IMU sample
    from quad_mavlink.link import load_signing_key
    liars = [MavEndpoint(f"udpout:127.0.0.1:{bport}", 1, 1, signing_key=load_signing_key(str(wrong))),
             MavEndpoint(f"udpout:127.0.0.1:{bport}", 1, 1)]
    try:
        for _ in range(20):
            for ep in liars:
                ep.send(ML.MAVLink_heartbeat_message(2, mav.MAV_AUTOPILOT_PX4, 0, 0, 3, 3))
                ep.send(ML.MAVLink_highres_imu_message(1, 123.0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 20, 0x3F, 0))
            time.sleep(0.01)
        probe.spin_for(2.0)
        assert probe.spin_until(lambda: int(diag_values(diag).get("link.signing_rejected", 0)) >= 80, 20.0)
        d = diag_values(diag)
        assert int(d["link.signing_bad_signature"]) >= 40 and int(d["link.signing_unsigned_rejected"]) >= 40
        assert d["autopilot"] == "MAV_AUTOPILOT_GENERIC" and d["command_mode_ok"] == "True"
        assert not any(abs(m.linear_acceleration.x - 123.0) < 1.0 for m in imu), "no forged sample published"
        assert d["link"] == "connected"
    finally:
        for ep in liars:
            ep.close()


def test_bridge_with_the_wrong_key_never_connects(group, probe, tmp_path):
    key, other = tmp_path / "key", tmp_path / "other"
    key.write_text("bb" * 32)
    other.write_text("cc" * 32)
    bport = free_udp_port()
    start_vehicle_and_bridge(group, bport, ["--signing-key", str(key)], {"signing_key_file": str(other)})
    imu = probe.subscribe("imu/data_raw", Imu)
    diag = probe.subscribe("/diagnostics", DiagnosticArray, qos=10)
    assert probe.spin_until(lambda: int(diag_values(diag).get("link.signing_rejected", 0)) > 1000, 40.0)
    d = diag_values(diag)
    assert d["link"] == "waiting" and not imu and d["_level"] == 1
    assert int(d["link.msgs_in"]) == 0
