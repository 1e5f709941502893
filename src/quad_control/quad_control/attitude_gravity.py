"""Attitude control with the gravity-vector parameterisation, thesis §5.3.

The roll/pitch channel is the body gravity vector ``g_xy = [g_x, g_y]`` (4.44), whose
kinematics (5.10)/(5.16) are

    g_B_dot = g_B x omega:   g_x_dot = g_y r - g_z q,   g_y_dot = g_z p - g_x r,
    g_z_dot = g_x q - g_y p.

Three laws produce the desired angular acceleration ``omega_dot_d`` (the rate controller then
applies the inertial decoupling (5.7) and allocation (5.1)):

* :class:`GravityNDI` - design a, classical NDI (5.12)-(5.15). The ṙ term of (5.14) is
  ``[g_x, g_y] r_dot_d`` (docs/thesis.md E-14; the print has ``[g_y, -g_x]``).
* :class:`GravityNDIOriginal` - design c, NDI on the original model with the nonlinear
  reference (5.16)-(5.18) and the modification term ``g_z^-1 g_z_dot ([p,q]_r - [p,q])``
  (switch ``modification``; off = the variant of Fig. 5.5).
* :class:`GravityBackstepping` - design d, analytical Backstepping (5.19)-(5.20), error
  dynamics (5.22) with the state-dependent ``g_z^2`` added to the proportional gain.

Interpretations (docs/thesis.md E-15, E-35): in (5.17), (5.19), (5.20) the quantities without the
subscript r (``g_xy``, ``g_z``, ``g_z_dot``, ``r``) are the measured/estimated values; (5.19)
is the rate command ``[p, q]_d``; ``r_dot`` is approximated by the yaw law's ``r_dot_d``.

Reference model (5.8, damping sign corrected, docs/thesis.md E-04): the commanded ``g_xy`` passes a
second-order model ``omega0^2/(s^2 + 2 zeta omega0 s + omega0^2)`` giving ``g_r, g_r_dot,
g_r_ddot``. With ``rm_enable = False`` the command's own ``g_xy, g_xy_dot, g_xy_ddot`` are
used as the reference. Feedback gains are scaled with ``omega_fb`` (default = omega0, as in the
thesis: "decreased to 15, so as the feedback gains"): design a ``K_d = 2 zeta w, K_p = w^2``;
designs c/d ``K_2 = 2 zeta w, K_1 = w/(2 zeta)`` so that ``K_2 K_1 = w^2`` (thesis §5.3 [D]).

Yaw (decoupled, §5.3): the PI yaw-rate law (5.13) is split as in the b2 rate loop: the heading
block (``heading.HeadingController``, mode ``pi_rate``) sends ``cmd.yaw_rate = r_r + (k_I/k_p)
int(r_r - r)`` and the feed-forward ``cmd.rates_dot[2] = r_r_dot``; this law closes
``r_dot_d = r_r_dot + k_p (cmd.yaw_rate - r)``, together exactly (5.13). ``yaw_kp`` defaults to
the b2 rate-loop yaw bandwidth (``gains.GAINS_PARAMS`` ``rate_omega_z``).

Singularity: ``g_z`` is bounded below by ``gz_min_frac * g`` (thesis §6.2.1 [A]).
Inputs are validated: a non-finite command, attitude or rate raises ValueError before any
state is touched.
"""
from __future__ import annotations

import math

import numpy as np

from quad_common.filters import SecondOrderLowPass
from quad_common.finite_check import finite as _finite
from quad_common.params import ParamSpec, validate
from quad_common.rotations import G0
from quad_common.types import InnerCommand

from .gains import GAINS_PARAMS

ATTITUDE_GRAVITY_PARAMS = [
    ParamSpec("omega0", 16.0, "attitude reference-model natural frequency (rad/s), (5.8); "
              "16 = simulation maximum, 15 flight, 13 design d in flight [T]", 0.5, 100.0),
    ParamSpec("zeta", 1.0, "reference-model and feedback relative damping [T]", 0.3, 3.0),
    ParamSpec("omega_fb", 0.0, "feedback-gain design frequency (rad/s); 0 = same as omega0", 0.0, 100.0),
    ParamSpec("rm_enable", True, "filter the g_xy command through the 2nd-order reference model (5.8); "
              "False = use the command's g_xy, g_xy_dot, g_xy_ddot directly"),
    ParamSpec("modification", True, "design c: include the g_z^-1 g_z_dot ([p,q]_r - [p,q]) term (3.20)"),
    ParamSpec("gz_min_frac", 0.2, "lower bound of g_z as a fraction of g (singularity guard) [A]", 0.01, 0.9),
    ParamSpec("yaw_kp", 0.0, "yaw-rate proportional gain k_p of (5.13) (1/s); 0 = b2 rate-loop K_omega,z", 0.0, 200.0),
]


class _GravityAttitudeBase:
    """Shared part of designs a, c, d: reference model, measured g_B and its derivative, yaw."""

    design = "?"

    def __init__(self, params: dict | None = None):
        self.params = validate(ATTITUDE_GRAVITY_PARAMS, params or {})
        p = self.params
        self.zeta = p["zeta"]
        self.omega0 = p["omega0"]
        w = p["omega_fb"] if p["omega_fb"] > 0.0 else self.omega0
        self.omega_fb = w
        self.gz_min = p["gz_min_frac"] * G0
        self._rm = SecondOrderLowPass(self.omega0, self.zeta, dim=2)
        self.yaw_kp = p["yaw_kp"] if p["yaw_kp"] > 0.0 else _b2_default("rate_omega_z")
        self._w2 = self.omega0 * self.omega0
        self._2zw = 2.0 * self.zeta * self.omega0
        self._rm_started = False
        self.last_terms: dict = {}   # diagnostics of the last call (Fig. 5.5/5.6 style plots)

    # -- reference ------------------------------------------------------------------------------
    def reset(self, q=None, omega=None) -> None:
        """Start the reference model at the current attitude (or at the first call's attitude)."""
        if q is not None:
            g_b = _gravity(q)
            self._rm.reset([g_b[0], g_b[1]])
        else:
            self._rm.reset([0.0, 0.0])
        self._rm_started = q is not None

    def _reference(self, cmd: InnerCommand, gx: float, gy: float, dt: float):
        """Returns (gxr, gyr, gxr_d, gyr_d, gxr_dd, gyr_dd)."""
        if not self.params["rm_enable"]:
            return (float(cmd.g_xy[0]), float(cmd.g_xy[1]), float(cmd.g_xy_dot[0]),
                    float(cmd.g_xy_dot[1]), float(cmd.g_xy_ddot[0]), float(cmd.g_xy_ddot[1]))
        rm = self._rm
        if not self._rm_started:
            rm.reset([gx, gy])
            self._rm_started = True
        cx, cy = float(cmd.g_xy[0]), float(cmd.g_xy[1])
        yx, yy = float(rm.y[0]), float(rm.y[1])
        dx, dy = float(rm.ydot[0]), float(rm.ydot[1])
        ddx = self._w2 * (cx - yx) - self._2zw * dx
        ddy = self._w2 * (cy - yy) - self._2zw * dy
        rm.step(cmd.g_xy, dt)
        return yx, yy, dx, dy, ddx, ddy

    # -- main entry -----------------------------------------------------------------------------
    def angular_accel(self, cmd: InnerCommand, q, omega, dt: float) -> np.ndarray:
        """Desired angular acceleration [p_dot, q_dot, r_dot]_d (rad/s^2) for MODE_GRAVITY."""
        p, qq, r = float(omega[0]), float(omega[1]), float(omega[2])
        if not (_finite(p, qq, r, float(cmd.g_xy[0]), float(cmd.g_xy[1]), float(cmd.yaw_rate),
                        float(cmd.rates_dot[2]), dt)
                and all(math.isfinite(float(x)) for x in q)):
            raise ValueError("attitude law: non-finite command, attitude or rate")
        if not self.params["rm_enable"] and not (
                _finite(*(float(x) for x in cmd.g_xy_dot)) and _finite(*(float(x) for x in cmd.g_xy_ddot))):
            raise ValueError("attitude law: non-finite g_xy derivatives")
        gx, gy, gz = _gravity(q)
        gz = max(gz, self.gz_min)
        # (5.10): measured g_B derivative
        gx_d = gy * r - gz * qq
        gy_d = gz * p - gx * r
        gz_d = gx * qq - gy * p
        ref = self._reference(cmd, gx, gy, dt)
        r_dot_d = float(cmd.rates_dot[2]) + self.yaw_kp * (float(cmd.yaw_rate) - r)   # (5.13), see above
        pd, qd = self._law(ref, gx, gy, gz, gx_d, gy_d, gz_d, p, qq, r, r_dot_d)
        return np.array((pd, qd, r_dot_d))

    def _law(self, ref, gx, gy, gz, gx_d, gy_d, gz_d, p, q, r, r_dot):  # pragma: no cover
        raise NotImplementedError


def _b2_default(name: str) -> float:
    """Default of a b2 gain parameter (gains.GAINS_PARAMS), so that every design shares it."""
    return float(next(s.default for s in GAINS_PARAMS if s.name == name))


def _gravity(q):
    """g_B (4.44) as three floats."""
    q0, q1, q2, q3 = float(q[0]), float(q[1]), float(q[2]), float(q[3])
    return (2.0 * G0 * (q1 * q3 - q0 * q2), 2.0 * G0 * (q2 * q3 + q0 * q1),
            G0 * (q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3))


class GravityNDI(_GravityAttitudeBase):
    """Design a: classical NDI on g_xy, (5.14) with the PD pseudo-control (5.15)."""

    design = "a"

    def _law(self, ref, gx, gy, gz, gx_d, gy_d, gz_d, p, q, r, r_dot):
        gxr, gyr, gxr_d, gyr_d, gxr_dd, gyr_dd = ref
        w = self.omega_fb
        kd, kp = 2.0 * self.zeta * w, w * w
        vx = gxr_dd + kd * (gxr_d - gx_d) + kp * (gxr - gx)          # (5.15)
        vy = gyr_dd + kd * (gyr_d - gy_d) + kp * (gyr - gy)
        inv = 1.0 / gz
        pd = inv * (vy + gx * r_dot + r * gx_d - p * gz_d)            # (5.14), docs/thesis.md E-14
        qd = inv * (-vx + gy * r_dot + r * gy_d - q * gz_d)
        self.last_terms = {"v": (vx, vy)}
        return pd, qd


def rates_reference(gx, gy, gz, gz_d, r, r_dot, gx_d, gy_d, gxr_d, gyr_d, gxr_dd, gyr_dd):
    """Nonlinear reference of designs c/d: ([p, q]_r, [p_dot, q_dot]_r), (3.14)-(3.16) and (5.17).

    ``[p,q]_r = G1^-1 (g_xy,r_dot - f1)`` with ``f1 = [g_y, -g_x] r``, ``G1 = g_z [[0,-1],[1,0]]``;
    its time derivative (5.17). Measured ``g_xy, g_z, g_z_dot, r, r_dot`` (docs/thesis.md E-35).
    """
    inv = 1.0 / gz
    wx = gyr_d + gx * r                 # G1^-1 (x1r_dot - f1) = g_z^-1 [gyr_d + g_x r, -gxr_d + g_y r]
    wy = -gxr_d + gy * r
    pr, qr = inv * wx, inv * wy
    wx_d = gyr_dd + gx_d * r + gx * r_dot
    wy_d = -gxr_dd + gy_d * r + gy * r_dot
    pr_d = inv * wx_d - inv * inv * gz_d * wx                           # (5.17)
    qr_d = inv * wy_d - inv * inv * gz_d * wy
    return pr, qr, pr_d, qr_d


def rates_command(gx, gy, gz, r, gxr, gyr, gxr_d, gyr_d, k1):
    """(5.19): [p, q]_d = g_z^-1 ([g_x, g_y] r + [g_y,r_dot, -g_x,r_dot] + K1 [g_y,r - g_y, g_x - g_x,r])."""
    inv = 1.0 / gz
    return (inv * (gx * r + gyr_d + k1 * (gyr - gy)),
            inv * (gy * r - gxr_d + k1 * (gx - gxr)))


class _GravityCascadeBase(_GravityAttitudeBase):
    """Designs c and d: the rate reference (5.16)-(5.17) and the rate command of the outer loop with
    ``K1 = w / (2 zeta)``, ``K2 = 2 zeta w`` (``K2 K1 = w^2``), shared; each design adds its own law."""

    def gains(self):
        w = self.omega_fb
        return w / (2.0 * self.zeta), 2.0 * self.zeta * w      # K1, K2 (K2 K1 = w^2)

    def _cascade(self, ref, gx, gy, gz, gx_d, gy_d, gz_d, r, r_dot):
        """``(k1, k2, (pr, qr, pr_d, qr_d), (pcmd, qcmd))`` for the reference ``ref``."""
        gxr, gyr, gxr_d, gyr_d, gxr_dd, gyr_dd = ref
        k1, k2 = self.gains()
        rates_ref = rates_reference(gx, gy, gz, gz_d, r, r_dot, gx_d, gy_d, gxr_d, gyr_d, gxr_dd, gyr_dd)
        return k1, k2, rates_ref, rates_command(gx, gy, gz, r, gxr, gyr, gxr_d, gyr_d, k1)


class GravityNDIOriginal(_GravityCascadeBase):
    """Design c: NDI with the original model (3.20) applied to g_xy, error dynamics (5.18)."""

    design = "c"

    def _law(self, ref, gx, gy, gz, gx_d, gy_d, gz_d, p, q, r, r_dot):
        k1, k2, (pr, qr, pr_d, qr_d), (pcmd, qcmd) = self._cascade(ref, gx, gy, gz, gx_d, gy_d, gz_d, r, r_dot)
        pd = pr_d + k2 * (pcmd - p)
        qd = qr_d + k2 * (qcmd - q)
        mod = (0.0, 0.0)
        if self.params["modification"]:
            c = gz_d / gz
            mod = (c * (pr - p), c * (qr - q))
            pd += mod[0]
            qd += mod[1]
        self.last_terms = {"rates_cmd": (pcmd, qcmd), "rates_ref": (pr, qr), "modification": mod}
        return pd, qd


class GravityBackstepping(_GravityCascadeBase):
    """Design d: analytical Backstepping with the original model, (5.19)-(5.20).

    ``u = x2r_dot + K2 (x2des - x2) + G1^-1 K1 z1_dot - G1^-2 G1_dot K1 z1 + G1^T z1`` with
    ``z1 = g_xy,r - g_xy``; the last term adds ``g_z^2`` (0..96) to the proportional gain of the
    error dynamics (5.22).
    """

    design = "d"

    def _law(self, ref, gx, gy, gz, gx_d, gy_d, gz_d, p, q, r, r_dot):
        gxr, gyr, gxr_d, gyr_d = ref[0], ref[1], ref[2], ref[3]
        k1, k2, (pr, qr, pr_d, qr_d), (pcmd, qcmd) = self._cascade(ref, gx, gy, gz, gx_d, gy_d, gz_d, r, r_dot)
        inv = 1.0 / gz
        ey, ex = gyr - gy, gx - gxr                      # [z_y, -z_x]
        edy, edx = gyr_d - gy_d, gx_d - gxr_d
        c = gz - inv * inv * gz_d * k1                   # [g_z - g_z^-2 g_z_dot K1]
        bs = (inv * k1 * edy + c * ey, inv * k1 * edx + c * ex)
        pd = pr_d + k2 * (pcmd - p) + bs[0]              # (5.20)
        qd = qr_d + k2 * (qcmd - q) + bs[1]
        self.last_terms = {"rates_cmd": (pcmd, qcmd), "backstepping": bs}
        return pd, qd


GRAVITY_DESIGNS = {"a": GravityNDI, "c": GravityNDIOriginal, "d": GravityBackstepping}


def make_gravity_attitude_law(design: str = "a", params: dict | None = None):
    """Gravity-vector attitude law by design letter ('a', 'c', 'c0' = c without modification, 'd')."""
    params = dict(params or {})
    if design == "c0":
        params["modification"] = False
        design = "c"
    try:
        cls = GRAVITY_DESIGNS[design]
    except KeyError:
        raise ValueError(f"unknown gravity-vector attitude design {design!r}; known: a, c, c0, d") from None
    return cls(params)
