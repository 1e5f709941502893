"""Design h: Command-Filtered Backstepping (CFB) on the NDI-RD3 model, thesis §6.2.3 (SPEC §4.4.7).

Sequential form (6.100) (SPEC §8 item 26: the compact (6.101) drops the ``xi1_dot`` and
``A3 xi1`` terms of the exact expansion, so (6.100) is implemented step by step):

    alpha1 = v_r + A1 z1,                 z2 = alpha1 - v
    alpha2 = alpha1_dot + z1 + xi1 + A2 z2,   z3 = alpha2 - a
    alpha3 = G3^-1 (alpha2_dot + z2 + xi2 + A3 z3)
    omega_dot_d = alpha3_f_dot + [G3^T(1:2,:) (z3 + xi3); 0] + A4 z4_hat,   z4_hat = alpha3_f - omega

with the analytic derivatives (only ``r, v, a`` and the reference are needed):
``alpha1_dot = a_r + A1 z1'``, ``alpha1_ddot = j_r + A1 z1''``, ``z2' = alpha1_dot - a``,
``alpha2_dot = alpha1_ddot + z1' + xi1_dot + A2 z2'``, and the compensators (6.99)

    xi1_dot = -A1 xi1 + xi2
    xi2_dot = -A2 xi2 + xi3
    xi3_dot = -A3 xi3 + G3 [(alpha3_f - alpha3)(1:2); 0]

``alpha3`` in ``xi3`` is the raw (unlimited) rate command, ``alpha3_f`` the filtered limited one,
so the compensators also absorb the rate limit (the purpose of CFB, Farrell [21]). With
``xi = 0`` the law is exactly g2's (:mod:`backstepping_g2`; tested). ``V_CFB`` of (6.97) penalises
the compensated errors ``z_i + xi_i``, not the raw tracking error (§6.2.3.1).
Gains, filter, limits and dynamic extension: as g2.
"""
from __future__ import annotations

import numpy as np

from quad_reference.flatness import rates_to_jerk_f

from .backstepping_g2 import _RD3BacksteppingBase


def cfb_virtual_controls(z1, z1d, z1dd, vr, ar, jr, v, a, xi1, xi2, A1, A2, A3):
    """(6.100) levels 1-3 per axis: returns (alpha1, alpha2, alpha2_dot, z2, z3, G3 alpha3, xi1_dot)."""
    alpha1 = [vr[i] + A1[i] * z1[i] for i in range(3)]
    z2 = [alpha1[i] - v[i] for i in range(3)]
    alpha1d = [ar[i] + A1[i] * z1d[i] for i in range(3)]
    xi1d = [-A1[i] * xi1[i] + xi2[i] for i in range(3)]
    alpha2 = [alpha1d[i] + z1[i] + xi1[i] + A2[i] * z2[i] for i in range(3)]
    z3 = [alpha2[i] - a[i] for i in range(3)]
    z2d = [alpha1d[i] - a[i] for i in range(3)]
    alpha1dd = [jr[i] + A1[i] * z1dd[i] for i in range(3)]
    alpha2d = [alpha1dd[i] + z1d[i] + xi1d[i] + A2[i] * z2d[i] for i in range(3)]
    vj = [alpha2d[i] + z2[i] + xi2[i] + A3[i] * z3[i] for i in range(3)]
    return alpha1, alpha2, alpha2d, z2, z3, vj, xi1d


class CommandFilteredBacksteppingH(_RD3BacksteppingBase):
    """Design h (CFB) -> MODE_ANG_ACCEL inner command; ``status()['xi3_term']`` is Fig. 6.24's term."""

    design = "h"

    def _reset_extra(self) -> None:
        self.xi1 = [0.0, 0.0, 0.0]
        self.xi2 = [0.0, 0.0, 0.0]
        self.xi3 = [0.0, 0.0, 0.0]
        self._xi1d = [0.0, 0.0, 0.0]
        self.xi3_term = [0.0, 0.0, 0.0]

    def __init__(self, *args, **kw):
        self._reset_extra()
        super().__init__(*args, **kw)

    def _pseudo_control(self, z1, z1d, z1dd, rr, vr, ar, jr, r, v, a, dt):
        bs = self.bs
        _, _, _, _, z3, vj, xi1d = cfb_virtual_controls(z1, z1d, z1dd, vr, ar, jr, v, a, self.xi1, self.xi2,
                                                         bs.A1, bs.A2, bs.A3)
        self._xi1d = xi1d
        return vj, z3

    def _post(self, mwb, T, alpha3_raw, alpha3_f, z3, dt):
        bs = self.bs
        # G3 [(alpha3_f - alpha3)(1:2); 0]
        g3 = rates_to_jerk_f(alpha3_f[0] - alpha3_raw[0], alpha3_f[1] - alpha3_raw[1], 0.0, mwb, T, self.mass)
        xi1, xi2, xi3 = self.xi1, self.xi2, self.xi3
        z3u = [z3[i] + xi3[i] for i in range(3)]
        # cross term of xi3 alone (Fig. 6.24): (T/m) [(M_BW xi3)_y, -(M_BW xi3)_x, 0]
        w0, w1, w2, w3, w4, w5, w6, w7, w8 = mwb
        zx = w0 * xi3[0] + w3 * xi3[1] + w6 * xi3[2]
        zy = w1 * xi3[0] + w4 * xi3[1] + w7 * xi3[2]
        tm = max(T, self.lim.t_min) / self.mass
        self.xi3_term = [tm * zy, -tm * zx, 0.0]
        xi1d = self._xi1d
        for i in range(3):
            d2 = -bs.A2[i] * xi2[i] + xi3[i]
            d3 = -bs.A3[i] * xi3[i] + g3[i]
            xi1[i] += dt * xi1d[i]
            xi2[i] += dt * d2
            xi3[i] += dt * d3
        return z3u

    def status(self) -> dict:
        d = super().status()
        d.update({"xi1": np.array(self.xi1), "xi2": np.array(self.xi2), "xi3": np.array(self.xi3),
                  "xi3_term": np.array(self.xi3_term)})
        return d
