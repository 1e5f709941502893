"""The simulated vehicle's MAVLink autopilot, without sockets or clocks (like PX4's SIH).

:class:`VehicleCore` wraps the project's plant (``quad_sim.simulator.Simulator``), the project's
on-board rate loop, the flight core's inner loop (``quad_control.inner_loop.InnerLoop``: supervisor +
RD1 rate loop + L1 + allocation, with the design whose inner mode is attitude so that attitude setpoints
fly through its Euler law), and speaks MAVLink:

* :meth:`VehicleCore.step` advances one physics step (1 ms) and returns the telemetry due:
  HIGHRES_IMU from the IMU model (magnetometer and pressure fields flagged when those models
  delivered), SCALED_PRESSURE, GPS_RAW_INT (stamped with the capture time), ATT_POS_MOCAP from the
  motion-capture model (capture time), ATTITUDE_QUATERNION + LOCAL_POSITION_NED (the autopilot's
  "estimate" is the truth, as in PX4 SIH's ground-truth mode), ATTITUDE for ground stations,
  HEARTBEAT and SYS_STATUS (a simple battery model) at 1 Hz, STATUSTEXT on failsafe transitions.
* :meth:`VehicleCore.handle` processes one received message and returns the replies:
  SET_ACTUATOR_CONTROL_TARGET (motors: controls[0..3] = rotor speeds n in [0, 1], group
  ``actuator_group``), SET_ATTITUDE_TARGET (type_mask bit 128: body rates + thrust; else the
  quaternion + thrust; thrust normalised by ``vehicle.thrust_max``), COMMAND_LONG
  (ARM_DISARM, DO_SET_MODE, NAV_LAND) with COMMAND_ACK, SET_MODE, TIMESYNC, PARAM_* (a few).

Setpoints are taken only in the setpoint flight mode (OFFBOARD; GUIDED when emulating ArduPilot)
and only if finite and in range (else rejected and counted). Failsafe (the supervisor): when no
valid setpoint arrived for ``setpoint_timeout`` while armed, hover for ``failsafe_hover_s`` (level,
vertical speed held), then descend at ``descent_rate``, detect the ground, idle, disarm. Setpoints
resuming during the hover recover normal flight. Mode LAND takes the same path (setpoints are
ignored in LAND). Arming needs a fresh setpoint stream (``arm_requires_setpoint``, the PX4
offboard rule); disarming in the air needs the force code 21196.

Emulation (``autopilot``): ``generic`` (default; every command mode, everything streamed at full rate,
boots in OFFBOARD), ``px4`` or ``ardupilot``, closely enough for the bring-up (quad_bringup.vehicle_fly)
to be tested against them:

* both: HEARTBEAT autopilot field and mode numbering, no SET_ACTUATOR_CONTROL_TARGET, the vehicle boots in
  a mode that takes no setpoints (PX4 AUTO.LOITER, ArduPilot STABILIZE), streams answer
  MAV_CMD_SET_MESSAGE_INTERVAL (``message_interval_cmd`` false: MAV_RESULT_UNSUPPORTED, old firmware) and
  REQUEST_DATA_STREAM, AUTOPILOT_VERSION on MAV_CMD_REQUEST_MESSAGE, SYS_STATUS with the pre-arm bit, the
  hover-throttle parameter (``hover_throttle``: normalised thrust 1.0 = vehicle weight / hover throttle);
  LAND mode descends, detects the ground and disarms; ``withhold`` lists messages never sent (a missing
  stream).
* PX4: OFFBOARD (entered and armed only with a setpoint stream flowing, > 2 Hz), MPC_THR_HOVER, a default
  stream set (``streams: default``; ``on_request``: nothing until requested), HIGHRES_IMU and ESTIMATOR_STATUS;
  offboard loss (no setpoint for ``setpoint_timeout``): failsafe, mode AUTO.LOITER (hold), then AUTO.LAND.
* ArduPilot: GUIDED (armable without setpoints), nothing streamed until requested, SCALED_IMU / RAW_IMU in
  ArduPilot's units (mG, mrad/s, mgauss; no HIGHRES_IMU), GUID_OPTIONS (without bit 3 the thrust field is a
  climb-rate demand, 0.5 = hold), GUID_TIMEOUT (no setpoint for that long: level hover, vertical speed held,
  then descent), MOT_THST_HOVER, a disarm request refused (MAV_RESULT_FAILED) while a fresh setpoint
  commands thrust (ArduPilot detects no landing then), LAND disarms after touch-down.

Outgoing messages are ``(dest, msg)`` pairs with dest ``"link"`` (companion / bridge endpoint),
``"gcs"`` (ground station endpoint), ``"all"`` or ``"reply"`` (the endpoint the request came from).
"""
from __future__ import annotations

import math

import numpy as np

from quad_common.params import ParamSpec, validate
from quad_common.rotations import G0, euler_from_quat, quat_from_euler
from quad_common.types import MODE_ATTITUDE, MODE_RATES, InnerCommand
from quad_common.vehicle import VehicleParams
from quad_control.designs import INNER_MODE
from quad_control.inner_loop import InnerLoop
from quad_control.supervisor import ARMED, DESCENT, DISARMED, FALLBACK_HOVER, LANDED, STATE_NAMES
from quad_sim.simulator import Simulator

from . import autopilot as AP
from . import convert as CV
from . import mav
from .mav import mavlink as ML

VEHICLE_PARAMS = [
    ParamSpec("autopilot", "generic", "autopilot emulated in HEARTBEAT / modes / accepted setpoints",
              choices=("generic", "px4", "ardupilot")),
    ParamSpec("system_id", 1, "vehicle MAVLink system id", 1, 255),
    ParamSpec("component_id", 1, "vehicle MAVLink component id (1 = autopilot)", 1, 255),
    ParamSpec("setpoint_timeout", 0.2, "failsafe when no valid setpoint arrived for this long while armed (s)",
              0.005, 10.0),
    ParamSpec("failsafe_hover_s", 2.0, "failsafe: hover this long before descending (s)", 0.0, 60.0),
    ParamSpec("descent_rate", 0.5, "failsafe / LAND descent speed (m/s)", 0.05, 5.0),
    ParamSpec("arm_requires_setpoint", True, "arming needs a fresh setpoint stream (PX4 offboard rule)"),
    ParamSpec("actuator_group", 0, "SET_ACTUATOR_CONTROL_TARGET group carrying the rotor speeds", 0, 255),
    ParamSpec("imu_decimation", 1, "send HIGHRES_IMU for every k-th IMU sample", 1, 1000),
    ParamSpec("telemetry_rate", 100.0, "ATTITUDE_QUATERNION + LOCAL_POSITION_NED rate on the link (Hz)", 1.0, 1000.0),
    ParamSpec("gcs_rate", 20.0, "ATTITUDE / LOCAL_POSITION_NED / ATTITUDE_QUATERNION rate to the GCS (Hz)", 0.5, 200.0),
    ParamSpec("mocap_to_link", True, "send the motion-capture samples as ATT_POS_MOCAP on the link"),
    ParamSpec("guid_options", 0, "ArduPilot emulation: value of the GUID_OPTIONS parameter", 0, 2**16 - 1),
    ParamSpec("guid_timeout", 3.0, "ArduPilot emulation: GUID_TIMEOUT, setpoint loss in GUIDED (s)", 0.1, 30.0),
    ParamSpec("hover_throttle", 0.0, "PX4 / ArduPilot emulation: MPC_THR_HOVER / MOT_THST_HOVER (normalised thrust "
              "1.0 = vehicle weight / this); 0 = vehicle weight / vehicle.thrust_max", 0.0, 0.95),
    ParamSpec("streams", "default", "link streams before any request: default (generic: everything at full rate; "
              "PX4: its onboard set; ArduPilot: nothing) or on_request (nothing until requested)",
              choices=("default", "on_request")),
    ParamSpec("message_interval_cmd", True, "answer MAV_CMD_SET_MESSAGE_INTERVAL (false: UNSUPPORTED, as old "
              "firmware; REQUEST_DATA_STREAM still works)"),
    ParamSpec("withhold", "", "comma-separated message names the vehicle never sends (a missing stream)"),
    ParamSpec("start_mode", "", "flight mode at boot (empty: generic OFFBOARD, PX4 AUTO.LOITER, ArduPilot "
              "STABILIZE)"),
    ParamSpec("battery_capacity_ah", 2.1, "battery capacity (Ah), 3S LiPo [A]", 0.1, 100.0),
    ParamSpec("start_position", [0.0, 0.0, 0.0], "start position NED (m); landed if r_D >= 0", -1e4, 1e4),
    ParamSpec("start_yaw", 0.0, "start heading NED (rad)", -7.0, 7.0),
]

_FORCE_DISARM = 21196.0

#: messages each emulated autopilot can send on the link (ATT_POS_MOCAP: the simulator's motion-capture
#: stand-in, requested like a stream)
SENDABLE = {
    "generic": {"HIGHRES_IMU", "SCALED_IMU", "RAW_IMU", "ATTITUDE_QUATERNION", "LOCAL_POSITION_NED", "SYS_STATUS",
                "ESTIMATOR_STATUS", "SCALED_PRESSURE", "GPS_RAW_INT", "ATT_POS_MOCAP", "ATTITUDE"},
    "px4": {"HIGHRES_IMU", "SCALED_IMU", "ATTITUDE_QUATERNION", "LOCAL_POSITION_NED", "SYS_STATUS", "ESTIMATOR_STATUS",
            "SCALED_PRESSURE", "GPS_RAW_INT", "ATT_POS_MOCAP", "ATTITUDE"},
    "ardupilot": {"SCALED_IMU", "RAW_IMU", "ATTITUDE_QUATERNION", "LOCAL_POSITION_NED", "SYS_STATUS",
                  "SCALED_PRESSURE", "GPS_RAW_INT", "ATT_POS_MOCAP", "ATTITUDE"},
}
#: REQUEST_DATA_STREAM groups (MAV_DATA_STREAM_*) -> the messages they carry
DATA_STREAMS = {1: ("RAW_IMU", "SCALED_IMU", "HIGHRES_IMU", "SCALED_PRESSURE", "GPS_RAW_INT"), 2: ("SYS_STATUS",),
                6: ("LOCAL_POSITION_NED",), 10: ("ATTITUDE", "ATTITUDE_QUATERNION")}
_FIRMWARE = {"generic": (0, 1, 0, 0), "px4": (1, 15, 0, 255), "ardupilot": (4, 7, 0, 0)}   # major minor patch type
_HOVER_PARAM = {"px4": "MPC_THR_HOVER", "ardupilot": "MOT_THST_HOVER"}
_START_MODE = {"generic": "OFFBOARD", "px4": "AUTO.LOITER", "ardupilot": "STABILIZE"}
_IMU_MSGS = ("HIGHRES_IMU", "SCALED_IMU", "RAW_IMU")


def default_intervals(autopilot: str, streams: str, telemetry_rate: float, mocap: bool, imu_decimation: int) -> dict:
    """Link streams at boot: {message: interval s} (0 = with every sample of its sensor model)."""
    if streams == "on_request" or autopilot == "ardupilot":
        return {}
    if autopilot == "px4":          # PX4's onboard-mode set (a subset, at its default rates)
        return {"HIGHRES_IMU": 1 / 50, "ATTITUDE_QUATERNION": 1 / 50, "LOCAL_POSITION_NED": 1 / 30,
                "SYS_STATUS": 1 / 5, "ESTIMATOR_STATUS": 1 / 5}
    d = {"HIGHRES_IMU": 0.0 if imu_decimation <= 1 else None, "ATTITUDE_QUATERNION": 1.0 / telemetry_rate,
         "LOCAL_POSITION_NED": 1.0 / telemetry_rate, "SYS_STATUS": 1.0, "SCALED_PRESSURE": 0.0, "GPS_RAW_INT": 0.0}
    if mocap:
        d["ATT_POS_MOCAP"] = 0.0
    return d


class VehicleCore:
    def __init__(self, vehicle: VehicleParams, sim_params: dict | None = None, params: dict | None = None,
                 seed: int = 0, on_setpoint=None):
        self.cfg = c = validate(VEHICLE_PARAMS, dict(params or {}))
        self.vehicle = vehicle
        self.sim = Simulator(vehicle, sim_params or {}, seed=seed)
        self.dt = self.sim.dt
        self.ap = c["autopilot"]
        self.profile = AP.profile_by_name(c["autopilot"])
        sp_timeout = c["guid_timeout"] if self.ap == "ardupilot" else c["setpoint_timeout"]
        # the inner loop of the flight core; the design is the one whose inner loop takes attitude commands
        # (its Euler law flies SET_ATTITUDE_TARGET quaternions; rates fly as with every design)
        att_design = next(d for d, m in INNER_MODE.items() if m == MODE_ATTITUDE)
        self.inner = InnerLoop(vehicle, {"design": att_design, "supervisor": {
            "command_timeout": sp_timeout, "fallback_hover_time": c["failsafe_hover_s"],
            "descent_rate": c["descent_rate"], "estimate_timeout": 0.1, "imu_timeout": 0.05, "recover": True,
            "require_estimate": True}})
        self.sysid, self.compid = c["system_id"], c["component_id"]
        self.start_mode = c["start_mode"].upper() or _START_MODE[self.ap]
        self.profile.custom_mode_of(self.start_mode)        # (raises on a mode the autopilot does not have)
        self.sp_timeout = sp_timeout
        self.on_setpoint = on_setpoint          # callback(kind, vehicle_time_us) for latency measurement
        self.params = {"SP_TIMEOUT": float(sp_timeout), "FS_HOVER_S": float(c["failsafe_hover_s"])}
        if self.ap == "ardupilot":
            self.params["GUID_OPTIONS"] = float(c["guid_options"])
            self.params["GUID_TIMEOUT"] = float(c["guid_timeout"])
        weight = vehicle.mass * G0
        hover = c["hover_throttle"] or min(0.95, weight / vehicle.thrust_max)
        if self.ap in _HOVER_PARAM:
            self.params[_HOVER_PARAM[self.ap]] = float(hover)
        self.withhold = {x.strip().upper() for x in c["withhold"].split(",") if x.strip()}
        self.sendable = SENDABLE[self.ap] - self.withhold
        self.counts = {k: 0 for k in ("setpoints_motors", "setpoints_rates", "setpoints_attitude",
                                      "setpoints_rejected", "setpoints_ignored_mode", "setpoints_unsupported",
                                      "commands", "acks_accepted", "acks_denied", "failsafe_events",
                                      "other_target", "unhandled", "interval_requests", "disarm_refused")}
        self.events: list = []               # (t, text) failsafe and mode transitions
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        c = self.cfg
        r = c["start_position"]
        landed = r[2] >= 0.0
        self.sim.reset(r=(r[0], r[1], min(r[2], 0.0)), yaw=c["start_yaw"], landed=landed)
        self.mode = self.start_mode
        self.intervals = default_intervals(self.ap, c["streams"], c["telemetry_rate"], c["mocap_to_link"],
                                           c["imu_decimation"])
        self._next_msg: dict = {}
        self._t_seen = -math.inf            # newest valid setpoint in any mode (PX4: OFFBOARD needs a stream)
        self._thr_norm = 0.0                # its normalised thrust (ArduPilot: no disarm while thrust commanded)
        self._land_pending = False
        self.inner.reset(self.sim.t)
        self._n_out = np.zeros(4)
        self._n_sp = [0.0] * 4
        self._sp_kind = None
        self._sp_cmd: InnerCommand | None = None
        self._t_sp = -math.inf
        self._gyro = (0.0, 0.0, 0.0)
        self._pending_mag = None
        self._k_imu = 0
        self._next_tel = 0.0
        self._next_gcs = 0.0
        self._next_hb = 0.0
        self._next_est = 0.0
        self._consumed_ah = 0.0
        self._current = 0.0
        self._last_state = self.sup.state

    @property
    def sup(self):
        """The inner loop's supervisor (a new one after each reset)."""
        return self.inner.sup

    @property
    def t(self) -> float:
        return self.sim.t

    @property
    def k(self) -> int:
        return int(round(self.sim.t / self.dt))

    @property
    def armed(self) -> bool:
        return self.sup.state != DISARMED

    @property
    def state_name(self) -> str:
        return STATE_NAMES[self.sup.state]

    def _setpoint_fresh(self) -> bool:
        return self.t - self._t_sp <= self.cfg["setpoint_timeout"]

    # ------------------------------------------------------------------ messages out
    def heartbeat(self):
        base = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mav.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0)
        s = self.sup.state
        status = (mav.MAV_STATE_CRITICAL if s in (FALLBACK_HOVER, DESCENT) else
                  mav.MAV_STATE_ACTIVE if s in (ARMED, LANDED) else mav.MAV_STATE_STANDBY)
        return ML.MAVLink_heartbeat_message(mav.MAV_TYPE_QUADROTOR, self.profile.autopilot, base,
                                            self.profile.custom_mode_of(self.mode), status, 3)

    def _statustext(self, severity: int, text: str):
        self.events.append((round(self.t, 3), text))
        return ML.MAVLink_statustext_message(severity, text.encode()[:50], 0, 0)

    def _sys_status(self):
        cap = self.cfg["battery_capacity_ah"]
        rem = max(0.0, 1.0 - self._consumed_ah / cap)
        volt = 3.0 * (3.5 + 0.7 * rem) - 0.015 * self._current
        # gyro acc mag baro ... motor outputs, battery, pre-arm checks (healthy: the simulated vehicle has no
        # failing sensor)
        sensors = 0x3F | 0x20000 | 0x200000 | ML.MAV_SYS_STATUS_PREARM_CHECK
        return ML.MAVLink_sys_status_message(sensors, sensors, sensors, 200, int(volt * 1000),
                                             int(self._current * 100), int(round(rem * 100)), 0, 0, 0, 0, 0, 0)

    # ------------------------------------------------------------------ the step
    def step(self) -> list:
        """One physics step; returns the (dest, msg) pairs due."""
        out = []
        sim, inner, dt = self.sim, self.inner, self.dt
        t = sim.t
        if self._land_pending:
            self._land_pending = False
            self._begin_landing(t)
        n = self._n_out
        if inner.state == ARMED and self._sp_kind == "motors":
            n = inner.sup.gate(self._n_sp)        # direct rotor speeds (generic vehicle), gated by the supervisor
        sim.step(n)
        t = sim.t
        imu = baro = gps = vis = None
        for m in sim.measurements:
            kind = type(m).__name__
            if kind == "ImuSample":
                imu = m
            elif kind == "BaroSample":
                baro = m
            elif kind == "MagSample":
                self._pending_mag = m
            elif kind == "GpsSample":
                gps = m
            elif kind == "VisionSample":
                vis = m
        if imu is not None:
            g = imu.gyro
            self._gyro = (float(g[0]), float(g[1]), float(g[2]))
            # the autopilot's estimate is the truth (as PX4 SIH): with every sample in flight, at 100 Hz on the
            # ground; the inner loop steps in flight, on the ground (disarmed) only its supervisor sees the IMU
            # (a full step per sample costs the real-time vehicle its 1 ms budget on a loaded machine)
            if inner.state != DISARMED or imu.t >= self._next_est:
                self._next_est = imu.t + 0.01
                inner.feed_estimate(sim.nav_state(), imu.t)
            prev = inner.state
            if prev == DISARMED:
                inner.sup.feed_imu(imu.gyro, imu.accel, imu.t)
                self._n_out[:] = 0.0
            else:
                o = inner.step(imu)
                self._n_out = np.array(o.n, dtype=float)
                if o.state != prev:
                    out.extend(self._on_state_change(prev, o.state))
            self._k_imu += 1
            if self._k_imu >= self.cfg["imu_decimation"]:
                self._k_imu = 0
                if self.intervals.get("HIGHRES_IMU") == 0.0 and "HIGHRES_IMU" in self.sendable:
                    out.append(("link", self._highres(imu, baro)))
            for name in _IMU_MSGS:
                if self._due(name, t, sample=name != "HIGHRES_IMU" or self.intervals.get(name) != 0.0):
                    out.append(("link", self._highres(imu, baro) if name == "HIGHRES_IMU" else
                                self._scaled_imu(imu, name)))
        if baro is not None:
            out.append((self._link_copy("SCALED_PRESSURE", t), ML.MAVLink_scaled_pressure_message(
                CV.msec(baro.t), baro.pressure_pa * 0.01, 0.0, 2000, 0)))
        if gps is not None:
            out.append((self._link_copy("GPS_RAW_INT", t), ML.MAVLink_gps_raw_int_message(
                CV.usec(gps.t_capture), 3, int(round(gps.lat_deg * 1e7)), int(round(gps.lon_deg * 1e7)),
                int(round(gps.alt_m * 1000)), 80, 120,
                int(round(math.hypot(gps.v_ned[0], gps.v_ned[1]) * 100)) & 0xFFFF,
                int(round(math.degrees(math.atan2(gps.v_ned[1], gps.v_ned[0])) % 360.0 * 100)) % 36000, 12,
                0, int(gps.h_acc_m * 1000), int(gps.v_acc_m * 1000), 100, 0, 0)))
        if vis is not None and self._due("ATT_POS_MOCAP", t):
            q = quat_from_euler(0.0, 0.0, vis.yaw)
            out.append(("link", ML.MAVLink_att_pos_mocap_message(
                CV.usec(vis.t_capture), [float(x) for x in q], float(vis.r[0]), float(vis.r[1]), float(vis.r[2]),
                [0.0] * 21)))
        st_msgs = None
        for name in ("ATTITUDE_QUATERNION", "LOCAL_POSITION_NED", "ATTITUDE"):
            if self._due(name, t, sample=False):
                st_msgs = st_msgs or self._state_msgs(True)
                out.append(("link", st_msgs[("ATTITUDE_QUATERNION", "LOCAL_POSITION_NED", "ATTITUDE").index(name)]))
        if self._due("SYS_STATUS", t, sample=False):
            out.append(("link", self._sys_status()))
        if self._due("ESTIMATOR_STATUS", t, sample=False):
            out.append(("link", self._estimator_status()))
        if t >= self._next_gcs - 1e-9:
            self._next_gcs = t + 1.0 / self.cfg["gcs_rate"]
            out.extend(("gcs", m) for m in self._state_msgs(True))
        if t >= self._next_hb - 1e-9:
            self._next_hb = t + 1.0
            out.append(("all", self.heartbeat()))
            out.append(("gcs", self._sys_status()))
        # battery: current from the rotor thrust (about 1.2 A per N, hover ~6 A) [A]
        f = float(sum(sim.rotor_forces()))
        self._current = 0.3 + 1.2 * f
        self._consumed_ah += self._current * dt / 3600.0
        return out

    def _link_copy(self, name: str, t: float) -> str:
        return "all" if self._due(name, t) else "gcs"

    def _due(self, name: str, t: float, sample: bool = True) -> bool:
        """Is message ``name`` due on the link at ``t``? Interval 0 = every sample of its sensor model
        (``sample``), None / absent = off."""
        iv = self.intervals.get(name)
        if iv is None or name not in self.sendable:
            return False
        if iv == 0.0:
            return sample
        nxt = self._next_msg.get(name)
        if nxt is not None and t < nxt - 1e-9:
            return False
        # next due one interval on, on the grid (the mean rate is the requested one), unless that is past
        n = nxt + iv if nxt is not None else t + iv
        self._next_msg[name] = n if n > t else t + iv
        return True

    def _scaled_imu(self, imu, name: str):
        """SCALED_IMU / RAW_IMU in ArduPilot's units: mG, mrad/s, mgauss (RAW_IMU: time in us)."""
        a, g = imu.accel, imu.gyro
        mg = self._pending_mag
        m = [int(round(float(x) / CV.GAUSS * 1000.0)) for x in mg.field_b] if mg is not None else [0, 0, 0]

        def i16(x):
            return max(-32767, min(32767, int(round(x))))
        acc = [i16(float(x) / G0 * 1000.0) for x in a]
        gyr = [i16(float(x) * 1000.0) for x in g]
        if name == "SCALED_IMU":
            return ML.MAVLink_scaled_imu_message(CV.msec(imu.t), *acc, *gyr, *(i16(x) for x in m), 0)
        return ML.MAVLink_raw_imu_message(CV.usec(imu.t), *acc, *gyr, *(i16(x) for x in m), 0, 0)

    def _estimator_status(self):
        ok = (ML.ESTIMATOR_ATTITUDE | ML.ESTIMATOR_VELOCITY_HORIZ | ML.ESTIMATOR_VELOCITY_VERT |
              ML.ESTIMATOR_POS_HORIZ_REL | ML.ESTIMATOR_POS_VERT_ABS | ML.ESTIMATOR_PRED_POS_HORIZ_REL)
        return ML.MAVLink_estimator_status_message(CV.usec(self.t), ok, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.01, 0.01)

    def _begin_landing(self, t: float) -> None:
        """LAND mode: descend at ``descent_rate``, detect the ground, idle, disarm (the supervisor's
        descent path, entered at once; on the ground straight to the landed idle)."""
        sup = self.sup
        if sup.state == ARMED or sup.state == FALLBACK_HOVER:
            if self.sim.state.on_ground:
                sup._set(LANDED, t, "mode LAND on the ground")          # (vehicle core: emulated autopilot)
            else:
                if sup.state == ARMED:
                    sup._enter_fallback(t, "mode LAND")
                sup._land_timer = 0.0
                sup._set(DESCENT, t, "mode LAND: descending")

    def _highres(self, imu, baro):
        fu = CV.HIRES_ACC | CV.HIRES_GYRO
        mx = my = mz = 0.0
        p = 0.0
        mg = self._pending_mag
        if mg is not None:
            fu |= CV.HIRES_MAG
            mx, my, mz = (float(x) / CV.GAUSS for x in mg.field_b)
            self._pending_mag = None
        if baro is not None:
            fu |= CV.HIRES_ABS_PRESSURE
            p = baro.pressure_pa * 0.01
        a, g = imu.accel, imu.gyro
        return ML.MAVLink_highres_imu_message(CV.usec(imu.t), float(a[0]), float(a[1]), float(a[2]), float(g[0]),
                                              float(g[1]), float(g[2]), mx, my, mz, p, 0.0, 0.0, 20.0, fu, 0)

    def _state_msgs(self, gcs: bool) -> list:
        st = self.sim.state
        tm = CV.msec(st.t)
        q = [float(x) for x in st.q]
        w = [float(x) for x in st.omega]
        msgs = [ML.MAVLink_attitude_quaternion_message(tm, q[0], q[1], q[2], q[3], w[0], w[1], w[2], [0.0] * 4),
                ML.MAVLink_local_position_ned_message(tm, float(st.r[0]), float(st.r[1]), float(st.r[2]),
                                                      float(st.v[0]), float(st.v[1]), float(st.v[2]))]
        if gcs:
            phi, theta, psi = (float(x) for x in euler_from_quat(st.q))
            msgs.append(ML.MAVLink_attitude_message(tm, phi, theta, psi, w[0], w[1], w[2]))
        return msgs

    def _on_state_change(self, prev: int, s: int) -> list:
        out = []
        if s == FALLBACK_HOVER:
            self.counts["failsafe_events"] += 1
            out.append(("all", self._statustext(2, f"failsafe: {self.sup.reason}; hover")))
            if self.ap == "px4" and self.mode == "OFFBOARD":
                self.mode = "AUTO.LOITER"          # PX4 offboard loss: failsafe out of OFFBOARD (hold, then land)
        elif s == DESCENT:
            if self.mode in self.profile.setpoint_modes or self.mode == self.profile.aliases.get("hold"):
                out.append(("all", self._statustext(2, "failsafe: descending")))
                if self.ap == "px4":
                    self.mode = "AUTO.LAND"
        elif s == LANDED:
            out.append(("all", self._statustext(4, f"landed ({self.sup.reason})")))
        elif s == DISARMED:
            out.append(("all", self._statustext(5, f"disarmed: {self.sup.reason}")))
        elif s == ARMED and prev in (FALLBACK_HOVER, DESCENT):
            out.append(("all", self._statustext(5, "setpoints recovered")))
        out.append(("all", self.heartbeat()))
        return out

    # ------------------------------------------------------------------ messages in
    def _for_us(self, ts: int, tc: int | None = None) -> bool:
        if ts not in (0, self.sysid) or (tc is not None and tc not in (0, self.compid)):
            self.counts["other_target"] += 1
            return False
        return True

    def handle(self, m, now_ns: int | None = None) -> list:
        """Process one valid incoming message; returns (dest, msg) replies."""
        name = m.get_type()
        if name == "SET_ACTUATOR_CONTROL_TARGET":
            if self._for_us(m.target_system, m.target_component):
                self._on_actuators(m)
            return []
        if name == "SET_ATTITUDE_TARGET":
            if self._for_us(m.target_system, m.target_component):
                self._on_attitude_target(m)
            return []
        if name == "COMMAND_LONG":
            if not self._for_us(m.target_system, m.target_component):
                return []
            return self._on_command(m)
        if name == "SET_MODE":
            if not self._for_us(m.target_system):
                return []
            mode = self.profile.mode_name(int(m.custom_mode), strict=True)
            if mode is not None:
                return self._set_mode(mode)
            return []
        if name == "TIMESYNC":
            if m.tc1 == 0:
                tc1 = now_ns if now_ns is not None else int(round(self.t * 1e9))
                return [("reply", ML.MAVLink_timesync_message(int(tc1), int(m.ts1)))]
            return []
        if name in ("PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"):
            return self._on_param(m)
        if name == "REQUEST_DATA_STREAM":
            if self._for_us(m.target_system, m.target_component):
                self._on_data_stream(m)
            return []
        if name not in ("HEARTBEAT", "SYSTEM_TIME", "RADIO_STATUS"):
            self.counts["unhandled"] += 1
        return []

    def _on_data_stream(self, m) -> None:
        """REQUEST_DATA_STREAM (old firmware's stream request): every message of the group at req_message_rate."""
        groups = DATA_STREAMS if int(m.req_stream_id) == 0 else {int(m.req_stream_id): DATA_STREAMS.get(
            int(m.req_stream_id), ())}
        for names in groups.values():
            for n in names:
                if n in self.sendable:
                    on = int(m.start_stop) == 1 and int(m.req_message_rate) > 0
                    self.intervals[n] = 1.0 / int(m.req_message_rate) if on else None
                    self._next_msg.pop(n, None)

    def _on_message_interval(self, m) -> list:
        cmd = int(m.command)
        if not self.cfg["message_interval_cmd"]:
            return self._ack(cmd, mav.MAV_RESULT_UNSUPPORTED)
        self.counts["interval_requests"] += 1
        msg_id, iv = int(round(m.param1)), float(m.param2)
        name = next((n for n in SENDABLE["generic"] if getattr(ML, f"MAVLINK_MSG_ID_{n}") == msg_id), None)
        if name is None or name not in self.sendable:
            return self._ack(cmd, mav.MAV_RESULT_DENIED)
        if iv < 0.0:
            self.intervals[name] = None
        elif iv == 0.0:
            self.intervals[name] = default_intervals(self.ap, "default", self.cfg["telemetry_rate"], True,
                                                     1).get(name)
        else:
            self.intervals[name] = max(iv * 1e-6, 0.0)        # faster than its sensor: with every sample
            if name in _IMU_MSGS and iv * 1e-6 <= self.dt * 1.01:
                self.intervals[name] = 0.0
        self._next_msg.pop(name, None)
        return self._ack(cmd, mav.MAV_RESULT_ACCEPTED)

    def _autopilot_version(self):
        ma, mi, pa, ty = _FIRMWARE[self.ap]
        v = (ma << 24) | (mi << 16) | (pa << 8) | ty
        return ML.MAVLink_autopilot_version_message(0, v, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 0)

    def _accepting_setpoints(self, kind: str) -> bool:
        if kind == "motors" and self.profile.autopilot != mav.MAV_AUTOPILOT_GENERIC:
            self.counts["setpoints_unsupported"] += 1     # PX4 >= 1.14 / ArduPilot: no handler
            return False
        if self.mode not in self.profile.setpoint_modes:
            self.counts["setpoints_ignored_mode"] += 1
            return False
        return True

    def _on_actuators(self, m) -> None:
        if int(m.group_mlx) != self.cfg["actuator_group"] or not self._accepting_setpoints("motors"):
            return
        n = CV.controls_to_rotors(m.controls)
        if n is None:
            self.counts["setpoints_rejected"] += 1
            return
        self._n_sp = n
        self._sp_kind = "motors"
        self._t_sp = self.t
        self.counts["setpoints_motors"] += 1
        # the supervisor sees the rotor command as an inner-loop command with its thrust
        cmd = InnerCommand(mode=MODE_RATES, thrust=float(np.sum(self.vehicle.rotor_force(np.array(n)))))
        self.inner.feed_command(cmd, self.t)
        if self.on_setpoint is not None:
            self.on_setpoint("motors", int(m.time_usec))

    def _thrust_n(self, thr: float) -> float:
        """Normalised thrust -> N as the emulated autopilot reads it: generic thrust_max; PX4 and ArduPilot
        (GUID_OPTIONS bit 3) weight / hover throttle; ArduPilot without bit 3 a climb-rate demand (0.5 = hold,
        0 / 1 = 2.5 m/s down / up, its PILOT_SPEED defaults) flown by a vertical-speed loop (gain 3 /s)."""
        weight = self.vehicle.mass * G0
        if self.ap == "generic":
            return thr * self.vehicle.thrust_max
        hover = self.params[_HOVER_PARAM[self.ap]]
        if self.ap == "ardupilot" and not int(self.params.get("GUID_OPTIONS", 0)) & AP.GUID_OPTIONS_THRUST:
            v_up_dem = (thr - 0.5) * 2.0 * 2.5
            v_up = -float(self.sim.state.v[2])
            return min(max(weight * (1.0 + 3.0 * (v_up_dem - v_up) / G0), 0.0), self.vehicle.thrust_max)
        return thr * weight / max(hover, 0.05)           # (hover_throttle is validated in [0, 0.95]; 0.05 guard)

    def _on_attitude_target(self, m) -> None:
        tm = int(m.type_mask)
        kind = "rates" if tm & CV.ATT_IGNORE_ATTITUDE else "attitude"
        thr = float(m.thrust)
        if tm & CV.ATT_IGNORE_THRUST or not (math.isfinite(thr) and -1e-6 <= thr <= 1.0 + 1e-6):
            self.counts["setpoints_rejected"] += 1
            return
        if self.ap != "generic":
            self._t_seen, self._thr_norm = self.t, thr     # a stream, in whatever mode (PX4's OFFBOARD rule)
        if not self._accepting_setpoints(kind):
            return
        thrust = self._thrust_n(min(max(thr, 0.0), 1.0))
        if kind == "rates":
            w = (float(m.body_roll_rate), float(m.body_pitch_rate), float(m.body_yaw_rate))
            if not all(math.isfinite(x) and abs(x) < CV.GYRO_MAX for x in w):
                self.counts["setpoints_rejected"] += 1
                return
            cmd = InnerCommand(mode=MODE_RATES, rates=np.array(w), thrust=thrust)
        else:
            q = CV.unit_quat(m.q)
            if q is None:
                self.counts["setpoints_rejected"] += 1
                return
            cmd = InnerCommand(mode=MODE_ATTITUDE, q=np.array(q), thrust=thrust)
        if not self.inner.feed_command(cmd, self.t):
            self.counts["setpoints_rejected"] += 1
            return
        self._sp_cmd = cmd
        self._sp_kind = kind
        self._t_sp = self.t
        self.counts["setpoints_" + kind] += 1
        if self.on_setpoint is not None:
            self.on_setpoint(kind, int(m.time_boot_ms) * 1000)

    def _ack(self, command: int, result: int, text: str | None = None) -> list:
        self.counts["acks_accepted" if result == mav.MAV_RESULT_ACCEPTED else "acks_denied"] += 1
        out = [("reply", ML.MAVLink_command_ack_message(command, result, 0, 0, 0, 0))]
        if text:
            out.append(("all", self._statustext(4 if result else 6, text)))
        return out

    def _on_command(self, m) -> list:
        self.counts["commands"] += 1
        cmd = int(m.command)
        if cmd == mav.MAV_CMD_COMPONENT_ARM_DISARM:
            if m.param1 >= 0.5:
                if self.armed:
                    return self._ack(cmd, mav.MAV_RESULT_ACCEPTED)
                if self.cfg["arm_requires_setpoint"] and self.ap != "ardupilot" and not self._setpoint_fresh():
                    return self._ack(cmd, mav.MAV_RESULT_DENIED, "arm denied: no setpoint stream")
                if self.mode not in self.profile.setpoint_modes:
                    return self._ack(cmd, mav.MAV_RESULT_DENIED, f"arm denied: mode {self.mode}")
                self.inner.feed_estimate(self.sim.nav_state(), self.t)
                ok, why = self.inner.arm(self.t)
                if not ok:
                    return self._ack(cmd, mav.MAV_RESULT_DENIED, why)
                return self._ack(cmd, mav.MAV_RESULT_ACCEPTED, "armed") + [("all", self.heartbeat())]
            forced = abs(m.param2 - _FORCE_DISARM) <= 0.5
            if self.armed and not self.sim.state.on_ground and not forced:
                return self._ack(cmd, mav.MAV_RESULT_DENIED, "disarm denied: in the air (force: 21196)")
            if (self.ap == "ardupilot" and self.armed and not forced and self.sup.state == ARMED
                    and self.t - self._t_seen <= self.sp_timeout
                    and self._thrust_n(self._thr_norm) > 0.25 * self.vehicle.mass * G0):
                # ArduPilot disarms only once it has detected the landing, which it never does while the
                # setpoints keep commanding thrust on the ground: LAND mode is what disarms it
                self.counts["disarm_refused"] += 1
                return self._ack(cmd, mav.MAV_RESULT_FAILED, "Arm: disarm refused, not landed (thrust commanded)")
            self.inner.disarm(self.t)
            return self._ack(cmd, mav.MAV_RESULT_ACCEPTED, "disarmed") + [("all", self.heartbeat())]
        if cmd == mav.MAV_CMD_DO_SET_MODE:
            mode = self.profile.mode_from_set_mode(m.param2, m.param3)
            if mode is None:
                return self._ack(cmd, mav.MAV_RESULT_DENIED, "unknown mode")
            if (self.ap == "px4" and mode == "OFFBOARD" and mode != self.mode
                    and self.t - self._t_seen > self.sp_timeout):
                return self._ack(cmd, mav.MAV_RESULT_DENIED, "OFFBOARD denied: no setpoint stream")
            return self._ack(cmd, mav.MAV_RESULT_ACCEPTED) + self._set_mode(mode)
        if cmd == mav.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self._on_message_interval(m)
        if cmd == mav.mavlink.MAV_CMD_REQUEST_MESSAGE:
            if int(round(m.param1)) == ML.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
                return self._ack(cmd, mav.MAV_RESULT_ACCEPTED) + [("reply", self._autopilot_version())]
            return self._ack(cmd, mav.MAV_RESULT_DENIED)
        if cmd == mav.MAV_CMD_NAV_LAND:
            land = self.profile.aliases.get("land")
            return self._ack(cmd, mav.MAV_RESULT_ACCEPTED) + self._set_mode(land)
        return self._ack(cmd, mav.MAV_RESULT_UNSUPPORTED)

    def _set_mode(self, mode: str) -> list:
        if mode == self.mode:
            return [("all", self.heartbeat())]
        self.mode = mode
        if mode not in self.profile.setpoint_modes:
            self._t_sp = -math.inf          # setpoints ignored: the supervisor times out -> hover, descend
        if mode == self.profile.aliases.get("land"):
            self._land_pending = True       # (the next step begins the descent)
        # the supervisor hands back to the setpoints only in a setpoint mode (else LAND / HOLD would be left as
        # soon as the last setpoint looked fresh)
        self.sup.p["recover"] = mode in self.profile.setpoint_modes
        return [("all", self._statustext(6, f"mode {mode}")), ("all", self.heartbeat())]

    def _on_param(self, m) -> list:
        names = list(self.params)
        name = m.get_type()
        if name == "PARAM_REQUEST_LIST":
            if not self._for_us(m.target_system):
                return []
            return [("reply", self._param_value(k, i)) for i, k in enumerate(names)]
        pid = m.param_id.decode("ascii", "replace") if isinstance(m.param_id, (bytes, bytearray)) else m.param_id
        pid = pid.rstrip("\x00")
        if not self._for_us(m.target_system):
            return []
        if name == "PARAM_REQUEST_READ":
            if pid not in self.params and 0 <= m.param_index < len(names):
                pid = names[m.param_index]
            return [("reply", self._param_value(pid, names.index(pid)))] if pid in self.params else []
        if pid in self.params and math.isfinite(m.param_value):     # PARAM_SET
            self.params[pid] = float(m.param_value)
            if pid == "GUID_OPTIONS":
                self.cfg["guid_options"] = int(m.param_value)
            return [("reply", self._param_value(pid, names.index(pid)))]
        return []

    def _param_value(self, name: str, index: int):
        ptype = ML.MAV_PARAM_TYPE_INT32 if name == "GUID_OPTIONS" else ML.MAV_PARAM_TYPE_REAL32
        return ML.MAVLink_param_value_message(name.encode(), float(self.params[name]), ptype, len(self.params), index)

    def report(self) -> dict:
        st = self.sim.state
        return {"t": round(self.t, 4), "state": self.state_name, "mode": self.mode, "armed": self.armed,
                "r": [round(float(x), 4) for x in st.r], "on_ground": bool(st.on_ground), **self.counts}
