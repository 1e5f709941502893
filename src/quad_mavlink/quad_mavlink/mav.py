"""The one place pymavlink is imported: MAVLink 2, dialect ``common`` (tool notes §4).

``MAVLINK20=1`` must be in the environment before :mod:`pymavlink.mavutil` picks a dialect, so it
is set here before anything else of pymavlink is imported; the codec itself is the generated
``pymavlink.dialects.v20.common`` module (every frame starts with the v2 magic 0xFD).
"""
from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"

from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

MAVLink = mavlink.MAVLink
MAVError = mavlink.MAVError

#: message id of pymavlink's pseudo messages (bad data, unknown ids)
BAD_DATA = mavlink.MAVLINK_MSG_ID_BAD_DATA
UNKNOWN = mavlink.MAVLINK_MSG_ID_UNKNOWN

# enums used across the package (kept as plain ints for the hot paths)
MAV_TYPE_QUADROTOR = mavlink.MAV_TYPE_QUADROTOR
MAV_TYPE_GCS = mavlink.MAV_TYPE_GCS
MAV_TYPE_ONBOARD_CONTROLLER = mavlink.MAV_TYPE_ONBOARD_CONTROLLER
MAV_AUTOPILOT_GENERIC = mavlink.MAV_AUTOPILOT_GENERIC
MAV_AUTOPILOT_ARDUPILOTMEGA = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
MAV_AUTOPILOT_PX4 = mavlink.MAV_AUTOPILOT_PX4
MAV_AUTOPILOT_INVALID = mavlink.MAV_AUTOPILOT_INVALID
MAV_MODE_FLAG_SAFETY_ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
MAV_CMD_COMPONENT_ARM_DISARM = mavlink.MAV_CMD_COMPONENT_ARM_DISARM
MAV_CMD_DO_SET_MODE = mavlink.MAV_CMD_DO_SET_MODE
MAV_CMD_NAV_LAND = mavlink.MAV_CMD_NAV_LAND
MAV_RESULT_ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
MAV_RESULT_TEMPORARILY_REJECTED = mavlink.MAV_RESULT_TEMPORARILY_REJECTED
MAV_RESULT_DENIED = mavlink.MAV_RESULT_DENIED
MAV_RESULT_UNSUPPORTED = mavlink.MAV_RESULT_UNSUPPORTED
MAV_RESULT_FAILED = mavlink.MAV_RESULT_FAILED
MAV_RESULT_IN_PROGRESS = mavlink.MAV_RESULT_IN_PROGRESS
MAV_STATE_STANDBY = mavlink.MAV_STATE_STANDBY
MAV_STATE_ACTIVE = mavlink.MAV_STATE_ACTIVE
MAV_STATE_CRITICAL = mavlink.MAV_STATE_CRITICAL
MAV_COMP_ID_AUTOPILOT1 = mavlink.MAV_COMP_ID_AUTOPILOT1
MAV_COMP_ID_ONBOARD_COMPUTER = mavlink.MAV_COMP_ID_ONBOARD_COMPUTER

RESULT_NAMES = {k: v.name for k, v in mavlink.enums["MAV_RESULT"].items()}
AUTOPILOT_NAMES = {k: v.name for k, v in mavlink.enums["MAV_AUTOPILOT"].items()}


def result_name(code: int) -> str:
    return RESULT_NAMES.get(int(code), f"MAV_RESULT_{int(code)}")


def autopilot_name(code: int) -> str:
    return AUTOPILOT_NAMES.get(int(code), f"MAV_AUTOPILOT_{int(code)}")
