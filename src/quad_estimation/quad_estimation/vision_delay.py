"""Online estimation of the vision delay: the shift that makes the IMU's motion agree with the vision track.

The delayed-vision observer (thesis §4.2.2, §8.1.1, eq. (8.9) and Fig. 8.4) fuses a vision fix at
its capture time ``t_capture = t_stamp - d``; the delay ``d`` is a parameter there (thesis: known
from the camera system). Here ``d`` is estimated, with the configured value as the initial one.

Principle. For three vision fixes at stamps ``t1 < t2 < t3`` the weighted second difference
``D = w1 r1 + w2 r2 + w3 r3`` with ``w1 = 1/(t2 - t1)``, ``w3 = 1/(t3 - t2)``, ``w2 = -(w1 + w3)``
cancels any constant and any linear function of time, so it depends on the acceleration alone:
``D = sum_i w_i P(t_i - d)`` for ``P`` *any* double integral of the world acceleration
``a_bar = M_WB f_B + g_W`` (the observer's input, eq. (8.6)): integration constants (initial
position and velocity) drop out. Scaled by ``2 / (t3 - t1)`` it is a kernel-weighted mean
acceleration. For every candidate delay ``d_j`` on a grid the residual ``e_j = D_vision -
D_imu(d_j)`` is accumulated in exponentially forgotten sums; a constant accelerometer bias adds
a world-frame offset to every residual and a body-frame one (``M_WB b``) a term linear in ``b``
through the double integral of ``M_WB`` (kept beside that of the acceleration); both are removed by a
least-squares fit shared by all candidates (regressors ``[I, A]``, ``A`` the second difference of
``iint M_WB``), so the cost ``J_j`` is the residual variance left after that fit. The estimate is the grid minimum refined by a parabola through
its neighbours; its standard deviation is ``sqrt(J_min / (N_eff * c))`` with ``c`` the cost's
curvature (Gauss-Newton on ``e(d)``) and ``N_eff`` the forgotten sample count.

Observability: ``c`` is the mean square of the (kernel-filtered) jerk: hovering gives ``c ~ 0``
and an unbounded standard deviation, and the estimate is not used (:attr:`in_use` False, the
configured delay holds) until the standard deviation is below ``std_use``; it stops being used
when it rises above twice that. Hence it cannot make a still vehicle worse.

Pure Python + numpy, SI units, world NED; no exception and no NaN for finite input
(every division guarded; non-finite samples are counted and ignored).
"""
from __future__ import annotations

import math
from collections import deque

import numpy as np

from quad_common.params import ParamSpec, validate

VISION_DELAY_SPECS = [
    ParamSpec("enabled", True, "estimate the vision delay online (else the configured delay is used)"),
    ParamSpec("initial", 0.0, "configured vision delay: stamp minus capture time, the estimate's initial "
              "value (s)", 0.0, 2.0),
    ParamSpec("max", 0.4, "largest delay searched (s)", 0.01, 2.0),
    ParamSpec("resolution", 0.002, "candidate grid step (s)", 0.0005, 0.02),
    ParamSpec("window", 20.0, "forgetting time constant of the agreement sums (s)", 0.5, 120.0),
    ParamSpec("span", 0.5, "spacing of the vision fixes in one second difference (s): longer averages the "
              "vision noise down (std ~ 1/span^2) as long as the motion is slower than the span", 0.02, 1.0),
    ParamSpec("std_use", 0.004, "the estimate is used once its standard deviation is below this (s)",
              1e-4, 0.5),
    ParamSpec("min_samples", 100.0, "forgotten sample count needed before the estimate is used", 1.0, 1e5),
]

_HIST_MARGIN = 0.25     # s of IMU history kept beyond max + 2 span


class VisionDelayEstimator:
    """``push_imu(t, a_world)`` at the IMU rate, ``push_vision(t_stamp, r)`` per fix; :attr:`delay` is
    the delay to use (the estimate when :attr:`in_use`, else the configured value)."""

    def __init__(self, params: dict | None = None):
        p = validate(VISION_DELAY_SPECS, params or {})
        self.p = p
        self.grid = np.arange(0.0, p["max"] + 0.5 * p["resolution"], p["resolution"])
        self.configured = min(float(p["initial"]), float(self.grid[-1]))
        self._cap = 4096
        self.reset()

    def reset(self) -> None:
        n = self.grid.size
        self._t = np.empty(self._cap)
        self._P = np.empty((self._cap, 12))       # double integrals of a_world (3) and of M_WB (9)
        self._n = 0
        self._v = np.zeros(12)
        self._a_prev = None
        self._vis: deque = deque()
        self._S0 = 0.0
        self._H = np.zeros((6, 6))
        self._G = np.zeros((n, 6))
        self._S2 = np.zeros(n)
        self._t_last = None
        self.estimate = self.configured
        self.std = math.inf
        self.in_use = False
        self.rejected = 0
        self.updates = 0

    # ---- inputs -------------------------------------------------------------------------------------
    def push_imu(self, t: float, a_world, m_wb=None) -> None:
        """World acceleration ``M_WB f_B + g_W`` (m/s^2, NED) at time ``t`` (s, increasing) and the
        attitude ``M_WB`` it was rotated with (3x3; None: level), for the body-frame bias term."""
        ax, ay, az = (float(c) for c in a_world)
        if not (math.isfinite(t) and math.isfinite(ax) and math.isfinite(ay) and math.isfinite(az)):
            self.rejected += 1
            return
        a = np.empty(12)
        a[:3] = (ax, ay, az)
        if m_wb is None:
            a[3:] = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
        else:
            a[3:] = np.asarray(m_wb, dtype=float).reshape(9)
            if not np.all(np.isfinite(a[3:])):
                self.rejected += 1
                return
        n = self._n
        if n == 0:
            self._store(t, np.zeros(12))
            self._a_prev = a
            return
        dt = t - self._t[n - 1]
        if not dt > 0.0:
            self.rejected += 1
            return
        if n == self._cap:
            self._compact()
            n = self._n
        v_new = self._v + 0.5 * dt * (self._a_prev + a)
        P = self._P[n - 1] + 0.5 * dt * (self._v + v_new)
        self._v, self._a_prev = v_new, a
        self._store(t, P)

    def _store(self, t: float, P) -> None:
        self._t[self._n] = t
        self._P[self._n] = P
        self._n += 1

    def _compact(self) -> None:
        """Drop IMU history older than the search needs; grow the buffer when all of it is needed. The
        kept double integral is rebased by a linear function of time (which cancels in every second
        difference), with the velocity state reduced by the same slope, so the numbers stay small."""
        keep = self.p["max"] + 2.0 * self.p["span"] + _HIST_MARGIN + 1.0
        n = self._n
        i0 = int(np.searchsorted(self._t[:n], self._t[n - 1] - keep))
        i0 = max(0, min(i0, n - 2))
        m = n - i0
        if m > self._cap // 2:
            self._cap *= 2
            self._t = np.resize(self._t, self._cap)
            self._P = np.resize(self._P, (self._cap, 12))
        else:
            self._t[:m] = self._t[i0:n]
            self._P[:m] = self._P[i0:n]
            self._n = m
        n = self._n
        t0, P0 = self._t[n - 1], self._P[n - 1].copy()
        self._P[:n] -= P0 + np.outer(self._t[:n] - t0, self._v)
        self._v = np.zeros(12)

    def push_vision(self, t_stamp: float, r) -> None:
        """A vision position (m, NED) stamped ``t_stamp`` (s; stamp = capture time + the unknown delay)."""
        rx, ry, rz = (float(c) for c in r)
        if not (math.isfinite(t_stamp) and math.isfinite(rx) and math.isfinite(ry) and math.isfinite(rz)):
            self.rejected += 1
            return
        vis = self._vis
        if vis and t_stamp <= vis[-1][0]:
            self.rejected += 1
            return
        vis.append((t_stamp, np.array((rx, ry, rz))))
        span = self.p["span"]
        while len(vis) > 2 and vis[1][0] <= t_stamp - 2.0 * span:
            vis.popleft()
        if not self.p["enabled"] or len(vis) < 3 or self._n < 2:
            return
        t1, r1 = vis[0]
        t3, r3 = vis[-1]
        if t3 - t1 < 1.5 * span:
            return
        # the middle fix: the one nearest the centre
        mid = 0.5 * (t1 + t3)
        t2, r2 = min(list(vis)[1:-1], key=lambda e: abs(e[0] - mid))
        self._update(t1, t2, t3, r1, r2, r3)

    # ---- estimation ---------------------------------------------------------------------------------
    def _update(self, t1, t2, t3, r1, r2, r3) -> None:
        h1, h2 = t2 - t1, t3 - t2
        if not (h1 > 1e-6 and h2 > 1e-6):
            return
        w1, w3 = 1.0 / h1, 1.0 / h2
        w2 = -(w1 + w3)
        scale = 2.0 / (t3 - t1)
        g = self.grid
        tt, PP = self._t[:self._n], self._P[:self._n]
        lo, hi = tt[0], tt[-1]
        if t1 - g[-1] < lo or t3 > hi + 0.05:       # IMU history does not cover every candidate yet
            return
        D_vis = scale * (w1 * r1 + w2 * r2 + w3 * r3)
        D_imu = np.empty((g.size, 3))
        for ax in range(3):
            col = PP[:, ax]
            D_imu[:, ax] = scale * (w1 * np.interp(t1 - g, tt, col) + w2 * np.interp(t2 - g, tt, col)
                                    + w3 * np.interp(t3 - g, tt, col))
        e = D_vis - D_imu
        # regressors of the nuisance terms: a world offset (I) and a body-frame bias (A = second
        # difference of iint M_WB at the current estimate; its dependence on the candidate is negligible)
        d0 = self.estimate
        A = np.empty(9)
        for j in range(9):
            col = PP[:, 3 + j]
            A[j] = scale * (w1 * np.interp(t1 - d0, tt, col) + w2 * np.interp(t2 - d0, tt, col)
                            + w3 * np.interp(t3 - d0, tt, col))
        X = np.hstack((np.eye(3), A.reshape(3, 3)))
        if not (np.all(np.isfinite(e)) and np.all(np.isfinite(X))):
            self.rejected += 1
            return
        dt = 0.0 if self._t_last is None else max(0.0, t3 - self._t_last)
        self._t_last = t3
        lam = math.exp(-dt / self.p["window"])
        self._S0 = lam * self._S0 + 1.0
        self._H *= lam
        self._H += X.T @ X
        self._G *= lam
        self._G += e @ X
        self._S2 *= lam
        self._S2 += np.einsum("ij,ij->i", e, e)
        self.updates += 1
        self._solve()

    def cost(self) -> np.ndarray:
        """Residual variance per candidate delay after the nuisance fit (m^2/s^4)."""
        S0 = max(self._S0, 1e-12)
        H = self._H
        # ridge: a level, non-turning flight leaves the bias and the offset collinear
        Hr = H + (1e-9 * float(np.trace(H)) + 1e-12) * np.eye(6)
        try:
            sol = np.linalg.solve(Hr, self._G.T)          # (6, n)
        except np.linalg.LinAlgError:
            sol = np.zeros((6, self._G.shape[0]))
        explained = np.einsum("ij,ji->i", self._G, sol)
        return np.maximum((self._S2 - explained) / S0, 0.0)

    def _solve(self) -> None:
        J = self.cost()
        k = int(np.argmin(J))
        res = float(self.grid[1] - self.grid[0]) if self.grid.size > 1 else 1.0
        d = float(self.grid[k])
        c = 0.0
        if 0 < k < J.size - 1:
            jm, j0, jp = float(J[k - 1]), float(J[k]), float(J[k + 1])
            curv = jm - 2.0 * j0 + jp                 # = 2 c res^2 for J = J0 + c (d - d*)^2
            if curv > 0.0:
                d += res * 0.5 * (jm - jp) / curv
                c = curv / (2.0 * res * res)
        n_eff = self._S0
        if c > 0.0 and n_eff > 1.0:
            self.std = math.sqrt(max(float(J[k]), 1e-30) / (n_eff * c))
        else:
            self.std = math.inf
        self.estimate = min(max(d, 0.0), float(self.grid[-1]))
        if self.in_use:
            self.in_use = self.std < 2.0 * self.p["std_use"]
        else:
            self.in_use = self.std < self.p["std_use"] and n_eff >= self.p["min_samples"]

    @property
    def delay(self) -> float:
        """The delay to apply: the estimate while it is in use, else the configured value (s)."""
        return self.estimate if self.in_use else self.configured

    def status(self) -> dict:
        return {"vision_delay_s": self.delay, "vision_delay_estimate_s": self.estimate,
                "vision_delay_std_s": self.std if math.isfinite(self.std) else -1.0,
                "vision_delay_in_use": self.in_use, "vision_delay_configured_s": self.configured,
                "vision_delay_updates": self.updates, "vision_delay_rejected": self.rejected}
