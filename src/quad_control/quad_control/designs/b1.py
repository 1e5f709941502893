"""Design b1: RD2 position loop + RD2 attitude loop, thesis §6.1.1.

Outer law (6.5): ``a_des = a_r + K_d (v_r - v) + K_p (r_r - r)`` with ``K_p = w^2``, ``K_d = 2 zeta w``
(pole placement on the double integrator; ``w`` defaults to the b2 position bandwidth so that the
designs are compared at the same error bandwidth). It is implemented in the cascaded form
``v_d = v_r + (K_p/K_d)(r_r - r)`` (limited to ``speed_limit``), ``a_des = a_r + K_d (v_d - v)``,
which is algebraically identical when no limit is active.

* :class:`PositionB1Gravity` (§6.1.1.2): inversion (6.14)
  ``[g_x,d, g_y,d, -T_d/m] = M_BW a_des - [f_x, f_y, g_z]`` (= flatness f2^-1, 6.112) with the
  conditioned accelerometer ``f_x, f_y`` (§8.1.2.2): at steady state ``g_x,cmd = -f_x`` (Fig. 6.15).
  Output MODE_GRAVITY: ``g_xy``, thrust, ``yaw_rate`` (+ ``rates_dot[2]`` feed-forward) for a
  chapter 5 gravity-vector attitude law (:mod:`attitude_gravity`).
* :class:`PositionB1Euler` (§6.1.1.1): rotate ``a_des`` into the heading frame,
  ``a_v = R_z(Psi)^T a_des`` (small yaw rate assumed), then (6.8)-(6.10)
  ``T_d = m sqrt(a_x^2 + a_y^2 + (a_z - g)^2)``, ``Theta_d = atan2(-a_x, -(a_z - g))`` (the quadrant-safe
  form of 6.9), ``Phi_d = asin(m a_y / T_d)``; drag and disturbances are ignored (no accelerometer).
  Output MODE_ATTITUDE: ``q_d`` (Z-Y-X from ``Phi_d, Theta_d, Psi_ref``) and thrust for the Euler
  attitude law (:mod:`attitude_euler`).

Heading: ``r_d`` from :class:`heading.HeadingController` (b1g); the Euler design carries the
heading in ``q_d`` (its attitude loop controls Psi by RD2, §5.2).
"""
from __future__ import annotations

import math

import numpy as np

from quad_common.params import ParamSpec
from quad_common.rotations import G0, quat_from_euler
from quad_common.types import MODE_ATTITUDE, MODE_GRAVITY, InnerCommand

from .base import COMMON_PARAMS, DesignInputs, PositionDesign, design_bandwidth, limit_accel, pos_omega_spec

POSITION_B1_PARAMS = COMMON_PARAMS + [
    pos_omega_spec("xy", "RD2"),
    pos_omega_spec("z", "RD2"),
    ParamSpec("zeta", 1.0, "relative damping of the RD2 error dynamics (K_d = 2 zeta w, K_p = w^2)", 0.3, 3.0),
]

AZ_MIN = 1e-3      # b1e: least upward specific-force demand (m/s^2): keeps T_d > 0 in (6.10)


class _PositionB1Base(PositionDesign):
    PARAMS = POSITION_B1_PARAMS

    def setup(self, p: dict) -> None:
        g = self.gains
        wxy = design_bandwidth(p["omega_xy"], g, 0, "omega_xy")
        wz = design_bandwidth(p["omega_z"], g, 2, "omega_z")
        z = p["zeta"]
        self.kd = (2 * z * wxy, 2 * z * wxy, 2 * z * wz)
        self.kp = (wxy * wxy, wxy * wxy, wz * wz)
        self.c_rv = tuple(kp / kd for kp, kd in zip(self.kp, self.kd))   # kd > 0: zeta >= 0.3, w > 0
        self.a_des = [0.0, 0.0, 0.0]
        self.sat_speed = self.sat_accel = False

    def _outer(self, r, v, rr, vr, ar):
        """(6.5) in the limited cascaded form -> a_des (3 floats)."""
        c, kd = self.c_rv, self.kd
        vd = [vr[i] + c[i] * (rr[i] - r[i]) for i in range(3)]
        sp = math.sqrt(vd[0] * vd[0] + vd[1] * vd[1] + vd[2] * vd[2])
        self.sat_speed = sp > self.lim.speed
        if self.sat_speed:
            k = self.lim.speed / sp
            vd = [x * k for x in vd]
        return [ar[i] + kd[i] * (vd[i] - v[i]) for i in range(3)]

    def law_status(self) -> dict:
        return {"a_des": np.array(self.a_des), "sat_speed": self.sat_speed, "sat_accel": self.sat_accel,
                "accel_f": np.array(self.acc.f)}


class PositionB1Gravity(_PositionB1Base):
    """b1 with the gravity-vector interface (6.11)-(6.14) -> MODE_GRAVITY."""

    NAME = "b1g"
    MODE = MODE_GRAVITY

    def law(self, x: DesignInputs, dt: float) -> InnerCommand:
        fx, fy, _ = x.f
        a_des = self._outer(x.r, x.v, x.rr, x.vr, x.ar)
        a_des, gxd, gyd, t_d, self.sat_accel = limit_accel(a_des, x.mbw, x.mwb, fx, fy, x.g_z, self.mass,
                                                           self.lim)   # (6.14)
        self.a_des = list(a_des)
        self.thrust = t_d
        r_d, r_dot_ff = self.heading.step(x.yaw_r, x.yaw_rate_r, x.yaw_acc_r, x.q, x.w, dt)
        return self.pack_gravity(gxd, gyd, t_d, r_d, r_dot_ff)


class PositionB1Euler(_PositionB1Base):
    """b1 with the Euler-angle interface (6.6)-(6.10) -> MODE_ATTITUDE (no accelerometer)."""

    NAME = "b1e"
    MODE = MODE_ATTITUDE
    USES_ACCEL = False

    def law(self, x: DesignInputs, dt: float) -> InnerCommand:
        m, lim = self.mass, self.lim
        a_des = self._outer(x.r, x.v, x.rr, x.vr, x.ar)
        self.a_des = list(a_des)
        q0, q1, q2, q3 = x.q
        psi = math.atan2(2.0 * (q1 * q2 + q0 * q3), q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3)
        c, s = math.cos(psi), math.sin(psi)
        ax = c * a_des[0] + s * a_des[1]          # M_OW a_des (6.6): heading frame
        ay = -s * a_des[0] + c * a_des[1]
        az = a_des[2]
        az_g = az - G0
        # tilt limit on the horizontal part (|g_xy| <= g sin(tilt_max) <=> tan(tilt) bound)
        h = math.sqrt(ax * ax + ay * ay)
        tan_max = lim.gxy / math.sqrt(max(G0 * G0 - lim.gxy * lim.gxy, 1e-9))
        sat = False
        if az_g > -AZ_MIN:                        # no upward thrust demanded: keep level, minimum thrust
            az_g = -AZ_MIN; sat = True
        if h > tan_max * (-az_g):
            k = tan_max * (-az_g) / h             # h > 0 here
            ax *= k; ay *= k; sat = True
        t_d = m * math.sqrt(ax * ax + ay * ay + az_g * az_g)                 # (6.8), >= m AZ_MIN > 0
        theta_d = math.atan2(-ax, -az_g)                                     # (6.9)
        phi_d = math.asin(max(-1.0, min(1.0, m * ay / t_d)))                 # (6.10)
        t_c = lim.clamp_t(t_d)
        self.sat_accel = sat or t_c != t_d
        self.thrust = t_c
        return self.pack_attitude(quat_from_euler(phi_d, theta_d, x.yaw_r), t_c, x.yaw_rate_r)
