"""Quaternion and rotation helpers, written once for the whole stack.

Convention (thesis eq. 4.2, thesis Nomenclature): unit quaternion ``q = [q0, q1, q2, q3]``,
scalar first, representing the rotation of the body frame B relative to the world
frame W, so that ``v_W = M_WB(q) @ v_B`` with ``M_WB = dcm_from_quat(q)``.
``M_BW = M_WB.T`` is the thesis's (4.51). Euler angles are Z-Y-X (azimuth Psi,
pitch Theta, bank Phi).

Hot-path functions take and return numpy arrays of shape (4,) / (3,) / (3, 3).
The ``*_into`` variants write into a caller-owned buffer to avoid allocation. The ``*_t`` kernels and
:func:`rotate` / :func:`rotate_t` work on Python floats and tuples for the per-sample paths (the same
operations as the array forms, without building an array per call).
"""
from __future__ import annotations

import math

import numpy as np

G0 = 9.81  # thesis value of gravity, m/s^2 (thesis Nomenclature, eq. (4.2))


def components(v):
    """A vector's or quaternion's components, ready to unpack: a float array as Python floats in one call
    (arithmetic on numpy scalars one by one is ~3x slower: dcm_from_quat 4.1 -> 1.6 us), any other
    sequence as it is. Same values, so the same results to the last bit."""
    return v.tolist() if type(v) is np.ndarray else v


def quat_mul(a, b):
    """Hamilton product a ⊗ b (scalar first)."""
    a0, a1, a2, a3 = components(a)
    b0, b1, b2, b3 = components(b)
    return np.array((
        a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3,
        a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
        a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1,
        a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0,
    ))


def quat_conj(q):
    """Conjugate (inverse of a unit quaternion)."""
    return np.array((q[0], -q[1], -q[2], -q[3]))


def quat_normalize(q):
    """Return q / |q| with a positive scalar part; raises ValueError on a zero or non-finite q."""
    q0, q1, q2, q3 = components(q)
    n = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
    if not (n > 1e-12) or not math.isfinite(n):
        raise ValueError(f"cannot normalize quaternion {q!r}")
    s = 1.0 / n if q0 >= 0.0 else -1.0 / n
    return np.array((q0 * s, q1 * s, q2 * s, q3 * s))


def dcm_from_quat(q, out=None):
    """M_WB from q_WB (thesis 4.51 expressed with quaternions)."""
    q0, q1, q2, q3 = components(q)
    m = out if out is not None else np.empty((3, 3))
    m[0, 0] = q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3
    m[0, 1] = 2.0 * (q1 * q2 - q0 * q3)
    m[0, 2] = 2.0 * (q1 * q3 + q0 * q2)
    m[1, 0] = 2.0 * (q1 * q2 + q0 * q3)
    m[1, 1] = q0 * q0 - q1 * q1 + q2 * q2 - q3 * q3
    m[1, 2] = 2.0 * (q2 * q3 - q0 * q1)
    m[2, 0] = 2.0 * (q1 * q3 - q0 * q2)
    m[2, 1] = 2.0 * (q2 * q3 + q0 * q1)
    m[2, 2] = q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3
    return m


def quat_from_dcm(m):
    """q_WB from M_WB (Shepperd's method, numerically robust)."""
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = (0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s)
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = ((m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s)
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = ((m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = ((m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s)
    return quat_normalize(np.array(q))


def quat_from_euler(phi, theta, psi):
    """q_WB from Z-Y-X Euler angles (bank Phi, pitch Theta, azimuth Psi), thesis §4.3.4."""
    cr, sr = math.cos(0.5 * phi), math.sin(0.5 * phi)
    cp, sp = math.cos(0.5 * theta), math.sin(0.5 * theta)
    cy, sy = math.cos(0.5 * psi), math.sin(0.5 * psi)
    return np.array((
        cy * cp * cr + sy * sp * sr,
        cy * cp * sr - sy * sp * cr,
        cy * sp * cr + sy * cp * sr,
        sy * cp * cr - cy * sp * sr,
    ))


def euler_from_quat(q):
    """(Phi, Theta, Psi) Z-Y-X Euler angles from q_WB (inverse of :func:`quat_from_euler`)."""
    q0, q1, q2, q3 = components(q)
    phi = math.atan2(2.0 * (q2 * q3 + q0 * q1), q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3)
    s = 2.0 * (q0 * q2 - q1 * q3)
    theta = math.asin(max(-1.0, min(1.0, s)))
    psi = math.atan2(2.0 * (q1 * q2 + q0 * q3), q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3)
    return phi, theta, psi


def yaw_from_quat(q):
    """Azimuth Psi of q_WB."""
    q0, q1, q2, q3 = components(q)
    return math.atan2(2.0 * (q1 * q2 + q0 * q3), q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3)


def cos_tilt(q) -> float:
    """Cosine of the angle between the body z axis and the vertical, M_WB[2, 2] of q_WB (scalar first)."""
    q1, q2 = float(q[1]), float(q[2])
    return 1.0 - 2.0 * (q1 * q1 + q2 * q2)


def gravity_body(q, g=G0, out=None):
    """Gravity vector in the body frame, g_B = M_BW [0, 0, g]^T (thesis eq. 4.44)."""
    q0, q1, q2, q3 = components(q)
    o = out if out is not None else np.empty(3)
    o[0] = 2.0 * g * (q1 * q3 - q0 * q2)
    o[1] = 2.0 * g * (q2 * q3 + q0 * q1)
    o[2] = g * (q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3)
    return o


def skew(w, out=None):
    """Skew matrix [w x] (thesis 4.10 / 6.16): skew(w) @ v == cross(w, v)."""
    m = out if out is not None else np.empty((3, 3))
    m[0, 0] = 0.0; m[0, 1] = -w[2]; m[0, 2] = w[1]
    m[1, 0] = w[2]; m[1, 1] = 0.0; m[1, 2] = -w[0]
    m[2, 0] = -w[1]; m[2, 1] = w[0]; m[2, 2] = 0.0
    return m


def quat_from_rotvec(v):
    """Quaternion of the rotation vector v (axis * angle), exact for any angle."""
    a = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    if a < 1e-9:
        return quat_normalize(np.array((1.0, 0.5 * v[0], 0.5 * v[1], 0.5 * v[2])))
    s = math.sin(0.5 * a) / a
    return np.array((math.cos(0.5 * a), v[0] * s, v[1] * s, v[2] * s))


def rotvec_from_quat(q):
    """Rotation vector (axis * angle, angle in [0, pi]) of a unit quaternion."""
    q = quat_normalize(q)
    vn = math.sqrt(q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if vn < 1e-12:
        return np.array((2.0 * q[1], 2.0 * q[2], 2.0 * q[3]))
    ang = 2.0 * math.atan2(vn, q[0])
    return np.array((q[1], q[2], q[3])) * (ang / vn)


def quat_angle_between(a, b):
    """Smallest rotation angle (rad) between two attitudes a and b."""
    d = quat_mul(quat_conj(a), b)
    vn = math.sqrt(d[1] * d[1] + d[2] * d[2] + d[3] * d[3])
    return 2.0 * math.atan2(vn, abs(d[0]))


def quat_integrate(q, omega_b, dt, k_norm=0.0):
    """Propagate q_WB by the body rate omega_b over dt.

    With ``k_norm == 0`` the exact exponential map is used (q ⊗ exp(omega dt / 2)).
    With ``k_norm > 0`` the thesis's first-order form with gradient norm feedback
    (eq. 4.4/4.5, factor 1/2 restored, docs/thesis.md E-06) is used:
    q_dot = 1/2 Xi(q) omega + k lambda q, lambda = 1 - |q|^2, k dt < 1.
    """
    if k_norm > 0.0:
        q0, q1, q2, q3 = q
        p, qq, r = omega_b
        lam = 1.0 - (q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
        kl = k_norm * lam
        return np.array((
            q0 + dt * (0.5 * (-q1 * p - q2 * qq - q3 * r) + kl * q0),
            q1 + dt * (0.5 * (q0 * p - q3 * qq + q2 * r) + kl * q1),
            q2 + dt * (0.5 * (q3 * p + q0 * qq - q1 * r) + kl * q2),
            q3 + dt * (0.5 * (-q2 * p + q1 * qq + q0 * r) + kl * q3),
        ))
    return quat_mul(q, quat_from_rotvec((omega_b[0] * dt, omega_b[1] * dt, omega_b[2] * dt)))


# ---------------------------------------------------------------- float kernels (per-sample paths)
def quat_mul_t(a, b) -> tuple:
    """Hamilton product a ⊗ b of two 4-sequences of floats, as a tuple (same operations as :func:`quat_mul`)."""
    a0, a1, a2, a3 = a
    b0, b1, b2, b3 = b
    return (a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3,
            a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
            a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1,
            a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0)


def quat_conj_t(q) -> tuple:
    """:func:`quat_conj` of a 4-sequence of floats, as a tuple (the inverse of a unit quaternion)."""
    return (q[0], -q[1], -q[2], -q[3])


def quat_from_rotvec_t(x: float, y: float, z: float) -> tuple:
    """:func:`quat_from_rotvec` of (x, y, z) as a tuple (same operations)."""
    a = math.sqrt(x * x + y * y + z * z)
    if a < 1e-9:
        hx, hy, hz = 0.5 * x, 0.5 * y, 0.5 * z
        s = 1.0 / math.sqrt(1.0 + hx * hx + hy * hy + hz * hz)     # > 0: the norm is >= 1
        return (s, hx * s, hy * s, hz * s)
    s = math.sin(0.5 * a) / a
    return (math.cos(0.5 * a), x * s, y * s, z * s)


def rotate(q, x: float, y: float, z: float) -> tuple:
    """M_WB(q) (x, y, z): a body vector in the world frame, as a tuple of floats."""
    q0, q1, q2, q3 = q
    return ((q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3) * x + 2.0 * (q1 * q2 - q0 * q3) * y + 2.0 * (q1 * q3 + q0 * q2) * z,
            2.0 * (q1 * q2 + q0 * q3) * x + (q0 * q0 - q1 * q1 + q2 * q2 - q3 * q3) * y + 2.0 * (q2 * q3 - q0 * q1) * z,
            2.0 * (q1 * q3 - q0 * q2) * x + 2.0 * (q2 * q3 + q0 * q1) * y + (q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3) * z)


def rotate_t(q, x: float, y: float, z: float) -> tuple:
    """M_BW(q) (x, y, z) = M_WB^T (x, y, z): a world vector in the body frame, as a tuple of floats."""
    q0, q1, q2, q3 = q
    return ((q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3) * x + 2.0 * (q1 * q2 + q0 * q3) * y + 2.0 * (q1 * q3 - q0 * q2) * z,
            2.0 * (q1 * q2 - q0 * q3) * x + (q0 * q0 - q1 * q1 + q2 * q2 - q3 * q3) * y + 2.0 * (q2 * q3 + q0 * q1) * z,
            2.0 * (q1 * q3 + q0 * q2) * x + 2.0 * (q2 * q3 - q0 * q1) * y + (q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3) * z)


def wrap_pi(a):
    """Wrap an angle to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi
