"""Counts of the raw IMU stream an estimator node consumed: samples received and samples missing.

A node subscribed to ``imu/data_raw`` may lose samples on the way (a full subscription queue under load);
the estimate it publishes is then that of the samples it got. :class:`ImuStreamCounter` counts them from
the stamps alone: a step of ``k`` nominal periods between two received samples lost ``k - 1``. The nominal
period is given (``quad_bringup.replay.imu_gaps``: the configured IMU rate) or the smallest positive step
seen (a regular stream: the IMU's period), so a node needs no parameter.
The counts go to /diagnostics (``imu_received``, ``imu_missing``, ``imu_gaps``) and
``quad_bringup.replay`` reports them beside the raw-sensor log's complete stream.

Pure Python; non-finite or non-increasing stamps are counted apart (``imu_out_of_order``) and change nothing
else. Guard: the period is only used once positive, so the ratio ``step / period`` is always defined.
"""
from __future__ import annotations

import math


class ImuStreamCounter:
    __slots__ = ("received", "missing", "gaps", "out_of_order", "period", "_fixed", "_t_last")

    def __init__(self, period: float | None = None):
        """``period``: the nominal IMU period (s); None (or not positive and finite): the smallest step seen."""
        self.received = 0
        self.missing = 0
        self.gaps = 0
        self.out_of_order = 0
        self._fixed = period is not None and math.isfinite(period) and period > 0.0
        self.period = float(period) if self._fixed else math.inf
        self._t_last = None

    def push(self, t: float) -> None:
        """One received sample stamped ``t`` (s)."""
        if not math.isfinite(t) or (self._t_last is not None and not t > self._t_last):
            self.out_of_order += 1
            return
        self.received += 1
        tl, self._t_last = self._t_last, t
        if tl is None:
            return
        dt = t - tl
        if dt < self.period and not self._fixed:
            self.period = dt
        k = int(dt / self.period + 0.5)       # period > 0 here: it is the smallest positive step seen
        if k > 1:
            self.missing += k - 1
            self.gaps += 1

    def diagnostics(self) -> dict:
        return {"imu_received": self.received, "imu_missing": self.missing, "imu_gaps": self.gaps,
                "imu_out_of_order": self.out_of_order}
