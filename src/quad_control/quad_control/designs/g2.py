"""Design g2: Backstepping with command filter on the NDI-RD3 model, thesis §6.2.2.

Model (6.66)/(6.67): ``x1 = r, x2 = v, x3 = a, x4 = omega``, ``u1 = T_dot``,
``x3_dot = G3 [x4(1:2); u1]`` with ``G3 = M_WB (1/m) [[0,-T,0],[T,0,0],[0,0,-1]]`` (6.19), and the
rotational dynamics ``x4_dot = f4 + G4 u2`` (``G4 = I^-1``, ``f4 = -I^-1 omega x I omega``).

Control law (6.84)-(6.94) with ``z1 = r_r - r``, ``z1' = v_r - v``, ``z1'' = a_r - a``:

    alpha3 = G3^-1 { j_r + K_a z1'' + K_v z1' + K_r z1 }          (G3^-1 = flatness f3^-1, 6.20)
    K_a = A1 + A2 + A3,  K_v = A1 A2 + A1 A3 + A2 A3 + 2,  K_r = A1 A2 A3 + A1 + A3
    u1 = alpha3(3) = T_dot_d  (dynamic extension T = int T_dot_d, as b2)
    alpha3_hat = [alpha3(1:2); r_d],  command filter (6.95) alpha3_f = alpha3_hat/(T_f s + 1)
    omega_dot_d = alpha3_f_dot + [G3^T(1:2,:) z3; 0] + A4 z4_hat                      (6.96)
    z3 = z1'' + (A1 + A2) z1' + (A1 A2 + 1) z1,   z4_hat = alpha3_f - omega

(the moments ``u2 = G4^-1 (omega_dot_d - f4)`` are the rate controller's inertial decoupling 5.7).
The pseudo-control is the b2 outer loop's when ``(K_a, K_v, K_r) = (K2, K1, K0)``
(:func:`backstepping_gains` inverts this relation); the rate gain ``A4`` and the filter bandwidth
``1/T_f`` default to the b2 rate loop's ``K_omega`` and ``K_f``, so g2 differs from b2 only by the
Backstepping term ``[G3^T(1:2,:) z3; 0]`` (thesis §6.4.3 / Fig. 6.24), which is reported in
``status()['bs_term']``.

Limits as b2: ``|p_d|, |q_d| <= rate_limit`` (before the filter), ``|T_dot_d|``, ``T in [T_min, T_max]``.
Acceleration feedback ``a = M_WB f + g_W`` from the conditioned accelerometer (designs.base.AccelConditioner).
"""
from __future__ import annotations

from .backstepping import (BACKSTEPPING_PARAMS, BacksteppingGains, CommandFilter, RD3Backstepping,  # noqa: F401
                           backstepping_gains, expand_gains)


class BacksteppingG2(RD3Backstepping):
    """Design g2 (6.94)-(6.96) -> MODE_ANG_ACCEL inner command."""

    NAME = "g2"

    def pseudo_control(self, z1, z1d, z1dd, rr, vr, ar, jr, r, v, a, dt):
        bs = self.bs
        vj = [jr[i] + bs.Ka[i] * z1dd[i] + bs.Kv[i] * z1d[i] + bs.Kr[i] * z1[i] for i in range(3)]
        z3 = [z1dd[i] + (bs.A1[i] + bs.A2[i]) * z1d[i] + (bs.A1[i] * bs.A2[i] + 1.0) * z1[i] for i in range(3)]
        return vj, z3
