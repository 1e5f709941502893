"""Wind model: constant mean wind + discrete 1-cosine gusts + Dryden-style turbulence (seeded).

thesis §4.3.5, eq. (4.50) [A]: the thesis gives no wind model; its sim environment has a "static and dynamic
atmosphere" (§4.1). Wind acts on the vehicle only through the air-relative
velocity in the body drag (see :mod:`quad_sim.dynamics`).

Turbulence ("Dryden-style", MIL-F-8785C forms, components taken along the NED axes):
  * x (north):  H_u(s) = sigma_u sqrt(2 L_u / (pi V)) / (1 + (L_u/V) s)                (first order)
  * y, z:       H(s)   = sigma sqrt(L/(pi V)) (1 + sqrt(3) (L/V) s) / (1 + (L/V) s)^2   (second order)
discretised at ``turbulence_rate_hz`` (held between updates). The first-order filter is exact
(AR(1) with stationary std sigma); the second-order filter is a cascade of two exact first-order
lags with the lead term, normalised so that its stationary standard deviation is exactly sigma.
The white noise is scaled with the sample time ``T`` (input gain ``sigma sqrt(1 - e^{-2T/tau})``,
``~ sigma sqrt(2 T / tau)``), so the requested intensity holds at any update rate (1 kHz and
100 Hz give the same stationary standard deviation; a filter that took one unit noise sample per
call whatever the step would give far too little turbulence at 1 kHz).
The reference airspeed V is a parameter (a frozen-turbulence time scale, not the flown speed).
"""
from __future__ import annotations

import math

import numpy as np

from quad_common.params import ParamSpec

from .random_streams import NormalPool

WIND_PARAMS = [
    ParamSpec("wind_mean", [0.0, 0.0, 0.0], "constant mean wind velocity in NED (m/s) [A]", -40.0, 40.0),
    ParamSpec("turbulence_sigma", [0.0, 0.0, 0.0], "Dryden turbulence intensity per NED axis (m/s, 0 = off) [A]", 0.0, 10.0),
    ParamSpec("turbulence_length", [67.0, 67.0, 10.0],
              "Dryden length scales L_u, L_v, L_w (m); defaults: MIL-F-8785C low-altitude values at 10 m [A]", 0.5, 2000.0),
    ParamSpec("turbulence_airspeed", 5.0, "reference airspeed V for the Dryden time scales L/V (m/s) [A]", 0.5, 50.0),
    ParamSpec("turbulence_rate_hz", 100.0, "update rate of the turbulence filters (wind held in between) [A]", 1.0, 1000.0),
    ParamSpec("gust_duration", 1.0, "default duration of a 1-cosine gust started by set_wind(gust=...) (s) [A]", 0.01, 60.0),
]


class WindModel:
    """Wind velocity in NED as a function of time (call :meth:`update` with non-decreasing t)."""

    def __init__(self, cfg: dict, rng: np.random.Generator):
        self._pool = NormalPool(rng, 3, block=512)
        self.mean = [float(x) for x in cfg["wind_mean"]]
        self.sigma = [float(x) for x in cfg["turbulence_sigma"]]
        self.length = [float(x) for x in cfg["turbulence_length"]]
        self.airspeed = float(cfg["turbulence_airspeed"])
        self.period = 1.0 / float(cfg["turbulence_rate_hz"])
        self.gust_duration_default = float(cfg["gust_duration"])
        self.gust = [0.0, 0.0, 0.0]
        self.gust_t0 = 0.0
        self.gust_dur = 1.0
        self.gust_active = False
        self.turb = [0.0, 0.0, 0.0]
        self._x = [[0.0, 0.0], [0.0, 0.0], [0.0, 0.0]]  # filter states per axis
        self._next_t = 0.0
        self._design()
        self._init_stationary()
        self.value = list(self.mean)

    def _design(self) -> None:
        """Discrete filter coefficients for the current sigma, length and airspeed."""
        T = self.period
        self._coef = []
        self._cov = [None, None, None]
        for ax in range(3):
            tau = self.length[ax] / self.airspeed
            a = math.exp(-T / tau)
            if ax == 0:
                self._coef.append((a, float(self.sigma[ax] * math.sqrt(max(0.0, 1.0 - a * a))), 0.0, 0.0))
                continue
            # x1+ = a x1 + (1-a) e ; x2+ = a x2 + (1-a) x1 ; y = sqrt3 x1 + (1 - sqrt3) x2
            A = np.array([[a, 0.0], [1.0 - a, a]])
            B = np.array([1.0 - a, 0.0])
            # stationary covariance: P = A P A^T + B B^T  <=>  (I - A (x) A) vec P = vec(B B^T)
            P = np.linalg.solve(np.eye(4) - np.kron(A, A), np.outer(B, B).ravel()).reshape(2, 2)
            c = np.array([math.sqrt(3.0), 1.0 - math.sqrt(3.0)])
            var = float(c @ P @ c)
            k = self.sigma[ax] / math.sqrt(var) if var > 0.0 else 0.0
            self._coef.append((a, 1.0 - a, float(k * c[0]), float(k * c[1])))
            self._cov[ax] = P

    def _init_stationary(self) -> None:
        """Start the filters in their stationary distribution (no spin-up transient)."""
        z = self._pool.take() + self._pool.take()
        x0 = self._x[0]
        x0[0] = self.sigma[0] * z[0]
        for ax in (1, 2):
            P = self._cov[ax]
            L = np.linalg.cholesky(P + 1e-300 * np.eye(2))
            x = L @ np.array([z[ax], z[ax + 2]])
            self._x[ax][0] = float(x[0])
            self._x[ax][1] = float(x[1])

    def set(self, mean=None, turbulence_sigma=None, gust=None, gust_duration_s=None, t: float = 0.0) -> None:
        if mean is not None:
            self.mean = _vec3(mean, "mean")
        if turbulence_sigma is not None:
            s = _vec3(turbulence_sigma, "turbulence_sigma")
            if min(s) < 0.0:
                raise ValueError("turbulence_sigma must be >= 0")
            self.sigma = s
            self._design()
        if gust is not None:
            self.gust = _vec3(gust, "gust")
            d = self.gust_duration_default if gust_duration_s is None else float(gust_duration_s)
            if not (d > 0.0 and math.isfinite(d)):
                raise ValueError("gust_duration_s must be > 0")
            self.gust_dur = d
            self.gust_t0 = t
            self.gust_active = True
        self.update(t, force=True)

    def update(self, t: float, force: bool = False) -> list:
        """Advance to time t and return the wind [w_N, w_E, w_D] (m/s), also kept in ``self.value``."""
        if t >= self._next_t - 1e-12:
            self._next_t += self.period
            if self._next_t < t:
                self._next_t = t + self.period
            s = self.sigma
            if s[0] > 0.0 or s[1] > 0.0 or s[2] > 0.0:
                z = self._pool.take()
                out = self.turb
                for ax in range(3):
                    a, b, c1, c2 = self._coef[ax]
                    x = self._x[ax]
                    if ax == 0:
                        x[0] = a * x[0] + b * z[0]
                        out[0] = x[0]
                    else:
                        x1 = x[0]
                        x[1] = a * x[1] + b * x1
                        x[0] = a * x1 + b * z[ax]
                        out[ax] = c1 * x[0] + c2 * x[1]
            else:
                self.turb[0] = self.turb[1] = self.turb[2] = 0.0
            force = True
        if self.gust_active:
            tau = (t - self.gust_t0) / self.gust_dur
            if tau >= 1.0:
                self.gust_active = False
                g = 0.0
            else:
                g = 0.5 * (1.0 - math.cos(2.0 * math.pi * max(0.0, tau)))
            gw = self.gust
            v = self.value
            m = self.mean
            tb = self.turb
            v[0] = m[0] + tb[0] + g * gw[0]
            v[1] = m[1] + tb[1] + g * gw[1]
            v[2] = m[2] + tb[2] + g * gw[2]
        elif force:
            v = self.value
            m = self.mean
            tb = self.turb
            v[0] = m[0] + tb[0]
            v[1] = m[1] + tb[1]
            v[2] = m[2] + tb[2]
        return self.value


def turbulence_series(cfg: dict, dt: float, n: int, seed: int = 0, stream: int = 6) -> np.ndarray:
    """``n`` wind samples (NED, m/s) at ``t = k dt`` from the simulator's model (same seed and stream as
    :class:`quad_sim.simulator.Simulator`'s wind), to replay the same gusts to another plant."""
    from quad_common.params import validate
    from .random_streams import make_rng
    wm = WindModel(validate(WIND_PARAMS, dict(cfg)), make_rng(seed, stream))
    out = np.empty((int(n), 3))
    for k in range(int(n)):
        out[k] = wm.update(k * dt)
    return out


def _vec3(x, name: str) -> list:
    try:
        v = [float(a) for a in x]
    except TypeError as e:
        raise ValueError(f"{name} must be a 3-vector") from e
    if len(v) != 3 or not all(math.isfinite(a) for a in v):
        raise ValueError(f"{name} must be a finite 3-vector, got {x!r}")
    return v
