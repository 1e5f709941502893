"""First- and second-order reference models (thesis §2.2.2, eqs. 2.22-2.25; §6.3.1, Figs. 6.7-6.10).

* :class:`FirstOrderReference` - (2.22) ``x_r' = (x_c - x_r) / T`` with the derivative limit on
  ``x_r'`` (Fig. 2.1/2.3, example limit 5) and the state limit on the command ``x_c`` (no
  overshoot, so limiting ``x_c`` limits ``x_r``).
* :class:`SecondOrderReference` - (2.24)/(2.25) with the damping sign corrected (docs/thesis.md E-04):
  ``x_r'' = w0^2 (x_c - x_r) - 2 zeta w0 x_r'``, implemented in the consistent structure of
  Fig. 6.8 (thesis §6.3.1): an unlimited double integrator driven by a reference controller whose
  commands are limited, ``x_d' = sat(k0/k1 (x_c - x_r)) + x_c'``, ``x_r'' = sat(k1 (x_d' - x_r') - v_h)``
  with ``k1 = 2 zeta w0``, ``k0 = w0^2``. Optional: PCH hedge ``v_h`` (2.39), angle wrap-around
  (heading), square-root braking of the outer level (see :mod:`limited_cascade`).
* :class:`NaiveSecondOrderReference` - Fig. 6.7: the limits placed in the integrators; kept to
  reproduce the inconsistency of Fig. 6.9 (the integrated ``x_r''`` no longer reproduces ``x_r``).

All are scalar, allocation-free, and integrate the held highest derivative exactly
(``x += x' dt + x'' dt^2 / 2``), so the states are consistent to round-off.
"""
from __future__ import annotations

import math

from quad_common.filters import sat
from quad_common.rotations import wrap_pi

from .limited_cascade import sqrt_gain

_INF = float("inf")


def _check_dt(dt: float) -> float:
    if not (dt > 0.0) or not math.isfinite(dt):
        raise ValueError(f"reference model: dt must be finite and > 0, got {dt!r}")
    return dt


def _finite(name: str, x: float) -> float:
    x = float(x)
    if not math.isfinite(x):
        raise ValueError(f"reference model: {name} must be finite, got {x!r}")
    return x


class FirstOrderReference:
    """(2.22)-(2.23): ``x_r = x_c / (T s + 1)`` with ``|x_r'| <= xdot_max`` and ``x_c`` in [x_min, x_max]."""

    def __init__(self, T: float, xdot_max: float = _INF, x_min: float = -_INF, x_max: float = _INF, x0: float = 0.0):
        if not T > 0.0:
            raise ValueError("FirstOrderReference: time constant T must be > 0")
        if not xdot_max > 0.0 or not x_min < x_max:
            raise ValueError("FirstOrderReference: need xdot_max > 0 and x_min < x_max")
        self.T, self.xdot_max, self.x_min, self.x_max = float(T), float(xdot_max), float(x_min), float(x_max)
        self.x = float(x0)
        self.xdot = 0.0
        self.x_c = float(x0)

    def reset(self, x: float) -> None:
        self.x = self.x_c = _finite("x", x)
        self.xdot = 0.0

    def set_command(self, x_c: float) -> None:
        x_c = _finite("x_c", x_c)
        self.x_c = self.x_min if x_c < self.x_min else self.x_max if x_c > self.x_max else x_c

    def step(self, dt: float) -> float:
        _check_dt(dt)
        self.xdot = sat((self.x_c - self.x) / self.T, -self.xdot_max, self.xdot_max)
        # exact for the held derivative; never step past the command (dt may exceed T)
        nx = self.x + self.xdot * dt
        if (nx - self.x_c) * (self.x - self.x_c) < 0.0:
            nx = self.x_c
        self.x = nx
        return self.x


class SecondOrderReference:
    """Consistent second-order reference model (Fig. 6.8, corrected 2.24, optional PCH 2.39).

    Parameters: ``omega`` (w0, rad/s), ``zeta``, ``xdot_max``, ``xddot_max`` (limits on the
    controller's commands only), ``wrap`` (treat x as an angle, error wrapped to [-pi, pi) and
    state kept in [-pi, pi)), ``braking`` (square-root braking of the outer level with
    ``braking_fraction * xddot_max``; identical to the linear law for small errors).
    """

    def __init__(self, omega: float, zeta: float = 1.0, xdot_max: float = _INF, xddot_max: float = _INF,
                 wrap: bool = False, braking: bool = False, braking_fraction: float = 0.5):
        if not omega > 0.0 or not zeta > 0.0:
            raise ValueError("SecondOrderReference: omega and zeta must be > 0")
        if not xdot_max > 0.0 or not xddot_max > 0.0:
            raise ValueError("SecondOrderReference: limits must be > 0")
        if braking and not math.isfinite(xddot_max):
            raise ValueError("SecondOrderReference: braking needs a finite xddot_max")
        self.k1 = 2.0 * zeta * omega
        self.k0 = omega * omega
        self.k01 = self.k0 / self.k1
        self.xdot_max = float(xdot_max)
        self.xddot_max = float(xddot_max)
        self.wrap = bool(wrap)
        self.braking = bool(braking)
        self.a_brake = braking_fraction * self.xddot_max if braking else 0.0
        self.x = self.xdot = self.xddot = 0.0
        self.x_c = 0.0
        self.xdot_c = 0.0
        self.v_h = 0.0

    def reset(self, x: float, xdot: float = 0.0) -> None:
        x = _finite("x", x)
        self.x = wrap_pi(x) if self.wrap else x
        self.x_c = self.x
        self.xdot = _finite("xdot", xdot)
        self.xddot = 0.0
        self.xdot_c = 0.0
        self.v_h = 0.0

    def set_command(self, x_c: float, xdot_c: float = 0.0) -> None:
        x_c = _finite("x_c", x_c)
        self.x_c = wrap_pi(x_c) if self.wrap else x_c
        self.xdot_c = _finite("xdot_c", xdot_c)

    def hedge(self, v_h: float) -> None:
        """PCH (2.34)/(2.38): the reaction deficit ``v_h = v - v_hat`` slows the reference."""
        v_h = float(v_h)
        self.v_h = v_h if math.isfinite(v_h) else 0.0

    def accel(self, dt: float) -> float:
        """The ``x_r''`` the next step of ``dt`` holds (from the current state and command, nothing
        changed): the acceleration of the current state, where ``xddot`` is the one of the step made."""
        e = self.x_c - self.x
        if self.wrap:
            e = wrap_pi(e)
        if self.braking:
            xdot_d = sqrt_gain(e, self.k01, self.a_brake)
        else:
            xdot_d = self.k01 * e
        xdot_d = sat(xdot_d, -self.xdot_max, self.xdot_max) + self.xdot_c
        xdot_d = sat(xdot_d, -self.xdot_max, self.xdot_max)
        xdd = sat(self.k1 * (xdot_d - self.xdot) - self.v_h, -self.xddot_max, self.xddot_max)
        # a held xddot overshooting xdot_d within dt would chatter: the first-order rate loop
        # reaches xdot_d at most, so cap the step (only matters for k1 dt > 1)
        if self.k1 * dt > 1.0:
            cap = abs(xdot_d - self.xdot) / dt + abs(self.v_h)
            xdd = sat(xdd, -cap, cap)
        return xdd

    def step(self, dt: float) -> float:
        _check_dt(dt)
        xdd = self.xddot = self.accel(dt)
        x = self.x + self.xdot * dt + 0.5 * xdd * dt * dt
        self.xdot += xdd * dt
        self.x = wrap_pi(x) if self.wrap else x
        return self.x


class NaiveSecondOrderReference:
    """Fig. 6.7: second-order model with the limits placed directly in the integrators.

    ``x_r'' = sat(w0^2 (x_c - x_r) - 2 zeta w0 x_r', xddot_max)``; ``x_r' = clip(integral, xdot_max)``.
    The clipped velocity integrator makes the states inconsistent (Fig. 6.9): ``x_r''`` is
    non-zero while ``x_r'`` sits at its limit. Kept for comparison only.
    """

    def __init__(self, omega: float, zeta: float = 1.0, xdot_max: float = _INF, xddot_max: float = _INF):
        if not omega > 0.0 or not zeta > 0.0:
            raise ValueError("NaiveSecondOrderReference: omega and zeta must be > 0")
        self.w0, self.zeta = float(omega), float(zeta)
        self.xdot_max, self.xddot_max = float(xdot_max), float(xddot_max)
        self.x = self.xdot = self.xddot = 0.0
        self.x_c = 0.0

    def reset(self, x: float, xdot: float = 0.0) -> None:
        self.x = self.x_c = _finite("x", x)
        self.xdot = _finite("xdot", xdot)
        self.xddot = 0.0

    def set_command(self, x_c: float) -> None:
        self.x_c = _finite("x_c", x_c)

    def step(self, dt: float) -> float:
        _check_dt(dt)
        w = self.w0
        self.xddot = sat(w * w * (self.x_c - self.x) - 2.0 * self.zeta * w * self.xdot, -self.xddot_max, self.xddot_max)
        xdot_new = sat(self.xdot + self.xddot * dt, -self.xdot_max, self.xdot_max)   # the limited integrator
        self.x += 0.5 * (self.xdot + xdot_new) * dt
        self.xdot = xdot_new
        return self.x
