"""Which command modes each autopilot accepts, and its flight-mode numbering.

The autopilot type comes from the vehicle's HEARTBEAT (``autopilot`` field, MAV_AUTOPILOT).
Command modes of the bridge (``command_mode`` parameter):

* ``motors``   -- SET_ACTUATOR_CONTROL_TARGET with the normalised rotor speeds (the AscTec direct
  motor mode). ArduPilot has no handler for this message; PX4 routed it to its mixer *inputs*
  (roll/pitch/yaw/thrust, never direct motors) and removed it in v1.14. So it is for vehicles that
  take direct actuator outputs: our simulated vehicle (MAV_AUTOPILOT_GENERIC).
* ``rates``    -- SET_ATTITUDE_TARGET, type_mask 128 (ignore attitude): body rates + normalised thrust.
  PX4: OFFBOARD mode. ArduPilot Copter 4.x: GUIDED (or GUIDED_NOGPS) mode only; it reads ``thrust``
  as a climb-rate demand (0.5 = hold altitude) unless GUID_OPTIONS bit 3 (value 8) selects thrust,
  and stops the vehicle when setpoints stop for GUID_TIMEOUT (default 3 s).
* ``attitude`` -- SET_ATTITUDE_TARGET, type_mask 7 (ignore rates): quaternion + normalised thrust.
  Same autopilot modes and thrust caveat as ``rates``.
* ``none``     -- telemetry only, no setpoints.

PX4 custom_mode: ``main_mode << 16 | sub_mode << 24``; DO_SET_MODE takes param2 = main, param3 = sub.
ArduPilot Copter custom_mode is the mode number; DO_SET_MODE param2 = number.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from . import mav

COMMAND_MODES = ("none", "motors", "rates", "attitude")

#: ArduPilot GUID_OPTIONS bit that makes SET_ATTITUDE_TARGET.thrust a thrust (not a climb rate)
GUID_OPTIONS_THRUST = 8


def _px4(main: int, sub: int = 0) -> int:
    return (main << 16) | (sub << 24)


@dataclass(frozen=True)
class AutopilotProfile:
    name: str
    autopilot: int
    command_modes: frozenset
    #: flight-mode name -> custom_mode as reported in HEARTBEAT
    modes: dict
    #: semantic name (offboard / land / hold) -> flight-mode name
    aliases: dict
    #: command mode -> why it is refused
    refusals: dict = field(default_factory=dict)
    #: flight modes in which the autopilot accepts external setpoints
    setpoint_modes: tuple = ()

    def do_set_mode_params(self, mode_name: str) -> tuple:
        """(param1 base_mode, param2, param3) of MAV_CMD_DO_SET_MODE for a flight mode."""
        name = self.aliases.get(mode_name, mode_name).upper()
        if name not in self.modes:
            raise ValueError(f"mode {mode_name!r} is unknown for {self.name} "
                             f"(known: {sorted(self.modes)} or {sorted(self.aliases)})")
        cm = self.modes[name]
        base = float(mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
        if self.autopilot == mav.MAV_AUTOPILOT_PX4:
            return base, float((cm >> 16) & 0xFF), float((cm >> 24) & 0xFF)
        return base, float(cm), 0.0

    def custom_mode_of(self, mode_name: str) -> int:
        name = self.aliases.get(mode_name, mode_name).upper()
        if name not in self.modes:
            raise ValueError(f"mode {mode_name!r} is unknown for {self.name} (known: {sorted(self.modes)})")
        return self.modes[name]

    def mode_from_set_mode(self, p2: float, p3: float) -> str | None:
        """Flight-mode name requested by DO_SET_MODE params (None if unknown)."""
        cm = _px4(int(p2), int(p3)) if self.autopilot == mav.MAV_AUTOPILOT_PX4 else int(p2)
        return self.mode_name(cm, strict=True)

    def mode_name(self, custom_mode: int, strict: bool = False) -> str | None:
        for k, v in self.modes.items():
            if v == custom_mode:
                return k
        if self.autopilot == mav.MAV_AUTOPILOT_PX4 and not strict:   # sub mode not in the table
            main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
            for k, v in self.modes.items():
                if v == _px4(main):
                    return k
            if main == 4:
                return f"AUTO.SUB{sub}"
        return None if strict else f"CUSTOM_{custom_mode}"


GENERIC = AutopilotProfile(
    name="generic (quad_mavlink sim_vehicle)", autopilot=mav.MAV_AUTOPILOT_GENERIC,
    command_modes=frozenset({"none", "motors", "rates", "attitude"}),
    modes={"OFFBOARD": 1, "LAND": 2},
    aliases={"offboard": "OFFBOARD", "land": "LAND"},
    setpoint_modes=("OFFBOARD",))

PX4 = AutopilotProfile(
    name="PX4", autopilot=mav.MAV_AUTOPILOT_PX4,
    command_modes=frozenset({"none", "rates", "attitude"}),
    modes={"MANUAL": _px4(1), "ALTCTL": _px4(2), "POSCTL": _px4(3), "AUTO.TAKEOFF": _px4(4, 2),
           "AUTO.LOITER": _px4(4, 3), "AUTO.MISSION": _px4(4, 4), "AUTO.RTL": _px4(4, 5),
           "AUTO.LAND": _px4(4, 6), "ACRO": _px4(5), "OFFBOARD": _px4(6), "STABILIZED": _px4(7)},
    aliases={"offboard": "OFFBOARD", "land": "AUTO.LAND", "hold": "AUTO.LOITER"},
    refusals={"motors": "PX4 has no direct-motor MAVLink input: SET_ACTUATOR_CONTROL_TARGET fed its mixer "
                        "inputs (roll/pitch/yaw/thrust) and was removed in PX4 v1.14; use command_mode "
                        "'rates' (OFFBOARD mode)"},
    setpoint_modes=("OFFBOARD",))

ARDUPILOT = AutopilotProfile(
    name="ArduPilot Copter", autopilot=mav.MAV_AUTOPILOT_ARDUPILOTMEGA,
    command_modes=frozenset({"none", "rates", "attitude"}),
    modes={"STABILIZE": 0, "ACRO": 1, "ALT_HOLD": 2, "AUTO": 3, "GUIDED": 4, "LOITER": 5, "RTL": 6,
           "CIRCLE": 7, "LAND": 9, "POSHOLD": 16, "BRAKE": 17, "GUIDED_NOGPS": 20, "SMART_RTL": 21},
    aliases={"offboard": "GUIDED", "land": "LAND", "hold": "LOITER"},
    refusals={"motors": "ArduPilot has no handler for SET_ACTUATOR_CONTROL_TARGET; use command_mode 'rates' "
                        "(GUIDED or GUIDED_NOGPS mode, GUID_OPTIONS bit 3 = 8 for thrust)"},
    setpoint_modes=("GUIDED", "GUIDED_NOGPS"))

PROFILES = {p.autopilot: p for p in (GENERIC, PX4, ARDUPILOT)}


def profile_for(autopilot: int) -> AutopilotProfile | None:
    return PROFILES.get(int(autopilot))


def profile_by_name(name: str) -> AutopilotProfile:
    by = {"generic": GENERIC, "px4": PX4, "ardupilot": ARDUPILOT}
    if name not in by:
        raise ValueError(f"unknown autopilot {name!r} (known: {sorted(by)})")
    return by[name]


def check_command_mode(autopilot: int, command_mode: str, allow_unknown: bool = False) -> tuple:
    """(ok, message): can the connected autopilot take ``command_mode``? The message says why not."""
    if command_mode not in COMMAND_MODES:
        return False, f"unknown command_mode {command_mode!r} (known: {list(COMMAND_MODES)})"
    if command_mode == "none":
        return True, "telemetry only"
    prof = profile_for(autopilot)
    if prof is None:
        if allow_unknown:
            return True, f"autopilot {mav.autopilot_name(autopilot)} not in the compatibility table (allowed by " \
                         f"allow_unknown_autopilot)"
        return False, (f"command_mode '{command_mode}' refused: autopilot {mav.autopilot_name(autopilot)} is not in "
                       f"the compatibility table (generic/sim_vehicle, PX4, ArduPilot); set "
                       f"allow_unknown_autopilot to try anyway")
    if command_mode in prof.command_modes:
        return True, f"{prof.name} accepts '{command_mode}' in mode(s) {list(prof.setpoint_modes)}"
    return False, f"command_mode '{command_mode}' refused for {prof.name}: {prof.refusals.get(command_mode, '')}"


def compatibility_table() -> list:
    """Rows (autopilot, motors, rates, attitude) for the README."""
    rows = []
    for p in (GENERIC, PX4, ARDUPILOT):
        rows.append((p.name, *("yes" if m in p.command_modes else "no" for m in ("motors", "rates", "attitude"))))
    return rows
