"""Minimum-snap waypoint trajectories (closed-form linear solve, no QP solver).

Per axis and segment i a 7th-order polynomial in the normalised time ``tau = (t - t_i) / T_i``.
Minimising ``sum_i int (d^4 r / dt^4)^2 dt`` with the waypoints fixed, position, velocity,
acceleration and jerk continuous at the interior waypoints, and given velocity, acceleration and
jerk at both ends (default rest) has as its Euler-Lagrange conditions ``d^8 r / dt^8 = 0`` on each
segment and continuity of the 4th-6th derivatives at the interior waypoints. The optimum is
therefore the unique C6 septic spline through the waypoints: 8 N linear equations for 8 N
coefficients, solved once for all axes (and the unwrapped heading) with numpy.

``fit_to_limits`` stretches time uniformly: the n-th derivative scales with ``k^-n``, so one
factor makes the linear limits exactly feasible; nonlinear limits (thrust, tilt, rates) are
then met by a few further stretches checked with :func:`~quad_reference.trajectories.check_limits`.
"""
from __future__ import annotations

import bisect
import math

import numpy as np

from quad_common.rotations import wrap_pi

from .trajectories import Trajectory, _fill, check_limits

_DEG = 7
_NC = _DEG + 1


def _dcoef(n: int) -> np.ndarray:
    """k!/(k-n)! for k = 0..7 (zero for k < n): d^n tau^k / d tau^n = _dcoef(n)[k] tau^(k-n)."""
    return np.array([math.factorial(k) / math.factorial(k - n) if k >= n else 0.0 for k in range(_NC)])


_DC = [_dcoef(n) for n in range(_NC)]


def _row(n: int, tau: float) -> np.ndarray:
    """Row vector with d^n/dtau^n of [1, tau, ..., tau^7] at tau."""
    out = np.zeros(_NC)
    for k in range(n, _NC):
        out[k] = _DC[n][k] * tau ** (k - n)
    return out


def solve_min_snap(waypoints: np.ndarray, times: np.ndarray, start=None, end=None) -> np.ndarray:
    """Coefficients (N, 8, D) of the minimum-snap spline through ``waypoints`` (N+1, D).

    ``times``: N segment durations (s). ``start``/``end``: optional (3, D) arrays of the velocity,
    acceleration and jerk at the ends (default zero). Coefficients are in normalised time.
    """
    W = np.asarray(waypoints, dtype=float)
    T = np.asarray(times, dtype=float)
    N = len(T)
    D = W.shape[1]
    if W.shape[0] != N + 1:
        raise ValueError("min-snap: need len(waypoints) == len(times) + 1")
    if not np.all(T > 0.0) or not np.all(np.isfinite(T)):
        raise ValueError("min-snap: segment durations must be finite and > 0")
    if not np.all(np.isfinite(W)):
        raise ValueError("min-snap: waypoints must be finite")
    start = np.zeros((3, D)) if start is None else np.asarray(start, dtype=float).reshape(3, D)
    end = np.zeros((3, D)) if end is None else np.asarray(end, dtype=float).reshape(3, D)
    M = np.zeros((_NC * N, _NC * N))
    b = np.zeros((_NC * N, D))
    row = 0
    r0, r1 = _row(0, 0.0), _row(0, 1.0)
    for i in range(N):          # waypoints at both ends of every segment
        M[row, _NC * i:_NC * (i + 1)] = r0
        b[row] = W[i]
        row += 1
        M[row, _NC * i:_NC * (i + 1)] = r1
        b[row] = W[i + 1]
        row += 1
    for n in range(1, 4):       # end conditions: derivative n in physical time = value
        M[row, 0:_NC] = _row(n, 0.0)
        b[row] = start[n - 1] * T[0] ** n
        row += 1
        M[row, _NC * (N - 1):] = _row(n, 1.0)
        b[row] = end[n - 1] * T[-1] ** n
        row += 1
    for i in range(1, N):       # C1..C6 at interior waypoints: T_{i-1}^-n p_{i-1}^(n)(1) = T_i^-n p_i^(n)(0)
        for n in range(1, 7):
            M[row, _NC * (i - 1):_NC * i] = _row(n, 1.0)
            M[row, _NC * i:_NC * (i + 1)] = -_row(n, 0.0) * (T[i - 1] / T[i]) ** n
            row += 1
    assert row == _NC * N
    c = np.linalg.solve(M, b)
    return c.reshape(N, _NC, D)


class MinSnapTrajectory(Trajectory):
    """Minimum-snap trajectory through ``waypoints`` (K x 3, NED), optionally with headings.

    ``times``: K-1 segment durations, or None to allot ``distance / avg_speed`` per segment
    (at least ``min_segment`` s). ``yaws``: K headings (unwrapped internally and interpolated with
    the same minimum-snap spline) or None for a constant ``yaw0``. Starts and ends at rest.
    """

    def __init__(self, waypoints, times=None, avg_speed: float = 1.0, yaws=None, yaw0: float = 0.0,
                 t0: float = 0.0, min_segment: float = 0.5):
        W = np.asarray(waypoints, dtype=float)
        if W.ndim != 2 or W.shape[1] != 3 or W.shape[0] < 2:
            raise ValueError("MinSnapTrajectory: waypoints must be a K x 3 array with K >= 2")
        if times is None:
            if not avg_speed > 0.0:
                raise ValueError("MinSnapTrajectory: avg_speed must be > 0")
            d = np.linalg.norm(np.diff(W, axis=0), axis=1)
            times = np.maximum(d / avg_speed, min_segment)
        T = np.asarray(times, dtype=float).reshape(-1)
        self.waypoints = W.copy()
        self.segment_times = T.copy()
        self.t0 = float(t0)
        self.knots = np.concatenate(([0.0], np.cumsum(T)))
        self.duration = float(self.knots[-1])
        self.yaw0 = float(yaw0)
        self.yaws = None if yaws is None else np.unwrap(np.asarray(yaws, dtype=float).reshape(-1))
        if self.yaws is not None and len(self.yaws) != len(W):
            raise ValueError("MinSnapTrajectory: need one yaw per waypoint")
        data = W if self.yaws is None else np.column_stack((W, self.yaws))
        self.coeffs = solve_min_snap(data, T)

    @property
    def waypoint_times(self) -> np.ndarray:
        return self.knots + self.t0

    def scaled(self, factor: float) -> "MinSnapTrajectory":
        """The same path with all segment durations multiplied by ``factor``."""
        return MinSnapTrajectory(self.waypoints, self.segment_times * factor, yaws=self.yaws, yaw0=self.yaw0,
                                 t0=self.t0)

    def derivatives(self, t: float, order: int = 4) -> np.ndarray:
        """(order+1, D) array of the position derivatives 0..order at time t (held outside [0, duration])."""
        tau_abs = t - self.t0
        held = tau_abs < 0.0 or tau_abs > self.duration
        tau_abs = min(max(tau_abs, 0.0), self.duration)
        i = min(bisect.bisect_right(self.knots, tau_abs) - 1, len(self.segment_times) - 1)
        Ti = self.segment_times[i]
        tau = (tau_abs - self.knots[i]) / Ti
        c = self.coeffs[i]
        out = np.zeros((order + 1, c.shape[1]))
        for n in range(order + 1):
            if held and n > 0:
                break
            out[n] = _row(n, tau) @ c / Ti ** n
        return out

    def sample(self, t, out=None):
        d = self.derivatives(t, 4)
        if self.yaws is None:
            yaw, yr, ya = self.yaw0, 0.0, 0.0
        else:
            yaw, yr, ya = wrap_pi(d[0, 3]), d[1, 3], d[2, 3]
        return _fill(out, t, d[0, :3], d[1, :3], d[2, :3], d[3, :3], d[4, :3], yaw, yr, ya)

    def snap_cost(self) -> float:
        """sum_i int_0^T_i |d^4 r/dt^4|^2 dt (position axes), evaluated exactly from the coefficients."""
        Q = np.zeros((_NC, _NC))
        for k in range(4, _NC):
            for l in range(4, _NC):
                Q[k, l] = _DC[4][k] * _DC[4][l] / (k + l - 7)
        cost = 0.0
        for i, Ti in enumerate(self.segment_times):
            c = self.coeffs[i][:, :3]
            cost += float(np.trace(c.T @ Q @ c)) / Ti ** 7
        return cost

    def fit_to_limits(self, limits: dict, max_iter: int = 30, dt: float = 0.01) -> "MinSnapTrajectory":
        """Uniformly stretched copy that passes :func:`check_limits` (shrinks too if far inside).

        The linear limits fix the factor exactly (n-th derivative ~ factor^-n); remaining
        (nonlinear) violations are removed by 5 % stretches. Raises ValueError if a waypoint lies
        outside the capture volume (no time scaling can fix that).
        """
        k = 0.0
        probe = self
        n_samp = max(200, int(self.duration / dt))
        ts = np.linspace(0.0, self.duration, n_samp) + self.t0
        derivs = np.array([self.derivatives(t, 4)[:, :3] for t in ts])    # (n, 5, 3)
        for n, key in ((1, "v_max"), (2, "a_max"), (3, "j_max"), (4, "s_max")):
            if limits.get(key) is None:
                continue
            lv = np.broadcast_to(np.asarray(limits[key], dtype=float), (3,))
            ratio = float(np.max(np.abs(derivs[:, n, :]) / lv))
            k = max(k, ratio ** (1.0 / n))
        if limits.get("speed_max") is not None:
            k = max(k, float(np.max(np.linalg.norm(derivs[:, 1, :], axis=1))) / limits["speed_max"])
        if k > 0.0:
            probe = self.scaled(k * (1.0 + 1e-6))
        for _ in range(max_iter):
            viol = check_limits(probe, limits, dt=dt)
            if any(v["quantity"].startswith("position") for v in viol):
                raise ValueError(f"MinSnapTrajectory: path leaves the capture volume: {viol}")
            if not viol:
                return probe
            probe = probe.scaled(1.05)
        raise ValueError(f"MinSnapTrajectory: could not meet the limits by time scaling: {viol}")
