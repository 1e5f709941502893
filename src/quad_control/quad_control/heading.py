"""Heading control for the rate-commanding position loops (thesis §6.1.4; docs/thesis.md E-20, E-21).

The heading is a secondary goal: it must use little control power (roll/pitch have priority in
the allocation). Modes (``mode`` parameter):

* ``pi_rate`` (default, 6.28 = 5.13): PI yaw-rate control with attitude hold,
  ``r_dot_d = r_dot_r + k_p (r_r - r) + k_I int(r_r - r) dt``. The b2 rate loop already applies
  ``K_omega,z (r_d - r)`` with ``k_p = K_omega,z``, so the heading block sends
  ``r_d = r_r + (k_I / k_p) int(r_r - r) dt`` and the feed-forward ``r_dot_r``: the two together
  are exactly (6.28) (for ``K_f = K_omega``). The integral holds the heading indirectly; gyro
  drift (400 deg/h) is negligible over one battery (R-27). The integrator is clamped
  (``integral_limit``) and frozen while the yaw moment saturates (anti-windup).
* ``ndi`` (exact inversion of 4.48, docs/thesis.md E-20 for 6.30):
  ``psi_dot_v = psi_dot_r + k_Psi wrap(Psi_r - Psi)``,
  ``r_d = (1/g_z) ((g^2 - g_x^2)/g psi_dot_v - g_y q)`` with ``g_z`` bounded away from zero.
  (The thesis prints ``r_d = (g psi_dot_v - g_y q)/g_z``, exact only at Theta = 0.)
* ``pd`` (6.31 as interpreted in docs/thesis.md E-21): ``r_d = r_r + k_Psi wrap(Psi_r - Psi)``, and the rate
  loop closes ``r_dot_d = k_r (r_d - r)``.

Output: ``(r_d, r_dot_ff)`` for the InnerCommand's ``rates[2]`` / ``rates_dot[2]``.
"""
from __future__ import annotations

import math

from quad_common.params import ParamSpec, validate
from quad_common.rotations import G0, gravity_body, wrap_pi, yaw_from_quat

HEADING_PARAMS = [
    ParamSpec("mode", "pi_rate", "heading law: PI yaw rate (6.28), exact NDI (6.30 corrected) or PD (6.31)",
              choices=("pi_rate", "ndi", "pd")),
    ParamSpec("integral_limit", 0.5, "PI: clamp of int(r_r - r) dt (rad)", 0.0, 10.0),
    ParamSpec("gz_min_fraction", 0.2, "NDI: g_z bounded below by this fraction of g", 0.01, 1.0),
    ParamSpec("yaw_rate_limit_dps", 200.0, "limit on r_d (deg/s)", 1.0, 2000.0),
]


class HeadingController:
    """Yaw-rate command for the rate loop (§6.1.4)."""

    def __init__(self, params: dict | None = None, k_p: float = 8.0, k_i: float = 2.0, k_psi: float = 2.0):
        p = validate(HEADING_PARAMS, params or {}, allow_unknown=True)
        self.mode = p["mode"]
        self.integral_limit = p["integral_limit"]
        self.gz_min = p["gz_min_fraction"] * G0
        self.rate_limit = math.radians(p["yaw_rate_limit_dps"])
        if not k_p > 0.0:
            raise ValueError("heading: k_p (the rate loop's yaw gain) must be > 0")
        self.k_p, self.k_i, self.k_psi = float(k_p), float(k_i), float(k_psi)
        self.integral = 0.0

    def reset(self) -> None:
        self.integral = 0.0

    def step(self, yaw_ref: float, yaw_rate_ref: float, yaw_acc_ref: float, q, omega, dt: float,
             freeze: bool = False) -> tuple:
        """Return ``(r_d, r_dot_ff)``. ``q`` = q_WB, ``omega`` = measured body rates (p, q, r).

        ``freeze`` stops the PI integrator (yaw saturated in the allocation: anti-windup).
        """
        pm, qm, rm = float(omega[0]), float(omega[1]), float(omega[2])
        if self.mode == "pi_rate":
            if not freeze:
                i = self.integral + (yaw_rate_ref - rm) * dt
                lim = self.integral_limit
                self.integral = lim if i > lim else -lim if i < -lim else i
            r_d = yaw_rate_ref + (self.k_i / self.k_p) * self.integral
        else:
            psi = yaw_from_quat(q)
            psi_dot_v = yaw_rate_ref + self.k_psi * wrap_pi(yaw_ref - psi)
            if self.mode == "pd":
                r_d = psi_dot_v
            else:
                g = G0
                gx, gy, gz = gravity_body(q, g).tolist()     # (4.44)
                if gz < self.gz_min:
                    gz = self.gz_min
                r_d = ((g * g - gx * gx) / g * psi_dot_v - gy * qm) / gz
        lim = self.rate_limit
        if r_d > lim:
            r_d = lim
        elif r_d < -lim:
            r_d = -lim
        return r_d, yaw_acc_ref
