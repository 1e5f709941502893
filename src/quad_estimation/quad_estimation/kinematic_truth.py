"""Analytic figure-eight truth and simple sensor models for estimator tests (no dynamics).

The trajectory is the lemniscate ``x = A sin(w t)``, ``y = B sin(2 w t)`` at constant height
(W = NED), with ``w`` chosen so that the peak speed is ``speed``. The attitude is the one of
a thrust-vectoring vehicle without drag: body z along ``-(a - g_W)`` (so the specific force
is ``f_B = [0, 0, -|a - g_W|]``), heading ``yaw(t)``. The body rates are exact for the
sampled attitude: ``q_{k+1} = q_k ⊗ exp(omega_k dt)``.

Sensor models (all optional): gyro/accelerometer white noise + constant bias at the IMU
rate, vision position/heading with noise, sample rate and latency (Table 8.1), magnetometer,
GPS position/velocity. Used by the unit tests; ``bench/estimation.py`` uses the simulator.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from quad_common.rotations import G0


@dataclass
class Truth:
    t: np.ndarray       # (N,) sample times
    r: np.ndarray       # (N, 3) position W
    v: np.ndarray       # (N, 3) velocity W
    a: np.ndarray       # (N, 3) acceleration W
    q: np.ndarray       # (N, 4) q_WB scalar first
    omega: np.ndarray   # (N, 3) body rate held over [t_k, t_k+1)
    f_b: np.ndarray     # (N, 3) specific force B
    dt: float


def figure_eight(duration: float, dt: float = 1e-3, speed: float = 3.0, A: float = 2.5, B: float = 1.0,
                 height: float = -1.0, yaw_amp: float = 0.3, yaw_freq: float = 0.1, yaw0: float = 0.0) -> Truth:
    n = int(round(duration / dt))
    t = np.arange(n + 1) * dt
    w = speed / np.sqrt(A * A + 4.0 * B * B)
    s1, c1 = np.sin(w * t), np.cos(w * t)
    s2, c2 = np.sin(2 * w * t), np.cos(2 * w * t)
    r = np.stack([A * s1, B * s2, np.full_like(t, height)], axis=1)
    v = np.stack([A * w * c1, 2 * B * w * c2, np.zeros_like(t)], axis=1)
    a = np.stack([-A * w * w * s1, -4 * B * w * w * s2, np.zeros_like(t)], axis=1)
    yaw = yaw0 + yaw_amp * np.sin(2 * np.pi * yaw_freq * t)
    return _thrust_vectoring(t, r, v, a, yaw, dt)


def circle(duration: float, dt: float = 1e-3, speed: float = 4.0, radius: float = 2.0, height: float = -1.0,
           yaw_rate: float = 0.0, yaw0: float = 0.0, phase: float = 0.0) -> Truth:
    """Horizontal circle about the origin at constant speed (centripetal speed^2/radius), heading
    ``yaw0 + yaw_rate t``; starts at angle ``phase`` already moving (an in-flight start)."""
    n = int(round(duration / dt))
    t = np.arange(n + 1) * dt
    w = speed / radius
    ang = phase + w * t
    r = np.stack([radius * np.cos(ang), radius * np.sin(ang), np.full_like(t, height)], axis=1)
    v = np.stack([-speed * np.sin(ang), speed * np.cos(ang), np.zeros_like(t)], axis=1)
    a = np.stack([-speed * w * np.cos(ang), -speed * w * np.sin(ang), np.zeros_like(t)], axis=1)
    return _thrust_vectoring(t, r, v, a, yaw0 + yaw_rate * t, dt)


def _thrust_vectoring(t, r, v, a, yaw, dt) -> Truth:
    """Attitude of a drag-free thrust-vectoring vehicle: body z along -(a - g_W), heading ``yaw``."""
    f_w = a - np.array([0.0, 0.0, G0])
    zb = -f_w / np.linalg.norm(f_w, axis=1, keepdims=True)
    xc = np.stack([np.cos(yaw), np.sin(yaw), np.zeros_like(t)], axis=1)
    yb = np.cross(zb, xc)
    yb /= np.linalg.norm(yb, axis=1, keepdims=True)
    xb = np.cross(yb, zb)
    M = np.stack([xb, yb, zb], axis=2)          # columns = body axes in W
    rot = Rotation.from_matrix(M)
    q = rot.as_quat(scalar_first=True)
    q[q[:, 0] < 0] *= -1.0
    om = (rot[:-1].inv() * rot[1:]).as_rotvec() / dt
    f_b = np.einsum("nji,nj->ni", M, f_w)       # M_BW f_W
    return Truth(t[:-1], r[:-1], v[:-1], a[:-1], q[:-1], om, f_b[:-1], dt)


def hover(duration: float, dt: float = 1e-3, q0=(1.0, 0.0, 0.0, 0.0), omega=(0.0, 0.0, 0.0)) -> Truth:
    """Hover at the origin with a constant body rate (attitude rotates, position fixed)."""
    n = int(round(duration / dt))
    t = np.arange(n) * dt
    om = np.tile(np.asarray(omega, float), (n, 1))
    r0 = Rotation.from_quat(np.asarray(q0, float), scalar_first=True)
    rot = r0 * Rotation.from_rotvec(om * t[:, None])
    q = rot.as_quat(scalar_first=True)
    q[q[:, 0] < 0] *= -1.0
    f_b = rot.inv().apply(np.array([0.0, 0.0, -G0]))
    z = np.zeros((n, 3))
    return Truth(t, z.copy(), z.copy(), z.copy(), q, om, f_b, dt)


def imu(truth: Truth, rng, gyro_std=0.003, accel_std=0.05, gyro_bias=(0, 0, 0), accel_bias=(0, 0, 0)):
    """(gyro, accel) arrays (N, 3): truth + constant bias + white noise (per-sample std)."""
    n = len(truth.t)
    gyro = truth.omega + np.asarray(gyro_bias, float) + gyro_std * rng.standard_normal((n, 3))
    acc = truth.f_b + np.asarray(accel_bias, float) + accel_std * rng.standard_normal((n, 3))
    return gyro, acc


def vision(truth: Truth, rng, rate_hz=100.0, delay_s=0.04, pos_std=0.001, yaw_std=0.005):
    """List of (t_capture, t_delivery, r(3), yaw) sorted by delivery."""
    step = int(round(1.0 / (rate_hz * truth.dt)))
    out = []
    yaw = Rotation.from_quat(truth.q, scalar_first=True).as_euler("ZYX")[:, 0]
    for k in range(0, len(truth.t), step):
        tc = truth.t[k]
        out.append((tc, tc + delay_s, truth.r[k] + pos_std * rng.standard_normal(3),
                    float(yaw[k] + yaw_std * rng.standard_normal())))
    return out


def magnetometer(truth: Truth, rng, field_w=(0.21, 0.0, 0.43), std=0.005, rate_hz=50.0):
    """List of (t, field_b) with field_w in W (gauss-like units), rotated into B."""
    step = int(round(1.0 / (rate_hz * truth.dt)))
    rot = Rotation.from_quat(truth.q[::step], scalar_first=True)
    fb = rot.inv().apply(np.asarray(field_w, float))
    fb += std * rng.standard_normal(fb.shape)
    return list(zip(truth.t[::step], fb))
