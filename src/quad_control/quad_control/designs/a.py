"""Design a: non-cascaded RD4 NDI position control with a double dynamic extension, thesis §6.1.3
and §6.3.2.2.1. Not for flight: the thesis lost a vehicle when the rate-level feed-forward of this
design saturated the 400 deg/s gyro.

Snap model (6.25) and its inversion (6.26) are ``flatness.angacc_to_snap`` /
``snap_to_angacc`` (f4 / f4^-1, 6.116-6.117). The thrust is extended twice:
``T_ddot_d -> T_dot -> T`` (both integrators clamped: ``|T_dot| <= thrust_rate_limit``,
``T in [T_min, T_max]``, anti-windup).

Error controller (6.108)/(6.109), cascaded so that every level can be limited (§6.3.2.3):

    v_d  = (k0/k1)(r_r - r) + v_r          |v_d| <= speed_limit
    a_d  = (k1/k2)(v_d - v) + a_r          f2^-1 -> T in [T_min, T_max], |g_xy| <= g sin(tilt) -> f2
    j_d  = (k2/k3)(a_d - a) + j_r          f3^-1 -> |p|, |q| <= rate_limit, |T_dot| -> f3
    s_d  = k3 (j_d - j) + s_r              f4^-1 -> [p_dot, q_dot, T_ddot]_d

Gains (per axis). Default (``omega_xy`` / ``omega_z`` = 0): the closed loop of the cascaded design b2
it is compared with, the thesis's rule for comparing a non-cascaded design with a cascaded one (ch. 3,
Table 3.1: design a gets ``k_p = k1 k2``, ``k_d = k2``, the characteristic polynomial of the cascade
b). b2's RD3 position loop (6.21, ``K0, K1, K2``) closed around its rate loop
``omega_dot = K_omega (omega_d - omega)`` (6.24) has the RD4 polynomial
``s^4 + K_omega (s^3 + K2 s^2 + K1 s + K0)``, i.e. in the cascade form (6.109)
``k0/k1, k1/k2, k2/k3`` = b2's ``cascade_rv, cascade_va, cascade_aj`` and ``k3 = K_omega`` (x: the pitch
rate gain, y: the roll rate gain; z, where b2 commands ``T_dot`` directly: the smaller of the two, the
thrust running through the same motors). Given ``omega_*`` > 0: all four poles at ``-w`` (6.106)/(6.111),
``k3 = 4w, k2/k3 = 3w/2, k1/k2 = 2w/3, k0/k1 = w/4`` (``gains.pole_placement(w, 4)``,
``gains.cascade_ratios``). (All four poles at b2's *position* bandwidth would leave design a's jerk and
snap levels at ``4w, 3w/2`` against b2's rate loop ``K_omega``: a slower loop, not the same one.)

Feedback: ``a = M_WB f + g_W`` from the conditioned accelerometer (as b2) and the jerk from the model
(6.19), ``j = f3(p, q, T_dot)`` with the measured ``p, q`` and the ``T_dot`` state.

Heading: ``r_d`` from :class:`heading.HeadingController`; the yaw angular acceleration is
``r_dot_d = r_dot_ff + K_omega,z (r_d - r)`` (RD1 rate + heading block = RD2 heading, Fig. 6.5).
Output MODE_ANG_ACCEL: ``ang_accel = [p_dot_d, q_dot_d, r_dot_d]``, thrust ``T`` and ``T_dot``;
``rates`` carries the (limited) rate command of the jerk level for reporting.
"""
from __future__ import annotations

import math

import numpy as np

from quad_common.params import ParamSpec
from quad_common.types import MODE_ANG_ACCEL, InnerCommand
from quad_reference.flatness import jerk_to_rates_f, rates_to_jerk_f, snap_to_angacc_f

from ..gains import BANDWIDTH_MIN, cascade_ratios, pole_placement
from .base import COMMON_PARAMS, DesignInputs, PositionDesign, design_bandwidth, limit_accel


def _rd4_omega_spec(axis: str) -> ParamSpec:
    return ParamSpec(f"omega_{axis}", 0.0, f"RD4 error-dynamics bandwidth {axis}: all four poles at -omega (rad/s), "
                     f"eq. (6.111); 0 = the closed loop of design b2 (its RD3 position gains around its rate-loop "
                     f"gain K_omega, thesis Table 3.1 rule)", 0.0, 20.0)


POSITION_RD4_PARAMS = COMMON_PARAMS + [
    _rd4_omega_spec("xy"),
    _rd4_omega_spec("z"),
    ParamSpec("thrust_accel_limit", 2000.0, "limit on T_ddot_d (N/s^2)", 1.0, 1e6),
]


def rd4_gains_of_b2(g) -> list:
    """The RD4 cascade gains ``[k0/k1, k1/k2, k2/k3, k3]`` per axis (x, y, z) whose closed loop is design b2's:
    b2's cascade ratios (``cascade_rv, cascade_va, cascade_aj``) and ``k3 = K_omega`` (x: pitch ``K_omega[1]``,
    y: roll ``K_omega[0]``, z: the smaller of the two). ``k3`` is floored at ``BANDWIDTH_MIN`` (the gains
    refuse a smaller rate gain; the floor keeps every level positive)."""
    kq, kp = float(g.K_omega[1]), float(g.K_omega[0])
    k3 = (kq, kp, min(kp, kq))
    return [[float(g.cascade_rv[i]), float(g.cascade_va[i]), float(g.cascade_aj[i]), max(k3[i], BANDWIDTH_MIN)]
            for i in range(3)]


class PositionRD4(PositionDesign):
    """Non-cascaded RD4 position controller (design a) -> MODE_ANG_ACCEL inner command."""

    NAME = "a"
    MODE = MODE_ANG_ACCEL
    PARAMS = POSITION_RD4_PARAMS

    def setup(self, p: dict) -> None:
        g = self.gains
        # per axis x, y, z: cascade gains (k0/k1, k1/k2, k2/k3, k3) of (6.109)
        b2 = rd4_gains_of_b2(g)
        axes = []
        for i, name in ((0, "omega_xy"), (1, "omega_xy"), (2, "omega_z")):
            w = p[name]
            axes.append(cascade_ratios(pole_placement(design_bandwidth(w, g, i, name), 4)) if w else b2[i])
        # per level (r->v, v->a, a->j, j->s), per axis
        self.c = [(axes[0][lv], axes[1][lv], axes[2][lv]) for lv in range(4)]
        self.k_omega_z = float(g.K_omega[2])
        self.tdd_limit = p["thrust_accel_limit"]
        self.thrust_rate = 0.0
        self.pseudo_control = [0.0, 0.0, 0.0]   # s_d
        self.jerk_fb = [0.0, 0.0, 0.0]
        self.accel_fb = [0.0, 0.0, 0.0]
        self.sat = {"speed": False, "accel": False, "rates": False, "thrust": False}

    def reset_law(self) -> None:
        self.thrust_rate = 0.0

    def law(self, x: DesignInputs, dt: float) -> InnerCommand:
        m, lim, c = self.mass, self.lim, self.c
        r, v, w, rr, vr, ar, jr, sr = x.r, x.v, x.w, x.rr, x.vr, x.ar, x.jr, x.sr
        mwb, mbw, g_z = x.mwb, x.mbw, x.g_z
        T, Td = self.thrust, self.thrust_rate
        p_m, q_m, r_m = w
        fx, fy, _ = x.f
        a = x.a
        j = rates_to_jerk_f(p_m, q_m, Td, mwb, T, m)                         # (6.19) with the T_dot state
        self.accel_fb = list(a)
        self.jerk_fb = list(j)
        # ---- (6.109) with the limits of §6.3.2.3
        vd = [c[0][i] * (rr[i] - r[i]) + vr[i] for i in range(3)]
        sp = math.sqrt(vd[0] * vd[0] + vd[1] * vd[1] + vd[2] * vd[2])
        self.sat["speed"] = sp > lim.speed
        if self.sat["speed"]:
            k = lim.speed / sp
            vd = [x_ * k for x_ in vd]
        ad = [c[1][i] * (vd[i] - v[i]) + ar[i] for i in range(3)]
        ad, _, _, _, self.sat["accel"] = limit_accel(ad, mbw, mwb, fx, fy, g_z, m, lim)
        jd = [c[2][i] * (ad[i] - a[i]) + jr[i] for i in range(3)]
        p_d, q_d, td_d = jerk_to_rates_f(jd[0], jd[1], jd[2], mbw, T, m, lim.t_min)   # f3^-1 (6.114)
        p_c, q_c = lim.clamp_rate(p_d), lim.clamp_rate(q_d)
        tl = lim.thrust_rate
        td_c = tl if td_d > tl else -tl if td_d < -tl else td_d
        self.sat["rates"] = p_c != p_d or q_c != q_d
        if p_c != p_d or q_c != q_d or td_c != td_d:
            jd = list(rates_to_jerk_f(p_c, q_c, td_c, mwb, T, m))                      # f3 (6.115)
        sd = [c[3][i] * (jd[i] - j[i]) + sr[i] for i in range(3)]
        self.pseudo_control = sd
        pdot, qdot, tdd = snap_to_angacc_f(sd[0], sd[1], sd[2], mbw, T, Td, p_m, q_m, r_m, m, lim.t_min)  # (6.26)
        tddl = self.tdd_limit
        tdd = tddl if tdd > tddl else -tddl if tdd < -tddl else tdd
        # ---- double dynamic extension T_ddot -> T_dot -> T (clamped, anti-windup)
        Td_new = Td + tdd * dt
        Td_new = tl if Td_new > tl else -tl if Td_new < -tl else Td_new
        T_new = T + Td_new * dt
        self.sat["thrust"] = False
        if T_new > lim.t_max:
            T_new = lim.t_max; Td_new = min(Td_new, 0.0); self.sat["thrust"] = True
        elif T_new < lim.t_min:
            T_new = lim.t_min; Td_new = max(Td_new, 0.0); self.sat["thrust"] = True
        self.thrust, self.thrust_rate = T_new, Td_new
        # ---- heading (RD2 = heading block + RD1 yaw rate)
        r_d, r_dot_ff = self.heading.step(x.yaw_r, x.yaw_rate_r, x.yaw_acc_r, x.q, w, dt)
        rdot = r_dot_ff + self.k_omega_z * (r_d - r_m)
        return self.pack_ang_accel((pdot, qdot, rdot), (p_c, q_c, r_d), T_new, Td_new)

    def law_status(self) -> dict:
        d = {"pseudo_control": np.array(self.pseudo_control), "jerk_fb": np.array(self.jerk_fb),
             "accel_fb": np.array(self.accel_fb), "thrust_rate": self.thrust_rate}
        d.update({"sat_" + k: v for k, v in self.sat.items()})
        return d
