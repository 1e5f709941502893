"""Shared Backstepping machinery of designs g1, g2 and h (thesis §6.2): the gains A1..A4 and their
relation to the RD3 gains (:func:`expand_gains`, :func:`backstepping_gains`), the first-order command
filter (6.64)/(6.95), and :class:`RD3Backstepping`, the RD3-model chain that g2 and h share (inversion
G3^-1 = flatness f3^-1 (6.20), dynamic extension, command filter, rate level (6.96)).
"""
from __future__ import annotations

import math

import numpy as np

from quad_common.filters import FirstOrderLowPass
from quad_common.params import ParamSpec
from quad_common.types import MODE_ANG_ACCEL, InnerCommand
from quad_reference.flatness import jerk_to_rates_f

from ..gains import B2Gains
from .base import COMMON_PARAMS, DesignInputs, PositionDesign

SQRT2 = math.sqrt(2.0)

BACKSTEPPING_PARAMS = COMMON_PARAMS + [
    ParamSpec("a1", [0.0, 0.0, 0.0], "Backstepping gain A1 (x, y, z) (1/s); 0 = derived from the b2 gains", 0.0, 100.0),
    ParamSpec("a2", [0.0, 0.0, 0.0], "Backstepping gain A2 (x, y, z) (1/s); 0 = derived from the b2 gains", 0.0, 100.0),
    ParamSpec("a3", [0.0, 0.0, 0.0], "Backstepping gain A3 (x, y, z) (1/s); 0 = derived from the b2 gains", 0.0, 100.0),
    ParamSpec("a4", [0.0, 0.0, 0.0], "rate-level gain A4 (p, q, r) (1/s); 0 = b2 rate loop K_omega", 0.0, 500.0),
    ParamSpec("filter_omega", [0.0, 0.0, 0.0], "command-filter bandwidth 1/T_f (p, q, r) (rad/s), (6.64)/(6.95); "
              "0 = b2 rate reference filter K_f", 0.0, 1000.0),
    ParamSpec("backstepping_term", True, "include the Backstepping cross term [G3^T z3; 0] (off = cascaded form)"),
]


def expand_gains(a1: float, a2: float, a3: float):
    """(K_a, K_v, K_r) of the RD3 form from the Backstepping gains (verified by expansion of the g2 law)."""
    return a1 + a2 + a3, a1 * a2 + a1 * a3 + a2 * a3 + 2.0, a1 * a2 * a3 + a1 + a3


def backstepping_gains(k0: float, k1: float, k2: float):
    """Positive ``(A1, A2, A3)`` with ``expand_gains(A1, A2, A3) == (k2, k1, k0)``.

    For a triple pole ``(s + w)^3`` (``k2 = 3w, k1 = 3w^2, k0 = w^3``) the solution is
    ``(w - sqrt 2, w, w + sqrt 2)``, positive for ``w > sqrt 2``. Otherwise it is solved numerically.
    Raises ValueError if no positive solution exists (use explicit ``a1..a3`` then).
    """
    w = k2 / 3.0
    if abs(k1 - 3.0 * w * w) < 1e-9 * max(1.0, k1) and abs(k0 - w ** 3) < 1e-9 * max(1.0, k0) and w > SQRT2:
        return w - SQRT2, w, w + SQRT2
    from scipy.optimize import least_squares
    target = np.array([k2, k1, k0])

    def res(x):
        return (np.array(expand_gains(*x)) - target) / target

    best = None
    rng = np.random.default_rng(0)
    for _ in range(32):
        x0 = rng.uniform(0.05, max(k2, 0.2), 3)
        sol = least_squares(res, x0, bounds=(1e-6, np.inf), xtol=1e-14, ftol=1e-14)
        if best is None or sol.cost < best.cost:
            best = sol
        if best.cost < 1e-24:
            break
    if best.cost > 1e-16:
        raise ValueError(f"no positive Backstepping gains reproduce K2={k2}, K1={k1}, K0={k0} "
                         f"(closest {best.x}); give a1..a3 explicitly")
    return tuple(float(x) for x in best.x)


class BacksteppingGains:
    """Per-axis A1..A4 and the command-filter bandwidth, from parameters or the b2 gains."""

    def __init__(self, p: dict, g: B2Gains):
        def axis(name, i, default):
            v = p[name][i]
            return v if v > 0.0 else default
        a = []
        for i in range(3):
            d = backstepping_gains(g.K0[i], g.K1[i], g.K2[i]) if not all(p[n][i] > 0 for n in ("a1", "a2", "a3")) \
                else (0.0, 0.0, 0.0)
            a.append((axis("a1", i, d[0]), axis("a2", i, d[1]), axis("a3", i, d[2])))
        self.A1 = tuple(x[0] for x in a)
        self.A2 = tuple(x[1] for x in a)
        self.A3 = tuple(x[2] for x in a)
        self.A4 = tuple(axis("a4", i, float(g.K_omega[i])) for i in range(3))
        self.filter_omega = tuple(axis("filter_omega", i, float(g.K_f[i])) for i in range(3))
        ka, kv, kr = zip(*(expand_gains(self.A1[i], self.A2[i], self.A3[i]) for i in range(3)))
        self.Ka, self.Kv, self.Kr = ka, kv, kr


class CommandFilter:
    """First-order command filter (6.64)/(6.95): ``alpha_f = alpha/(T_f s + 1)`` and ``alpha_f_dot``."""

    def __init__(self, omega, dim: int = 3):
        self.lpf = [FirstOrderLowPass(float(w), 1) for w in omega]
        self.x = [0.0] * dim
        self.x_dot = [0.0] * dim
        self._started = False

    def reset(self, x0=None) -> None:
        self._started = x0 is not None
        for i, f in enumerate(self.lpf):
            v = 0.0 if x0 is None else float(x0[i])
            f.reset([v])
            self.x[i] = v
            self.x_dot[i] = 0.0

    def step(self, u, dt: float):
        if not self._started:
            self.reset(u)
        for i, f in enumerate(self.lpf):
            old = self.x[i]
            new = float(f.step(u[i], dt)[0])
            self.x[i] = new
            self.x_dot[i] = (new - old) / dt       # mean derivative over the step (exact discretisation)
        return self.x, self.x_dot


class RD3Backstepping(PositionDesign):
    """Shared machinery of g2 and h: RD3 inversion, dynamic extension, command filter, rate level.

    A design implements :meth:`pseudo_control` (and optionally :meth:`post_filter`)."""

    MODE = MODE_ANG_ACCEL
    PARAMS = BACKSTEPPING_PARAMS

    def setup(self, p: dict) -> None:
        self.bs = BacksteppingGains(p, self.gains)
        self.bs_term_on = p["backstepping_term"]
        self.filter = CommandFilter(self.bs.filter_omega)
        self.bs_term = [0.0, 0.0, 0.0]
        self.pseudo_control_value = [0.0, 0.0, 0.0]
        self.alpha3 = [0.0, 0.0, 0.0]
        self.accel_fb = [0.0, 0.0, 0.0]
        self.sat_rates = self.sat_thrust = False
        self.reset_extra()

    def reset_law(self) -> None:
        self.filter.reset()
        self.reset_extra()

    def reset_extra(self) -> None:
        """State of the design's own law (h: compensators)."""

    def pseudo_control(self, z1, z1d, z1dd, rr, vr, ar, jr, r, v, a, dt):
        """Jerk-level pseudo-control G3 alpha3 and z3 (3 + 3 floats)."""
        raise NotImplementedError

    def post_filter(self, mwb, T, alpha3_raw, alpha3_f, z3, dt):
        """Hook after the filter (h: compensators); returns the z3 used in the cross term."""
        return z3

    def law(self, x: DesignInputs, dt: float) -> InnerCommand:
        m, lim, bs = self.mass, self.lim, self.bs
        r, v, w, rr, vr, ar, jr = x.r, x.v, x.w, x.rr, x.vr, x.ar, x.jr
        mwb, mbw = x.mwb, x.mbw
        T = self.thrust
        a = x.a
        self.accel_fb = list(a)
        z1 = [rr[i] - r[i] for i in range(3)]
        z1d = [vr[i] - v[i] for i in range(3)]
        z1dd = [ar[i] - a[i] for i in range(3)]
        vj, z3 = self.pseudo_control(z1, z1d, z1dd, rr, vr, ar, jr, r, v, a, dt)
        self.pseudo_control_value = list(vj)
        p_d, q_d, td_d = jerk_to_rates_f(vj[0], vj[1], vj[2], mbw, T, m, lim.t_min)     # alpha3 = G3^-1 (.)
        raw = (p_d, q_d)
        p_c, q_c = lim.clamp_rate(p_d), lim.clamp_rate(q_d)
        self.sat_rates = p_c != p_d or q_c != q_d
        tl = lim.thrust_rate
        td_c = tl if td_d > tl else -tl if td_d < -tl else td_d
        # ---- dynamic extension (u1 = T_dot_d)
        T_new = T + td_c * dt
        self.sat_thrust = not (lim.t_min <= T_new <= lim.t_max)
        T_new = lim.clamp_t(T_new)
        td_eff = (T_new - T) / dt
        self.thrust = T_new
        # ---- heading and command filter on alpha3_hat = [p_d, q_d, r_d]
        r_d, _ = self.heading.step(x.yaw_r, x.yaw_rate_r, x.yaw_acc_r, x.q, w, dt)
        a3 = (p_c, q_c, r_d)
        self.alpha3 = list(a3)
        a3f, a3f_dot = self.filter.step(a3, dt)
        z3u = self.post_filter(mwb, T, raw, a3f, z3, dt)
        # ---- Backstepping cross term [G3^T(1:2,:) z3; 0] = (T/m) [(M_BW z3)_y, -(M_BW z3)_x, 0]
        if self.bs_term_on:
            b0, b1, b2, b3, b4, b5 = mbw[:6]
            zx = b0 * z3u[0] + b1 * z3u[1] + b2 * z3u[2]
            zy = b3 * z3u[0] + b4 * z3u[1] + b5 * z3u[2]
            tm = (T if T > lim.t_min else lim.t_min) / m
            bst = (tm * zy, -tm * zx, 0.0)
        else:
            bst = (0.0, 0.0, 0.0)
        self.bs_term = list(bst)
        A4 = bs.A4
        acc = [a3f_dot[i] + bst[i] + A4[i] * (a3f[i] - w[i]) for i in range(3)]   # (6.96), z4_hat = alpha3_f - omega
        return self.pack_ang_accel(acc, a3f, T_new, td_eff)

    def law_status(self) -> dict:
        return {"bs_term": np.array(self.bs_term), "pseudo_control": np.array(self.pseudo_control_value),
                "alpha3": np.array(self.alpha3), "accel_fb": np.array(self.accel_fb),
                "sat_rates": self.sat_rates, "sat_thrust": self.sat_thrust}
