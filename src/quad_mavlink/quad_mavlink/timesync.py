"""Vehicle time <-> local (ROS) time with the MAVLink TIMESYNC protocol (message 111).

Protocol (as PX4 and ArduPilot implement it): a request carries ``tc1 = 0, ts1 = sender's time (ns)``;
the receiver answers ``tc1 = its own time (ns), ts1 = the request's ts1``. For an answer to our
request received at local time ``now``:

    rtt    = now - ts1
    offset = (ts1 + now) / 2 - tc1          (local - vehicle, ns; symmetric-delay assumption)

Samples with ``rtt > max_rtt`` are rejected (counted). The estimate is the running mean of the
first ``n_fast`` samples, then an exponential filter with ``alpha``. ``n_reset`` consecutive samples
further than ``jump`` from the estimate (the vehicle rebooted, or its clock jumped) restart it.
Before the first sample, :meth:`TimeSync.coarse` sets the offset from a message's arrival time
(vehicle stamp ~ arrival time; the one-way latency is ignored): ``source`` says which one is in use.

Requests from the vehicle (``tc1 == 0``) are answered by the caller with :meth:`TimeSync.answer`.
"""
from __future__ import annotations

from collections import deque

SOURCE_NONE, SOURCE_ARRIVAL, SOURCE_TIMESYNC = "none", "arrival", "timesync"


class TimeSync:
    def __init__(self, alpha: float = 0.05, max_rtt_s: float = 0.05, n_fast: int = 8, jump_s: float = 0.05,
                 n_reset: int = 5):
        if not 0.0 < alpha <= 1.0:
            raise ValueError("timesync alpha must be in (0, 1]")
        self.alpha = float(alpha)
        self.max_rtt_ns = int(max_rtt_s * 1e9)
        self.n_fast = int(n_fast)
        self.jump_ns = int(jump_s * 1e9)
        self.n_reset = int(n_reset)
        self.offset_ns = 0.0
        self.source = SOURCE_NONE
        self.samples = 0
        self.rejected_rtt = 0
        self.foreign = 0
        self.resets = 0
        self.rtt_ns = 0
        self._outliers = 0
        self._pending: deque = deque(maxlen=32)

    # ------------------------------------------------------------------ requests and answers
    def request(self, now_ns: int) -> tuple:
        """(tc1, ts1) of a new request; remembers ts1 to match the answer."""
        now_ns = int(now_ns)
        self._pending.append(now_ns)
        return 0, now_ns

    @staticmethod
    def answer(ts1_of_request: int, now_ns: int) -> tuple:
        """(tc1, ts1) answering a request of the peer."""
        return int(now_ns), int(ts1_of_request)

    def on_answer(self, tc1: int, ts1: int, now_ns: int) -> bool:
        """Process an answer (tc1 != 0); True if it updated the estimate."""
        if ts1 not in self._pending:
            self.foreign += 1
            return False
        self._pending.remove(ts1)
        rtt = int(now_ns) - int(ts1)
        if rtt < 0 or rtt > self.max_rtt_ns:
            self.rejected_rtt += 1
            return False
        self.rtt_ns = rtt
        sample = 0.5 * (int(ts1) + int(now_ns)) - int(tc1)
        if self.source != SOURCE_TIMESYNC:
            self.offset_ns = sample
            self.source = SOURCE_TIMESYNC
            self.samples = 1
            self._outliers = 0
            return True
        if abs(sample - self.offset_ns) > self.jump_ns:
            self._outliers += 1
            if self._outliers >= self.n_reset:
                self.resets += 1
                self.offset_ns = sample
                self.samples = 1
                self._outliers = 0
                return True
            return False
        self._outliers = 0
        self.samples += 1
        a = 1.0 / self.samples if self.samples <= self.n_fast else self.alpha
        self.offset_ns += a * (sample - self.offset_ns)
        return True

    def coarse(self, vehicle_ns: int, now_ns: int) -> None:
        """Arrival-time offset until the first TIMESYNC answer."""
        if self.source == SOURCE_NONE:
            self.offset_ns = float(int(now_ns) - int(vehicle_ns))
            self.source = SOURCE_ARRIVAL

    # ------------------------------------------------------------------ mapping
    @property
    def synced(self) -> bool:
        return self.source == SOURCE_TIMESYNC

    def to_local_ns(self, vehicle_ns: int) -> int:
        return int(vehicle_ns + self.offset_ns)

    def to_vehicle_ns(self, local_ns: int) -> int:
        return int(local_ns - self.offset_ns)

    def report(self) -> dict:
        return {"source": self.source, "offset_s": self.offset_ns * 1e-9, "rtt_ms": self.rtt_ns * 1e-6,
                "samples": self.samples, "rejected_rtt": self.rejected_rtt, "resets": self.resets}
