"""Link loss on both sides: the bridge reports it and stops forwarding (no stale setpoint replayed
when the vehicle comes back); the simulated vehicle fails safe (hover, descend, disarm) when the
bridge disappears."""
import functools
import os
import signal
import time

from diagnostic_msgs.msg import DiagnosticArray
from std_srvs.srv import SetBool

from quad_mavlink.link import free_udp_port
from quad_mavlink.testing import diag_values, link_loss_rig, read_truth_log
from quad_mavlink.testing import spin_publishing as publish_while_spinning


def test_bridge_reports_link_loss_and_stops_forwarding(group, probe):
    veh, link, pub, msg = link_loss_rig(group, probe, free_udp_port())
    try:
        diag = probe.subscribe("/diagnostics", DiagnosticArray, qos=10)
        spin_publishing = functools.partial(publish_while_spinning, probe, pub, msg)

        assert spin_publishing(30.0, lambda: veh.count("SET_ACTUATOR_CONTROL_TARGET") > 20), \
            group.nodes["mavlink_bridge"].log_text()
        assert probe.spin_until(lambda: link and link[-1].data == "connected", 10.0)
        veh.sending = False                               # the vehicle goes silent (radio out of range)
        t_off = time.monotonic()
        assert spin_publishing(5.0, lambda: link[-1].data == "lost")
        t_lost = time.monotonic()
        detect = t_lost - t_off
        assert 0.4 < detect < 2.5, detect
        spin_publishing(0.3)
        n_lost = veh.count("SET_ACTUATOR_CONTROL_TARGET")
        spin_publishing(1.5)                              # rotor_cmd keeps coming: nothing is forwarded
        assert veh.count("SET_ACTUATOR_CONTROL_TARGET") == n_lost
        assert probe.spin_until(lambda: diag_values(diag).get("link") == "lost", 3.0)
        d = diag_values(diag)
        assert d["_level"] == 2 and int(d["link_lost_events"]) == 1
        assert int(d["rx.setpoints_blocked_link"]) > 10

        veh.sending = True                                # back in range
        t_on = time.monotonic()
        assert spin_publishing(5.0, lambda: link[-1].data == "connected")
        assert spin_publishing(5.0, lambda: veh.count("SET_ACTUATOR_CONTROL_TARGET") > n_lost + 5)
        after = [m for t, m in veh.received("SET_ACTUATOR_CONTROL_TARGET") if t > t_on]
        # the first setpoint after the outage carries a stamp from after it (vehicle clock, via TIMESYNC)
        assert after[0].time_usec > veh.boot_us(t_lost) - 50_000, "nothing from the outage was replayed"
    finally:
        veh.stop()


def test_vehicle_fails_safe_when_the_bridge_disappears(group, probe, tmp_path):
    port = free_udp_port()
    truth = tmp_path / "truth.jsonl"
    group.start("vehicle", "quad_mavlink", "sim_vehicle",
                args=["--link", f"udpin:127.0.0.1:{port}", "--gcs", "none", "--truth-log", str(truth),
                      "--truth-rate", "20", "--set", "setpoint_timeout=0.3", "--set", "failsafe_hover_s=1.0",
                      "--status-period", "0"])
    group.start("mavlink_bridge", "quad_mavlink", "mavlink_bridge", params={"url": f"udpout:127.0.0.1:{port}"})
    # a fixed 5.9 N (1.2 x weight) with zero rates: the vehicle climbs once armed
    group.start("responder", "quad_mavlink", "mavlink_test_responder", params={"mode": "motors", "thrust": 5.9})
    diag = probe.subscribe("/diagnostics", DiagnosticArray, qos=10)
    assert probe.spin_until(lambda: int(diag_values(diag).get("rx.setpoints_sent", 0)) > 200, 40.0)
    arm = probe.node.create_client(SetBool, "mavlink/arm")
    assert arm.wait_for_service(timeout_sec=10.0)
    fut = arm.call_async(SetBool.Request(data=True))
    assert probe.spin_until(fut.done, 10.0) and fut.result().success, fut.result()

    def last():
        rec = read_truth_log(truth)
        return rec[-1] if rec else {}

    assert probe.spin_until(lambda: -last().get("r", [0, 0, 0])[2] > 0.6, 10.0), last()
    os.killpg(group.nodes["mavlink_bridge"].pid, signal.SIGKILL)     # the companion computer dies
    t_kill = last()["t_ms"]
    assert probe.spin_until(lambda: last().get("state") == "DISARMED", 40.0), last()
    rec = [r for r in read_truth_log(truth) if r["t_ms"] >= t_kill]
    states = [r["state"] for r in rec]
    assert "FALLBACK_HOVER" in states and "DESCENT" in states and states[-1] == "DISARMED"
    t_fb = next(r["t_ms"] for r in rec if r["state"] == "FALLBACK_HOVER")
    assert t_fb - t_kill < 800, "failsafe within the setpoint timeout"
    hover = [r for r in rec if r["state"] == "FALLBACK_HOVER"]
    assert abs(hover[-1]["v"][2]) < 0.4, "the hover stops the climb before descending"
    assert rec[-1]["on_ground"] and abs(rec[-1]["v"][2]) < 0.2
    assert max(abs(r["euler"][0]) + abs(r["euler"][1]) for r in rec) < 0.35
