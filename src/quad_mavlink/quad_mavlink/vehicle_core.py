"""The simulated vehicle's MAVLink autopilot, without sockets or clocks (like PX4's SIH).

:class:`VehicleCore` wraps the project's plant (``quad_sim.simulator.Simulator``), the project's
rate loop (``quad_control.rate_rd1.RateController``, with ``quad_control.attitude_euler.EulerNDI``
for attitude setpoints) and the project's safety supervisor (``quad_control.supervisor``), and
speaks MAVLink:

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

Emulation (``autopilot``): ``generic`` (default; every command mode), ``px4`` or ``ardupilot``: the
HEARTBEAT autopilot field, the mode numbering and the accepted setpoints (no
SET_ACTUATOR_CONTROL_TARGET) follow that autopilot, and ArduPilot's GUID_OPTIONS parameter is
served, so the bridge's refusal logic can be tested. The thrust field is always read as thrust.

Outgoing messages are ``(dest, msg)`` pairs with dest ``"link"`` (companion / bridge endpoint),
``"gcs"`` (ground station endpoint), ``"all"`` or ``"reply"`` (the endpoint the request came from).
"""
from __future__ import annotations

import math

import numpy as np

from quad_common.params import ParamSpec, validate
from quad_common.rotations import euler_from_quat, quat_from_euler
from quad_common.types import MODE_ATTITUDE, MODE_RATES, InnerCommand
from quad_common.vehicle import VehicleParams
from quad_control.attitude_euler import EulerNDI
from quad_control.rate_rd1 import RateController
from quad_control.supervisor import (ARMED, DESCENT, DISARMED, FALLBACK_HOVER, LANDED, STATE_NAMES,
                                     Supervisor)
from quad_sim.simulator import Simulator

from . import autopilot as AP
from . import convert as CV
from . import mav
from .mav import mavlink as ML

VEHICLE_SPECS = [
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
    ParamSpec("battery_capacity_ah", 2.1, "battery capacity (Ah), 3S LiPo [A]", 0.1, 100.0),
    ParamSpec("start_position", [0.0, 0.0, 0.0], "start position NED (m); landed if r_D >= 0", -1e4, 1e4),
    ParamSpec("start_yaw", 0.0, "start heading NED (rad)", -7.0, 7.0),
]

_FORCE_DISARM = 21196.0


class VehicleCore:
    def __init__(self, vehicle: VehicleParams, sim_params: dict | None = None, params: dict | None = None,
                 seed: int = 0, on_setpoint=None):
        self.cfg = c = validate(VEHICLE_SPECS, dict(params or {}))
        self.vehicle = vehicle
        self.sim = Simulator(vehicle, sim_params or {}, seed=seed)
        self.dt = self.sim.dt
        self.profile = AP.profile_by_name(c["autopilot"])
        self.sup = Supervisor(vehicle, {"command_timeout": c["setpoint_timeout"],
                                        "fallback_hover_time": c["failsafe_hover_s"],
                                        "descent_rate": c["descent_rate"], "estimate_timeout": 0.1,
                                        "imu_timeout": 0.05, "recover": True})
        self.rc = RateController(vehicle, attitude_law=EulerNDI())
        self.sysid, self.compid = c["system_id"], c["component_id"]
        self.mode = self.profile.setpoint_modes[0]
        self.on_setpoint = on_setpoint          # callback(kind, vehicle_time_us) for latency measurement
        self.params = {"SP_TIMEOUT": float(c["setpoint_timeout"]), "FS_HOVER_S": float(c["failsafe_hover_s"])}
        if c["autopilot"] == "ardupilot":
            self.params["GUID_OPTIONS"] = float(c["guid_options"])
        self.counts = {k: 0 for k in ("setpoints_motors", "setpoints_rates", "setpoints_attitude",
                                      "setpoints_rejected", "setpoints_ignored_mode", "setpoints_unsupported",
                                      "commands", "acks_accepted", "acks_denied", "failsafe_events",
                                      "other_target", "unhandled")}
        self.events: list = []               # (t, text) failsafe and mode transitions
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        c = self.cfg
        r = c["start_position"]
        landed = r[2] >= 0.0
        self.sim.reset(r=(r[0], r[1], min(r[2], 0.0)), yaw=c["start_yaw"], landed=landed)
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
        sensors = 0x3F | 0x20000 | 0x200000     # gyro acc mag baro ... motor outputs, battery
        return ML.MAVLink_sys_status_message(sensors, sensors, sensors, 200, int(volt * 1000),
                                             int(self._current * 100), int(round(rem * 100)), 0, 0, 0, 0, 0, 0)

    # ------------------------------------------------------------------ the step
    def step(self) -> list:
        """One physics step; returns the (dest, msg) pairs due."""
        out = []
        sim, sup, rc, dt = self.sim, self.sup, self.rc, self.dt
        t = sim.t
        if t >= self._next_est:
            self._next_est = t + 0.01
            sup.feed_estimate(sim.nav_state(), t)
        prev = sup.state
        s = sup.update(t, dt)
        if s != prev:
            out.extend(self._on_state_change(prev, s))
        n = self._n_sp
        if s == ARMED:
            if self._sp_kind in ("rates", "attitude"):
                if rc.cmd is not self._sp_cmd:
                    rc.set_command(self._sp_cmd)
                n = rc.step(self._gyro, dt, q=sim.state.q).n
        elif s in (FALLBACK_HOVER, DESCENT):
            rc.set_command(sup.fallback_command(t, dt))
            n = rc.step(self._gyro, dt, q=sim.state.q).n
        n = sup.gate(n)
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
            sup.feed_imu(imu.gyro, imu.accel, imu.t)
            self._k_imu += 1
            if self._k_imu >= self.cfg["imu_decimation"]:
                self._k_imu = 0
                out.append(("link", self._highres(imu, baro)))
        if baro is not None:
            out.append(("all", ML.MAVLink_scaled_pressure_message(CV.msec(baro.t), baro.pressure_pa * 0.01, 0.0,
                                                                  2000, 0)))
        if gps is not None:
            out.append(("all", ML.MAVLink_gps_raw_int_message(
                CV.usec(gps.t_capture), 3, int(round(gps.lat_deg * 1e7)), int(round(gps.lon_deg * 1e7)),
                int(round(gps.alt_m * 1000)), 80, 120,
                int(round(math.hypot(gps.v_ned[0], gps.v_ned[1]) * 100)) & 0xFFFF,
                int(round(math.degrees(math.atan2(gps.v_ned[1], gps.v_ned[0])) % 360.0 * 100)) % 36000, 12,
                0, int(gps.h_acc_m * 1000), int(gps.v_acc_m * 1000), 100, 0, 0)))
        if vis is not None and self.cfg["mocap_to_link"]:
            q = quat_from_euler(0.0, 0.0, vis.yaw)
            out.append(("link", ML.MAVLink_att_pos_mocap_message(
                CV.usec(vis.t_capture), [float(x) for x in q], float(vis.r[0]), float(vis.r[1]), float(vis.r[2]),
                [0.0] * 21)))
        if t >= self._next_tel - 1e-9:
            self._next_tel = t + 1.0 / self.cfg["telemetry_rate"]
            out.extend(("link", m) for m in self._state_msgs(False))
        if t >= self._next_gcs - 1e-9:
            self._next_gcs = t + 1.0 / self.cfg["gcs_rate"]
            out.extend(("gcs", m) for m in self._state_msgs(True))
        if t >= self._next_hb - 1e-9:
            self._next_hb = t + 1.0
            out.append(("all", self.heartbeat()))
            out.append(("all", self._sys_status()))
        # battery: current from the rotor thrust (about 1.2 A per N, hover ~6 A) [A]
        f = float(sum(sim.rotor_forces()))
        self._current = 0.3 + 1.2 * f
        self._consumed_ah += self._current * dt / 3600.0
        return out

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
        elif s == DESCENT:
            out.append(("all", self._statustext(2, "failsafe: descending")))
        elif s == LANDED:
            out.append(("all", self._statustext(4, f"landed ({self.sup.reason})")))
        elif s == DISARMED:
            self.rc.reset()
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
        if name not in ("HEARTBEAT", "REQUEST_DATA_STREAM", "SYSTEM_TIME", "RADIO_STATUS"):
            self.counts["unhandled"] += 1
        return []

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
        self.sup.feed_command(cmd, self.t)
        if self.on_setpoint is not None:
            self.on_setpoint("motors", int(m.time_usec))

    def _on_attitude_target(self, m) -> None:
        tm = int(m.type_mask)
        kind = "rates" if tm & CV.ATT_IGNORE_ATTITUDE else "attitude"
        if not self._accepting_setpoints(kind):
            return
        thr = float(m.thrust)
        if tm & CV.ATT_IGNORE_THRUST or not (math.isfinite(thr) and -1e-6 <= thr <= 1.0 + 1e-6):
            self.counts["setpoints_rejected"] += 1
            return
        thrust = min(max(thr, 0.0), 1.0) * self.vehicle.thrust_max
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
        if not self.sup.feed_command(cmd, self.t):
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
                if self.cfg["arm_requires_setpoint"] and not self._setpoint_fresh():
                    return self._ack(cmd, mav.MAV_RESULT_DENIED, "arm denied: no setpoint stream")
                if self.mode not in self.profile.setpoint_modes:
                    return self._ack(cmd, mav.MAV_RESULT_DENIED, f"arm denied: mode {self.mode}")
                self.sup.feed_estimate(self.sim.nav_state(), self.t)
                if not self.sup.arm(self.t):
                    return self._ack(cmd, mav.MAV_RESULT_DENIED, self.sup.reason)
                self.rc.reset(omega=self._gyro)
                return self._ack(cmd, mav.MAV_RESULT_ACCEPTED, "armed") + [("all", self.heartbeat())]
            if self.armed and not self.sim.state.on_ground and abs(m.param2 - _FORCE_DISARM) > 0.5:
                return self._ack(cmd, mav.MAV_RESULT_DENIED, "disarm denied: in the air (force: 21196)")
            self.sup.disarm(self.t, "disarm command")
            self.rc.reset()
            return self._ack(cmd, mav.MAV_RESULT_ACCEPTED, "disarmed") + [("all", self.heartbeat())]
        if cmd == mav.MAV_CMD_DO_SET_MODE:
            mode = self.profile.mode_from_set_mode(m.param2, m.param3)
            if mode is None:
                return self._ack(cmd, mav.MAV_RESULT_DENIED, "unknown mode")
            return self._ack(cmd, mav.MAV_RESULT_ACCEPTED) + self._set_mode(mode)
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
