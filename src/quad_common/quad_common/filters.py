"""Small discrete filters and saturation helpers shared by every core (allocation-free steps).

* :class:`FirstOrderLowPass`  x_dot = w (u - x), exact discretisation.
* :class:`SecondOrderLowPass` w^2 / (s^2 + 2 zeta w s + w^2), exact discretisation of the
  state-space form (used for the accelerometer x-y conditioning of thesis §8.1.2.2 and
  as the rate reference filter option).
* :func:`sat`, :func:`sat_vec_norm`.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.linalg import expm


def sat(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


def sat_vec_norm(v: np.ndarray, limit: float) -> np.ndarray:
    """Scale v in place so that |v| <= limit; returns v."""
    n = math.sqrt(float(v @ v))
    if n > limit > 0.0:
        v *= limit / n
    return v


class FirstOrderLowPass:
    """Vector first-order low pass w/(s+w), exact for a held input."""

    def __init__(self, omega: float, dim: int = 3, x0=None):
        if not omega > 0.0:
            raise ValueError("FirstOrderLowPass: omega must be > 0")
        self.omega = float(omega)
        self.x = np.zeros(dim) if x0 is None else np.array(x0, dtype=float)
        self._dt = -1.0
        self._a = 0.0

    def reset(self, x0) -> None:
        self.x[:] = x0

    def step(self, u, dt: float) -> np.ndarray:
        if dt != self._dt:
            self._dt = dt
            self._a = 1.0 - math.exp(-self.omega * dt)
        self.x += self._a * (u - self.x)
        return self.x


class SecondOrderLowPass:
    """Vector 2nd-order low pass w^2/(s^2 + 2 zeta w s + w^2); ``y`` and ``ydot`` are available."""

    def __init__(self, omega: float, zeta: float = 0.7, dim: int = 3):
        if not omega > 0.0 or not zeta > 0.0:
            raise ValueError("SecondOrderLowPass: omega and zeta must be > 0")
        self.omega, self.zeta = float(omega), float(zeta)
        self.y = np.zeros(dim)
        self.ydot = np.zeros(dim)
        self._dt = -1.0

    def reset(self, y0, ydot0=None) -> None:
        self.y[:] = y0
        self.ydot[:] = 0.0 if ydot0 is None else ydot0

    def _discretise(self, dt: float) -> None:
        w, z = self.omega, self.zeta
        a = np.array([[0.0, 1.0, 0.0], [-w * w, -2.0 * z * w, w * w], [0.0, 0.0, 0.0]])
        e = expm(a * dt)
        self._phi = e[:2, :2].copy()
        self._gam = e[:2, 2].copy()
        self._dt = dt

    def step(self, u, dt: float) -> np.ndarray:
        if dt != self._dt:
            self._discretise(dt)
        p, g = self._phi, self._gam
        y = p[0, 0] * self.y + p[0, 1] * self.ydot + g[0] * u
        self.ydot = p[1, 0] * self.y + p[1, 1] * self.ydot + g[1] * u
        self.y = y
        return self.y
