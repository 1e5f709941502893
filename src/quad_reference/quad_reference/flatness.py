"""Flatness conversions between the linear derivative chain and the physical states (differential
flatness of the quadrotor's translational dynamics).

Thesis §6.3.2.3, eqs. (6.112)-(6.118); the jerk model (6.19) and its inversion (6.20) of design b2
(§6.1.2) and the snap model (6.25) / inversion (6.26) of design a (§6.1.3) are the f3 / f4 pairs. World
W = NED, body B = FRD, ``M_WB`` maps body to world, ``M_BW = M_WB^T``.
Drag-free translational model (4.56): ``a = M_WB (f_B + g_B)`` with the specific force
``f_B = [f_x, f_y, -T/m]`` and the gravity vector ``g_B = M_BW [0, 0, g]``.

The module lives in ``quad_reference`` because both sides use it: the reference model's nonlinear
limit blocks (Fig. 6.14) and the position designs' inversions (``quad_control`` depends on
``quad_reference``, never the other way).

===============================  ============================================  ===========
function                         maps                                          equation
===============================  ============================================  ===========
accel_to_thrust_gravity          a_d -> (g_x,d, g_y,d, T_d)                    f2^-1 (6.112)
thrust_gravity_to_accel          (g_x, g_y, T) -> a                            f2    (6.113)
jerk_to_rates                    jerk -> (p_d, q_d, Tdot_d)                    f3^-1 (6.114) = (6.20)
rates_to_jerk                    (p, q, Tdot) -> jerk                          f3    (6.115) = (6.19)
snap_to_angacc                   snap -> (pdot_d, qdot_d, Tddot_d)             f4^-1 (6.116) = (6.26)
angacc_to_snap                   (pdot, qdot, Tddot) -> snap                   f4    (6.117) = (6.25)
attitude_from_reference_accel    a_r, heading -> M_WB,r                        (6.118) corrected
===============================  ============================================  ===========

f3/f4 assume ``f_x = f_y = 0`` and a thrust along -z_B only (as the thesis's (6.19)/(6.25));
they are exact rigid-body kinematics under that assumption (the yaw rate ``r`` does not
enter the jerk, and enters the snap only through the ``-T r p`` / ``-T r q`` terms).
(6.114) prints the left side as ``[pdot, qdot, Tdot]``; it is the rate command
``[p, q, Tdot]`` of (6.20). (6.116) prints ``Tdot`` in the third row; it is ``Tddot`` (the
derivative order of the left side of (6.26)).

Thrust guard: the inversions f3^-1/f4^-1 divide by T. They use ``max(T, t_min, 0.05 m g)``
(:func:`thrust_guard`, ``THRUST_GUARD_FRACTION`` of the hover weight), so a zero or negative
thrust, or a vehicle whose ``thrust_min`` is 0, never yields a division by zero or an infinite
rate: near zero thrust the rates are those of 5 % of the hover weight, and the caller's rate limit
clips them (the thrust and the roll/pitch command stay defined; the yaw rate does not enter).
Round trips are exact for T >= the guard.

Speed: every public function does plain float math. The ``*_f`` kernels take the rotation
matrix as a flat row-major 9-sequence of Python floats and return tuples of floats; the
reference model and controllers call them directly in their 1 kHz loops. The public
wrappers accept numpy arrays / sequences and optionally write into ``out``.
"""
from __future__ import annotations

import math

import numpy as np

from quad_common.rotations import G0

THRUST_GUARD_FRACTION = 0.05   # the 1/T of (6.114)/(6.116) uses at least 0.05 m g


def thrust_guard(mass: float, t_min: float | None = None) -> float:
    """The minimum thrust used in the 1/T of the inversions (N): ``max(t_min, 0.05 m g)``, always > 0
    for a positive mass (a ``t_min`` of 0, negative or non-finite does not lower the floor)."""
    floor = THRUST_GUARD_FRACTION * abs(mass) * G0
    if not floor > 0.0:
        floor = THRUST_GUARD_FRACTION * G0 * 1e-3     # mass 0 (not accepted by the parameter layer): 1 g
    return t_min if t_min is not None and t_min > floor else floor


def flat9(M):
    """Row-major 9-tuple of Python floats from a (3, 3) array, a nested or a flat sequence."""
    if isinstance(M, np.ndarray):
        return tuple(M.ravel().tolist())
    if len(M) == 9:
        return tuple(float(x) for x in M)
    return (float(M[0][0]), float(M[0][1]), float(M[0][2]),
            float(M[1][0]), float(M[1][1]), float(M[1][2]),
            float(M[2][0]), float(M[2][1]), float(M[2][2]))


def _vec(v, out):
    o = np.empty(3) if out is None else out
    o[0], o[1], o[2] = v
    return o


# ---------------------------------------------------------------------------------------------
# scalar kernels (m: flat row-major 9-sequence of floats; the matrix named in each docstring)
# ---------------------------------------------------------------------------------------------
def accel_to_thrust_gravity_f(ax, ay, az, m_bw, f_x, f_y, g_z, mass):
    """f2^-1 (6.112): [g_x,d, g_y,d, -T_d/m] = M_BW a_d - [f_x, f_y, g_z]; m_bw = M_BW."""
    b0, b1, b2, b3, b4, b5, b6, b7, b8 = m_bw
    g_xd = b0 * ax + b1 * ay + b2 * az - f_x
    g_yd = b3 * ax + b4 * ay + b5 * az - f_y
    t_d = -mass * (b6 * ax + b7 * ay + b8 * az - g_z)
    return g_xd, g_yd, t_d


def thrust_gravity_to_accel_f(g_x, g_y, t, f_x, f_y, g_z, m_wb, mass):
    """f2 (6.113): a = M_WB ([f_x, f_y, g_z] + [g_x, g_y, -T/m]); m_wb = M_WB."""
    w0, w1, w2, w3, w4, w5, w6, w7, w8 = m_wb
    u0 = f_x + g_x
    u1 = f_y + g_y
    u2 = g_z - t / mass
    return (w0 * u0 + w1 * u1 + w2 * u2,
            w3 * u0 + w4 * u1 + w5 * u2,
            w6 * u0 + w7 * u1 + w8 * u2)


def jerk_to_rates_f(jx, jy, jz, m_bw, t, mass, t_min=None):
    """f3^-1 (6.114) = (6.20): [p, q, Tdot]_d = diag-inverse(T) m M_BW j; m_bw = M_BW."""
    b0, b1, b2, b3, b4, b5, b6, b7, b8 = m_bw
    tg = thrust_guard(mass, t_min)
    if not t > tg:
        t = tg
    u0 = mass * (b0 * jx + b1 * jy + b2 * jz)
    u1 = mass * (b3 * jx + b4 * jy + b5 * jz)
    u2 = mass * (b6 * jx + b7 * jy + b8 * jz)
    return u1 / t, -u0 / t, -u2


def rates_to_jerk_f(p, q, tdot, m_wb, t, mass):
    """f3 (6.115) = (6.19): j = M_WB (1/m) [-T q, T p, -Tdot]; m_wb = M_WB."""
    w0, w1, w2, w3, w4, w5, w6, w7, w8 = m_wb
    u0 = -t * q / mass
    u1 = t * p / mass
    u2 = -tdot / mass
    return (w0 * u0 + w1 * u1 + w2 * u2,
            w3 * u0 + w4 * u1 + w5 * u2,
            w6 * u0 + w7 * u1 + w8 * u2)


def snap_to_angacc_f(sx, sy, sz, m_bw, t, tdot, p, q, r, mass, t_min=None):
    """f4^-1 (6.116) = (6.26): [pdot, qdot, Tddot]_d = B^-1 (m M_BW s - c(p, q, r, T, Tdot))."""
    b0, b1, b2, b3, b4, b5, b6, b7, b8 = m_bw
    tg = thrust_guard(mass, t_min)
    if not t > tg:
        t = tg
    u0 = mass * (b0 * sx + b1 * sy + b2 * sz) - (-t * r * p - 2.0 * tdot * q)
    u1 = mass * (b3 * sx + b4 * sy + b5 * sz) - (-t * r * q + 2.0 * tdot * p)
    u2 = mass * (b6 * sx + b7 * sy + b8 * sz) - t * (p * p + q * q)
    return u1 / t, -u0 / t, -u2


def angacc_to_snap_f(pdot, qdot, tddot, m_wb, t, tdot, p, q, r, mass):
    """f4 (6.117) = (6.25): s = M_WB (1/m) (c(p, q, r, T, Tdot) + B(T) [pdot, qdot, Tddot])."""
    w0, w1, w2, w3, w4, w5, w6, w7, w8 = m_wb
    u0 = (-r * p * t - 2.0 * q * tdot - t * qdot) / mass
    u1 = (-r * q * t + 2.0 * p * tdot + t * pdot) / mass
    u2 = ((p * p + q * q) * t - tddot) / mass
    return (w0 * u0 + w1 * u1 + w2 * u2,
            w3 * u0 + w4 * u1 + w5 * u2,
            w6 * u0 + w7 * u1 + w8 * u2)


def attitude_from_reference_accel_f(ax, ay, az, yaw=0.0, g=G0):
    """M_WB,r as a flat row-major 9-tuple (6.118 corrected: entries (1,2) and (3,2) as printed are not orthonormal).

    The body z axis is along -(a - g_W) (thrust opposes the specific force), the body x axis
    lies in the vertical plane of the heading ``yaw``: this is the Z-Y-X Euler attitude
    (yaw, Theta, Phi) whose thrust produces ``a``. Computed as ``Rz(yaw) M_WB,r(Rz(yaw)^T a)``
    where ``M_WB,r`` is the thesis's zero-heading matrix with
    ``f_z = -sqrt(a_x^2 + a_y^2 + (a_z - g)^2)`` and ``a_xz = -sqrt(a_x^2 + (a_z - g)^2)``.

    Degenerate cases: if ``|f_z| < 1e-6 g`` (free fall, thrust direction undefined) the level
    attitude with heading ``yaw`` is returned; if ``|a_xz| < 1e-9 g`` (thrust exactly along
    +-y of the heading frame, bank +-90 deg) pitch is taken as zero (x_B along the heading).
    """
    cy = math.cos(yaw)
    sy = math.sin(yaw)
    # acceleration in the heading frame
    hx = cy * ax + sy * ay
    hy = -sy * ax + cy * ay
    hz = az - g
    f2 = hx * hx + hy * hy + hz * hz
    if not f2 > (1e-6 * g) ** 2:
        return (cy, -sy, 0.0, sy, cy, 0.0, 0.0, 0.0, 1.0)
    fz = -math.sqrt(f2)
    axz2 = hx * hx + hz * hz
    if axz2 > (1e-9 * g) ** 2:
        axz = -math.sqrt(axz2)
        c00, c20 = hz / axz, -hx / axz          # column 1 (x_B)
        c01, c11, c21 = -hx * hy / (axz * fz), axz / fz, -hy * hz / (axz * fz)   # column 2 = col3 x col1
    else:
        # thrust along -+y of the heading frame: pitch 0, x_B along the heading,
        # z_B = (0, -sign(hy), 0), y_B = z_B x x_B = (0, 0, sign(hy))
        c00, c20 = 1.0, 0.0
        c01, c11, c21 = 0.0, 0.0, (1.0 if hy > 0.0 else -1.0)
    c02, c12, c22 = hx / fz, hy / fz, hz / fz    # column 3 (z_B)
    # rotate back by the heading: M = Rz(yaw) M_h (row 2 unchanged)
    return (cy * c00, cy * c01 - sy * c11, cy * c02 - sy * c12,
            sy * c00, sy * c01 + cy * c11, sy * c02 + cy * c12,
            c20, c21, c22)


# ---------------------------------------------------------------------------------------------
# public wrappers (array inputs)
# ---------------------------------------------------------------------------------------------
def accel_to_thrust_gravity(a_d, M_BW, f_x, f_y, g_z, mass):
    """f2^-1 (6.112): returns (g_x,d, g_y,d, T_d) from the desired acceleration a_d (W).

    ``[g_x,d, g_y,d, -T_d/m]_B = M_BW a_d - [f_x, f_y, g_z]_B``. Limit T_d on body z only and
    g_xy separately (tilt); do not scale a_d proportionally (thesis §6.3.2.3).
    """
    return accel_to_thrust_gravity_f(float(a_d[0]), float(a_d[1]), float(a_d[2]), flat9(M_BW),
                                     f_x, f_y, g_z, mass)


def thrust_gravity_to_accel(g_x, g_y, T, f_x, f_y, g_z, M_WB, mass, out=None):
    """f2 (6.113): acceleration (3,) in W from gravity components, thrust and specific force."""
    return _vec(thrust_gravity_to_accel_f(g_x, g_y, T, f_x, f_y, g_z, flat9(M_WB), mass), out)


def jerk_to_rates(j_d, M_BW, T, mass, t_min=None):
    """f3^-1 (6.114) == design b2 inversion (6.20): returns (p_d, q_d, Tdot_d) from jerk j_d (W)."""
    return jerk_to_rates_f(float(j_d[0]), float(j_d[1]), float(j_d[2]), flat9(M_BW), T, mass, t_min)


def rates_to_jerk(p, q, Tdot, M_WB, T, mass, out=None):
    """f3 (6.115) == model (6.19): jerk (3,) in W from body rates p, q and the thrust rate."""
    return _vec(rates_to_jerk_f(p, q, Tdot, flat9(M_WB), T, mass), out)


def snap_to_angacc(s_d, M_BW, T, Tdot, p, q, r, mass, t_min=None):
    """f4^-1 (6.116) == RD4 inversion (6.26): returns (pdot_d, qdot_d, Tddot_d) from snap s_d (W)."""
    return snap_to_angacc_f(float(s_d[0]), float(s_d[1]), float(s_d[2]), flat9(M_BW),
                            T, Tdot, p, q, r, mass, t_min)


def angacc_to_snap(pdot, qdot, Tddot, M_WB, T, Tdot, p, q, r, mass, out=None):
    """f4 (6.117) == model (6.25): snap (3,) in W from angular accelerations and Tddot."""
    return _vec(angacc_to_snap_f(pdot, qdot, Tddot, flat9(M_WB), T, Tdot, p, q, r, mass), out)


def attitude_from_reference_accel(a_r, yaw=0.0, g=G0, out=None):
    """M_WB,r (3x3) from the reference acceleration a_r (W) and heading (corrected 6.118)."""
    m = attitude_from_reference_accel_f(float(a_r[0]), float(a_r[1]), float(a_r[2]), yaw, g)
    o = np.empty((3, 3)) if out is None else out
    o.flat[:] = m
    return o
