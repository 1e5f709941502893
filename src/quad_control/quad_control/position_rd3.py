"""RD3 NDI position loop of design b2 (thesis §6.1.2, eqs. 6.15-6.21; §6.3.2.3; §8.1.2.2;
SPEC §4.4.2, §3.7, §6.5, §8 items 18, 31).

Jerk model (6.19) ``a_dot = M_WB (1/m) [[0,-T,0],[T,0,0],[0,0,-1]] [p, q, T_dot]`` and its
inversion (6.20) ``[p, q, T_dot]_d = [[0,1/T,0],[-1/T,0,0],[0,0,-1]] M_BW m v`` are
``quad_reference.flatness.jerk_to_rates`` (f3^-1, 6.114). The pseudo-control ``v`` (jerk)
comes from the linear RD3 error controller (6.21, notation of SPEC §8 item 18)
``v = j_r + K2 (a_r - a) + K1 (v_r - v) + K0 (r_r - r)``, implemented in the cascaded limited
form like (6.109) (algebraically identical when no limit is active):

* ``v_d = v_r + (K0/K1)(r_r - r)``, limited to ``|v_d| <= speed_limit``;
* ``a_d = a_r + (K1/K2)(v_d - v)``, limited through the nonlinear state conversion (§6.3.2.3):
  f2^-1 (6.112) to ``(g_x,d, g_y,d, T_d)``, ``T_d`` clipped to ``[T_min, T_max]`` on body z only
  and ``|g_xy,d| <= g sin(tilt_max)``, then back with f2 (6.113) (never a proportional scaling of
  ``a_d``, which would reduce thrust and attitude together);
* ``j_d = j_r + K2 (a_d - a)``, limited to ``|j_d| <= jerk_limit``, inverted with (6.20);
  ``p_d, q_d`` are limited to ``rate_limit`` (<= 300 deg/s, AT-16) and ``T_dot_d`` to
  ``thrust_rate_limit``.

Dynamic extension (§6.1.2, SPEC §4.4.2 [A]): ``T_cmd = int T_dot_d dt``, initialised at ``m g``,
clamped to ``[T_min, T_max]`` with anti-windup (the reported thrust rate is the one actually
integrated); ``max(T_cmd, T_min)`` is used in ``1/T``.

Acceleration feedback (§8.1.2.2, SPEC §6.5 / §8 item 31): ``a = M_WB f + g_W`` with the
accelerometer's specific force ``f_B`` through a 2nd-order low pass (20 rad/s, zeta 0.7 [A]);
``f_x, f_y`` saturated at 7 m/s^2 and scaled (``accel_xy_scale``; the thesis's optional 50 %);
``f_z`` from the filtered accelerometer (``fz_source = measured``, default), the
dynamic-extension model ``-T_cmd/m`` (``model``: no filter lag, but a thrust-model error or a
payload becomes a steady position error ``K2 d / K0``), or ``complementary``: the model through a
first-order motor lag plus the low-passed model error, ``-T_act/m + LPF(f_z + T_act/m)`` (the
filter lag is removed from the thrust channel, low-frequency thrust errors are still measured;
in the bench it lowers the 8 m/s figure-eight error by about a third). The same conditioned
``f_x, f_y`` and the measured ``g_z`` enter f2^-1 / f2.

The low pass re-discretises when ``dt`` changes; ``dt`` is quantised to 0.1 ms for it.

Heading: ``r_d`` from :class:`heading.HeadingController` (PI yaw rate by default).
Output: a :class:`quad_common.types.InnerCommand` in ``MODE_RATES`` (rates incl. ``r_d``,
``rates_dot`` feed-forward, thrust, thrust rate). The command object is owned by the
controller and updated in place on every step.

Optional snap feed-forward (``snap_feedforward``, off by default: the thesis's b2 rate loop has no
risky feed-forward, AT-16): ``rates_dot[0:2]`` from the reference snap through f4^-1 (6.116).

Known linear drag (``drag_compensation``, off by default): the translational model (4.50) with
``F_aero,B = -D v_B``, ``D = diag(vehicle.drag_linear)`` (ground velocity: the wind is unknown,
its share stays in the measured residual), i.e. a model specific force
``f_B = [0, 0, -T/m] + f_D``, ``f_D = -(D/m) M_BW v``. It enters both levels the RD3 loop inverts:

* acceleration level (f2^-1 / f2, 6.112/6.113, and the feedback ``a = M_WB f + g``): the filter
  gets the residual ``f_meas - f_D`` and ``f_D`` is added back unfiltered,
  ``f = f_D + LPF(f_meas - f_D)`` (the 20 rad/s low pass no longer delays the drag; the §8.1.2.2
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

from quad_common.filters import SecondOrderLowPass
from quad_common.params import ParamSpec, validate
from quad_common.rotations import G0, dcm_from_quat
from quad_reference.flatness import (accel_to_thrust_gravity_f, jerk_to_rates_f, snap_to_angacc_f,
                                          thrust_gravity_to_accel_f)
from quad_common.types import MODE_RATES, InnerCommand, NavState, RefState
from quad_common.vehicle import VehicleParams

from .gains import B2Gains, design_b2
from .heading import HeadingController

POSITION_SPECS = [
    ParamSpec("rate_limit_dps", 300.0, "limit on p_d, q_d (deg/s); well below the 400 deg/s gyro range (AT-16)", 10.0, 1000.0),
    ParamSpec("thrust_rate_limit", 200.0, "limit on T_dot_d (N/s)", 1.0, 1e4),
    ParamSpec("speed_limit", 10.0, "limit on |v_d| (m/s), thesis 10-15 m/s", 0.1, 50.0),
    ParamSpec("tilt_max_deg", 65.0, "limit on the commanded tilt: |g_xy,d| <= g sin(tilt_max)", 5.0, 89.0),
    ParamSpec("jerk_limit", 200.0, "limit on |j_d| (m/s^3)", 1.0, 1e4),
    ParamSpec("thrust_min", 0.0, "T_min (N); 0 = vehicle's", 0.0, 100.0),
    ParamSpec("thrust_max", 0.0, "T_max (N); 0 = vehicle's", 0.0, 800.0),
    ParamSpec("accel_feedback", True, "use the accelerometer in the acceleration feedback (else model only, f_xy = 0)"),
    ParamSpec("accel_lpf_omega", 20.0, "accelerometer 2nd-order low-pass natural frequency (rad/s), §8.1.2.2", 1.0, 1000.0),
    ParamSpec("accel_lpf_zeta", 0.7, "accelerometer low-pass damping [A]", 0.1, 2.0),
    ParamSpec("accel_xy_limit", 7.0, "saturation of the f_x, f_y feedback (m/s^2), §8.1.2.2", 0.0, 50.0),
    ParamSpec("accel_xy_scale", 1.0, "scaling of the f_x, f_y feedback (thesis option: 0.5)", 0.0, 1.0),
    ParamSpec("fz_source", "measured", "f_z in the acceleration feedback: filtered accelerometer, -T/m of the "
              "dynamic extension, or the model plus the low-passed model error (SPEC §8 item 31)",
              choices=("measured", "model", "complementary")),
    ParamSpec("snap_feedforward", False, "feed the reference snap forward as rates_dot (f4^-1, 6.116)"),
    ParamSpec("drag_compensation", False, "model the vehicle's linear body drag (vehicle.drag_linear) at the "
              "acceleration level and its rate in the jerk model (6.19) before the inversion (6.20)"),
]


class PositionControllerRD3:
    """Design b2 outer loop: RD3 NDI with dynamic extension -> MODE_RATES inner command."""

    def __init__(self, vehicle: VehicleParams, params: dict | None = None, gains: B2Gains | None = None,
                 heading: HeadingController | None = None, heading_params: dict | None = None):
        p = validate(POSITION_SPECS, params or {}, allow_unknown=True)
        self.vehicle = vehicle
        self.mass = float(vehicle.mass)
        self.gains = gains if gains is not None else design_b2({}, vehicle.tau_motor)
        g = self.gains
        self._crv, self._cva, self._caj = g.cascade_rv, g.cascade_va, g.cascade_aj
        self.heading = heading if heading is not None else HeadingController(
            heading_params, k_p=g.yaw_kp, k_i=g.yaw_ki, k_psi=g.heading_k_psi)
        self.rate_limit = math.radians(p["rate_limit_dps"])
        self.thrust_rate_limit = p["thrust_rate_limit"]
        self.speed_limit = p["speed_limit"]
        self.gxy_limit = G0 * math.sin(math.radians(p["tilt_max_deg"]))
        self.jerk_limit = p["jerk_limit"]
        self.t_min = float(p["thrust_min"] or vehicle.thrust_min)
        self.t_max = float(p["thrust_max"] or vehicle.thrust_max)
        if not self.t_min < self.t_max:
            raise ValueError(f"position_rd3: thrust_min {self.t_min} must be below thrust_max {self.t_max}")
        self.accel_feedback = p["accel_feedback"]
        self.xy_limit = p["accel_xy_limit"]
        self.xy_scale = p["accel_xy_scale"]
        self.fz_model = p["fz_source"] == "model"
        self.fz_comp = p["fz_source"] == "complementary"
        self._fbuf = np.zeros(3)
        self._t_act = self.vehicle.hover_thrust   # first-order motor-lag model of the thrust
        self._lag_dt = -1.0
        self._lag_a = 0.0
        self.snap_ff = p["snap_feedforward"]
        dl = [float(x) / self.mass for x in vehicle.drag_linear]
        self.drag = tuple(dl) if p["drag_compensation"] and any(dl) else None   # D/m (1/s) per body axis
        self.drag_jerk = [0.0, 0.0, 0.0]        # j_D of the last step (W)
        self._lpf_f0 = None                     # reset value, shifted by -f_D at the first step
        self.acc_lpf = SecondOrderLowPass(p["accel_lpf_omega"], p["accel_lpf_zeta"], 3)
        self.cmd = InnerCommand(mode=MODE_RATES, thrust=self._clamp_t(vehicle.hover_thrust))
        self.thrust_cmd = self.cmd.thrust
        self._initialised = False
        # reporting
        self.pseudo_control = [0.0, 0.0, 0.0]   # j_d (6.21)
        self.accel_fb = [0.0, 0.0, 0.0]         # a used in the feedback
        self.v_d = [0.0, 0.0, 0.0]
        self.a_d = [0.0, 0.0, 0.0]
        self.sat_speed = self.sat_accel = self.sat_jerk = self.sat_rates = self.sat_thrust = False
        self.rejected = 0
        self.yaw_freeze = False   # set by the caller when the allocation saturates yaw (anti-windup)

    def _clamp_t(self, t: float) -> float:
        return self.t_min if t < self.t_min else self.t_max if t > self.t_max else t

    def reset(self, f_b=None, thrust: float | None = None) -> None:
        """Re-initialise the dynamic extension (at ``m g`` unless given) and the accelerometer filter."""
        self.thrust_cmd = self._clamp_t(self.vehicle.hover_thrust if thrust is None else float(thrust))
        f0 = np.array([0.0, 0.0, -G0]) if f_b is None else np.array(f_b, dtype=float)
        self._t_act = self.thrust_cmd
        if self.fz_comp:
            f0[2] += self._t_act / self.mass
        self.acc_lpf.reset(f0)
        self._lpf_f0 = f0 if self.drag is not None else None   # the drag residual needs v: first step
        self.heading.reset()
        self._initialised = True

    def step(self, nav: NavState, ref: RefState, dt: float) -> InnerCommand:
        """One position-loop step -> the (in-place updated) MODE_RATES inner command.

        A non-finite navigation or reference input is rejected (``rejected`` counts it) and the
        previous command is returned with a zero thrust rate.
        """
        try:
            r = nav.r.tolist(); v = nav.v.tolist(); q = nav.q.tolist(); w = nav.omega.tolist()
            fb = nav.f_b.tolist()
            rr = ref.r.tolist(); vr = ref.v.tolist(); ar = ref.a.tolist(); jr = ref.j.tolist()
            yaw_r, yaw_rate_r, yaw_acc_r = float(ref.yaw), float(ref.yaw_rate), float(ref.yaw_acc)
        except AttributeError:
            r, v, q, w, fb = (list(map(float, x)) for x in (nav.r, nav.v, nav.q, nav.omega, nav.f_b))
            rr, vr, ar, jr = (list(map(float, x)) for x in (ref.r, ref.v, ref.a, ref.j))
            yaw_r, yaw_rate_r, yaw_acc_r = float(ref.yaw), float(ref.yaw_rate), float(ref.yaw_acc)
        vals = r + v + q + w + fb + rr + vr + ar + jr
        vals.append(yaw_r); vals.append(yaw_rate_r); vals.append(yaw_acc_r)
        if not all(map(math.isfinite, vals)) or not dt > 0.0 or not (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]) > 0.25:
            self.rejected += 1
            self.cmd.thrust_rate = 0.0
            return self.cmd
        if not self._initialised:
            self.reset(fb)
        m = self.mass
        g = G0
        mwb = dcm_from_quat(q).ravel().tolist()
        w0, w1, w2, w3, w4, w5, w6, w7, w8 = mwb
        mbw = (w0, w3, w6, w1, w4, w7, w2, w5, w8)
        g_z = g * w8
        t_cmd = self.thrust_cmd
        # ---- model drag specific force f_D = -(D/m) M_BW v (4.50 with linear drag)
        drag = self.drag
        if drag is not None:
            vb0 = w0 * v[0] + w3 * v[1] + w6 * v[2]
            vb1 = w1 * v[0] + w4 * v[1] + w7 * v[2]
            vb2 = w2 * v[0] + w5 * v[1] + w8 * v[2]
            fd0 = -drag[0] * vb0
            fd1 = -drag[1] * vb1
            fd2 = -drag[2] * vb2
            if self._lpf_f0 is not None:
                f0 = self._lpf_f0
                self.acc_lpf.reset((f0[0] - fd0, f0[1] - fd1, f0[2] - fd2))
                self._lpf_f0 = None
        else:
            fd0 = fd1 = fd2 = 0.0
        # ---- acceleration feedback (§8.1.2.2)
        if self.fz_comp:
            if dt != self._lag_dt:
                self._lag_dt = dt
                self._lag_a = 1.0 - math.exp(-dt / self.vehicle.tau_motor)
            self._t_act += self._lag_a * (t_cmd - self._t_act)
        if self.accel_feedback:
            if self.fz_comp or drag is not None:
                u = self._fbuf
                u[0] = fb[0] - fd0; u[1] = fb[1] - fd1; u[2] = fb[2] - fd2
                if self.fz_comp:
                    u[2] += self._t_act / m
            else:
                u = nav.f_b if isinstance(nav.f_b, np.ndarray) else np.array(fb)
            # the filter re-discretises (expm) whenever dt changes: quantise a jittering dt to 0.1 ms
            ff = self.acc_lpf.step(u, max(1e-4, round(dt * 1e4) * 1e-4)).tolist()
            lim = self.xy_limit
            fx = lim if ff[0] > lim else -lim if ff[0] < -lim else ff[0]
            fy = lim if ff[1] > lim else -lim if ff[1] < -lim else ff[1]
            fx = fd0 + fx * self.xy_scale
            fy = fd1 + fy * self.xy_scale
            if self.fz_comp:
                fz = -self._t_act / m + fd2 + ff[2]
            else:
                fz = -t_cmd / m + fd2 if self.fz_model else fd2 + ff[2]
        else:
            fx, fy = fd0, fd1
            fz = -t_cmd / m + fd2
        a0 = w0 * fx + w1 * fy + w2 * fz
        a1 = w3 * fx + w4 * fy + w5 * fz
        a2 = w6 * fx + w7 * fy + w8 * fz + g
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
            k = self.speed_limit / sp
            vd0 *= k; vd1 *= k; vd2 *= k
        ad0 = ar[0] + cva[0] * (vd0 - v[0])
        ad1 = ar[1] + cva[1] * (vd1 - v[1])
        ad2 = ar[2] + cva[2] * (vd2 - v[2])
        # limit a_d in the physical states (6.112 -> limits -> 6.113)
        gxd, gyd, t_d = accel_to_thrust_gravity_f(ad0, ad1, ad2, mbw, fx, fy, g_z, m)
        sat_a = False
        if t_d < self.t_min:
            t_d = self.t_min; sat_a = True
        elif t_d > self.t_max:
            t_d = self.t_max; sat_a = True
        gn = math.sqrt(gxd * gxd + gyd * gyd)
        if gn > self.gxy_limit:
            k = self.gxy_limit / gn
            gxd *= k; gyd *= k; sat_a = True
        if sat_a:
            ad0, ad1, ad2 = thrust_gravity_to_accel_f(gxd, gyd, t_d, fx, fy, g_z, mwb, m)
        self.sat_accel = sat_a
        jd0 = jr[0] + caj[0] * (ad0 - a0)
        jd1 = jr[1] + caj[1] * (ad1 - a1)
        jd2 = jr[2] + caj[2] * (ad2 - a2)
        jn = math.sqrt(jd0 * jd0 + jd1 * jd1 + jd2 * jd2)
        self.sat_jerk = jn > self.jerk_limit
        if self.sat_jerk:
            k = self.jerk_limit / jn
            jd0 *= k; jd1 *= k; jd2 *= k
        pc = self.pseudo_control
        pc[0] = jd0; pc[1] = jd1; pc[2] = jd2
        vdr = self.v_d; vdr[0] = vd0; vdr[1] = vd1; vdr[2] = vd2
        adr = self.a_d; adr[0] = ad0; adr[1] = ad1; adr[2] = ad2
        # ---- NDI inversion (6.20) with the dynamic-extension thrust
        t_inv = t_cmd if t_cmd > self.t_min else self.t_min
        if drag is not None:
            # drag rate j_D = M_WB (omega x f_D + f_D_dot), f_D_dot = -(D/m)(M_BW a_d - omega x v_B)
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
        tdot_eff = (t_new - t_cmd) / dt
        self.thrust_cmd = t_new
        # ---- heading (6.28 default)
        r_d, r_dot_ff = self.heading.step(yaw_r, yaw_rate_r, yaw_acc_r, q, w, dt, freeze=self.yaw_freeze)
        cmd = self.cmd
        cmd.mode = MODE_RATES
        rates = cmd.rates
        rates[0] = p_d; rates[1] = q_d; rates[2] = r_d
        rdot = cmd.rates_dot
        if self.snap_ff:
            try:
                sr = ref.s.tolist()
            except AttributeError:
                sr = [float(x) for x in ref.s]
            if all(map(math.isfinite, sr)):
                pdd, qdd, _ = snap_to_angacc_f(sr[0], sr[1], sr[2], mbw, t_inv, tdot_eff, p_d, q_d, r_d, m, self.t_min)
                lim_a = 200.0
                rdot[0] = lim_a if pdd > lim_a else -lim_a if pdd < -lim_a else pdd
                rdot[1] = lim_a if qdd > lim_a else -lim_a if qdd < -lim_a else qdd
            else:
                rdot[0] = rdot[1] = 0.0
        else:
            rdot[0] = rdot[1] = 0.0
        rdot[2] = r_dot_ff
        cmd.thrust = t_new
        cmd.thrust_rate = tdot_eff
        cmd.t = float(nav.t)
        return cmd

    def status(self) -> dict:
        return {"pseudo_control": np.array(self.pseudo_control), "accel_fb": np.array(self.accel_fb),
                "v_d": np.array(self.v_d), "a_d": np.array(self.a_d), "thrust": self.thrust_cmd,
                "sat_speed": self.sat_speed, "sat_accel": self.sat_accel, "sat_jerk": self.sat_jerk,
                "sat_rates": self.sat_rates, "sat_thrust": self.sat_thrust, "rejected": self.rejected,
                "drag_jerk": np.array(self.drag_jerk)}
