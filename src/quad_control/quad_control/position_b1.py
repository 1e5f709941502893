"""Design b1: RD2 position loop + RD2 attitude loop, thesis §6.1.1 (SPEC §4.4.1).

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
  ``T_d = m sqrt(a_x^2 + a_y^2 + (a_z - g)^2)``, ``Theta_d = atan2(-a_x, -(a_z - g))`` (SPEC [A] form of
  6.9), ``Phi_d = asin(m a_y / T_d)``; drag and disturbances are ignored (no accelerometer).
  Output MODE_ATTITUDE: ``q_d`` (Z-Y-X from ``Phi_d, Theta_d, Psi_ref``) and thrust for the Euler
  attitude law (:mod:`attitude_euler`).

Heading: ``r_d`` from :class:`heading.HeadingController` (b1g); the Euler design carries the
heading in ``q_d`` (its attitude loop controls Psi by RD2, §5.2).
"""
from __future__ import annotations

import math

import numpy as np

from quad_common.params import ParamSpec, validate
from quad_common.rotations import G0, dcm_from_quat, quat_from_euler
from quad_common.types import MODE_ATTITUDE, MODE_GRAVITY, InnerCommand, NavState, RefState
from quad_common.vehicle import VehicleParams

from .designs import (COMMON_SPECS, AccelConditioner, LimitSet, b2_bandwidth, limit_accel, pos_omega_spec,
                      read_inputs, reset_args, transpose9)
from .gains import B2Gains, design_b2
from .heading import HeadingController

POSITION_B1_SPECS = COMMON_SPECS + [
    pos_omega_spec("xy", "RD2"),
    pos_omega_spec("z", "RD2"),
    ParamSpec("zeta", 1.0, "relative damping of the RD2 error dynamics (K_d = 2 zeta w, K_p = w^2)", 0.3, 3.0),
]


class _PositionB1Base:
    mode = MODE_GRAVITY

    def __init__(self, vehicle: VehicleParams, params: dict | None = None, gains: B2Gains | None = None,
                 heading: HeadingController | None = None, heading_params: dict | None = None):
        p = self.params = validate(POSITION_B1_SPECS, params or {}, allow_unknown=True)
        self.vehicle = vehicle
        self.mass = float(vehicle.mass)
        g = self.gains = gains if gains is not None else design_b2({}, vehicle.tau_motor)
        wxy = p["omega_xy"] or b2_bandwidth(g, 0)
        wz = p["omega_z"] or b2_bandwidth(g, 2)
        z = p["zeta"]
        self.kd = (2 * z * wxy, 2 * z * wxy, 2 * z * wz)
        self.kp = (wxy * wxy, wxy * wxy, wz * wz)
        self.c_rv = tuple(kp / kd for kp, kd in zip(self.kp, self.kd))
        self.lim = LimitSet(p, vehicle)
        self.acc = AccelConditioner(p)
        self.heading = heading if heading is not None else HeadingController(
            heading_params, k_p=g.yaw_kp, k_i=g.yaw_ki, k_psi=g.heading_k_psi)
        self.cmd = InnerCommand(mode=self.mode, thrust=self.lim.clamp_t(vehicle.hover_thrust))
        self.a_des = [0.0, 0.0, 0.0]
        self.sat_speed = self.sat_accel = False
        self.rejected = 0
        self._initialised = False

    def reset(self, f_b=None, thrust: float | None = None) -> None:
        f_b, thrust = reset_args(f_b, thrust)
        self.acc.reset(f_b)
        self.heading.reset()
        self.cmd.thrust = self.lim.clamp_t(self.vehicle.hover_thrust if thrust is None else float(thrust))
        self._initialised = True

    def update(self, ref: RefState, nav: NavState, dt: float) -> InnerCommand:
        return self.step(nav, ref, dt)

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

    def status(self) -> dict:
        return {"a_des": np.array(self.a_des), "thrust": self.cmd.thrust, "sat_speed": self.sat_speed,
                "sat_accel": self.sat_accel, "rejected": self.rejected, "accel_f": np.array(self.acc.f)}


class PositionB1Gravity(_PositionB1Base):
    """b1 with the gravity-vector interface (6.11)-(6.14) -> MODE_GRAVITY."""

    mode = MODE_GRAVITY

    def step(self, nav: NavState, ref: RefState, dt: float) -> InnerCommand:
        vals = read_inputs(nav, ref)
        if vals is None or not dt > 0.0:
            self.rejected += 1
            return self.cmd
        r, v, q, w, fb, rr, vr, ar, jr, sr, (yaw_r, yaw_rate_r, yaw_acc_r) = vals
        if not self._initialised:
            self.reset(nav.f_b)
        m = self.mass
        mwb = tuple(dcm_from_quat(q).ravel().tolist())
        mbw = transpose9(mwb)
        g_z = G0 * mwb[8]
        fx, fy, _ = self.acc.step(nav.f_b, self.cmd.thrust, m, dt)
        a_des = self._outer(r, v, rr, vr, ar)
        a_des, gxd, gyd, t_d, self.sat_accel = limit_accel(a_des, mbw, mwb, fx, fy, g_z, m, self.lim)   # (6.14)
        self.a_des = list(a_des)
        r_d, r_dot_ff = self.heading.step(yaw_r, yaw_rate_r, yaw_acc_r, q, w, dt)
        cmd = self.cmd
        cmd.mode = MODE_GRAVITY
        cmd.g_xy[0] = gxd; cmd.g_xy[1] = gyd
        cmd.g_xy_dot[:] = 0.0
        cmd.g_xy_ddot[:] = 0.0
        cmd.thrust = t_d
        cmd.thrust_rate = 0.0
        cmd.yaw_rate = r_d
        cmd.rates[:] = 0.0
        cmd.rates[2] = r_d
        cmd.rates_dot[:] = 0.0
        cmd.rates_dot[2] = r_dot_ff
        cmd.t = float(nav.t)
        return cmd


class PositionB1Euler(_PositionB1Base):
    """b1 with the Euler-angle interface (6.6)-(6.10) -> MODE_ATTITUDE."""

    mode = MODE_ATTITUDE

    def step(self, nav: NavState, ref: RefState, dt: float) -> InnerCommand:
        vals = read_inputs(nav, ref)
        if vals is None or not dt > 0.0:
            self.rejected += 1
            return self.cmd
        r, v, q, w, fb, rr, vr, ar, jr, sr, (yaw_r, yaw_rate_r, yaw_acc_r) = vals
        if not self._initialised:
            self.reset(nav.f_b)
        m, lim = self.mass, self.lim
        a_des = self._outer(r, v, rr, vr, ar)
        self.a_des = list(a_des)
        q0, q1, q2, q3 = q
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
        if az_g > -1e-3:                           # no upward thrust demanded: keep level, minimum thrust
            az_g = -1e-3; sat = True
        if h > tan_max * (-az_g):
            k = tan_max * (-az_g) / h
            ax *= k; ay *= k; sat = True
        t_d = m * math.sqrt(ax * ax + ay * ay + az_g * az_g)                 # (6.8)
        theta_d = math.atan2(-ax, -az_g)                                     # (6.9), SPEC [A]
        phi_d = math.asin(max(-1.0, min(1.0, m * ay / t_d)))                 # (6.10)
        t_c = lim.clamp_t(t_d)
        self.sat_accel = sat or t_c != t_d
        cmd = self.cmd
        cmd.mode = MODE_ATTITUDE
        cmd.q[:] = quat_from_euler(phi_d, theta_d, yaw_r)
        cmd.thrust = t_c
        cmd.thrust_rate = 0.0
        cmd.yaw_rate = yaw_rate_r
        cmd.rates[:] = 0.0
        cmd.rates_dot[:] = 0.0
        cmd.t = float(nav.t)
        return cmd
