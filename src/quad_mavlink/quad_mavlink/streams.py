"""The bridge's own link set-up: which vehicle messages it needs at which rate, how it asks for them,
and the per-message arrival check with a fix for each autopilot (pure Python, no ROS, no sockets).

Request: MAV_CMD_SET_MESSAGE_INTERVAL (param1 = message id, param2 = interval in us) per message, one
command at a time (each waits for its COMMAND_ACK); when the vehicle does not know the command
(MAV_RESULT_UNSUPPORTED, or no answer after the retries: old firmware), REQUEST_DATA_STREAM for the
stream group that carries the message (MAV_DATA_STREAM_RAW_SENSORS, EXTENDED_STATUS, POSITION, EXTRA1).

Observe first: for :data:`OBSERVE_S` after the link comes up nothing is requested, and then only the
messages that do not already arrive at their rate (a vehicle that streams faster, or a ground station's
request on the same channel, is left alone).

Check: a message counts as arriving when its rate over the last :data:`RATE_WINDOW_S` is at least
:data:`MIN_RATE_FRACTION` of the requested rate (autopilots' schedulers round the interval and drop
messages on a busy link). Messages still below that after ``check_s`` of asking are re-requested (at
most ``retries`` times) and reported with what to set on that autopilot.

ArduPilot sends nothing on a new link until asked, sends SCALED_IMU / RAW_IMU (never HIGHRES_IMU) and
LOCAL_POSITION_NED only once its EKF has a position origin; PX4 streams a default set per MAVLink
instance mode (MAV_n_MODE) and takes SET_MESSAGE_INTERVAL within the instance's bandwidth (MAV_n_RATE).
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass

from .mav import mavlink as ML

#: a message arrives when its measured rate is at least this fraction of the requested one
MIN_RATE_FRACTION = 0.5
#: rates are measured over this many seconds of arrivals
RATE_WINDOW_S = 2.0
#: what already arrives is watched this long before the first request (s)
OBSERVE_S = 1.0

MSG_IDS = {name: getattr(ML, f"MAVLINK_MSG_ID_{name}") for name in (
    "HIGHRES_IMU", "SCALED_IMU", "RAW_IMU", "ATTITUDE_QUATERNION", "LOCAL_POSITION_NED", "ODOMETRY", "SYS_STATUS",
    "ESTIMATOR_STATUS", "ATT_POS_MOCAP", "SCALED_PRESSURE", "GPS_RAW_INT", "AUTOPILOT_VERSION", "ATTITUDE",
    "EXTENDED_SYS_STATE")}

#: REQUEST_DATA_STREAM group of a message (the fallback for firmware without SET_MESSAGE_INTERVAL)
DATA_STREAM = {"RAW_IMU": ML.MAV_DATA_STREAM_RAW_SENSORS, "SCALED_IMU": ML.MAV_DATA_STREAM_RAW_SENSORS,
               "HIGHRES_IMU": ML.MAV_DATA_STREAM_RAW_SENSORS, "SCALED_PRESSURE": ML.MAV_DATA_STREAM_RAW_SENSORS,
               "GPS_RAW_INT": ML.MAV_DATA_STREAM_RAW_SENSORS, "SYS_STATUS": ML.MAV_DATA_STREAM_EXTENDED_STATUS,
               "LOCAL_POSITION_NED": ML.MAV_DATA_STREAM_POSITION, "ATTITUDE_QUATERNION": ML.MAV_DATA_STREAM_EXTRA1,
               "ATTITUDE": ML.MAV_DATA_STREAM_EXTRA1}


def imu_message_for(autopilot_name: str) -> str:
    """The IMU message each autopilot actually sends: ArduPilot SCALED_IMU (mG, mrad/s; it never sends
    HIGHRES_IMU), PX4 and the generic vehicle HIGHRES_IMU (SI, float)."""
    return "SCALED_IMU" if autopilot_name == "ardupilot" else "HIGHRES_IMU"


def fix_hint(autopilot_name: str, msg: str, rate_hz: float, answer: str) -> str:
    """What to change on that autopilot when ``msg`` does not arrive at ``rate_hz``."""
    r = f"{rate_hz:g}"
    if autopilot_name == "ardupilot":
        h = (f"ArduPilot: the link's port must speak MAVLink 2 (SERIALn_PROTOCOL = 2) with the bandwidth for it "
             f"(SERIALn_BAUD; a 57600 radio cannot carry {msg} at {r} Hz); or add the line "
             f"'{MSG_IDS.get(msg, '?')} {int(round(1e6 / max(rate_hz, 1e-3)))}' ({msg} at {r} Hz: message id, "
             f"interval in us) to the vehicle's message-intervals-chanN.txt (N = the link's MAVLink channel)")
        if msg == "LOCAL_POSITION_NED":
            h += "; ArduPilot sends it only once its EKF has a position origin (GPS fix, or SET_GPS_GLOBAL_ORIGIN " \
                 "with mocap: EK3_SRC1_POSXY = 6 ExternalNav)"
        if msg == "HIGHRES_IMU":
            h += "; ArduPilot never sends HIGHRES_IMU: use imu_source 'auto', 'scaled_imu' or 'raw_imu'"
        return h
    if autopilot_name == "px4":
        return (f"PX4: raise the MAVLink instance's bandwidth (MAV_n_RATE, 0 = half the baud rate) or use "
                f"MAV_n_MODE = Onboard; from the NSH shell: 'mavlink stream -d <dev> -s {msg} -r {r}' "
                f"(or -u <port> for UDP)")
    return f"the vehicle does not send {msg} at {r} Hz ({answer}): configure it to stream {msg}"


@dataclass
class StreamState:
    name: str
    rate_hz: float
    required: bool = True
    state: str = "queued"      # queued | asking | requested | fallback | refused | unanswered
    answer: str = ""
    requests: int = 0
    t_requested: float = -1.0
    arrivals: deque = None

    def __post_init__(self):
        if self.arrivals is None:
            self.arrivals = deque(maxlen=int(max(self.rate_hz, 1.0) * RATE_WINDOW_S * 2) + 8)

    def measured_hz(self, now: float) -> float:
        a = self.arrivals
        while a and a[0] < now - RATE_WINDOW_S:
            a.popleft()
        return len(a) / RATE_WINDOW_S

    def arriving(self, now: float) -> bool:
        return self.measured_hz(now) >= MIN_RATE_FRACTION * self.rate_hz


class StreamPlan:
    """The bridge's wanted messages, their requests and their arrival (one per link)."""

    def __init__(self, wanted: dict, check_s: float = 3.0, retries: int = 2):
        """``wanted``: {message name: (rate Hz, required)}; rates <= 0 are left out."""
        self.streams = {n: StreamState(n, float(r), bool(req)) for n, (r, req) in wanted.items() if r > 0.0}
        self.check_s = float(check_s)
        self.retries = int(retries)
        self._queue: list = list(self.streams)
        self.pending = None              # (name, PendingCommand) of the SET_MESSAGE_INTERVAL in flight
        self.t_start: float | None = None    # end of the observation: requests (if any) from then on
        self._t_first: float | None = None
        self.checked = False             # the first check (check_s after the first request) is done
        self._next_check = 0.0

    def restart(self) -> None:
        """Ask again for everything (a new connection: a rebooted vehicle forgot the intervals)."""
        self._queue = list(self.streams)
        for s in self.streams.values():
            s.state, s.requests = "queued", 0
        self.pending = None
        self.t_start = None
        self._t_first = None
        self.checked = False

    def on_message(self, name: str, now: float) -> None:
        s = self.streams.get(name)
        if s is not None:
            s.arrivals.append(now)

    def next_request(self, now: float):
        """(name, rate) of the next SET_MESSAGE_INTERVAL to send, or None."""
        if self._t_first is None:
            self._t_first = now
        if self.t_start is None:
            if now < self._t_first + OBSERVE_S:
                return None
            self.t_start = now
            for n in list(self._queue):          # already arriving at its rate: not touched
                if self.streams[n].arriving(now):
                    self._queue.remove(n)
                    self.streams[n].state = "arriving unasked"
        if self.pending is not None or not self._queue:
            return None
        name = self._queue.pop(0)
        s = self.streams[name]
        s.state, s.requests, s.t_requested = "asking", s.requests + 1, now
        return name, s.rate_hz

    def on_answer(self, name: str, accepted: bool, unsupported: bool, answer: str) -> bool:
        """Record the COMMAND_ACK (or its absence); returns True when the REQUEST_DATA_STREAM fallback applies."""
        s = self.streams[name]
        s.answer = answer
        self.pending = None
        if accepted:
            s.state = "requested"
            return False
        if unsupported and name in DATA_STREAM:
            s.state = "fallback"
            return True
        s.state = "refused" if not unsupported else "unanswered"
        return False

    def due_check(self, now: float) -> bool:
        """Time for an arrival check (``check_s`` after the first request, then every ``check_s``)."""
        if self.t_start is None or self._queue or self.pending is not None:
            return False
        if now < max(self.t_start + self.check_s, self._next_check):
            return False
        self._next_check = now + self.check_s
        return True

    def check(self, now: float, autopilot_name: str) -> list:
        """Per message: {name, wanted_hz, measured_hz, ok, state, fix}; re-queues the missing ones."""
        rows = []
        for s in self.streams.values():
            hz = s.measured_hz(now)
            ok = s.arriving(now)
            row = {"message": s.name, "wanted_hz": s.rate_hz, "measured_hz": round(hz, 1), "ok": ok,
                   "required": s.required, "request": s.state + (f" ({s.answer})" if s.answer else "")}
            if not ok:
                row["fix"] = fix_hint(autopilot_name, s.name, s.rate_hz, s.answer or s.state)
                if s.requests <= self.retries and s.state != "refused":
                    s.state = "queued"
                    self._queue.append(s.name)
            rows.append(row)
        self.checked = True
        return rows

    def rows(self, now: float, autopilot_name: str) -> list:
        """The current per-message picture without side effects (for the checklist)."""
        out = []
        for s in self.streams.values():
            ok = s.arriving(now)
            r = {"message": s.name, "wanted_hz": s.rate_hz, "measured_hz": round(s.measured_hz(now), 1), "ok": ok,
                 "required": s.required, "request": s.state + (f" ({s.answer})" if s.answer else "")}
            if not ok:
                r["fix"] = fix_hint(autopilot_name, s.name, s.rate_hz, s.answer or s.state)
            out.append(r)
        return out
