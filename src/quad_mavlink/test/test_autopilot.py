"""Autopilot compatibility table and flight-mode numbering."""
import pytest

from quad_mavlink import autopilot as AP
from quad_mavlink import mav


@pytest.mark.parametrize("ap,mode,ok", [
    (mav.MAV_AUTOPILOT_GENERIC, "motors", True), (mav.MAV_AUTOPILOT_GENERIC, "rates", True),
    (mav.MAV_AUTOPILOT_PX4, "motors", False), (mav.MAV_AUTOPILOT_PX4, "rates", True),
    (mav.MAV_AUTOPILOT_PX4, "attitude", True), (mav.MAV_AUTOPILOT_ARDUPILOTMEGA, "motors", False),
    (mav.MAV_AUTOPILOT_ARDUPILOTMEGA, "rates", True), (mav.MAV_AUTOPILOT_ARDUPILOTMEGA, "none", True),
    (mav.MAV_AUTOPILOT_SLUGS if hasattr(mav, "MAV_AUTOPILOT_SLUGS") else 2, "rates", False),
])
def test_command_mode_compatibility(ap, mode, ok):
    got, msg = AP.check_command_mode(ap, mode)
    assert got is ok and msg


def test_refusal_messages_say_why_and_what_to_do():
    ok, msg = AP.check_command_mode(mav.MAV_AUTOPILOT_ARDUPILOTMEGA, "motors")
    assert not ok and "SET_ACTUATOR_CONTROL_TARGET" in msg and "'rates'" in msg
    ok, msg = AP.check_command_mode(mav.MAV_AUTOPILOT_PX4, "motors")
    assert not ok and "PX4" in msg and "OFFBOARD" in msg
    ok, msg = AP.check_command_mode(2, "rates")
    assert not ok and "allow_unknown_autopilot" in msg
    assert AP.check_command_mode(2, "rates", allow_unknown=True)[0]
    assert not AP.check_command_mode(mav.MAV_AUTOPILOT_PX4, "warp")[0]


def test_px4_custom_mode_encoding():
    p = AP.PX4
    assert p.custom_mode_of("OFFBOARD") == 6 << 16
    assert p.do_set_mode_params("offboard") == (1.0, 6.0, 0.0)
    assert p.do_set_mode_params("land") == (1.0, 4.0, 6.0)
    assert p.mode_from_set_mode(4.0, 3.0) == "AUTO.LOITER"
    assert p.mode_name((4 << 16) | (6 << 24)) == "AUTO.LAND"
    assert p.mode_name((4 << 16) | (9 << 24)) == "AUTO.SUB9"           # a sub mode not in the table
    assert p.mode_name(6 << 16) == "OFFBOARD"


def test_ardupilot_and_generic_modes():
    a = AP.ARDUPILOT
    assert a.do_set_mode_params("offboard") == (1.0, 4.0, 0.0)       # GUIDED
    assert a.mode_name(20) == "GUIDED_NOGPS" and "GUIDED_NOGPS" in a.setpoint_modes
    assert a.mode_from_set_mode(9, 0) == "LAND"
    g = AP.GENERIC
    assert g.do_set_mode_params("land") == (1.0, 2.0, 0.0)
    with pytest.raises(ValueError, match="unknown"):
        g.do_set_mode_params("hold")
    assert g.mode_name(77) == "CUSTOM_77" and g.mode_name(77, strict=True) is None
    rows = AP.compatibility_table()
    assert [r[1] for r in rows] == ["yes", "no", "no"]
