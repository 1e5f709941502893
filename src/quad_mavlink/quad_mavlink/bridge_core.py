"""The MAVLink bridge without ROS: link, heartbeat, link loss, time sync, telemetry decoding,
setpoint streaming, commands with COMMAND_ACK, autopilot compatibility (see ``bridge_node``).

Threads: the node's receive thread calls :meth:`BridgeCore.receive` (blocks on the link, decodes
and hands telemetry to the sink); the executor thread calls :meth:`submit_rotor`,
:meth:`submit_inner`, :meth:`submit_vision`, :meth:`command` and, from a timer, :meth:`service`.
Sends are serialised by the endpoint's lock.

Clocks (injected, so tests need no sleeping): ``now_ns()`` is the local (ROS) time used for stamps
and TIMESYNC; ``mono()`` is a monotonic clock in seconds for every timeout.

Setpoint rules: a setpoint is sent when it arrives and re-sent at ``setpoint_min_rate`` (the
autopilots' offboard minimum: PX4 > 2 Hz, ArduPilot GUID_TIMEOUT 3 s) while it is younger than
``setpoint_timeout``; never while the link is not connected, never when it arrived before the
last (re)connection (so a stale setpoint is not replayed after a link loss), never when the
connected autopilot cannot take ``command_mode`` (refused with a message), never with NaN
(:mod:`.convert` writers raise, the submit is rejected and counted).
"""
from __future__ import annotations

import math
import threading
import time
from collections import OrderedDict, deque
from dataclasses import dataclass, field

from quad_common.params import ParamSpec, validate
from quad_common.rotations import G0
from quad_common.types import MODE_ATTITUDE, MODE_RATES

from . import autopilot as AP
from . import convert as CV
from . import mav
from .streams import DATA_STREAM, MSG_IDS, StreamPlan, imu_message_for
from .link import CONNECTED, LOST, WAITING, LinkMonitor, MavEndpoint, load_signing_key
from .timesync import TimeSync

BRIDGE_PARAMS = [
    ParamSpec("url", "udpin:127.0.0.1:14540",
              "MAVLink connection: udpin:HOST:PORT | udpout:HOST:PORT | tcp:HOST:PORT | tcpin:HOST:PORT | "
              "serial:DEVICE[:BAUD]"),
    ParamSpec("baud", 921600, "serial baud rate when the URL gives none", 1200, 12000000),
    ParamSpec("system_id", 1, "our MAVLink system id (a companion computer shares the autopilot's)", 1, 255),
    ParamSpec("component_id", 191, "our MAVLink component id (191 = MAV_COMP_ID_ONBOARD_COMPUTER)", 1, 255),
    ParamSpec("target_system", 1, "vehicle system id (0 = the first autopilot heartbeat seen)", 0, 255),
    ParamSpec("target_component", 1, "vehicle component id (0 = any component of the target system)", 0, 255),
    ParamSpec("heartbeat_rate", 1.0, "our HEARTBEAT rate (Hz)", 0.2, 10.0),
    ParamSpec("link_timeout", 1.5, "link lost when no valid message of the vehicle arrived for this long (s)", 0.05, 60.0),
    ParamSpec("command_mode", "motors", "setpoints sent: motors (SET_ACTUATOR_CONTROL_TARGET), rates / attitude "
              "(SET_ATTITUDE_TARGET), none", choices=AP.COMMAND_MODES),
    ParamSpec("allow_unknown_autopilot", False, "send setpoints to an autopilot type not in the compatibility table"),
    ParamSpec("setpoint_timeout", 0.1, "a setpoint older than this (s since it arrived) is not (re)sent", 0.005, 5.0),
    ParamSpec("setpoint_min_rate", 20.0, "re-send the last fresh setpoint at least this often (Hz)", 2.5, 1000.0),
    ParamSpec("setpoint_max_rate", 0.0, "send setpoints at most this often (Hz, 0 = every command)", 0.0, 10000.0),
    ParamSpec("thrust_full_scale", 0.0, "thrust (N) sent as normalised thrust 1.0; 0 = derived: PX4 / ArduPilot "
              "vehicle.mass * g / hover throttle (MPC_THR_HOVER / MOT_THST_HOVER, read from the vehicle and re-read "
              "when it changes; no setpoints until it is known), the generic vehicle vehicle.thrust_max", 0.0, 1000.0),
    ParamSpec("actuator_group", 0, "SET_ACTUATOR_CONTROL_TARGET group_mlx for the rotor outputs", 0, 255),
    ParamSpec("imu_source", "auto", "vehicle message published on imu/data_raw; auto = what the autopilot sends "
              "(ArduPilot SCALED_IMU, PX4 and generic HIGHRES_IMU)",
              choices=("auto", "highres_imu", "scaled_imu", "raw_imu")),
    ParamSpec("stream_setup", True, "request the messages the bridge needs (SET_MESSAGE_INTERVAL, REQUEST_DATA_STREAM "
              "for old firmware) and check that they arrive (quad_mavlink.streams)"),
    ParamSpec("stream_check_s", 3.0, "check this long after the requests that every requested message arrives at "
              "half its rate or more, then again at this period (s)", 0.5, 60.0),
    ParamSpec("imu_rate", 200.0, "IMU message rate requested (Hz, 0 = not requested)", 0.0, 2000.0),
    ParamSpec("estimate_rate", 50.0, "ATTITUDE_QUATERNION + LOCAL_POSITION_NED rate requested (the vehicle's estimate "
              "on odom / nav_state; Hz, 0 = not requested)", 0.0, 1000.0),
    ParamSpec("status_rate", 2.0, "SYS_STATUS (battery, pre-arm checks) and ESTIMATOR_STATUS (PX4) rate requested "
              "(Hz, 0 = not requested)", 0.0, 50.0),
    ParamSpec("mocap_rate", 0.0, "ATT_POS_MOCAP rate requested from the vehicle (vision_from_vehicle; Hz, "
              "0 = not requested)", 0.0, 500.0),
    ParamSpec("baro_source", "scaled_pressure", "vehicle message published on baro/pressure",
              choices=("scaled_pressure", "highres_imu")),
    ParamSpec("mocap_forward", "off", "send vision/pose to the vehicle as ATT_POS_MOCAP or VISION_POSITION_ESTIMATE",
              choices=("off", "att_pos_mocap", "vision_position_estimate")),
    ParamSpec("vision_from_vehicle", False, "publish the vehicle's ATT_POS_MOCAP on vision/pose (the simulated "
              "vehicle's motion-capture stand-in)"),
    ParamSpec("time_source", "timesync", "timesync: ROS time is our clock, vehicle time mapped with TIMESYNC; "
              "vehicle: ROS time IS the vehicle's clock (stamps = vehicle time, /clock published; for sim_vehicle in "
              "a use_sim_time stack, like the simulator node)", choices=("timesync", "vehicle")),
    ParamSpec("clock_rate", 200.0, "time_source 'vehicle': /clock at most this often (Hz of vehicle time; 0 = every IMU "
              "sample). Every use_sim_time node wakes up for each /clock message; the stack's nodes time their work "
              "from the message stamps, like with the simulator node's clock_rate", 0.0, 10000.0),
    ParamSpec("timesync_rate", 2.0, "TIMESYNC request rate (Hz, 0 = arrival-time mapping only)", 0.0, 50.0),
    ParamSpec("timesync_max_rtt", 0.05, "TIMESYNC answers with a longer round trip are ignored (s)", 0.001, 2.0),
    ParamSpec("command_ack_timeout", 0.5, "wait this long for COMMAND_ACK before re-sending (s)", 0.05, 10.0),
    ParamSpec("command_retries", 3, "COMMAND_LONG re-sends before giving up", 0, 10),
    ParamSpec("ardupilot_check_guid_options", True, "ArduPilot: read GUID_OPTIONS and refuse rates/attitude unless "
              "bit 3 (thrust, value 8) is set"),
    ParamSpec("signing_key_file", "", "MAVLink 2 signing key file (64 hex chars / 32 bytes / passphrase); empty = off"),
    ParamSpec("signing_allow_unsigned", False, "with signing on, still accept unsigned incoming messages"),
    ParamSpec("signing_link_id", 0, "MAVLink 2 signing link id of our outgoing frames", 0, 255),
    ParamSpec("max_datagrams_per_poll", 512, "bound of one receive pass (datagrams or serial reads)", 1, 100000),
]

_TYPES_IMU = {"highres_imu": "HIGHRES_IMU", "scaled_imu": "SCALED_IMU", "raw_imu": "RAW_IMU"}
#: the vehicle parameter holding the hover throttle (normalised thrust that hovers), per autopilot
HOVER_PARAM = {mav.MAV_AUTOPILOT_ARDUPILOTMEGA: "MOT_THST_HOVER", mav.MAV_AUTOPILOT_PX4: "MPC_THR_HOVER"}
_AP_SHORT = {mav.MAV_AUTOPILOT_ARDUPILOTMEGA: "ardupilot", mav.MAV_AUTOPILOT_PX4: "px4",
             mav.MAV_AUTOPILOT_GENERIC: "generic"}
_EST_OK = (mav.mavlink.ESTIMATOR_ATTITUDE | mav.mavlink.ESTIMATOR_VELOCITY_HORIZ |
           mav.mavlink.ESTIMATOR_POS_HORIZ_REL | mav.mavlink.ESTIMATOR_POS_VERT_ABS)
_READERS_IMU = {"HIGHRES_IMU": CV.imu_from_highres, "SCALED_IMU": CV.imu_from_scaled, "RAW_IMU": CV.imu_from_raw}


class BridgeSink:
    """What the bridge hands over (times in local ns; vectors NED/FRD; SI). The node converts to ROS."""

    def imu(self, t_ns: int, gyro, accel) -> int | None:
        """Publish; may return the stamp actually written (ns) so setpoints map back exactly."""
        return None

    def mag(self, t_ns: int, field_t) -> None: ...
    def baro(self, t_ns: int, pressure_pa: float) -> None: ...
    def gps(self, t_ns: int, fix_type: int, lat: float, lon: float, alt: float, h_acc, v_acc, v_ned) -> None: ...
    def attitude(self, t_ns: int, q, omega, accel) -> None:
        """The vehicle's attitude estimate; ``accel`` is the last IMU specific force (or None)."""
    def odom(self, t_ns: int, r, v, q, omega) -> None: ...
    def vision(self, t_ns: int, r, q) -> None: ...
    def battery(self, voltage: float, current: float, remaining: float) -> None: ...
    def vehicle_state(self, link: str, armed: bool, mode: str, info: dict) -> None: ...
    def clock(self, t_ns: int) -> None:
        """time_source 'vehicle': the vehicle's time of the newest IMU sample (publish /clock)."""
    def statustext(self, severity: int, text: str) -> None: ...
    def log(self, level: str, text: str) -> None: ...
    def reject(self, what: str, reason: str) -> None: ...


@dataclass
class PendingCommand:
    command: int
    params: tuple
    confirmation: int = 0
    t_sent: float = 0.0
    attempts: int = 0
    result: int | None = None
    done: bool = False
    message: str = ""
    event: threading.Event = field(default_factory=threading.Event)

    @property
    def accepted(self) -> bool:
        return self.result == mav.MAV_RESULT_ACCEPTED


@dataclass
class _Setpoint:
    kind: str
    fields: tuple
    vehicle_us: int
    received: float     # mono seconds


class BridgeCore:
    def __init__(self, params: dict | None = None, thrust_max: float = 14.0, sink: BridgeSink | None = None,
                 now_ns=time.time_ns, mono=time.monotonic, mass: float = 0.0):
        self.cfg = c = validate(BRIDGE_PARAMS, dict(params or {}))
        self.sink = sink or BridgeSink()
        self.now_ns = now_ns
        self.mono = mono
        self.thrust_max = float(thrust_max)
        self.weight = float(mass) * G0           # N (0: unknown, no derivation from the hover throttle)
        self.full_scale = c["thrust_full_scale"] or float(thrust_max)
        if not self.full_scale > 0.0:
            raise ValueError("thrust_full_scale / vehicle.thrust_max must be > 0")
        # where full_scale comes from: configured | vehicle.thrust_max | waiting for <param> | <param> = x
        self.full_scale_source = "thrust_full_scale" if c["thrust_full_scale"] else "vehicle.thrust_max"
        self.hover_param: str | None = None
        self.hover_throttle: float | None = None
        self._hover_next = 0.0
        self.params_seen: dict = {}          # vehicle parameters read (PARAM_VALUE)
        self.streams: StreamPlan | None = None
        self.stream_report: list = []        # the last arrival check (quad_mavlink.streams.StreamPlan.check)
        self.firmware = ""                   # AUTOPILOT_VERSION flight_sw_version, "major.minor.patch-type"
        self._ver_next = 0.0
        self.estimator_flags: int | None = None      # ESTIMATOR_STATUS flags (PX4)
        self.prearm: bool | None = None      # SYS_STATUS MAV_SYS_STATUS_PREARM_CHECK (None: not reported)
        self.battery_state: tuple | None = None      # (voltage V, current A, remaining 0..1 or -1)
        self._t_vehicle = 0.0                # newest vehicle time seen (s; time_source 'vehicle')
        self._mono_at_tv: float | None = None    # monotonic time when it was seen
        self._tv_offset: float | None = None     # stream clock - vehicle time (set when the first one arrives)
        key = load_signing_key(c["signing_key_file"]) if c["signing_key_file"] else None
        self.ep = MavEndpoint(c["url"], c["system_id"], c["component_id"], signing_key=key,
                              allow_unsigned=c["signing_allow_unsigned"], signing_link_id=c["signing_link_id"],
                              peer_system=c["target_system"] or None, max_datagrams=c["max_datagrams_per_poll"],
                              default_baud=c["baud"])
        self.link = LinkMonitor(c["link_timeout"])
        self.tsync = TimeSync(max_rtt_s=c["timesync_max_rtt"])
        self.vehicle_time = c["time_source"] == "vehicle"
        if self.vehicle_time:
            self.tsync.offset_ns, self.tsync.source = 0.0, "vehicle"
        self.target_system = c["target_system"]
        self.target_component = c["target_component"]
        self.command_mode = c["command_mode"]
        self.imu_type = _TYPES_IMU.get(c["imu_source"], "HIGHRES_IMU")   # auto: set from the HEARTBEAT
        # vehicle info from HEARTBEAT
        self.autopilot: int | None = None
        self.vehicle_type: int | None = None
        self.armed = False
        self.mode = "unknown"
        self.system_status = 0
        self.profile: AP.AutopilotProfile | None = None
        self.mode_ok = False
        self.mode_message = "no vehicle heartbeat yet"
        self.guid_state = "n/a"             # ArduPilot GUID_OPTIONS check: n/a | checking | ok | refused
        self._guid_next = 0.0
        # setpoints
        self._sp: _Setpoint | None = None
        self._sp_last_send = -1e300
        self._t_link_up = math.inf
        # local stamp ns -> [vehicle time us, mono time published, answered] of the recent IMU samples
        self._stamp_map: OrderedDict = OrderedDict()
        self._ros_rtt: deque = deque(maxlen=2000)        # s from imu publish to the setpoint answering it
        self.trace: list | None = None     # a list: record (vehicle us, mono rx woke, published, answered)
        self._t_wake = 0.0
        self._last_imu_ns = -1
        self._next_clock_ns = -1
        self._att = None                   # last ATTITUDE_QUATERNION (for LOCAL_POSITION_NED -> odom)
        self._last_accel = None            # last IMU specific force (for the attitude topic)
        self._t_odom_msg = -1e300          # last ODOMETRY (preferred over LOCAL_POSITION_NED)
        # commands
        self._pending: dict[int, PendingCommand] = {}
        self._cmd_lock = threading.Lock()
        # schedules
        self._hb_next = 0.0
        self._ts_next = 0.0
        self._ts_fast = 10
        self.counts = {k: 0 for k in (
            "imu", "mag", "baro", "gps", "attitude", "odom", "vision_in", "battery", "heartbeat", "timesync_rx",
            "statustext", "other_source", "setpoints_sent", "setpoints_stale", "setpoints_blocked_link",
            "setpoints_blocked_mode", "setpoints_rate_limited", "setpoints_rejected", "vision_sent",
            "imu_stamp_adjusted", "commands_sent", "acks")}
        self._last_state = None
        self._state_lock = threading.Lock()

    # ================================================================== receive side
    def receive(self, timeout: float) -> int:
        """Wait up to ``timeout`` for data, decode and dispatch it; returns the number of messages."""
        ep = self.ep
        if not ep.wait(timeout):
            ep.poll()           # services TCP reconnects; nothing to read
            return 0
        self._t_wake = self.mono()
        msgs = ep.poll()
        for m in msgs:
            try:
                self._dispatch(m)
            except Exception as e:  # noqa: BLE001 - one bad message must never stop the bridge
                self.sink.reject(m.get_type(), f"handler error: {type(e).__name__}")
        return len(msgs)

    def _from_target(self, m) -> bool:
        sysid, comp = m.get_srcSystem(), m.get_srcComponent()
        if self.target_system == 0:
            if m.get_msgId() == mav.mavlink.MAVLINK_MSG_ID_HEARTBEAT and m.autopilot != mav.MAV_AUTOPILOT_INVALID:
                self.target_system = sysid
                if self.target_component == 0:
                    self.target_component = comp
                self.ep.peer_system = sysid
            else:
                return False
        if sysid != self.target_system:
            return False
        return self.target_component == 0 or comp == self.target_component

    def _dispatch(self, m) -> None:
        if not self._from_target(m):
            self.counts["other_source"] += 1
            return
        now = self.mono()
        name = m.get_type()
        if name == "HEARTBEAT":
            if m.autopilot == mav.MAV_AUTOPILOT_INVALID:
                return
            self.counts["heartbeat"] += 1
            if self.link.on_message(now, heartbeat=True):
                self._t_link_up = now
                self.sink.log("info", f"vehicle {m.get_srcSystem()}:{m.get_srcComponent()} connected "
                                      f"({mav.autopilot_name(m.autopilot)})")
            self._on_heartbeat(m)
            self._publish_state()
            return
        self.link.on_message(now)
        if self.vehicle_time:                # stream rates in the vehicle's time (a lockstep vehicle runs slower)
            tv = getattr(m, "time_usec", None)
            tv = tv * 1e-6 if tv is not None else getattr(m, "time_boot_ms", None)
            if tv is not None and not isinstance(tv, float):
                tv = tv * 1e-3
            if tv is not None and (tv > self._t_vehicle or self._tv_offset is None):
                if self._tv_offset is None:      # switch from the monotonic clock without a jump
                    self._tv_offset = now - tv
                self._t_vehicle = tv
                self._mono_at_tv = now
        if self.streams is not None:
            self.streams.on_message(name, self._stream_now(now))
        if name == self.imu_type:
            self._on_imu(m)
        elif name == "HIGHRES_IMU":
            pass            # another imu_source is selected
        elif name == "SCALED_PRESSURE":
            if self.cfg["baro_source"] == "scaled_pressure":
                r = CV.pressure_from_scaled(m)
                if r is None:
                    self.sink.reject("SCALED_PRESSURE", "out of range")
                else:
                    self.counts["baro"] += 1
                    self.sink.baro(self._local_ns(r[0] * 1_000_000), r[1])
        elif name == "ATTITUDE_QUATERNION":
            r = CV.attitude_from_quaternion(m)
            if r is None:
                self.sink.reject(name, "out of range")
            else:
                self._att = r
                self.counts["attitude"] += 1
                self.sink.attitude(self._local_ns(r[0] * 1_000_000), r[1], r[2], self._last_accel)
        elif name == "LOCAL_POSITION_NED":
            r = CV.local_position(m)
            if r is None:
                self.sink.reject(name, "out of range")
            elif self._att is not None and now - self._t_odom_msg > 1.0:
                _, q, w = self._att
                self.counts["odom"] += 1
                self.sink.odom(self._local_ns(r[0] * 1_000_000), r[1], r[2], q, w)
        elif name == "ODOMETRY":
            r = CV.odometry(m)
            if r is None:
                self.sink.reject(name, "out of range or unsupported frame")
            else:
                self._t_odom_msg = now
                self.counts["odom"] += 1
                self.sink.odom(self._local_ns(r[0] * 1000), r[1], r[3], r[2], r[4])
        elif name == "GPS_RAW_INT":
            r = CV.gps_from_raw_int(m)
            if r is None:
                self.sink.reject(name, "out of range")
            else:
                self.counts["gps"] += 1
                self.sink.gps(self._local_ns(r[0] * 1000), *r[1:])
        elif name == "SYS_STATUS":
            self.counts["battery"] += 1
            self.battery_state = CV.battery_from_sys_status(m)
            self.sink.battery(*self.battery_state)
            pre = mav.mavlink.MAV_SYS_STATUS_PREARM_CHECK
            if int(m.onboard_control_sensors_present) & pre:
                self.prearm = bool(int(m.onboard_control_sensors_health) & pre)
        elif name == "ESTIMATOR_STATUS":
            self.estimator_flags = int(m.flags)
        elif name == "AUTOPILOT_VERSION":
            v = int(m.flight_sw_version)
            kind = {0: "dev", 64: "alpha", 128: "beta", 192: "rc", 255: "official"}.get(v & 0xFF, str(v & 0xFF))
            self.firmware = f"{(v >> 24) & 0xFF}.{(v >> 16) & 0xFF}.{(v >> 8) & 0xFF}-{kind}"
        elif name == "TIMESYNC":
            self._on_timesync(m)
        elif name == "COMMAND_ACK":
            self._on_ack(m)
        elif name == "PARAM_VALUE":
            self._on_param(m)
        elif name == "STATUSTEXT":
            self.counts["statustext"] += 1
            txt = m.text.decode("utf-8", "replace") if isinstance(m.text, (bytes, bytearray)) else str(m.text)
            self.sink.statustext(int(m.severity), txt)
        elif name == "ATT_POS_MOCAP" and self.cfg["vision_from_vehicle"]:
            r = CV.mocap_from_att_pos_mocap(m)
            if r is None:
                self.sink.reject(name, "out of range")
            else:
                self.counts["vision_in"] += 1
                self.sink.vision(self._local_ns(r[0] * 1000), r[1], r[2])

    def _local_ns(self, vehicle_ns: int) -> int:
        if self.vehicle_time:
            return int(vehicle_ns)
        if self.tsync.source == "none":
            self.tsync.coarse(vehicle_ns, self.now_ns())
        return self.tsync.to_local_ns(vehicle_ns)

    def _on_imu(self, m) -> None:
        r = _READERS_IMU[m.get_type()](m)
        if r is None:
            self.sink.reject(m.get_type(), "out of range")
            return
        t_us, gyr, acc, mag, p, imu_valid = r
        t_ns = self._local_ns(t_us * 1000)
        if imu_valid:
            if t_ns <= self._last_imu_ns:
                t_ns = self._last_imu_ns + 1000
                self.counts["imu_stamp_adjusted"] += 1
            self._last_imu_ns = t_ns
            self._last_accel = acc
            self.counts["imu"] += 1
            if self.vehicle_time and t_ns >= self._next_clock_ns:
                rate = self.cfg["clock_rate"]      # (0.1 ms slack: samples exactly one period apart qualify)
                self._next_clock_ns = t_ns + int(1e9 / rate) - 100_000 if rate > 0.0 else 0
                self.sink.clock(t_ns)
            key = self.sink.imu(t_ns, gyr, acc)
            sm = self._stamp_map
            sm[t_ns if key is None else key] = [t_us, self.mono(), False, self._t_wake]
            if len(sm) > 512:
                sm.popitem(last=False)
        if mag is not None:
            self.counts["mag"] += 1
            self.sink.mag(t_ns, mag)
        if p is not None and self.cfg["baro_source"] == "highres_imu":
            self.counts["baro"] += 1
            self.sink.baro(t_ns, p)

    def _on_heartbeat(self, m) -> None:
        ap = int(m.autopilot)
        if ap != self.autopilot:
            self.autopilot = ap
            self.profile = AP.profile_for(ap)
            ok, msg = AP.check_command_mode(ap, self.command_mode, self.cfg["allow_unknown_autopilot"])
            self.mode_ok, self.mode_message = ok, msg
            self.sink.log("info" if ok else "error", msg)
            needs_guid = (ap == mav.MAV_AUTOPILOT_ARDUPILOTMEGA and self.command_mode in ("rates", "attitude")
                          and self.cfg["ardupilot_check_guid_options"])
            self.guid_state = "checking" if (ok and needs_guid) else "n/a"
            self._guid_next = 0.0
            self._on_new_autopilot(ap)
        self.vehicle_type = int(m.type)
        self.armed = bool(m.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
        self.system_status = int(m.system_status)
        if self.profile is not None and (m.base_mode & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED):
            self.mode = self.profile.mode_name(int(m.custom_mode))
        else:
            self.mode = f"base_{int(m.base_mode)}/custom_{int(m.custom_mode)}"

    def _on_timesync(self, m) -> None:
        self.counts["timesync_rx"] += 1
        now = self.now_ns()
        if m.tc1 == 0:     # the vehicle asks us
            tc1, ts1 = TimeSync.answer(m.ts1, now if not self.vehicle_time else int(m.ts1))
            self.ep.send(self.ep.mav.timesync_encode(tc1, ts1))
        else:
            self.tsync.on_answer(int(m.tc1), int(m.ts1), now)

    def _on_ack(self, m) -> None:
        self.counts["acks"] += 1
        with self._cmd_lock:
            pc = self._pending.get(int(m.command))
            if pc is None or pc.done:
                return
            res = int(m.result)
            if res == mav.MAV_RESULT_IN_PROGRESS:
                pc.t_sent = self.mono()          # keep waiting for the final answer
                return
            pc.result = res
            pc.done = True
            pc.message = mav.result_name(res)
            pc.event.set()

    def _on_new_autopilot(self, ap: int) -> None:
        """A (new) autopilot type: its IMU message, its hover-throttle parameter, the stream requests."""
        c = self.cfg
        short = _AP_SHORT.get(ap, "generic")
        if c["imu_source"] == "auto":
            self.imu_type = imu_message_for(short)
            self.sink.log("info", f"imu_source auto: {self.imu_type} ({short})")
        self.hover_param = HOVER_PARAM.get(ap)
        self.hover_throttle = None
        if not c["thrust_full_scale"]:
            if self.hover_param is not None and self.command_mode in ("rates", "attitude") and self.weight > 0.0:
                self.full_scale_source = f"waiting for {self.hover_param}"
            else:
                self.full_scale, self.full_scale_source = self.thrust_max, "vehicle.thrust_max"
        self._hover_next = self._ver_next = 0.0
        self.firmware = ""
        if c["stream_setup"]:
            wanted = {self.imu_type: (c["imu_rate"], True),
                      "ATTITUDE_QUATERNION": (c["estimate_rate"], True),
                      "LOCAL_POSITION_NED": (c["estimate_rate"], True),
                      "SYS_STATUS": (c["status_rate"], True),
                      "ATT_POS_MOCAP": (c["mocap_rate"] if c["vision_from_vehicle"] else 0.0, True)}
            if ap == mav.MAV_AUTOPILOT_PX4:
                wanted["ESTIMATOR_STATUS"] = (c["status_rate"], False)
            self.streams = StreamPlan(wanted, check_s=c["stream_check_s"])
            self.stream_report = []

    @property
    def autopilot_short(self) -> str:
        return _AP_SHORT.get(self.autopilot, "unknown") if self.autopilot is not None else "unknown"

    def _on_param(self, m) -> None:
        """PARAM_VALUE, whenever it comes (our request, a ground station's PARAM_SET, a PARAM_REQUEST_LIST):
        GUID_OPTIONS and the hover throttle are re-read on every change."""
        pid = m.param_id.decode("ascii", "replace") if isinstance(m.param_id, (bytes, bytearray)) else str(m.param_id)
        pid = pid.rstrip("\x00")
        val = float(m.param_value)
        if not math.isfinite(val):
            self.sink.reject("PARAM_VALUE", f"{pid} not finite")
            return
        self.params_seen[pid] = val
        if pid == "GUID_OPTIONS" and self.guid_state != "n/a":
            self._on_guid_options(int(round(val)))
        elif pid == self.hover_param and pid is not None:
            self._on_hover_throttle(val)
        self._publish_state()

    def _on_guid_options(self, v: int) -> None:
        was = self.guid_state
        if v & AP.GUID_OPTIONS_THRUST:
            self.guid_state = "ok"
            ok, msg = AP.check_command_mode(self.autopilot, self.command_mode, self.cfg["allow_unknown_autopilot"])
            self.mode_ok, self.mode_message = ok, msg
            if was != "ok":
                self.sink.log("info", f"ArduPilot GUID_OPTIONS = {v}: thrust field read as thrust")
        else:
            self.guid_state = "refused"
            self.mode_ok = False
            self.mode_message = (f"command_mode '{self.command_mode}' refused: ArduPilot GUID_OPTIONS = {v} reads the "
                                 f"SET_ATTITUDE_TARGET thrust as a climb-rate demand (0.5 = hold altitude); set "
                                 f"GUID_OPTIONS bit 3 (add 8) on the vehicle for normalised thrust")
            if was != "refused":
                self.sink.log("error", self.mode_message)

    def _on_hover_throttle(self, h: float) -> None:
        """thrust_full_scale = vehicle weight / hover throttle (both autopilots' normalised thrust is linear in
        thrust after their own thrust-curve linearisation, MOT_THST_EXPO / THR_MDL_FAC)."""
        if not 0.05 <= h <= 0.95:           # guard: outside this no sane vehicle hovers (and no division by ~0)
            self.sink.log("error", f"{self.hover_param} = {h:g} is outside [0.05, 0.95]: thrust scale not derived")
            return
        changed = self.hover_throttle != h
        self.hover_throttle = h
        if self.cfg["thrust_full_scale"] or not self.full_scale_source.startswith(("waiting", self.hover_param)):
            return
        self.full_scale = self.weight / h
        self.full_scale_source = f"{self.hover_param} = {h:g}"
        if changed:
            self.sink.log("info", f"thrust_full_scale = {self.full_scale:.3f} N (vehicle weight {self.weight:.3f} N / "
                                  f"{self.hover_param} {h:g})")

    def _publish_state(self) -> None:
        with self._state_lock:          # called from both threads: compare, remember and publish as one
            st = (self.link.state, self.armed, self.mode, self.mode_ok)
            if st != self._last_state:
                self._last_state = st
                self.sink.vehicle_state(*st[:3], self.info())

    # ================================================================== send side
    def _setpoints_allowed(self) -> bool:
        return self.mode_ok and self.guid_state in ("n/a", "ok") and not self.full_scale_source.startswith("waiting")

    def submit_rotor(self, n, stamp_ns: int, armed: bool = True) -> bool:
        """A RotorCommand (normalised rotor speeds of the vehicle's layout) for ``motors`` mode."""
        if self.command_mode != "motors":
            self.sink.reject("rotor_cmd", f"command_mode is '{self.command_mode}'")
            return False
        try:
            controls = CV.actuator_controls(n if armed else (0.0, 0.0, 0.0, 0.0))
        except ValueError:
            self.counts["setpoints_rejected"] += 1
            self.sink.reject("rotor_cmd", "non-finite or bad length")
            return False
        return self._new_setpoint("motors", (tuple(controls),), stamp_ns)

    def submit_inner(self, cmd, stamp_ns: int) -> bool:
        """An InnerCommand (core form, FRD rates / q_NED_FRD / thrust in N) for rates / attitude mode."""
        mode = self.command_mode
        try:
            if mode == "rates" and cmd.mode == MODE_RATES:
                f = CV.rates_target(cmd.rates, CV.normalized_thrust(cmd.thrust, self.full_scale))
            elif mode == "attitude" and cmd.mode == MODE_ATTITUDE:
                f = CV.attitude_target(cmd.q, CV.normalized_thrust(cmd.thrust, self.full_scale))
            else:
                self.sink.reject("inner_cmd", f"inner-loop mode {cmd.mode} not sendable in command_mode '{mode}'")
                return False
        except ValueError:
            self.counts["setpoints_rejected"] += 1
            self.sink.reject("inner_cmd", "non-finite")
            return False
        return self._new_setpoint(mode, f, stamp_ns)

    def _vehicle_us(self, stamp_ns: int) -> int:
        e = self._stamp_map.get(stamp_ns)
        if e is not None:
            if not e[2]:                  # first answer to this IMU sample: the ROS side's round trip
                e[2] = True
                now = self.mono()
                self._ros_rtt.append(now - e[1])
                if self.trace is not None and len(self.trace) < 500000:
                    self.trace.append((e[0], e[3], e[1], now))
            return e[0]
        return max(0, self.tsync.to_vehicle_ns(stamp_ns) // 1000)

    def _new_setpoint(self, kind: str, fields: tuple, stamp_ns: int) -> bool:
        now = self.mono()
        if not self.link.connected:       # never stored: nothing from a link outage is replayed later
            self.counts["setpoints_blocked_link"] += 1
            return False
        self._sp = _Setpoint(kind, fields, self._vehicle_us(int(stamp_ns)), now)
        mr = self.cfg["setpoint_max_rate"]
        if mr > 0.0 and now - self._sp_last_send < 1.0 / mr:
            self.counts["setpoints_rate_limited"] += 1
            return True
        return self._send_setpoint(now)

    def _send_setpoint(self, now: float) -> bool:
        sp = self._sp
        if sp is None:
            return False
        if not self.link.connected or sp.received < self._t_link_up:
            self.counts["setpoints_blocked_link"] += 1
            return False
        if not self._setpoints_allowed():
            self.counts["setpoints_blocked_mode"] += 1
            return False
        if now - sp.received > self.cfg["setpoint_timeout"]:
            self.counts["setpoints_stale"] += 1
            return False
        ep, ts, tc = self.ep, self.target_system, self.target_component
        if sp.kind == "motors":
            ep.send(ep.mav.set_actuator_control_target_encode(sp.vehicle_us, self.cfg["actuator_group"], ts, tc,
                                                              sp.fields[0]))
        else:
            tm, q, p, qq, r, thr = sp.fields
            ep.send(ep.mav.set_attitude_target_encode((sp.vehicle_us // 1000) & 0xFFFFFFFF, ts, tc, tm, q, p, qq,
                                                      r, thr))
        self._sp_last_send = now
        self.counts["setpoints_sent"] += 1
        return True

    def submit_vision(self, t_capture_ns: int, r_ned, q_ned_frd) -> bool:
        """Forward a motion-capture pose (capture time) as ATT_POS_MOCAP / VISION_POSITION_ESTIMATE."""
        kind = self.cfg["mocap_forward"]
        if kind == "off" or not self.link.connected:
            return False
        if self.tsync.source == "none":
            self.sink.reject("vision/pose", "vehicle time unknown yet")
            return False
        t_us = self.tsync.to_vehicle_ns(int(t_capture_ns)) // 1000
        if t_us < 0:
            self.sink.reject("vision/pose", "capture time before vehicle boot")
            return False
        try:
            if kind == "att_pos_mocap":
                q, x, y, z = CV.mocap_fields(r_ned, q_ned_frd)
                msg = self.ep.mav.att_pos_mocap_encode(t_us, q, x, y, z)
            else:
                x, y, z, ph, th, ps = CV.vision_fields(r_ned, q_ned_frd)
                msg = self.ep.mav.vision_position_estimate_encode(t_us, x, y, z, ph, th, ps)
        except ValueError:
            self.sink.reject("vision/pose", "invalid pose")
            return False
        self.ep.send(msg)
        self.counts["vision_sent"] += 1
        return True

    # ================================================================== commands
    def command(self, command: int, params=(0, 0, 0, 0, 0, 0, 0)) -> PendingCommand:
        """Send a COMMAND_LONG; the returned object completes on COMMAND_ACK or after the retries."""
        p = tuple(float(x) for x in params) + (0.0,) * (7 - len(params))
        pc = PendingCommand(int(command), p[:7])
        if not self.link.connected:
            pc.done, pc.message = True, f"link {self.link.state}: no vehicle to command"
            pc.event.set()
            return pc
        with self._cmd_lock:
            old = self._pending.get(pc.command)
            if old is not None and not old.done:
                old.done, old.message = True, "superseded by a newer request"
                old.event.set()
            self._pending[pc.command] = pc
        self._send_command(pc)
        return pc

    def _send_command(self, pc: PendingCommand) -> None:
        pc.confirmation = pc.attempts
        pc.attempts += 1
        pc.t_sent = self.mono()
        self.counts["commands_sent"] += 1
        self.ep.send(self.ep.mav.command_long_encode(self.target_system, self.target_component or 1, pc.command,
                                                     pc.confirmation & 0xFF, *pc.params))

    def arm(self, on: bool) -> PendingCommand:
        return self.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, (1.0 if on else 0.0,))

    def set_mode(self, name: str) -> PendingCommand:
        """Switch flight mode by name (``offboard`` / ``land`` / ``hold`` or the autopilot's own name)."""
        if self.profile is None:
            pc = PendingCommand(mav.MAV_CMD_DO_SET_MODE, ())
            pc.done = True
            pc.message = ("no vehicle heartbeat yet" if self.autopilot is None else
                          f"no mode table for autopilot {mav.autopilot_name(self.autopilot)}")
            pc.event.set()
            return pc
        try:
            p = self.profile.do_set_mode_params(name)
        except ValueError as e:
            pc = PendingCommand(mav.MAV_CMD_DO_SET_MODE, ())
            pc.done, pc.message = True, str(e)
            pc.event.set()
            return pc
        return self.command(mav.MAV_CMD_DO_SET_MODE, p)

    # ================================================================== periodic
    def service(self) -> None:
        """Heartbeat, link-loss check, TIMESYNC, setpoint re-send, command retries (call at >= 50 Hz)."""
        now = self.mono()
        ep = self.ep
        if now >= self._hb_next:
            self._hb_next = now + 1.0 / self.cfg["heartbeat_rate"]
            ep.send(ep.mav.heartbeat_encode(mav.MAV_TYPE_ONBOARD_CONTROLLER, mav.MAV_AUTOPILOT_INVALID, 0, 0,
                                            mav.MAV_STATE_ACTIVE))
        if self.link.update(now):
            self.sink.log("warn", f"link lost: no message from the vehicle for {self.link.timeout} s; "
                                  f"setpoints stopped")
        self._publish_state()
        rate = self.cfg["timesync_rate"]
        if rate > 0.0 and not self.vehicle_time and now >= self._ts_next and self.link.state != WAITING:
            fast = self._ts_fast > 0
            self._ts_fast -= 1 if fast else 0
            self._ts_next = now + (0.1 if fast else 1.0 / rate)
            tc1, ts1 = self.tsync.request(self.now_ns())
            ep.send(ep.mav.timesync_encode(tc1, ts1))
        if self.guid_state == "checking" and self.link.connected and now >= self._guid_next:
            self._guid_next = now + 1.0
            ep.send(ep.mav.param_request_read_encode(self.target_system, self.target_component or 1,
                                                     b"GUID_OPTIONS", -1))
        if (self.hover_param is not None and self.hover_throttle is None and self.link.connected
                and now >= self._hover_next):
            self._hover_next = now + 1.0
            ep.send(ep.mav.param_request_read_encode(self.target_system, self.target_component or 1,
                                                     self.hover_param.encode(), -1))
        if not self.firmware and self.link.connected and now >= self._ver_next and self.autopilot is not None:
            self._ver_next = now + 2.0          # (one-shot request; no ACK wait: it would supersede nothing)
            ep.send(ep.mav.command_long_encode(self.target_system, self.target_component or 1,
                                               mav.mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                                               MSG_IDS["AUTOPILOT_VERSION"], 0, 0, 0, 0, 0, 0))
        if self.streams is not None and self.link.connected:
            self._service_streams(self._stream_now(now))
        sp = self._sp
        if sp is not None and now - self._sp_last_send >= 1.0 / self.cfg["setpoint_min_rate"]:
            if now - sp.received <= self.cfg["setpoint_timeout"]:
                self._send_setpoint(now)
        with self._cmd_lock:
            pend = [pc for pc in self._pending.values() if not pc.done]
        for pc in pend:
            if now - pc.t_sent > self.cfg["command_ack_timeout"]:
                if pc.attempts <= self.cfg["command_retries"] and self.link.connected:
                    self._send_command(pc)
                else:
                    pc.done = True
                    pc.message = f"no COMMAND_ACK after {pc.attempts} attempt(s)"
                    pc.event.set()

    def _stream_now(self, mono_now: float) -> float:
        """The clock of the stream bookkeeping: monotonic, or the vehicle's time with time_source 'vehicle'.

        On the vehicle's time: the monotonic clock until the first message with a time field arrives (ArduPilot
        sends none until asked, so the requests must not wait for one; a vehicle may also show up seconds after
        the bridge started), then the newest vehicle time, offset so that the clock does not jump at the switch,
        run on with the monotonic clock for at most 2 s (a lockstep vehicle that pauses pauses the checks)."""
        if not self.vehicle_time or self._tv_offset is None or self._mono_at_tv is None:
            return mono_now
        return self._t_vehicle + self._tv_offset + min(max(mono_now - self._mono_at_tv, 0.0), 2.0)

    def _service_streams(self, now: float) -> None:
        sp = self.streams
        if sp.pending is not None:
            name, pc = sp.pending
            if pc.done:
                res = pc.result
                unsupported = res in (None, mav.MAV_RESULT_UNSUPPORTED)
                if sp.on_answer(name, res == mav.MAV_RESULT_ACCEPTED, unsupported, pc.message or "no answer"):
                    rate = int(max(1, round(sp.streams[name].rate_hz)))
                    self.ep.send(self.ep.mav.request_data_stream_encode(
                        self.target_system, self.target_component or 1, DATA_STREAM[name], min(rate, 65535), 1))
                    self.sink.log("warn", f"{name}: SET_MESSAGE_INTERVAL {pc.message or 'not answered'}; asked "
                                          f"with REQUEST_DATA_STREAM (stream {DATA_STREAM[name]}, {rate} Hz)")
                elif res != mav.MAV_RESULT_ACCEPTED:
                    self.sink.log("warn", f"{name}: SET_MESSAGE_INTERVAL {pc.message}")
        nxt = sp.next_request(now)
        if nxt is not None:
            name, rate = nxt
            pc = self.command(mav.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (MSG_IDS[name], 1e6 / rate))
            sp.pending = (name, pc)
        if sp.due_check(now):
            first = not sp.checked
            self.stream_report = sp.check(now, self.autopilot_short)
            bad = [r for r in self.stream_report if not r["ok"]]
            for r in bad:
                self.sink.log("error" if r["required"] else "warn",
                              f"{r['message']}: {r['measured_hz']} Hz of {r['wanted_hz']:g} Hz requested "
                              f"({r['request']}). Fix: {r['fix']}")
            if first and not bad:
                self.sink.log("info", "every requested message arrives: " + ", ".join(
                    f"{r['message']} {r['measured_hz']} Hz" for r in self.stream_report))

    def preflight(self) -> dict:
        """What the pre-flight checklist needs from the link side (quad_bringup.vehicle_fly): one entry per
        item, each {ok: bool | None (not reported), detail: str}."""
        now = self._stream_now(self.mono())
        items = {}
        items["link"] = {"ok": self.link.connected, "detail": f"link {self.link.state}"}
        fw = f" {self.firmware}" if self.firmware else " (firmware version not reported)"
        items["autopilot"] = {"ok": self.autopilot is not None and self.profile is not None,
                              "detail": (mav.autopilot_name(self.autopilot) + fw) if self.autopilot is not None
                              else "no heartbeat"}
        items["command_mode"] = {"ok": bool(self._setpoints_allowed()) or self.command_mode == "none",
                                 "detail": self.mode_message + (f"; thrust scale: {self.full_scale_source}"
                                                                if self.command_mode in ("rates", "attitude") else "")}
        if self.streams is None:
            items["streams"] = {"ok": None, "detail": "stream set-up off (stream_setup) or no vehicle yet"}
            rows = []
        else:
            rows = self.streams.rows(now, self.autopilot_short)
            bad = [r for r in rows if r["required"] and not r["ok"]]
            items["streams"] = {"ok": not bad and self.streams.t_start is not None, "detail": "; ".join(
                f"{r['message']} {r['measured_hz']}/{r['wanted_hz']:g} Hz" for r in rows)}
        est = []
        ok_est = True
        if self.estimator_flags is not None:
            good = (self.estimator_flags & _EST_OK) == _EST_OK
            ok_est &= good
            est.append(f"ESTIMATOR_STATUS flags 0x{self.estimator_flags:x} ({'ok' if good else 'not converged'})")
        for name in ("ATTITUDE_QUATERNION", "LOCAL_POSITION_NED"):
            st = self.streams.streams.get(name) if self.streams is not None else None
            if st is not None:
                a = st.arriving(now)
                ok_est &= a
                est.append(f"{name} {'arriving' if a else 'missing'}")
        items["vehicle_estimator"] = {"ok": ok_est if est else None,
                                      "detail": "; ".join(est) or "not requested (estimate_rate 0)"}
        b = self.battery_state

        def fmt(x, unit, k=1.0, nd=2):
            return f"{x * k:.{nd}f} {unit}" if x is not None and math.isfinite(x) else f"? {unit}"
        items["battery"] = {"ok": None, "detail": "no SYS_STATUS" if b is None else
                            f"{fmt(b[0], 'V')}, {fmt(b[1], 'A', nd=1)}, remaining {fmt(b[2], '%', 100.0, 0)}",
                            "voltage": None if b is None or not math.isfinite(b[0]) else b[0],
                            "remaining": None if b is None or not math.isfinite(b[2]) else b[2]}
        items["arming_checks"] = {"ok": self.prearm, "detail": {True: "pre-arm checks pass (SYS_STATUS)",
                                                                False: "pre-arm checks fail (SYS_STATUS; the "
                                                                       "vehicle's STATUSTEXT says why)",
                                                                None: "pre-arm state not reported"}[self.prearm]}
        return {"items": items, "streams": rows, "armed": self.armed, "mode": self.mode,
                "autopilot": self.autopilot_short, "firmware": self.firmware, "full_scale_n": self.full_scale,
                "full_scale_source": self.full_scale_source, "imu_message": self.imu_type}

    # ================================================================== reporting
    @property
    def setpoint_stale(self) -> bool:
        sp = self._sp
        return sp is None or self.mono() - sp.received > self.cfg["setpoint_timeout"]

    def info(self) -> dict:
        return {"autopilot": mav.autopilot_name(self.autopilot) if self.autopilot is not None else "unknown",
                "command_mode": self.command_mode, "command_mode_ok": self.mode_ok,
                "command_mode_message": self.mode_message, "guid_options_check": self.guid_state,
                "thrust_full_scale": round(self.full_scale, 4), "thrust_full_scale_source": self.full_scale_source,
                "imu_message": self.imu_type, "firmware": self.firmware,
                "system_status": self.system_status, "target": f"{self.target_system}:{self.target_component}"}

    def report(self) -> dict:
        d = {"link": self.link.state, "link_lost_events": self.link.lost_events, "armed": self.armed,
             "mode": self.mode, **self.info(), "setpoint_stale": self.setpoint_stale}
        d.update({f"rx.{k}": v for k, v in self.counts.items()})
        d.update({f"link.{k}": v for k, v in self.ep.counters().items()})
        d.update({f"timesync.{k}": v for k, v in self.tsync.report().items()})
        d.update(self.ros_latency())
        return d

    def ros_latency(self) -> dict:
        """The ROS side's share of the round trip: IMU sample published -> the setpoint answering it
        submitted (last 2000 answered samples, ms)."""
        rt = sorted(self._ros_rtt)
        if not rt:
            return {"ros_rtt.n": 0}
        n = len(rt)
        return {"ros_rtt.n": n, "ros_rtt.p50_ms": round(rt[n // 2] * 1e3, 3),
                "ros_rtt.p99_ms": round(rt[min(n - 1, int(0.99 * n))] * 1e3, 3), "ros_rtt.max_ms": round(rt[-1] * 1e3, 3)}

    def close(self) -> None:
        self.ep.close()


__all__ = ["BRIDGE_PARAMS", "BridgeCore", "BridgeSink", "PendingCommand", "CONNECTED", "LOST", "WAITING"]
