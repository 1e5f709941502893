"""The one time module: ROS stamps <-> float seconds, sim-time helpers, and the one policy for which
input stamps a node accepts (:class:`StampGuard`, applied to every subscription by
``quad_common.node_base.QuadNode``)."""
from __future__ import annotations

import math
import time

NS = 1_000_000_000


def stamp_to_sec(stamp) -> float:
    """builtin_interfaces/Time (or anything with sec/nanosec) -> float seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


def sec_to_stamp_fields(t: float):
    """Float seconds -> (sec, nanosec) with 0 <= nanosec < 1e9; raises on non-finite or negative."""
    if not math.isfinite(t) or t < 0.0:
        raise ValueError(f"invalid time {t!r}")
    return divmod(int(round(t * NS)), NS)


def fill_stamp(stamp, t: float):
    """Write float seconds into a builtin_interfaces/Time in place and return it."""
    stamp.sec, stamp.nanosec = sec_to_stamp_fields(t)
    return stamp


def copy_stamp(dst, src) -> None:
    """Copy a stamp's fields into a message's stamp (``src`` may be a read-only view from
    quad_common.cdr, which must never be assigned into a real message)."""
    dst.sec, dst.nanosec = src.sec, src.nanosec


def steps(duration: float, dt: float) -> int:
    """Number of fixed steps of size dt covering duration (robust to float round-off)."""
    return int(math.floor(duration / dt + 1e-9))


# ---- admission of message stamps (one policy for every node) ------------------------------------
#: rejection reasons of :class:`StampGuard` (the ``reason`` of ``QuadNode.reject(topic, reason)``)
STAMP_FUTURE = "stamp in the future"
STAMP_TOO_OLD = "stamp too old"
STAMP_OUT_OF_ORDER = "stamp out of order"
STAMP_DUPLICATE = "stamp duplicate"
STAMP_INVALID = "stamp invalid"

#: topics whose stamps are not sensor/estimate times and are not checked: a goal or a trajectory is a
#: command (a zero stamp means "now", latched copies arrive late, a trajectory stamp is its start time)
STAMP_EXEMPT_TOPICS = ("goal_pose", "trajectory")


def stamp_checked(topic: str) -> bool:
    """Does :class:`StampGuard` apply to this topic (its last name component not exempt)?"""
    return topic.rstrip("/").rsplit("/", 1)[-1] not in STAMP_EXEMPT_TOPICS


class StampGuard:
    """Which input stamps a node can use, checked before a message reaches its core.

    The node's time is the newest stamp it has accepted on any input (``latest``; every node steps on
    its input stamps, one time base per node). A message stamped ``t`` on ``topic`` is rejected when

    * ``t`` is negative or not finite (``STAMP_INVALID``);
    * ``t`` is ahead of ``latest`` by more than ``future_s + rate_max * (wall seconds since latest
      advanced)`` (``STAMP_FUTURE``): one clock glitch must not become the node's time and make every
      later, correctly stamped sample look old (the stall the fuzz campaign found). The wall-clock
      term lets a slow or resumed stream through: sim time runs at most ``rate_max`` x real time;
    * ``t`` equals (``STAMP_DUPLICATE``) or precedes (``STAMP_OUT_OF_ORDER``) the last accepted stamp
      of the same topic;
    * ``t`` is more than ``past_s`` older than ``latest`` (``STAMP_TOO_OLD``): no core keeps a history
      that long (delayed vision/GPS are buffered for 0.5 s at most).

    A real time jump (a simulator reset, a vehicle reboot, a stack resumed after a pause) is told from
    a glitch by consistency: ``confirm`` consecutive rejected-as-future/old/out-of-order messages of one
    topic that form a plausible stream (increasing, spaced like real samples) re-anchor the node's time
    at the new stamps (counted in :attr:`jumps`). A single glitch, or a scatter of bad stamps, never does.

    ``accept(topic, t)`` must be called once the message was used (the node did not reject it), so a
    message that its core refused does not move the node's time. The first accepted message anchors it.
    """

    __slots__ = ("future_s", "past_s", "rate_max", "confirm", "latest", "_mono", "_checked_at", "last", "_run",
                 "jumps", "_clock")

    def __init__(self, future_s: float = 0.1, past_s: float = 1.0, rate_max: float = 20.0, confirm: int = 5,
                 clock=None):
        self.future_s, self.past_s, self.rate_max, self.confirm = float(future_s), float(past_s), \
            float(rate_max), int(confirm)
        self._clock = clock or time.monotonic
        self.latest: float | None = None
        self._mono = 0.0                # wall (monotonic) time at which `latest` was checked
        self._checked_at = 0.0          # ... and that of the message checked last
        self.last: dict = {}
        self._run: dict = {}            # topic -> (n, t, mono) of consecutive rejected candidates
        self.jumps = 0

    def check(self, topic: str, t: float) -> str | None:
        """Reason to reject a message stamped ``t`` on ``topic``, or None if it may be used."""
        if not (t >= 0.0) or t == math.inf:
            return STAMP_INVALID
        # the check time, not the end of the callback, dates an accepted stamp: a slow callback lets the
        # queue drop samples, and the next one is legitimately that much newer
        self._checked_at = now = self._clock()
        latest = self.latest
        if latest is None:
            return None
        why = None
        if t > latest:
            if t - latest > self.future_s + self.rate_max * (now - self._mono):
                why = STAMP_FUTURE
        else:
            last = self.last.get(topic)
            if last is not None and t <= last:
                why = STAMP_DUPLICATE if t == last else STAMP_OUT_OF_ORDER
            elif t < latest - self.past_s:
                why = STAMP_TOO_OLD
        if why is None:
            if self._run:
                self._run.pop(topic, None)
            return None
        if why != STAMP_DUPLICATE and self._jump_confirmed(topic, t, now):
            self.jumps += 1
            self.latest = t
            self._mono = now
            self.last.clear()
            self._run.clear()
            return None
        return why

    def _jump_confirmed(self, topic: str, t: float, now: float) -> bool:
        prev = self._run.get(topic)
        if prev is not None and t > prev[1] and t - prev[1] <= self.future_s + self.rate_max * (now - prev[2]):
            n = prev[0] + 1
        else:
            n = 1
        self._run[topic] = (n, t, now)
        return n >= self.confirm

    def accept(self, topic: str, t: float) -> None:
        """The message stamped ``t`` on ``topic`` was used: it is the topic's last stamp (and maybe the node's time)."""
        self.last[topic] = t
        if self.latest is None or t >= self.latest:
            self.latest = t
            self._mono = self._checked_at
