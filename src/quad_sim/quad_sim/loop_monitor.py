"""Closed-loop timing as the plant sees it: from the wall time an IMU sample is published to the
wall time the RotorCommand answering it (same stamp) arrives back at the simulator.

This is the figure that matters for the control loop (the whole sensor -> controller -> actuator
path, DDS both ways, every executor in between), measured without an extra subscriber on the 1 kHz
topics. O(1) per sample (a fixed histogram, 10 us bins to 50 ms, exact maximum); percentiles only
on demand. Pure Python; the simulator node feeds it and reports it in /diagnostics and on request
(``sim/command loop_stats``).
"""
from __future__ import annotations

import time


class LoopMonitor:
    """Bounded bookkeeping of published sample stamps and the answers to them."""

    BIN_S = 1e-5
    BINS = 5000

    def __init__(self, pending: int = 256):
        self._sent: dict[int, float] = {}
        self._pending = pending
        self.reset()

    def reset(self) -> None:
        """Start a new measurement window (counts, histogram, maximum, wall time)."""
        self._hist = [0] * (self.BINS + 1)
        self.published = 0         # samples published in the window
        self.answered = 0          # answers matched to a published sample
        self.unmatched = 0         # answers whose stamp was never published (or too old)
        self.max_s = 0.0
        self.t0 = time.monotonic()

    def sent(self, stamp_ns: int, wall: float | None = None) -> None:
        s = self._sent
        self.published += 1
        s[stamp_ns] = time.perf_counter() if wall is None else wall
        if len(s) > self._pending:
            del s[next(iter(s))]

    def answer(self, stamp_ns: int, wall: float | None = None) -> float | None:
        """Record the answer to ``stamp_ns``; returns its latency (s) or None if unmatched."""
        t = self._sent.pop(stamp_ns, None)
        if t is None:
            self.unmatched += 1
            return None
        lat = (time.perf_counter() if wall is None else wall) - t
        k = int(lat / self.BIN_S)
        self._hist[k if 0 <= k < self.BINS else (self.BINS if k >= self.BINS else 0)] += 1
        if lat > self.max_s:
            self.max_s = lat
        self.answered += 1
        return lat

    def percentile(self, p: float) -> float | None:
        """Latency percentile (s, bin centre; the maximum for the overflow bin); None if no answer."""
        if self.answered == 0:
            return None
        rank = max(1, int(round(p / 100.0 * self.answered + 0.5)))
        c = 0
        for k, n in enumerate(self._hist):
            c += n
            if c >= rank:
                return self.max_s if k == self.BINS else min((k + 0.5) * self.BIN_S, self.max_s)
        return self.max_s

    def stats(self) -> dict:
        """The window so far: answers per wall second, latency p50 / p99 / max (ms)."""
        wall = time.monotonic() - self.t0
        ms = (lambda x: None if x is None else round(x * 1e3, 3))
        return {"wall_s": round(wall, 3), "published": self.published, "answered": self.answered,
                "unmatched": self.unmatched,
                "answer_hz": round(self.answered / wall, 1) if wall > 0 else 0.0,
                "p50_ms": ms(self.percentile(50.0)), "p99_ms": ms(self.percentile(99.0)), "max_ms": ms(self.max_s)}
