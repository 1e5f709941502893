"""Design g1: Backstepping with the gravity-vector parameterisation and a command filter,
thesis §6.2.1.

Model (6.32)-(6.35): ``x1 = r, x2 = v, x3 = g_xy (B), x4 = omega``, ``u1 = -T/m``, ``u2 = [L, M, N]``;
``f1 = 0, G1 = I``; ``f2 = M_WB [f_x, f_y, g_z]``, ``G2 = M_WB``; ``f3 = [g_y, -g_x] r``,
``G3 = g_z [[0,-1],[1,0]]``; ``f4 = -I^-1 omega x I omega``, ``G4 = I^-1``.

Control law (6.58)-(6.65), ``z1 = r_r - r``, ``z2 = alpha1 - v``, ``z3 = alpha2 - g_xy``, ``z4 = alpha3 - omega``:

    alpha1     = v_r + A1 z1
    v_a        = a_r + (A1 + A2)(v_r - v) + (A1 A2 + I)(r_r - r)
    alpha2_hat = M_BW v_a - [f_x, f_y, g_z]                 (6.60)/(6.61) with undotted f, g_z
    u1 = alpha2_hat(3)  ->  T_d = -m u1  (direct thrust command)
    alpha2     = alpha2_hat(1:2) = g_xy,d
    v_a_dot    = j_r + (A1 + A2)(a_r - a) + (A1 A2 + I)(v_r - v),   a = M_WB (f_B + g_B)
    alpha2_dot = M_BW(1:2,:) v_a_dot - [Omega M_BW v_a](1:2)     (M_BW_dot = -Omega M_BW)
    alpha3_hat = G3^-1 (alpha2_dot - f3 + G2^T(1:2,:) z2 + A3 z3),   alpha3 = [alpha3_hat; r_d]
    omega_dot_d = alpha3_f_dot + [G3^T z3; 0] + A4 z4            (6.65), alpha3_f_dot from (6.64)

The derivatives ``f_x_dot, f_y_dot`` of the disturbance force are neglected (6.63) [T].
``g_z`` is bounded below by ``gz_min_frac g`` (singularity at 90 deg tilt, §6.2.1).
Gains: the linearisation about hover is the g2 chain with the same A1..A3, so they default to
:func:`designs.backstepping.backstepping_gains` of the b2 gains; ``A4`` and the filter to the b2 rate
loop's. The cross term ``[G3^T z3; 0]`` (negligible per the thesis) is in ``status()['bs_term']``.
"""
from __future__ import annotations

import math

import numpy as np

from quad_common.params import ParamSpec
from quad_common.rotations import G0
from quad_common.types import MODE_ANG_ACCEL, InnerCommand

from .backstepping import BACKSTEPPING_PARAMS, BacksteppingGains, CommandFilter
from .base import DesignInputs, PositionDesign

BACKSTEPPING_G1_PARAMS = BACKSTEPPING_PARAMS + [
    ParamSpec("gz_min_frac", 0.2, "lower bound of g_z as a fraction of g (singularity guard) [A]", 0.01, 0.9),
    ParamSpec("rate_error", "unfiltered", "rate error in A4 z4: alpha3 - omega as (6.65) or alpha3_f - omega "
              "(the b2 / g2 form)", choices=("unfiltered", "filtered")),
]


def g1_virtual_controls(rr, vr, ar, jr, r, v, a, mbw, omega, fx, fy, gx, gy, gz, A1, A2, A3):
    """Levels 1-3 of g1 (pure function, for tests). Returns a dict with alpha1, v_a, alpha2_hat (3),
    alpha2 (2), v_a_dot, alpha2_dot (2), z2, z3 (2) and alpha3_hat (2). ``mbw`` is M_BW flat row-major;
    A1, A2 act per world axis, A3 per body axis (x, y)."""
    p, q, rr_ = omega
    z1 = [rr[i] - r[i] for i in range(3)]
    alpha1 = [vr[i] + A1[i] * z1[i] for i in range(3)]
    z2 = [alpha1[i] - v[i] for i in range(3)]
    va = [ar[i] + (A1[i] + A2[i]) * (vr[i] - v[i]) + (A1[i] * A2[i] + 1.0) * z1[i] for i in range(3)]
    vad = [jr[i] + (A1[i] + A2[i]) * (ar[i] - a[i]) + (A1[i] * A2[i] + 1.0) * (vr[i] - v[i]) for i in range(3)]
    b0, b1, b2, b3, b4, b5, b6, b7, b8 = mbw
    ux = b0 * va[0] + b1 * va[1] + b2 * va[2]
    uy = b3 * va[0] + b4 * va[1] + b5 * va[2]
    uz = b6 * va[0] + b7 * va[1] + b8 * va[2]
    alpha2_hat = (ux - fx, uy - fy, uz - gz)
    # alpha2_dot = M_BW(1:2,:) v_a_dot - [omega x (M_BW v_a)](1:2)
    a2dx = b0 * vad[0] + b1 * vad[1] + b2 * vad[2] - (q * uz - rr_ * uy)
    a2dy = b3 * vad[0] + b4 * vad[1] + b5 * vad[2] - (rr_ * ux - p * uz)
    z3 = (alpha2_hat[0] - gx, alpha2_hat[1] - gy)
    # G2^T(1:2,:) z2 = M_BW(1:2,:) z2
    g2z2x = b0 * z2[0] + b1 * z2[1] + b2 * z2[2]
    g2z2y = b3 * z2[0] + b4 * z2[1] + b5 * z2[2]
    wx = a2dx - gy * rr_ + g2z2x + A3[0] * z3[0]      # alpha2_dot - f3 + G2^T z2 + A3 z3, f3 = [g_y r, -g_x r]
    wy = a2dy + gx * rr_ + g2z2y + A3[1] * z3[1]
    inv = 1.0 / gz
    alpha3_hat = (inv * wy, -inv * wx)                 # G3^-1 = g_z^-1 [[0, 1], [-1, 0]]
    return {"alpha1": alpha1, "z2": z2, "v_a": va, "v_a_dot": vad, "alpha2_hat": alpha2_hat,
            "alpha2": alpha2_hat[:2], "alpha2_dot": (a2dx, a2dy), "z3": z3, "alpha3_hat": alpha3_hat}


class BacksteppingG1(PositionDesign):
    """Design g1 -> MODE_ANG_ACCEL inner command with a direct thrust command."""

    NAME = "g1"
    MODE = MODE_ANG_ACCEL
    PARAMS = BACKSTEPPING_G1_PARAMS

    def setup(self, p: dict) -> None:
        self.bs = BacksteppingGains(p, self.gains)
        self.bs_term_on = p["backstepping_term"]
        self.filtered_error = p["rate_error"] == "filtered"
        self.gz_min = p["gz_min_frac"] * G0
        self.filter = CommandFilter(self.bs.filter_omega)
        self.terms: dict = {}
        self.bs_term = [0.0, 0.0, 0.0]
        self.sat_rates = self.sat_thrust = self.sat_tilt = False

    def reset_law(self) -> None:
        self.filter.reset()

    def law(self, x: DesignInputs, dt: float) -> InnerCommand:
        m, lim, bs = self.mass, self.lim, self.bs
        w, mwb = x.w, x.mwb
        gx, gy = G0 * mwb[6], G0 * mwb[7]            # g_B = M_BW [0, 0, g] = g * (row 3 of M_WB)
        gz = x.g_z
        gz = gz if gz > self.gz_min else self.gz_min  # singularity guard (tilt near 90 deg): g_z >= gz_min > 0
        fx, fy, _ = x.f
        t = g1_virtual_controls(x.rr, x.vr, x.ar, x.jr, x.r, x.v, x.a, x.mbw, w, fx, fy, gx, gy, gz,
                                bs.A1, bs.A2, bs.A3)
        self.terms = t
        t_d = -m * t["alpha2_hat"][2]                 # u1 = alpha2_hat(3) = -T/m
        t_c = lim.clamp_t(t_d)
        self.sat_thrust = t_c != t_d
        z3 = t["z3"]
        gxd, gyd = t["alpha2"]
        gn = math.sqrt(gxd * gxd + gyd * gyd)
        self.sat_tilt = gn > lim.gxy
        if self.sat_tilt:                             # limit the g_xy command: z3 from the limited alpha2
            k = lim.gxy / gn
            z3 = (gxd * k - gx, gyd * k - gy)
        p_d, q_d = t["alpha3_hat"]
        p_c, q_c = lim.clamp_rate(p_d), lim.clamp_rate(q_d)
        self.sat_rates = p_c != p_d or q_c != q_d
        r_d, _ = self.heading.step(x.yaw_r, x.yaw_rate_r, x.yaw_acc_r, x.q, w, dt)
        a3 = (p_c, q_c, r_d)
        a3f, a3f_dot = self.filter.step(a3, dt)
        bst = (gz * z3[1], -gz * z3[0], 0.0) if self.bs_term_on else (0.0, 0.0, 0.0)   # [G3^T z3; 0]
        self.bs_term = list(bst)
        e = a3f if self.filtered_error else a3
        A4 = bs.A4
        acc = [a3f_dot[i] + bst[i] + A4[i] * (e[i] - w[i]) for i in range(3)]           # (6.65)
        self.thrust = t_c
        cmd = self.pack_ang_accel(acc, (p_c, q_c, r_d), t_c, 0.0)
        cmd.g_xy[0] = gxd; cmd.g_xy[1] = gyd
        return cmd

    def law_status(self) -> dict:
        return {"bs_term": np.array(self.bs_term), "sat_rates": self.sat_rates, "sat_thrust": self.sat_thrust,
                "sat_tilt": self.sat_tilt, "alpha2": np.array(self.terms.get("alpha2", (0.0, 0.0))),
                "alpha3_hat": np.array(self.terms.get("alpha3_hat", (0.0, 0.0)))}
