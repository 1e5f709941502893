"""Python-float kernels of the quaternion operations used in the 1 kHz estimator loops.

These are the scalar (tuple-in, tuple-out) counterparts of ``quad_common.rotations``
(same convention: scalar-first ``q_WB``, ``v_W = M_WB v_B``, W = NED, B = FRD). They exist
because per-call numpy allocation costs several microseconds, more than the arithmetic
(docs/thesis.md P-02 "hot paths"). ``quad_common.rotations`` stays the reference (its float-only helpers ``yaw_from_quat`` and
``wrap_pi`` are used directly); the unit tests check these kernels against it.

* :func:`dcm_f`             M_WB as a row-major 9-tuple (thesis 4.51 transposed)
* :func:`quat_step_thesis_f` eq. (4.5) with the 1/2 factor restored (docs/thesis.md E-06) and
  the norm feedback ``k lambda``, lambda = 1 - |q|^2 (4.4), forward Euler, normalised where a step leaves
  the feedback's basin
* :func:`quat_step_exact_f`  q ⊗ exp(omega dt / 2)
* :func:`quat_inject_f`      q <- normalize(dq ⊗ q), dq = [1, dPsi/2] (4.6), left multiplied
  because the attitude error dPsi is expressed in W (4.11, thesis §4.2.1 "injection")
* :func:`pv_step_f`          the translational step of the observer (8.6) and the EKF's strap-down
  model: r += dt (v + a dt / 2), v += a dt with the world acceleration a held over dt
"""
from __future__ import annotations

import math


def dcm_f(q0, q1, q2, q3):
    """M_WB(q) as a row-major tuple (m00, m01, m02, m10, ..., m22)."""
    q00, q11, q22, q33 = q0 * q0, q1 * q1, q2 * q2, q3 * q3
    q01, q02, q03 = q0 * q1, q0 * q2, q0 * q3
    q12, q13, q23 = q1 * q2, q1 * q3, q2 * q3
    return (q00 + q11 - q22 - q33, 2.0 * (q12 - q03), 2.0 * (q13 + q02),
            2.0 * (q12 + q03), q00 - q11 + q22 - q33, 2.0 * (q23 - q01),
            2.0 * (q13 - q02), 2.0 * (q23 + q01), q00 - q11 - q22 + q33)


def quat_step_thesis_f(q0, q1, q2, q3, p, q, r, dt, k_norm):
    """One forward-Euler step of (4.5): q_dot = 1/2 Xi(q) omega + k lambda q.

    A step that leaves the norm feedback's basin (``|q|^2`` outside (0.81, 1.21): a long step at a high rate,
    where forward Euler grows the norm and the feedback ``k dt lambda`` then overshoots and diverges) is
    normalised; where the step cancels ``q`` exactly, ``q`` is kept."""
    kl = k_norm * (1.0 - (q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3))
    h = 0.5 * dt
    a0 = q0 + h * (-q1 * p - q2 * q - q3 * r) + dt * kl * q0
    a1 = q1 + h * (q0 * p - q3 * q + q2 * r) + dt * kl * q1
    a2 = q2 + h * (q3 * p + q0 * q - q1 * r) + dt * kl * q2
    a3 = q3 + h * (-q2 * p + q1 * q + q0 * r) + dt * kl * q3
    n2 = a0 * a0 + a1 * a1 + a2 * a2 + a3 * a3
    if 0.81 < n2 < 1.21:
        return (a0, a1, a2, a3)
    n = math.sqrt(n2) if n2 > 0.0 else 0.0
    if not n > 1e-6 or not math.isfinite(n):
        return (q0, q1, q2, q3)
    return (a0 / n, a1 / n, a2 / n, a3 / n)


def quat_step_exact_f(q0, q1, q2, q3, p, q, r, dt):
    """q ⊗ exp([p, q, r] dt / 2) (exact for a rate held over dt)."""
    ax, ay, az = p * dt, q * dt, r * dt
    a = math.sqrt(ax * ax + ay * ay + az * az)
    if a < 1e-9:
        c, s = 1.0, 0.5
    else:
        c, s = math.cos(0.5 * a), math.sin(0.5 * a) / a
    bx, by, bz = ax * s, ay * s, az * s
    return (q0 * c - q1 * bx - q2 * by - q3 * bz,
            q0 * bx + q1 * c + q2 * bz - q3 * by,
            q0 * by - q1 * bz + q2 * c + q3 * bx,
            q0 * bz + q1 * by - q2 * bx + q3 * c)


def quat_inject_f(q0, q1, q2, q3, dx, dy, dz):
    """normalize(dq ⊗ q) with dq = [1, dx/2, dy/2, dz/2] (eq. 4.6), world-frame error dPsi."""
    a, b, c = 0.5 * dx, 0.5 * dy, 0.5 * dz
    w = q0 - a * q1 - b * q2 - c * q3
    x = q1 + a * q0 + b * q3 - c * q2
    y = q2 - a * q3 + b * q0 + c * q1
    z = q3 + a * q2 - b * q1 + c * q0
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if w < 0.0:
        n = -n
    return w / n, x / n, y / n, z / n



def pv_step_f(r0, r1, r2, v0, v1, v2, ax, ay, az, dt):
    """Position and velocity after ``dt`` at the held world acceleration ``a`` (exact for constant a)."""
    return (r0 + dt * (v0 + 0.5 * dt * ax), r1 + dt * (v1 + 0.5 * dt * ay), r2 + dt * (v2 + 0.5 * dt * az),
            v0 + dt * ax, v1 + dt * ay, v2 + dt * az)
