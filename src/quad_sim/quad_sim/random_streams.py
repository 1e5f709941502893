"""Seeded, independent random streams and block-drawn noise pools for the simulator.

Determinism (thesis §4.1, Tables 8.1-8.2 "digital sampling", task brief): every random quantity of the
simulator comes from a numpy ``Generator`` seeded with ``(seed, stream_id)``, so that
switching one sensor on or off never changes the noise realisation of another.
On the 1 kHz hot path, drawing one normal at a time from numpy costs ~1 us per call;
:class:`NormalPool` draws them in blocks and hands out plain Python floats.
"""
from __future__ import annotations

import numpy as np

# stream identifiers (stable: changing them changes every seeded realisation)
STREAM_INIT = 0      # constant sensor errors drawn at reset (biases, scale factors, misalignment)
STREAM_IMU = 1
STREAM_VISION = 2
STREAM_GPS = 3
STREAM_BARO = 4
STREAM_MAG = 5
STREAM_WIND = 6


def make_rng(seed: int, stream: int) -> np.random.Generator:
    """Generator for one named stream of one seed."""
    return np.random.default_rng([int(seed) & 0xFFFFFFFF, int(stream)])


class NormalPool:
    """Standard-normal floats drawn ``block`` at a time; :meth:`take` returns ``width`` of them."""

    __slots__ = ("_rng", "_width", "_n", "_buf", "_i")

    def __init__(self, rng: np.random.Generator, width: int, block: int = 1024):
        self._rng = rng
        self._width = int(width)
        self._n = int(block) * self._width
        self._buf: list = []
        self._i = self._n  # empty: first take() refills

    def take(self) -> list:
        i = self._i
        j = i + self._width
        if j > self._n:
            self._buf = self._rng.standard_normal(self._n).tolist()
            i, j = 0, self._width
        self._i = j
        return self._buf[i:j]
