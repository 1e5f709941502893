"""RD3 NDI position loop of design b2 (thesis §6.1.2, eqs. 6.15-6.21; §6.3.2.3; §8.1.2.2).

Jerk model (6.19) ``a_dot = M_WB (1/m) [[0,-T,0],[T,0,0],[0,0,-1]] [p, q, T_dot]`` and its
inversion (6.20) ``[p, q, T_dot]_d = [[0,1/T,0],[-1/T,0,0],[0,0,-1]] M_BW m v`` are
``quad_reference.flatness.jerk_to_rates`` (f3^-1, 6.114). The pseudo-control ``v`` (jerk)
comes from the linear RD3 error controller (6.21)
``v = j_r + K2 (a_r - a) + K1 (v_r - v) + K0 (r_r - r)``, implemented in the cascaded limited
form like (6.109) (algebraically identical when no limit is active):

* ``v_d = v_r + (K0/K1)(r_r - r)``, limited to ``|v_d| <= speed_limit``;
* ``a_d = a_r + (K1/K2)(v_d - v)``, limited through the nonlinear state conversion (§6.3.2.3):
  f2^-1 (6.112) to ``(g_x,d, g_y,d, T_d)``, ``T_d`` clipped to ``[T_min, T_max]`` on body z only
  and ``|g_xy,d| <= g sin(tilt_max)``, then back with f2 (6.113) (never a proportional scaling of
  ``a_d``, which would reduce thrust and attitude together);
* ``j_d = j_r + K2 (a_d - a)``, limited to ``|j_d| <= jerk_limit``, inverted with (6.20);
  ``p_d, q_d`` are limited to ``rate_limit`` (<= 300 deg/s, below the 400 deg/s gyro range) and ``T_dot_d`` to
  ``thrust_rate_limit``.

Dynamic extension (§6.1.2): ``T_cmd = int T_dot_d dt``, initialised at ``m g``,
clamped to ``[T_min, T_max]`` with anti-windup (the reported thrust rate is the one actually
integrated); the ``1/T`` of (6.20) uses ``max(T_cmd, T_min, 0.05 m g)`` (``flatness.thrust_guard``),
so a thrust command at 0 with ``T_min = 0`` gives bounded rates that the rate limit clips.

Acceleration feedback (§8.1.2.2, conditioned in ``designs.base.AccelConditioner``): ``a = M_WB f + g_W`` with the
accelerometer's specific force ``f_B`` through a 2nd-order low pass (default 60 rad/s, the thesis's 20 rad/s
selectable; zeta 0.7); ``f_x, f_y`` saturated at 7 m/s^2 and scaled (``accel_xy_scale``; the thesis's optional
50 %); ``f_z`` from the filtered accelerometer (``fz_source = measured``, the thesis's), the
dynamic-extension model ``-T_cmd/m`` (``model``: no filter lag, but a thrust-model error or a
payload becomes a steady position error ``K2 d / K0``), or ``complementary``: the model through a
first-order motor lag plus the low-passed model error, ``-T_act/m + LPF(f_z + T_act/m)`` (the
filter lag is removed from the thrust channel, low-frequency thrust errors are still measured;
the default: with ``measured`` and the thesis's 20 rad/s the automatic gain design has to halve the
vertical bandwidth of the Hummingbird to keep 45 deg of phase margin, quad_control.margins). The same conditioned
``f_x, f_y`` and the measured ``g_z`` enter f2^-1 / f2.

The low pass re-discretises when ``dt`` changes; ``dt`` is quantised to 0.1 ms for it.

Heading: ``r_d`` from :class:`heading.HeadingController` (PI yaw rate by default).
Output: a :class:`quad_common.types.InnerCommand` in ``MODE_RATES`` (rates incl. ``r_d``,
``rates_dot`` feed-forward, thrust, thrust rate). The command object is owned by the
controller and updated in place on every step.

Optional snap feed-forward (``snap_feedforward``, off by default: the thesis's b2 rate loop has no
risky feed-forward): ``rates_dot[0:2]`` from the reference snap through f4^-1 (6.116).

Known linear drag (``drag_compensation``, off by default): the translational model (4.50) with
``F_aero,B = -D v_B``, ``D = diag(vehicle.drag_linear)`` (ground velocity: the wind is unknown,
its share stays in the measured residual), i.e. a model specific force
``f_B = [0, 0, -T/m] + f_D``, ``f_D = -(D/m) M_BW v``. It enters both levels the RD3 loop inverts:

* acceleration level (f2^-1 / f2, 6.112/6.113, and the feedback ``a = M_WB f + g``): the filter
  gets the residual ``f_meas - f_D`` and ``f_D`` is added back unfiltered,
  ``f = f_D + LPF(f_meas - f_D)`` (the low pass no longer delays the drag; the §8.1.2.2
  limit and scaling act on the residual, the disturbance part; with ``fz_source = model`` the
  vertical channel is ``-T/m + f_D,z``);
* jerk level: the jerk model (6.19) gains the drag rate ``j_D = d/dt (M_WB f_D) =
  M_WB (omega x f_D - (D/m)(M_BW a - omega x v_B))`` (body rates from the gyro, ``a`` the
  commanded ``a_d`` the inner loops realise), and (6.20) inverts ``j_d - j_D`` instead of ``j_d``.
  Without it an isotropic drag rate ``d/m`` leaves the unmodelled jerk ``(d/m) a``: a position
  error of about ``(d/m) |a| / K0`` on a circle.
"""
from __future__ import annotations

import math

import numpy as np

from quad_common.params import ParamSpec
from quad_common.types import MODE_RATES, InnerCommand
from quad_reference.flatness import jerk_to_rates_f, snap_to_angacc_f

from ..disturbance_rate import DISTURBANCE_RATE_PARAMS, DisturbanceRate
from .base import COMMON_PARAMS, DesignInputs, PositionDesign, limit_accel

POSITION_PARAMS = COMMON_PARAMS + [
    ParamSpec("jerk_limit", 200.0, "limit on |j_d| (m/s^3)", 1.0, 1e4),
    ParamSpec("snap_feedforward", False, "feed the reference snap forward as rates_dot (f4^-1, 6.116)"),
    ParamSpec("drag_compensation", False, "model the vehicle's linear body drag (vehicle.drag_linear) at the "
              "acceleration level and its rate in the jerk model (6.19) before the inversion (6.20)"),
] + DISTURBANCE_RATE_PARAMS

SNAP_FF_LIMIT = 200.0    # limit on the snap feed-forward rates_dot p, q (rad/s^2)


class PositionControllerRD3(PositionDesign):
    """Design b2 outer loop: RD3 NDI with dynamic extension -> MODE_RATES inner command."""

    NAME = "b2"
    MODE = MODE_RATES
    PARAMS = POSITION_PARAMS

    def setup(self, p: dict) -> None:
        g = self.gains
        self._crv, self._cva, self._caj = g.cascade_rv, g.cascade_va, g.cascade_aj
        lim = self.lim
        self.rate_limit = lim.rate
        self.thrust_rate_limit = lim.thrust_rate
        self.speed_limit = lim.speed
        self.gxy_limit = lim.gxy
        self.t_min, self.t_max = lim.t_min, lim.t_max
        self.jerk_limit = p["jerk_limit"]
        self.snap_ff = p["snap_feedforward"]
        self.drag = self.acc.drag
        self.drag_jerk = [0.0, 0.0, 0.0]        # j_D of the last step (W)
        # disturbance-force rate feed-forward (quad_control.disturbance_rate); it reads the accelerometer, so
        # it is off without the acceleration feedback
        self.dist = DisturbanceRate(dict(p, disturbance_rate_gain=p["disturbance_rate_gain"] if p["accel_feedback"]
                                         else 0.0), self.mass)
        self.pseudo_control = [0.0, 0.0, 0.0]   # j_d (6.21)
        self.accel_fb = [0.0, 0.0, 0.0]         # a used in the feedback
        self.v_d = [0.0, 0.0, 0.0]
        self.a_d = [0.0, 0.0, 0.0]
        self.sat_speed = self.sat_accel = self.sat_jerk = self.sat_rates = self.sat_thrust = False

    @property
    def thrust_cmd(self) -> float:
        """The dynamic-extension thrust T_cmd (N)."""
        return self.thrust

    def reset_law(self) -> None:
        self.dist.reset()

    def law(self, x: DesignInputs, dt: float) -> InnerCommand:
        m = self.mass
        r, v, w = x.r, x.v, x.w
        rr, vr, ar, jr = x.rr, x.vr, x.ar, x.jr
        mwb, mbw, g_z = x.mwb, x.mbw, x.g_z
        fx, fy, _ = x.f
        a0, a1, a2 = x.a
        t_cmd = self.thrust
        afb = self.accel_fb
        afb[0] = a0; afb[1] = a1; afb[2] = a2
        # ---- cascaded limited error controller (6.21 / 6.109)
        crv, cva, caj = self._crv, self._cva, self._caj
        vd0 = vr[0] + crv[0] * (rr[0] - r[0])
        vd1 = vr[1] + crv[1] * (rr[1] - r[1])
        vd2 = vr[2] + crv[2] * (rr[2] - r[2])
        sp = math.sqrt(vd0 * vd0 + vd1 * vd1 + vd2 * vd2)
        self.sat_speed = sp > self.speed_limit
        if self.sat_speed:
            k = self.speed_limit / sp          # sp > speed_limit > 0
            vd0 *= k; vd1 *= k; vd2 *= k
        ad0 = ar[0] + cva[0] * (vd0 - v[0])
        ad1 = ar[1] + cva[1] * (vd1 - v[1])
        ad2 = ar[2] + cva[2] * (vd2 - v[2])
        # limit a_d in the physical states (6.112 -> limits -> 6.113)
        (ad0, ad1, ad2), _, _, _, self.sat_accel = limit_accel((ad0, ad1, ad2), mbw, mwb, fx, fy, g_z, m, self.lim)
        jd0 = jr[0] + caj[0] * (ad0 - a0)
        jd1 = jr[1] + caj[1] * (ad1 - a1)
        jd2 = jr[2] + caj[2] * (ad2 - a2)
        jn = math.sqrt(jd0 * jd0 + jd1 * jd1 + jd2 * jd2)
        self.sat_jerk = jn > self.jerk_limit
        if self.sat_jerk:
            k = self.jerk_limit / jn           # jn > jerk_limit > 0
            jd0 *= k; jd1 *= k; jd2 *= k
        pc = self.pseudo_control
        pc[0] = jd0; pc[1] = jd1; pc[2] = jd2
        vdr = self.v_d; vdr[0] = vd0; vdr[1] = vd1; vdr[2] = vd2
        adr = self.a_d; adr[0] = ad0; adr[1] = ad1; adr[2] = ad2
        # ---- NDI inversion (6.20) with the dynamic-extension thrust (1/T guarded in jerk_to_rates_f)
        t_inv = t_cmd if t_cmd > self.t_min else self.t_min
        # the accelerometer's sample at the centre of gravity (designs.base), also where f_b is the observer's
        jx0, jx1, jx2 = self.dist.step(x.f_meas, self.acc.fd, self.acc.t_act, w, mwb, dt)
        jd0 -= jx0; jd1 -= jx1; jd2 -= jx2     # the model's jerk besides (6.19): invert the rest
        drag = self.drag
        if drag is not None:
            # drag rate j_D = M_WB (omega x f_D + f_D_dot), f_D_dot = -(D/m)(M_BW a_d - omega x v_B)
            w0, w1, w2, w3, w4, w5, w6, w7, w8 = mwb
            fd0, fd1, fd2 = self.acc.fd
            vb0 = w0 * v[0] + w3 * v[1] + w6 * v[2]
            vb1 = w1 * v[0] + w4 * v[1] + w7 * v[2]
            vb2 = w2 * v[0] + w5 * v[1] + w8 * v[2]
            wp, wq, wr = w
            ab0 = w0 * ad0 + w3 * ad1 + w6 * ad2 - (wq * vb2 - wr * vb1)
            ab1 = w1 * ad0 + w4 * ad1 + w7 * ad2 - (wr * vb0 - wp * vb2)
            ab2 = w2 * ad0 + w5 * ad1 + w8 * ad2 - (wp * vb1 - wq * vb0)
            jb0 = wq * fd2 - wr * fd1 - drag[0] * ab0
            jb1 = wr * fd0 - wp * fd2 - drag[1] * ab1
            jb2 = wp * fd1 - wq * fd0 - drag[2] * ab2
            jD = self.drag_jerk
            jD[0] = w0 * jb0 + w1 * jb1 + w2 * jb2
            jD[1] = w3 * jb0 + w4 * jb1 + w5 * jb2
            jD[2] = w6 * jb0 + w7 * jb1 + w8 * jb2
            p_d, q_d, tdot = jerk_to_rates_f(jd0 - jD[0], jd1 - jD[1], jd2 - jD[2], mbw, t_inv, m, self.t_min)
        else:
            p_d, q_d, tdot = jerk_to_rates_f(jd0, jd1, jd2, mbw, t_inv, m, self.t_min)
        rl = self.rate_limit
        sat_r = False
        if p_d > rl:
            p_d = rl; sat_r = True
        elif p_d < -rl:
            p_d = -rl; sat_r = True
        if q_d > rl:
            q_d = rl; sat_r = True
        elif q_d < -rl:
            q_d = -rl; sat_r = True
        self.sat_rates = sat_r
        tl = self.thrust_rate_limit
        if tdot > tl:
            tdot = tl
        elif tdot < -tl:
            tdot = -tl
        # ---- dynamic extension T_cmd = int T_dot dt, clamped with anti-windup
        t_new = t_cmd + tdot * dt
        self.sat_thrust = False
        if t_new > self.t_max:
            t_new = self.t_max; self.sat_thrust = True
        elif t_new < self.t_min:
            t_new = self.t_min; self.sat_thrust = True
        tdot_eff = (t_new - t_cmd) / dt        # dt > 0 (checked by the base)
        self.thrust = t_new
        # ---- heading (6.28 default)
        r_d, r_dot_ff = self.heading.step(x.yaw_r, x.yaw_rate_r, x.yaw_acc_r, x.q, w, dt, freeze=self.yaw_freeze)
        pdd = qdd = 0.0
        if self.snap_ff:
            sr = x.sr
            pdd, qdd, _ = snap_to_angacc_f(sr[0], sr[1], sr[2], mbw, t_inv, tdot_eff, p_d, q_d, r_d, m, self.t_min)
            lim_a = SNAP_FF_LIMIT
            pdd = lim_a if pdd > lim_a else -lim_a if pdd < -lim_a else pdd
            qdd = lim_a if qdd > lim_a else -lim_a if qdd < -lim_a else qdd
        return self.pack_rates(p_d, q_d, r_d, pdd, qdd, r_dot_ff, t_new, tdot_eff)

    def law_status(self) -> dict:
        return {"pseudo_control": np.array(self.pseudo_control), "accel_fb": np.array(self.accel_fb),
                "v_d": np.array(self.v_d), "a_d": np.array(self.a_d), "sat_speed": self.sat_speed,
                "sat_accel": self.sat_accel, "sat_jerk": self.sat_jerk, "sat_rates": self.sat_rates,
                "sat_thrust": self.sat_thrust, "drag_jerk": np.array(self.drag_jerk),
                "disturbance_jerk": np.array(self.dist.jerk), "disturbance_contact": self.dist.contact}
