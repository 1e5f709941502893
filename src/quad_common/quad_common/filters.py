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
        """Exact zero-order-hold discretisation in closed form (under-, critically or over-damped):
        Phi = e^{A dt} for A = [[0, 1], [-w^2, -2 zeta w]], and, because the DC gain is 1,
        Gamma = (I - Phi) [1, 0]^T. A few transcendental calls instead of an expm, so a jittering
        real-time dt costs nothing."""
        w, z = self.omega, self.zeta
        sig = z * w
        e = math.exp(-sig * dt)
        if z < 1.0 - 1e-9:
            wd = w * math.sqrt(1.0 - z * z)
            c, sn = math.cos(wd * dt), math.sin(wd * dt)
            s_w = sn / wd
        elif z > 1.0 + 1e-9:
            wd = w * math.sqrt(z * z - 1.0)
            c, sn = math.cosh(wd * dt), math.sinh(wd * dt)
            s_w = sn / wd
        else:
            c, s_w = 1.0, dt           # the limit wd -> 0: cos -> 1, sin(wd t)/wd -> t
        p00 = e * (c + sig * s_w)
        p01 = e * s_w
        p10 = -e * w * w * s_w
        p11 = e * (c - sig * s_w)
        self._phi = np.array(((p00, p01), (p10, p11)))
        self._gam = np.array((1.0 - p00, -p10))
        self._dt = dt

    def step(self, u, dt: float) -> np.ndarray:
        if dt != self._dt:
            self._discretise(dt)
        p, g = self._phi, self._gam
        y = p[0, 0] * self.y + p[0, 1] * self.ydot + g[0] * u
        self.ydot = p[1, 0] * self.y + p[1, 1] * self.ydot + g[1] * u
        self.y = y
        return self.y
