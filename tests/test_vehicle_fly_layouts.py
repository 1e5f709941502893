"""The vehicle layouts of config/stack.yaml and the pre-flight checklist logic (quad_bringup.vehicle_fly), no ROS."""
import pytest

from quad_bringup import vehicle_fly as VF
from quad_bringup.stack import StackOptions


@pytest.mark.parametrize("ap,est,mode", [("px4", "vehicle", "rates"), ("ardupilot", "own", "rates"),
                                         ("generic", "vehicle", "motors"), ("generic", "own", "motors")])
def test_every_autopilot_and_estimate_has_a_layout_with_the_right_command_mode(ap, est, mode):
    name = VF.choose_layout(ap, est)
    nodes = VF.layout_nodes(name, StackOptions(), "udpout:127.0.0.1:14540")
    br = nodes["mavlink_bridge"]["params"]
    assert br["command_mode"] == mode and br["url"] == "udpout:127.0.0.1:14540"
    assert ("rate_controller" in nodes) == (mode == "motors")
    assert all(n["params"]["use_sim_time"] is False for n in nodes.values()), "a vehicle flies on the machine's clock"
    assert float(VF.layouts()[name]["cpu_cores"]) > 0.0
    if est == "own":
        assert {"ahrs", "position_observer"} <= set(nodes) and br["odom_topic"] != "odom"
    else:
        assert "ahrs" not in nodes and br["odom_topic"] == "odom" and br["nav_state_topic"] == "nav_state"
    clock = VF.layout_nodes(name, StackOptions(), "udpout:127.0.0.1:1", vehicle_clock=True)
    assert clock["mavlink_bridge"]["params"]["time_source"] == "vehicle"
    with pytest.raises(ValueError):
        VF.choose_layout("px4", "telepathy")


def _pre(**over):
    it = {k: {"ok": True, "detail": k} for k in ("link", "autopilot", "command_mode", "streams", "vehicle_estimator")}
    it["battery"] = {"ok": None, "detail": "12.6 V", "voltage": 12.6, "remaining": 0.8}
    it["arming_checks"] = {"ok": None, "detail": "pre-arm state not reported"}
    for k, v in over.items():
        it[k] = v
    return {"items": it, "streams": []}


def test_checklist_passes_names_failures_and_does_not_block_on_unreported_items():
    est = {"ok": True, "detail": "fresh"}
    rows = VF.checklist(_pre(), est, 0.3)
    assert [r["item"] for r in rows] == ["link", "autopilot + firmware", "mode verdict", "streams + rates",
                                         "vehicle estimator", "our estimate", "battery", "arming checks"]
    assert VF.failing(rows) == []                              # arming checks not reported: shown, not blocking
    low = VF.checklist(_pre(battery={"ok": None, "detail": "11.1 V", "voltage": 11.1, "remaining": 0.2}), est, 0.3)
    assert [f.split(":")[0] for f in VF.failing(low)] == ["battery"]
    bad = VF.checklist(_pre(streams={"ok": False, "detail": "ATTITUDE_QUATERNION 0/100 Hz"}),
                       {"ok": False, "detail": "no estimate on odom"}, 0.3)
    assert VF.failing(bad) == ["streams + rates: ATTITUDE_QUATERNION 0/100 Hz", "our estimate: no estimate on odom"]
    assert VF.failing(VF.checklist(None, est, 0.3)) == ["link: no mavlink/preflight from the bridge yet"]
