"""Compiled kernel of the plant's RK4 step (:class:`quad_sim.dynamics.QuadDynamics`), on flat float arrays.

The same equations and the same floating-point operations, in the same order, as the pure-Python
derivative closure of ``QuadDynamics._build`` and ``QuadDynamics.step`` (thesis eq. 4.1, 4.4,
4.38/4.39, 4.50, the §4.1 ground contacts; see :mod:`quad_sim.dynamics` for the model). Compiled with
numba when :mod:`quad_common.kernels` is enabled; ``QuadDynamics`` keeps its pure-Python path
otherwise, and the two agree to rounding (``tests/test_plant_kernels.py``).

Layouts (float64):

* constants ``C`` (:func:`pack_constants`): see the ``C_*`` offsets below;
* step input ``io``: s (13) | n actual rotor speeds (4) | c held commands (4) | k_n per rotor (4) |
  wind of the step (3) | wind at the step's end (3) | k1 derivative at s (13) | exp(-dt/2 tau) |
  exp(-dt/tau) | contact flag of s (1.0: evaluate the ground contacts);
* step output ``out``: s (13) | n (4) | k1 at the new state (13) | contact flag of the new state.
"""
from __future__ import annotations

import math

import numpy as np

from quad_common.kernels import njit

# constants array offsets
C_M, C_MG, C_INV_M, C_OFFSET, C_DRAG = 0, 1, 2, 3, 4
C_RG = 5            # r_RG (3)
C_I = 8             # I_R row major (9)
C_AI = 17           # inverse of the 6x6 mass matrix, row major (36), used with a CG offset
C_JI = 53           # inverse inertia (9), used without one
C_DL, C_DQ = 62, 65
C_KC, C_CC, C_CR, C_MU, C_VEPS2 = 68, 69, 70, 71, 72
C_CPS = 73          # 4 contact points (12)
C_H, C_PEXP = 85, 86
C_MIX = 87          # rows of quad_common.vehicle.mixing_matrix (L, M, N rows used) x rotors, row major (16)
C_GROUND, C_REACH = 103, 104
N_CONST = 105

IO_S, IO_N, IO_C, IO_KN, IO_W, IO_WN, IO_K1, IO_EH, IO_E1, IO_CT = 0, 13, 17, 21, 25, 28, 31, 44, 45, 46
N_IO = 47
OUT_S, OUT_N, OUT_K1, OUT_CONTACT = 0, 13, 17, 30
N_OUT = 31


def pack_constants(dyn, Ai, Ji) -> np.ndarray:
    """The constants array of a :class:`QuadDynamics` (``Ai``: 6x6 inverse mass matrix or None, ``Ji``: 3x3
    inverse inertia or None, as its ``_build`` computed them)."""
    C = np.zeros(N_CONST)
    rx, ry, rz = dyn.r_rg
    C[C_M] = dyn.mass
    C[C_MG] = dyn.mass * dyn.g
    C[C_INV_M] = 1.0 / dyn.mass
    C[C_OFFSET] = 1.0 if (rx != 0.0 or ry != 0.0 or rz != 0.0) else 0.0
    C[C_DRAG] = 1.0 if (dyn.drag_enabled and (any(dyn.drag_lin) or any(dyn.drag_quad))) else 0.0
    C[C_RG:C_RG + 3] = dyn.r_rg
    C[C_I:C_I + 9] = np.asarray(dyn.I_r, dtype=float).ravel()
    if Ai is not None:
        C[C_AI:C_AI + 36] = np.asarray(Ai, dtype=float).ravel()
    if Ji is not None:
        C[C_JI:C_JI + 9] = np.asarray(Ji, dtype=float).ravel()
    C[C_DL:C_DL + 3] = dyn.drag_lin
    C[C_DQ:C_DQ + 3] = dyn.drag_quad
    C[C_KC], C[C_CC], C[C_CR], C[C_MU] = dyn.k_contact, dyn.c_contact, dyn.c_rebound, dyn.mu
    C[C_VEPS2] = dyn.v_eps * dyn.v_eps
    C[C_CPS:C_CPS + 12] = np.asarray(dyn.contact_points, dtype=float).ravel()
    C[C_H] = dyn.dt
    C[C_PEXP] = dyn.p_exp
    C[C_MIX:C_MIX + 16] = np.asarray(dyn.mix, dtype=float).ravel()
    C[C_GROUND] = 1.0 if dyn.ground_enabled else 0.0
    C[C_REACH] = dyn.contact_reach
    return C


@njit
def deriv(s, T, L, M, N, wx, wy, wz, contact, C, out, o):
    """ds/dt (13 values into ``out[o:o+13]``) at state ``s`` (13) for the wrench (T, L, M, N) about R and
    the wind (wx, wy, wz) (NED); ``contact``: evaluate the ground contacts."""
    x = s[0]; y = s[1]; z = s[2]; u = s[3]; v = s[4]; w = s[5]
    e0 = s[6]; e1 = s[7]; e2 = s[8]; e3 = s[9]; p = s[10]; q = s[11]; r = s[12]
    m = C[C_M]; mg = C[C_MG]
    e00 = e0 * e0; e11 = e1 * e1; e22 = e2 * e2; e33 = e3 * e3
    e01 = e0 * e1; e02 = e0 * e2; e03 = e0 * e3
    e12 = e1 * e2; e13 = e1 * e3; e23 = e2 * e3
    m00 = e00 + e11 - e22 - e33; m01 = 2.0 * (e12 - e03); m02 = 2.0 * (e13 + e02)
    m10 = 2.0 * (e12 + e03); m11 = e00 - e11 + e22 - e33; m12 = 2.0 * (e23 - e01)
    m20 = 2.0 * (e13 - e02); m21 = 2.0 * (e23 + e01); m22 = e00 - e11 - e22 + e33
    xd = m00 * u + m01 * v + m02 * w
    yd = m10 * u + m11 * v + m12 * w
    zd = m20 * u + m21 * v + m22 * w
    Fx = mg * m20
    Fy = mg * m21
    Fz = mg * m22 - T
    Mx = L; My = M; Mz = N
    if C[C_DRAG] != 0.0:
        ua = u - (m00 * wx + m10 * wy + m20 * wz)
        va = v - (m01 * wx + m11 * wy + m21 * wz)
        wa = w - (m02 * wx + m12 * wy + m22 * wz)
        sp = math.sqrt(ua * ua + va * va + wa * wa)
        Fx -= (C[C_DL] + C[C_DQ] * sp) * ua
        Fy -= (C[C_DL + 1] + C[C_DQ + 1] * sp) * va
        Fz -= (C[C_DL + 2] + C[C_DQ + 2] * sp) * wa
    if contact:
        kc = C[C_KC]; cc = C[C_CC]; cr = C[C_CR]; mu = C[C_MU]; veps2 = C[C_VEPS2]
        owx = m00 * p + m01 * q + m02 * r
        owy = m10 * p + m11 * q + m12 * r
        owz = m20 * p + m21 * q + m22 * r
        FWx = 0.0; FWy = 0.0; FWz = 0.0; MWx = 0.0; MWy = 0.0; MWz = 0.0
        hit = False
        for i in range(4):
            px = C[C_CPS + 3 * i]; py = C[C_CPS + 3 * i + 1]; pz = C[C_CPS + 3 * i + 2]
            dz = m20 * px + m21 * py + m22 * pz
            zi = z + dz
            if zi > 0.0:
                dx = m00 * px + m01 * py + m02 * pz
                dy = m10 * px + m11 * py + m12 * pz
                vzi = zd + owx * dy - owy * dx
                Nn = kc * zi + (cc if vzi > 0.0 else cr) * vzi
                if Nn > 0.0:
                    vxi = xd + owy * dz - owz * dy
                    vyi = yd + owz * dx - owx * dz
                    k = -mu * Nn / math.sqrt(vxi * vxi + vyi * vyi + veps2)   # veps2 > 0: no division by 0
                    ftx = k * vxi
                    fty = k * vyi
                    FWx += ftx; FWy += fty; FWz -= Nn
                    MWx -= dy * Nn + dz * fty
                    MWy += dz * ftx + dx * Nn
                    MWz += dx * fty - dy * ftx
                    hit = True
        if hit:
            Fx += m00 * FWx + m10 * FWy + m20 * FWz
            Fy += m01 * FWx + m11 * FWy + m21 * FWz
            Fz += m02 * FWx + m12 * FWy + m22 * FWz
            Mx += m00 * MWx + m10 * MWy + m20 * MWz
            My += m01 * MWx + m11 * MWy + m21 * MWz
            Mz += m02 * MWx + m12 * MWy + m22 * MWz
    cx = q * w - r * v
    cy = r * u - p * w
    cz = p * v - q * u
    hx = C[C_I] * p + C[C_I + 1] * q + C[C_I + 2] * r
    hy = C[C_I + 3] * p + C[C_I + 4] * q + C[C_I + 5] * r
    hz = C[C_I + 6] * p + C[C_I + 7] * q + C[C_I + 8] * r
    Mx -= q * hz - r * hy
    My -= r * hx - p * hz
    Mz -= p * hy - q * hx
    if C[C_OFFSET] != 0.0:
        rx = C[C_RG]; ry = C[C_RG + 1]; rz = C[C_RG + 2]
        Mx += mg * (ry * m22 - rz * m21)
        My += mg * (rz * m20 - rx * m22)
        Mz += mg * (rx * m21 - ry * m20)
        ox = q * rz - r * ry
        oy = r * rx - p * rz
        oz = p * ry - q * rx
        b0 = Fx - m * (cx + q * oz - r * oy)
        b1 = Fy - m * (cy + r * ox - p * oz)
        b2 = Fz - m * (cz + p * oy - q * ox)
        b3 = Mx - m * (ry * cz - rz * cy)
        b4 = My - m * (rz * cx - rx * cz)
        b5 = Mz - m * (rx * cy - ry * cx)
        for i in range(6):
            a = C_AI + 6 * i
            out[o + 3 + i] = (C[a] * b0 + C[a + 1] * b1 + C[a + 2] * b2 + C[a + 3] * b3 + C[a + 4] * b4
                              + C[a + 5] * b5)
    else:
        inv_m = C[C_INV_M]
        out[o + 3] = Fx * inv_m - cx
        out[o + 4] = Fy * inv_m - cy
        out[o + 5] = Fz * inv_m - cz
        for i in range(3):
            a = C_JI + 3 * i
            out[o + 10 + i] = C[a] * Mx + C[a + 1] * My + C[a + 2] * Mz
    if C[C_OFFSET] != 0.0:
        # p, q, r rates were written at o+6..o+8 by the loop above: move them after the quaternion rates
        out[o + 10] = out[o + 6]; out[o + 11] = out[o + 7]; out[o + 12] = out[o + 8]
    out[o] = xd; out[o + 1] = yd; out[o + 2] = zd
    out[o + 6] = 0.5 * (-e1 * p - e2 * q - e3 * r)
    out[o + 7] = 0.5 * (e0 * p - e3 * q + e2 * r)
    out[o + 8] = 0.5 * (e3 * p + e0 * q - e1 * r)
    out[o + 9] = 0.5 * (-e2 * p + e1 * q + e0 * r)


@njit
def _wrench(n0, n1, n2, n3, io, C, w):
    """(T, L, M, N) from rotor speeds (eq. 4.38 / 4.39) into ``w[0:4]``."""
    pe = C[C_PEXP]
    k0 = io[IO_KN]; k1 = io[IO_KN + 1]; k2 = io[IO_KN + 2]; k3 = io[IO_KN + 3]
    if pe == 2.0:
        f0 = k0 * n0 * n0
        f1 = k1 * n1 * n1
        f2 = k2 * n2 * n2
        f3 = k3 * n3 * n3
    else:
        f0 = k0 * n0 ** pe
        f1 = k1 * n1 ** pe
        f2 = k2 * n2 ** pe
        f3 = k3 * n3 ** pe
    w[0] = f0 + f1 + f2 + f3
    for i in range(1, 4):
        b = C_MIX + 4 * (i - 1)
        w[i] = C[b] * f0 + C[b + 1] * f1 + C[b + 2] * f2 + C[b + 3] * f3


@njit
def rk4_step(io, C, out):
    """One RK4 step with the commands held (see the module doc for ``io`` and ``out``)."""
    h = C[C_H]
    hh = 0.5 * h
    eh = io[IO_EH]; e1 = io[IO_E1]
    nm = np.empty(4)
    ne = np.empty(4)
    for i in range(4):
        c = io[IO_C + i]
        n = io[IO_N + i]
        nm[i] = c + (n - c) * eh
        ne[i] = c + (n - c) * e1
    wm = np.empty(4)
    we = np.empty(4)
    _wrench(nm[0], nm[1], nm[2], nm[3], io, C, wm)
    _wrench(ne[0], ne[1], ne[2], ne[3], io, C, we)
    wx = io[IO_W]; wy = io[IO_W + 1]; wz = io[IO_W + 2]
    s = io[IO_S:IO_S + 13]
    k1 = io[IO_K1:IO_K1 + 13]
    ct = io[IO_CT] != 0.0           # the contact flag the step was entered with (QuadDynamics.contact)
    k = np.empty(39)                # k2 | k3 | k4
    tmp = np.empty(13)
    for i in range(13):
        tmp[i] = s[i] + hh * k1[i]
    deriv(tmp, wm[0], wm[1], wm[2], wm[3], wx, wy, wz, ct, C, k, 0)
    for i in range(13):
        tmp[i] = s[i] + hh * k[i]
    deriv(tmp, wm[0], wm[1], wm[2], wm[3], wx, wy, wz, ct, C, k, 13)
    for i in range(13):
        tmp[i] = s[i] + h * k[13 + i]
    deriv(tmp, we[0], we[1], we[2], we[3], wx, wy, wz, ct, C, k, 26)
    h6 = h / 6.0
    for i in range(13):
        out[OUT_S + i] = s[i] + h6 * (k1[i] + 2.0 * (k[i] + k[13 + i]) + k[26 + i])
    q0 = out[6]; q1 = out[7]; q2 = out[8]; q3 = out[9]
    qn = 1.0 / math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)     # |q| ~ 1 after a finite step
    out[6] = q0 * qn; out[7] = q1 * qn; out[8] = q2 * qn; out[9] = q3 * qn
    for i in range(4):
        out[OUT_N + i] = ne[i]
    ct = False
    if C[C_GROUND] != 0.0:
        speed = abs(out[3]) + abs(out[4]) + abs(out[5])
        ct = out[2] + C[C_REACH] + 2.0 * speed * h + 1e-3 > 0.0
    out[OUT_CONTACT] = 1.0 if ct else 0.0
    deriv(out[OUT_S:OUT_S + 13], we[0], we[1], we[2], we[3], io[IO_WN], io[IO_WN + 1], io[IO_WN + 2], ct, C,
          out, OUT_K1)


__all__ = ["pack_constants", "deriv", "rk4_step", "N_IO", "N_OUT", "N_CONST"]
