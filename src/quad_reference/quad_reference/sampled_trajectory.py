"""A trajectory given as time-stamped samples (e.g. from a trajectory_msgs/MultiDOFJointTrajectory),
linearly interpolated, for the reference model's trajectory feed-forward (thesis §6.3.2.2, Fig. 6.13:
sparse, gappy commands turned into high-rate smooth references)."""
from __future__ import annotations

import bisect
import math

import numpy as np

from quad_common.types import RefState

from .trajectories import Trajectory, _fill


class SampledTrajectory(Trajectory):
    """Samples (t_i, r_i, v_i, a_i, yaw_i) with t_i strictly increasing, NED; holds the last sample.

    Between two samples r, v, a and the heading are interpolated linearly. The message carries no higher
    derivatives: the jerk and snap at each sample are the (non-uniform) central differences of the
    accelerations and of those jerks (one-sided at the ends, ``numpy.gradient``), interpolated linearly
    too, so the reference model gets the full feed-forward of a smooth trajectory (without the snap it
    lags a 3 m/s figure-eight by ~10 cm at omega = 3 rad/s); the heading rate is the slope of the heading.
    The divisions are safe: the sample times are strictly increasing (checked)."""

    def __init__(self, t, r, v=None, a=None, yaw=None):
        self.t = np.asarray(t, dtype=float)
        n = len(self.t)
        self.r = np.asarray(r, dtype=float).reshape(n, 3)
        self.v = np.zeros((n, 3)) if v is None else np.asarray(v, dtype=float).reshape(n, 3)
        self.a = np.zeros((n, 3)) if a is None else np.asarray(a, dtype=float).reshape(n, 3)
        self.yaw = None if yaw is None else np.unwrap(np.asarray(yaw, dtype=float))
        if n == 0:
            raise ValueError("trajectory has no points")
        if np.any(np.diff(self.t) <= 0.0):
            raise ValueError("trajectory times must be strictly increasing")
        for name, arr in (("time", self.t), ("position", self.r), ("velocity", self.v), ("acceleration", self.a)):
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"trajectory {name} contains non-finite values")
        if self.yaw is not None and not np.all(np.isfinite(self.yaw)):
            raise ValueError("trajectory yaw contains non-finite values")
        if n >= 2:
            self.j = np.gradient(self.a, self.t, axis=0)
            self.s = np.gradient(self.j, self.t, axis=0)
        else:
            self.j, self.s = np.zeros((n, 3)), np.zeros((n, 3))
        self.duration = float(self.t[-1])
        self.is_command = False

    def sample(self, t: float, out: RefState | None = None) -> RefState:
        ts = self.t
        z = (0.0, 0.0, 0.0)
        span = 0.0
        if t >= ts[-1]:
            i, w = len(ts) - 1, 0.0
            v = a = jerk = snap = z                  # hold the final point
            r = self.r[-1]
        elif t <= ts[0]:
            i, w = 0, 0.0
            r, v, a, jerk, snap = self.r[0], self.v[0], self.a[0], self.j[0], self.s[0]
        else:
            i = bisect.bisect_right(ts, t) - 1
            span = ts[i + 1] - ts[i]                 # > 0: times strictly increasing
            w = (t - ts[i]) / span
            r = self.r[i] + w * (self.r[i + 1] - self.r[i])
            v = self.v[i] + w * (self.v[i + 1] - self.v[i])
            a = self.a[i] + w * (self.a[i + 1] - self.a[i])
            jerk = self.j[i] + w * (self.j[i + 1] - self.j[i])
            snap = self.s[i] + w * (self.s[i + 1] - self.s[i])
        yaw, yaw_rate = 0.0, 0.0
        if self.yaw is not None:
            j = min(i + 1, len(ts) - 1)
            dy = self.yaw[j] - self.yaw[i]
            yaw = float(self.yaw[i] + w * dy)
            yaw = (yaw + math.pi) % (2 * math.pi) - math.pi
            if span > 0.0:
                yaw_rate = float(dy / span)
        return _fill(out, t, r, v, a, jerk, snap, yaw, yaw_rate, 0.0)

    def max_speed(self) -> float:
        return float(np.max(np.linalg.norm(self.v, axis=1)))

    def max_accel(self) -> float:
        return float(np.max(np.linalg.norm(self.a, axis=1)))
