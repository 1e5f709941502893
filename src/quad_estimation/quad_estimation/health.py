"""Shared health flag, rejection counters and innovation record of every estimator core.

The task's robustness rule (docs/thesis.md P-01, "all estimators"): a measurement that is NaN/Inf,
stamped in the future, older than the delay history, out of order, a duplicate, or far
outside the innovation gate is *rejected and counted*; the filter keeps running. A
dropout of the aiding sensor (vision, GPS) makes the estimate coast with a growing
covariance and the flag ``COASTING``; ``FAILED`` means the output must not be used.

The flag values and counters map one to one onto ``quad_interfaces/msg/EstimatorStatus``
(:meth:`EstimatorHealth.msg_counts`, :data:`HEALTH_CODES`).
"""
from __future__ import annotations

import math

OK = "OK"                # all aiding sensors recent, innovations in their gates
DEGRADED = "DEGRADED"    # running, but measurements are rejected / guarded / re-converging
COASTING = "COASTING"    # an aiding sensor is missing: prediction only, covariance growing
FAILED = "FAILED"        # not usable (not initialised, diverged, covariance beyond limit)
HEALTH_CODES = {OK: 0, DEGRADED: 1, COASTING: 2, FAILED: 3}   # EstimatorStatus.HEALTH_*

# rejection reasons (keys of EstimatorHealth.rejected[sensor])
NAN = "nan"                    # non-finite value or stamp
FUTURE = "future"              # capture stamp later than the filter time (+ tolerance)
TOO_OLD = "too_old"            # capture stamp older than the delay history
OUT_OF_ORDER = "out_of_order"  # capture stamp older than the last accepted one of that sensor
DUPLICATE = "duplicate"        # same capture stamp as the last accepted one of that sensor
GATED = "gated"                # innovation outside the chi-square gate
GUARD = "guard"                # AHRS accelerometer guard (specific force far from the expected one)
SATURATED = "saturated"        # gyro saturated: accelerometer update skipped
REASONS = (NAN, FUTURE, TOO_OLD, OUT_OF_ORDER, DUPLICATE, GATED, GUARD, SATURATED)

#: inputs beyond these are not measurements (gyro 5730 deg/s, 1000 g, a position 10 000 km away, a
#: magnetic field of 1000 in any unit): rejected as NAN before they reach a state, so no finite input
#: can overflow an estimator's arithmetic
MAX_GYRO = 100.0
MAX_ACCEL = 1e4
MAX_POSITION = 1e7
MAX_FIELD = 1e3


def within(lim: float, *xs) -> bool:
    """True if every scalar is finite and within [-lim, lim] (NaN compares false)."""
    for x in xs:
        if not (-lim <= x <= lim):
            return False
    return True


class EstimatorHealth:
    """Health flag, per-sensor/per-reason rejection counters and the last innovations.

    Cores call :meth:`accept` / :meth:`reject` for every measurement and :meth:`set_status`
    when their state changes; nodes read :attr:`status`, :meth:`msg_counts` and
    :attr:`innovation` / :attr:`nis` to fill ``EstimatorStatus``.
    """

    def __init__(self, name: str, sensors=()):
        self.name = name
        self.status = OK
        self.reason = ""
        self.accepted: dict[str, int] = {}
        self.rejected: dict[str, dict[str, int]] = {}
        self.innovation: dict[str, tuple] = {}   # sensor -> last innovation (tuple of floats)
        self.nis: dict[str, float] = {}          # sensor -> last normalised innovation squared
        self.last_accept_t: dict[str, float] = {}
        for s in sensors:
            self._ensure(s)

    def _ensure(self, sensor: str) -> None:
        if sensor not in self.accepted:
            self.accepted[sensor] = 0
            self.rejected[sensor] = {r: 0 for r in REASONS}

    def accept(self, sensor: str, t: float, innovation=(), nis: float = float("nan")) -> None:
        self._ensure(sensor)
        self.accepted[sensor] += 1
        self.innovation[sensor] = tuple(float(x) for x in innovation)
        self.nis[sensor] = float(nis)
        self.last_accept_t[sensor] = float(t)

    def reject(self, sensor: str, reason: str, innovation=None, nis: float | None = None) -> bool:
        """Count a rejected measurement; always returns False (so cores can ``return h.reject(...)``)."""
        if reason not in REASONS:
            raise ValueError(f"unknown rejection reason {reason!r}")
        self._ensure(sensor)
        self.rejected[sensor][reason] += 1
        if innovation is not None:
            self.innovation[sensor] = tuple(float(x) for x in innovation)
        if nis is not None:
            self.nis[sensor] = float(nis)
        return False

    def set_status(self, status: str, reason: str = "") -> None:
        if status not in HEALTH_CODES:
            raise ValueError(f"unknown health status {status!r}")
        self.status = status
        self.reason = reason

    def age(self, sensor: str, now: float) -> float:
        """Seconds since the last accepted measurement of ``sensor`` (inf if never)."""
        t = self.last_accept_t.get(sensor)
        return math.inf if t is None else now - t

    def count(self, sensor: str | None = None, reason: str | None = None) -> int:
        """Number of rejections, optionally restricted to one sensor and/or one reason."""
        sens = [sensor] if sensor is not None else list(self.rejected)
        n = 0
        for s in sens:
            d = self.rejected.get(s, {})
            n += d.get(reason, 0) if reason is not None else sum(d.values())
        return n

    def msg_counts(self) -> dict:
        """Counters in the field layout of EstimatorStatus.msg."""
        return {
            "accepted": sum(self.accepted.values()),
            "rejected_nan": self.count(reason=NAN),
            "rejected_future": self.count(reason=FUTURE),
            "rejected_old": self.count(reason=TOO_OLD),
            "rejected_gate": self.count(reason=GATED) + self.count(reason=GUARD),
            "rejected_other": self.count(reason=OUT_OF_ORDER) + self.count(reason=DUPLICATE)
            + self.count(reason=SATURATED),
        }

    def summary(self) -> dict:
        """Plain dict for logs / benchmarks."""
        return {
            "estimator": self.name, "status": self.status, "reason": self.reason,
            "accepted": dict(self.accepted),
            "rejected": {s: {r: n for r, n in d.items() if n} for s, d in self.rejected.items()},
        }
