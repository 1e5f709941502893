"""Alignment on a moving vehicle from the IMU and delayed vision fixes (pure core, W = NED, B = FRD).

The estimators of thesis §4.2 / §8.1.1 are started from rest in the thesis (gyro calibration and
levelling on the ground, §4.2.1; the observer from its first vision fix). A vehicle restarted in
flight, or after an IMU gap, is not at rest: levelling from the accelerometer would take the
centripetal acceleration for gravity and a zero initial velocity would be metres per second off.

This core estimates, over a short window ``[t0, t1]`` of IMU samples and the vision fixes captured
in it, the attitude at the window start ``R = M_WB(t0)``, the position ``r0`` and velocity ``v0``,
then carries them to the newest IMU time. With the gyro-propagated attitude change ``R_rel(t)``
(body at ``t0`` -> body at ``t``) and the specific force in the start-body frame
``F(t) = R_rel(t) f_B(t)``, the kinematics ``r_ddot = M_WB f_B + g_W`` integrate to::

    r(t) - g_W tau^2 / 2 = r0 + v0 tau + R D(tau),     D(tau) = int int F,    tau = t - t0

(the same forward integration as the observer's eq. 8.6 step). Fitting both sides of each fix
(captured at ``t_capture``, so the delay is handled by evaluating ``D`` at the capture time) with
the same least-squares quadratic in ``tau`` gives one pair of vectors: the vision-derived mean
``a - g`` in W and the mean specific force in the start-body frame, ``s_W = R f_B0``. That fixes
roll and pitch (the accelerometer corrected by the vision-derived acceleration); the heading,
the rotation about ``s_W``, comes from the vision yaw of the fixes (or the magnetometer field and
the site's declination). ``r0, v0`` then follow from the linear fit of ``r - R D``.

With the attitude known (``world=True``, the observer after the AHRS has started) ``F`` is the
world specific force ``M_WB f_B`` and only ``r0, v0`` are fitted.

Accuracy (least-squares quadratic over a window ``T`` with ``N`` fixes of noise ``sigma``): the
acceleration std is about ``2 sqrt(180 / N) sigma / T^2``: VICON (1 mm, 100 Hz) over 0.5 s: 0.015
m/s^2 (0.1 deg of tilt); webcam (5 cm, 25 Hz) over 2 s: 0.05 m/s^2 (0.3 deg). Guards: a window
with an IMU gap restarts; a fit with ``|s_W|`` or ``|f_B0|`` below ``MIN_FORCE_NORM`` (free
fall: tilt unobservable) or with norms that disagree by more than ``max_norm_mismatch`` is refused
and the window restarts; every division is by a checked non-zero norm.
"""
from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np

from quad_common.rotations import G0, quat_mul, wrap_pi

from .float_kernels import dcm_f, quat_step_exact_f
from .health import MAX_ACCEL, MAX_FIELD, MAX_GYRO, MAX_POSITION, within

#: below this specific-force norm (m/s^2) the tilt is not observable from the fit (free fall)
MIN_FORCE_NORM = 2.0


@dataclass
class AlignmentResult:
    """State at ``t`` (the newest IMU time): position, velocity (W), attitude q_WB, fit quality."""
    t: float
    r: np.ndarray
    v: np.ndarray
    q: np.ndarray
    n_fixes: int
    residual_m: float       # RMS position residual of the fit (m)
    accel_w: np.ndarray     # vision-derived mean world acceleration over the window (m/s^2)


def _rot_about(n, ang):
    """Quaternion of a rotation by ``ang`` about the unit axis ``n``."""
    s = math.sin(0.5 * ang)
    return np.array([math.cos(0.5 * ang), n[0] * s, n[1] * s, n[2] * s])


def _min_rotation(a, b):
    """Quaternion of the smallest rotation taking unit vector ``a`` to unit vector ``b``."""
    c = float(np.dot(a, b))
    ax = np.cross(a, b)
    if c < -0.999999:
        # opposite: any axis orthogonal to a
        o = np.array([1.0, 0.0, 0.0]) if abs(a[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        ax = np.cross(a, o)
        ax /= np.linalg.norm(ax)       # |a x o| >= 0.43 for unit a by the choice of o
        return np.array([0.0, ax[0], ax[1], ax[2]])
    q = np.array([1.0 + c, ax[0], ax[1], ax[2]])
    return q / np.linalg.norm(q)       # |q|^2 = 2 (1 + c) > 2e-6


class MotionAlignment:
    """Collects IMU samples and vision fixes over a window and solves for (r, v, q) (module docstring).

    ``window_s``: window length (s); ``min_fixes``: fixes needed in it; ``gyro_bias``: subtracted from
    the gyro (rad/s, FRD); ``world``: the attitude is known (``push_imu(..., q=...)``), fit r, v only.
    """

    def __init__(self, window_s: float, min_fixes: int = 5, gyro_bias=(0.0, 0.0, 0.0), world: bool = False,
                 max_dt: float = 0.05, max_norm_mismatch: float = 3.0, declination_rad: float = 0.0):
        self.window_s = max(float(window_s), 1e-3)
        self.min_fixes = max(int(min_fixes), 3)
        self.world = bool(world)
        self.max_dt = float(max_dt)
        self.max_norm_mismatch = float(max_norm_mismatch)
        self.declination = float(declination_rad)
        self.failures = 0
        self.reset(gyro_bias)

    def reset(self, gyro_bias=None) -> None:
        if gyro_bias is not None:
            self.bias = tuple(float(x) for x in gyro_bias)
        self._t = []           # IMU stamps
        self._D = []           # double integral of F (3-tuples)
        self._V = []           # single integral of F
        self._Q = []           # R_rel (start body -> body at t), scalar-first tuples
        self._fixes = []       # (t_capture, r (3), yaw or None)
        self._mags = []        # (t, field_b)
        self._q = (1.0, 0.0, 0.0, 0.0)
        self._d = (0.0, 0.0, 0.0)
        self._v = (0.0, 0.0, 0.0)

    @property
    def t0(self) -> float:
        return self._t[0] if self._t else math.nan

    @property
    def span(self) -> float:
        return self._t[-1] - self._t[0] if self._t else 0.0

    def push_imu(self, t: float, gyro, f_b, q=None) -> None:
        """One IMU sample (rad/s, m/s^2, FRD); ``q`` = known q_WB (``world`` mode). Implausible samples
        (quad_estimation.health limits) are ignored."""
        if not (math.isfinite(t) and within(MAX_GYRO, *gyro[:3]) and within(MAX_ACCEL, *f_b[:3])
                and (q is None or within(2.0, *q[:4]))):
            return
        if not self._t:
            self._t.append(t)
            self._D.append((0.0, 0.0, 0.0))
            self._V.append((0.0, 0.0, 0.0))
            self._Q.append(self._q)
            return
        dt = t - self._t[-1]
        if not (dt > 0.0):
            return
        if dt > self.max_dt:          # the integrals need continuous IMU data: start the window again
            fixes = [f for f in self._fixes if f[0] >= t]
            self.reset()
            self._fixes = fixes
            self.push_imu(t, gyro, f_b, q)
            return
        if t - self._t[0] > 3.0 * self.window_s:
            # never solved (e.g. waiting at rest for the calibration): keep a bounded, recent window
            fixes = [f for f in self._fixes if f[0] >= t - self.window_s]
            self.reset()
            self._fixes = fixes
            self.push_imu(t, gyro, f_b, q)
            return
        if self.world:
            self._q = (float(q[0]), float(q[1]), float(q[2]), float(q[3]))
            m = dcm_f(*self._q)
        else:
            b = self.bias
            self._q = quat_step_exact_f(*self._q, gyro[0] - b[0], gyro[1] - b[1], gyro[2] - b[2], dt)
            m = dcm_f(*self._q)
        fx, fy, fz = f_b[0], f_b[1], f_b[2]
        Fx = m[0] * fx + m[1] * fy + m[2] * fz
        Fy = m[3] * fx + m[4] * fy + m[5] * fz
        Fz = m[6] * fx + m[7] * fy + m[8] * fz
        d, v = self._d, self._v
        h = 0.5 * dt * dt
        self._d = (d[0] + dt * v[0] + h * Fx, d[1] + dt * v[1] + h * Fy, d[2] + dt * v[2] + h * Fz)
        self._v = (v[0] + dt * Fx, v[1] + dt * Fy, v[2] + dt * Fz)
        self._t.append(t)
        self._D.append(self._d)
        self._V.append(self._v)
        self._Q.append(self._q)

    def push_fix(self, t_capture: float, r, yaw: float | None = None) -> None:
        if not (within(MAX_POSITION, *r[:3]) and math.isfinite(t_capture)):
            return
        if self._t and t_capture < self._t[0]:
            return                      # captured before the window
        if yaw is not None and not within(1e3, yaw):
            yaw = None
        self._fixes.append((float(t_capture), (float(r[0]), float(r[1]), float(r[2])), yaw))

    def push_mag(self, t: float, field_b) -> None:
        if within(MAX_FIELD, *field_b[:3]) and math.isfinite(t):
            self._mags.append((float(t), tuple(float(x) for x in field_b)))

    def _usable(self):
        if not self._t:
            return []
        t0, t1 = self._t[0], self._t[-1]
        return [f for f in self._fixes if t0 <= f[0] <= t1]

    @property
    def ready(self) -> bool:
        return self.span >= self.window_s and len(self._usable()) >= self.min_fixes

    def _at(self, tc: float):
        """(D, q_rel) interpolated at ``tc`` inside the window."""
        i = bisect.bisect_right(self._t, tc) - 1
        i = min(max(i, 0), len(self._t) - 1)
        if i + 1 < len(self._t):
            t0, t1 = self._t[i], self._t[i + 1]
            w = (tc - t0) / (t1 - t0) if t1 > t0 else 0.0
            d0, d1 = self._D[i], self._D[i + 1]
            d = tuple(d0[k] + w * (d1[k] - d0[k]) for k in range(3))
        else:
            d = self._D[i]
        return d, self._Q[i]

    def solve(self) -> AlignmentResult | None:
        """Fit and return the state at the newest IMU time, or None (window restarted) if the data
        do not determine it (module docstring: guards)."""
        fixes = self._usable()
        if len(fixes) < self.min_fixes or self.span <= 0.0:
            return None
        t0 = self._t[0]
        tau = np.array([f[0] - t0 for f in fixes])
        Y = np.array([f[1] for f in fixes]) - 0.5 * np.outer(tau ** 2, (0.0, 0.0, G0))
        DQ = [self._at(f[0]) for f in fixes]
        D = np.array([d for d, _ in DQ])
        if self.world:
            q_r = np.array([1.0, 0.0, 0.0, 0.0])
        else:
            q_r = self._rotation(tau, Y, D, fixes, DQ)
            if q_r is None:
                self.failures += 1
                self.reset()
                return None
        M = _dcm(q_r)
        Z = Y - D @ M.T
        A1 = np.column_stack([np.ones_like(tau), tau])
        coef, *_ = np.linalg.lstsq(A1, Z, rcond=None)
        r0, v0 = coef[0], coef[1]
        res = Z - A1 @ coef
        rms = float(math.sqrt(np.mean(np.sum(res * res, axis=1))))
        T = self._t[-1] - t0
        g = np.array([0.0, 0.0, G0])
        d1, v1 = np.array(self._D[-1]), np.array(self._V[-1])
        r = r0 + v0 * T + M @ d1 + 0.5 * g * T * T
        v = v0 + M @ v1 + g * T
        q = np.array(self._Q[-1]) if self.world else np.asarray(quat_mul(q_r, self._Q[-1]))
        q = q / np.linalg.norm(q)
        a_w = (M @ v1) / T + g if T > 0.0 else g.copy()
        return AlignmentResult(self._t[-1], r, v, q, len(fixes), rms, a_w)

    def _rotation(self, tau, Y, D, fixes, DQ):
        """R = M_WB(t0) from the quadratic terms and the heading constraints, or None."""
        A2 = np.column_stack([np.ones_like(tau), tau, tau * tau])
        if np.linalg.matrix_rank(A2) < 3:
            return None
        cy, *_ = np.linalg.lstsq(A2, Y, rcond=None)
        cd, *_ = np.linalg.lstsq(A2, D, rcond=None)
        s, f = 2.0 * cy[2], 2.0 * cd[2]
        ns, nf = float(np.linalg.norm(s)), float(np.linalg.norm(f))
        if ns < MIN_FORCE_NORM or nf < MIN_FORCE_NORM or abs(ns - nf) > self.max_norm_mismatch:
            return None
        s_hat = s / ns
        q = _min_rotation(f / nf, s_hat)
        # heading constraints: (direction in the start-body frame, its azimuth in W)
        cons = []
        for (tc, _, yaw), (_, qrel) in zip(fixes, DQ):
            if yaw is not None:
                m = dcm_f(*qrel)
                cons.append(((m[0], m[3], m[6]), yaw))            # body x axis at capture, azimuth = yaw
        if not cons and self._mags:
            for tm, fb in self._mags:
                if self._t[0] <= tm <= self._t[-1]:
                    _, qrel = self._at(tm)
                    m = np.array(dcm_f(*qrel)).reshape(3, 3)
                    cons.append((tuple(m @ np.asarray(fb)), self.declination))
        if not cons:
            cons = [((1.0, 0.0, 0.0), 0.0)]
        U = np.array([c[0] for c in cons])
        psi = np.array([c[1] for c in cons])
        for _ in range(6):
            W = U @ _dcm(q).T
            hor = np.hypot(W[:, 0], W[:, 1])
            ok = hor > 1e-3 * np.maximum(np.linalg.norm(W, axis=1), 1e-12)
            if not np.any(ok):
                break
            err = np.array([wrap_pi(float(e)) for e in psi[ok] - np.arctan2(W[ok, 1], W[ok, 0])])
            d = math.atan2(float(np.mean(np.sin(err))), float(np.mean(np.cos(err))))
            # a rotation about s_hat turns azimuths about +z (NED down) by the sign of s_hat's z component
            q = np.asarray(quat_mul(_rot_about(s_hat, d if s_hat[2] >= 0.0 else -d), q))
            if abs(d) < 1e-9:
                break
        return q / np.linalg.norm(q)


def _dcm(q) -> np.ndarray:
    return np.array(dcm_f(float(q[0]), float(q[1]), float(q[2]), float(q[3]))).reshape(3, 3)


__all__ = ["MotionAlignment", "AlignmentResult", "MIN_FORCE_NORM"]
