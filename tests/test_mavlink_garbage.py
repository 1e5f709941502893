"""Random bytes, CRC errors, unknown message ids and out-of-range values on the MAVLink ports of the
bridge and of the simulated vehicle: counted, ignored, never a crash; the link stays up."""
import json
import math

from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import Imu

from quad_mavlink.link import free_udp_port
from quad_mavlink.testing import blast, diag_values, forged_frames, garbage_datagrams


def test_garbage_is_counted_and_ignored_on_both_ends(group, probe, tmp_path):
    bport, gport = free_udp_port(), free_udp_port()
    stats = tmp_path / "vehicle.json"
    # the bridge listens (udpin) so garbage can reach it; the vehicle's GCS endpoint listens too
    group.start("vehicle", "quad_mavlink", "sim_vehicle",
                args=["--link", f"udpout:127.0.0.1:{bport}", "--gcs", f"udpin:127.0.0.1:{gport}",
                      "--stats-file", str(stats), "--status-period", "0"])
    group.start("mavlink_bridge", "quad_mavlink", "mavlink_bridge", params={"url": f"udpin:127.0.0.1:{bport}"})
    imu = probe.subscribe("imu/data_raw", Imu, keep=5000)
    diag = probe.subscribe("/diagnostics", DiagnosticArray, qos=10)
    assert probe.spin_until(lambda: diag_values(diag).get("link") == "connected" and len(imu) > 50, 40.0), \
        group.nodes["mavlink_bridge"].log_text()
    imu_before = int(diag_values(diag)["rx.imu"])

    junk = garbage_datagrams(1500, seed=11) + forged_frames() * 20
    blast(bport, junk)
    blast(gport, junk)
    n_bad_imu = len(imu)
    probe.spin_for(2.5)
    assert probe.spin_until(lambda: int(diag_values(diag).get("link.garbage_bytes", 0)) > 0, 5.0)
    d = diag_values(diag)
    assert group.nodes["mavlink_bridge"].running() and group.nodes["vehicle"].running()
    assert d["link"] == "connected", "garbage from another address must not take the link over"
    assert int(d["link.garbage_runs"]) > 100 and int(d["link.crc_errors"]) >= 20
    assert int(d["link.unknown_msgs"]) >= 20
    assert int(d["rejected.HIGHRES_IMU:out of range"]) >= 20, "forged NaN IMU frames are rejected"
    assert int(d["rx.imu"]) > imu_before + 1000, "valid telemetry keeps flowing"
    assert all(math.isfinite(m.linear_acceleration.x) for m in imu[n_bad_imu - 50:])

    assert group.stop("vehicle") == 0
    s = json.loads(stats.read_text())
    g = s["endpoints"]["gcs"]
    assert g["garbage_bytes"] > 0 and g["crc_errors"] >= 20 and g["unknown_msgs"] >= 20
    assert s["vehicle"]["setpoints_rejected"] == 0
