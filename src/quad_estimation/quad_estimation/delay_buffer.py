"""Time-stamped history of predicted states and inputs, for delayed measurements.

Thesis §8.1.1, eqs. (8.8)/(8.9): a measurement captured at ``t - tau`` (VICON 40 ms,
webcam 100 ms, Table 8.1) is compared with the *prediction buffered at t - tau*, not with
the current estimate. Every core (AHRS heading, position observer, EKF) keeps one
:class:`DelayBuffer` filled at the IMU rate with its state before/after each step and the
input of that step, so it can either

* ``thesis``: correct against the buffered prediction and apply the correction now (8.9,
  error assumed constant over tau), or
* ``replay``: rewind to the buffered state, correct there and re-propagate the stored
  inputs up to now (exact for the linear observer; thesis §4.2.2, §8.1.1 "delay handling").

Edge cases (tested): a push with a stamp older than the newest entry is refused (returns
False; out-of-order input), a push with the *same* stamp replaces the newest entry
(duplicate stamp, e.g. a re-sent IMU sample), a lookup older than the oldest entry
returns -1 (measurement older than the history).
:func:`stamp_rejection` classifies a measurement's capture stamp with the reason names
of :mod:`quad_estimation.health`.
"""
from __future__ import annotations

import math

import numpy as np

from .health import DUPLICATE, FUTURE, NAN, OUT_OF_ORDER, TOO_OLD


class DelayBuffer:
    """Fixed-capacity ring buffer of ``(t, payload)`` with non-decreasing stamps.

    Logical index 0 is the oldest entry, ``len(buf) - 1`` the newest. Payloads are opaque
    (cores store tuples of floats). Capacity is in entries: ``ceil(history_s / dt) + 2``.
    """

    __slots__ = ("cap", "_t", "_p", "_head", "_n")

    def __init__(self, capacity: int):
        if capacity < 2:
            raise ValueError("DelayBuffer capacity must be >= 2")
        self.cap = int(capacity)
        self._t = [0.0] * self.cap
        self._p = [None] * self.cap
        self._head = 0
        self._n = 0

    def __len__(self) -> int:
        return self._n

    def clear(self) -> None:
        self._head = 0
        self._n = 0

    @property
    def oldest_t(self) -> float:
        return self._t[self._head] if self._n else math.nan

    @property
    def newest_t(self) -> float:
        return self._t[(self._head + self._n - 1) % self.cap] if self._n else math.nan

    def push(self, t: float, payload) -> bool:
        """Append an entry. Same stamp as the newest: replace it. Older stamp or NaN: refuse (False)."""
        if not math.isfinite(t):
            return False
        n = self._n
        if n:
            last = (self._head + n - 1) % self.cap
            tl = self._t[last]
            if t < tl:
                return False
            if t == tl:
                self._p[last] = payload
                return True
        if n < self.cap:
            i = (self._head + n) % self.cap
            self._n = n + 1
        else:
            i = self._head
            self._head = (self._head + 1) % self.cap
        self._t[i] = t
        self._p[i] = payload
        return True

    def slot(self, i: int) -> int:
        """Storage index of logical entry i, for tight loops over ``stamps`` / ``payloads``."""
        return (self._head + i) % self.cap

    @property
    def stamps(self) -> list:
        """Ring storage of the stamps (index with :meth:`slot`)."""
        return self._t

    @property
    def payloads(self) -> list:
        """Ring storage of the payloads (index with :meth:`slot`; may be overwritten in place)."""
        return self._p

    def t_at(self, i: int) -> float:
        return self._t[(self._head + i) % self.cap]

    def at(self, i: int):
        """Payload of logical entry i (0 oldest)."""
        return self._p[(self._head + i) % self.cap]

    def set(self, i: int, payload) -> None:
        """Overwrite the payload of logical entry i (used when replaying corrected states)."""
        self._p[(self._head + i) % self.cap] = payload

    def find(self, t: float) -> int:
        """Logical index of the newest entry with stamp <= t; -1 if t is older than the oldest entry."""
        n = self._n
        if n == 0 or not (t >= self._t[self._head]):
            return -1
        cap, head, ts = self.cap, self._head, self._t
        if t >= ts[(head + n - 1) % cap]:
            return n - 1
        lo, hi = 0, n - 1          # invariant: ts[lo] <= t < ts[hi]
        while hi - lo > 1:
            mid = (lo + hi) >> 1
            if ts[(head + mid) % cap] <= t:
                lo = mid
            else:
                hi = mid
        return lo

    def bracket(self, t: float):
        """(i, w): entries i and i+1 bracket t, interpolation weight w in [0, 1) on entry i+1.

        Returns (-1, 0.0) if t is older than the history; for t at/after the newest entry
        returns (newest, 0.0).
        """
        i = self.find(t)
        if i < 0:
            return -1, 0.0
        if i >= self._n - 1:
            return i, 0.0
        t0 = self.t_at(i)
        t1 = self.t_at(i + 1)
        return i, (t - t0) / (t1 - t0) if t1 > t0 else 0.0

    def state_at(self, t: float, n: int, m: int):
        """The delayed state of eq. (8.9): ``(i, x)`` with ``x`` the first ``n`` values of the payload buffered
        at ``t`` (entry ``i`` of :meth:`bracket`), its first ``m`` linearly interpolated towards entry i+1
        (the rest, e.g. attitude and biases, from the earlier entry); ``(-1, None)`` before the history."""
        i, w = self.bracket(t)
        if i < 0:
            return -1, None
        x = self.at(i)[:n]
        if w > 0.0:
            x1 = self.at(i + 1)
            x = tuple(x[j] + w * (x1[j] - x[j]) for j in range(m)) + x[m:n]
        return i, x


class BufferedState:
    """What the delayed-measurement cores (position observer, EKF) share about their state: the nominal
    state tuple ``_x`` (position, velocity first) at ``_t`` (None before the first input) with the step's
    input ``_u``, and its history ``_hist`` (a :class:`DelayBuffer` of ``x + u``)."""

    def _restart_history(self) -> None:
        """Forget the history; the current state (if any) is its first entry."""
        self._hist.clear()
        if self._t is not None:
            self._hist.push(self._t, self._x + self._u)

    @property
    def t(self) -> float:
        return math.nan if self._t is None else self._t

    @property
    def r(self) -> np.ndarray:
        return np.array(self._x[0:3])

    @property
    def v(self) -> np.ndarray:
        return np.array(self._x[3:6])


def stamp_rejection(t_capture: float, now: float, oldest: float, last_accepted: float | None,
                    future_tol: float = 1e-3) -> str | None:
    """Reason a measurement stamped ``t_capture`` must be rejected, or None if it is usable.

    ``now``: the filter's current time; ``oldest``: oldest stamp in the delay history
    (NaN if empty); ``last_accepted``: capture stamp of the last accepted sample of the same
    sensor (None if none). Order of checks: NaN, future, duplicate, out of order, too old.
    """
    if not math.isfinite(t_capture):
        return NAN
    if t_capture > now + future_tol:
        return FUTURE
    if last_accepted is not None:
        if t_capture == last_accepted:
            return DUPLICATE
        if t_capture < last_accepted:
            return OUT_OF_ORDER
    if not (t_capture >= oldest - 1e-9):
        return TOO_OLD
    return None
