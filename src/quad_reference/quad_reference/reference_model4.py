"""Fourth-order position reference model with linear and nonlinear limits (thesis §6.3.2, eqs. 6.106-6.118, Fig. 6.13-6.14).

Structure (Figs. 6.11, 6.13, 6.14): an *unlimited* chain of four integrators per W axis
(snap -> jerk -> acceleration -> velocity -> position) driven by a cascaded reference
controller whose desired states are limited (6.104/6.105)::

    v_d = k0/k1 (r_c - r_r) + v_c      -> linear limit (per axis) + speed limit |v| (norm)
    a_d = k1/k2 (v_d - v_r) + a_c      -> linear limit + f2 block (thrust, tilt via g_xy)   (6.112/6.113)
    j_d = k2/k3 (a_d - a_r)            -> linear limit + f3 block (p, q rate, Tdot)         (6.114/6.115)
    s   = k3    (j_d - j_r)            -> linear limit + f4 block (pdot, qdot, Tddot)       (6.116/6.117)

with all four poles at -omega (6.106/6.107): k3 = 4w, k2/k3 = 3w/2, k1/k2 = 2w/3, k0/k1 = w/4, so
the small-signal response is r_r = w^4 / (s + w)^4 r_c. Every limit block converts the linear
command to the physical state, saturates it and converts back; no integrator is ever clipped,
and the snap is held over a step and integrated exactly (polynomial), so r, v, a, j are the
exact integrals of the output snap (the outputs are consistent derivatives of each other).

Inside the model all plant quantities come from the reference states (thesis §6.3.2.3):
``T = m |a_r - g_W|``, ``f_x = f_y = 0``, ``M_WB,r`` from a_r and the reference heading
(corrected 6.118), p, q, Tdot from f3^-1 of j_r, r (body yaw rate) from the heading rate via the
Euler kinematics (4.42): ``r = (Psi' cos^2 Theta - M_WB[2,1] q) / M_WB[2,2]``.

Engineering additions (``strict_limits``, default on; off = the thesis's cascade verbatim):
square-root braking of the proportional levels for large errors and limiting of the predicted
settled states (see :mod:`limited_cascade`). Without them the cascade overshoots its
intermediate limits by 1-5 % in the Fig. 6.12 case and limit-cycles for omega >~ 10 rad/s.
Both reduce exactly to the thesis's law for small signals.

Heading: 2nd-order consistent model (Fig. 6.8 form, wrap-around, rate limit, yaw-acceleration
limit from the yaw moment), :class:`~quad_reference.low_order.SecondOrderReference`.

Pseudo-control hedging (§2.2.3, optional): :meth:`ReferenceModel4.hedge` takes the reaction
deficit ``v_h`` (commanded minus achievable pseudo-control: acceleration, jerk or snap); it is
subtracted from the reference controller's command at that derivative level (2.38/2.39) for
``pch_timeout`` seconds, so the reference slows down while the real vehicle saturates. It
enters before the limit blocks, so limits and state consistency are preserved. [A]: the thesis
gives PCH for the 2nd-order model only; entering the 4th-order cascade at the pseudo-control's
level (rather than clipping a state) is our interpretation.
"""
from __future__ import annotations

import math

from quad_common.params import ParamError, ParamSpec, validate
from quad_common.filters import sat
from quad_common.rotations import G0
from quad_reference.flatness import (
    accel_to_thrust_gravity_f, angacc_to_snap_f, attitude_from_reference_accel_f, jerk_to_rates_f,
    rates_to_jerk_f, snap_to_angacc_f, thrust_gravity_to_accel_f)
from quad_common.types import RefState
from quad_common.vehicle import VehicleParams

from .limited_cascade import predict_settled, sqrt_gain
from .low_order import SecondOrderReference

MAX_STEP = 1.0      # longest step integrated at once (s)

REFERENCE_PARAMS = [
    ParamSpec("omega", 3.0, "position reference model: all four poles at -omega (rad/s), eqs. 6.106-6.107 [A: thesis gives no value]", 0.05, 10.0),
    ParamSpec("strict_limits", True, "square-root braking + predicted-state limiting so no limit is exceeded (engineering addition); false = thesis cascade verbatim"),
    ParamSpec("braking_fraction", 0.5, "fraction of the next level's limit used by the square-root braking law", 0.05, 1.0),
    ParamSpec("nonlinear_limits", True, "f2..f4 limit blocks (thrust, tilt, rates, angular accelerations), thesis Fig. 6.14"),
    ParamSpec("v_max_xy", 5.0, "linear limit on the desired velocity, x and y axes of W (m/s)", 0.05, 50.0),
    ParamSpec("v_max_z", 2.0, "linear limit on the desired velocity, z axis of W (m/s)", 0.05, 50.0),
    ParamSpec("a_max_xy", 6.0, "linear limit on the desired acceleration, x/y (m/s^2)", 0.05, 100.0),
    ParamSpec("a_max_z", 4.0, "linear limit on the desired acceleration, z (m/s^2)", 0.05, 100.0),
    ParamSpec("j_max_xy", 40.0, "linear limit on the desired jerk, x/y (m/s^3)", 0.1, 1e4),
    ParamSpec("j_max_z", 30.0, "linear limit on the desired jerk, z (m/s^3)", 0.1, 1e4),
    ParamSpec("s_max_xy", 300.0, "linear limit on the snap, x/y (m/s^4)", 0.1, 1e5),
    ParamSpec("s_max_z", 200.0, "linear limit on the snap, z (m/s^4)", 0.1, 1e5),
    ParamSpec("speed_max", 0.0, "limit on |v_d| (m/s); 0 = vehicle.max_speed (thesis: 10-15 m/s)", 0.0, 50.0),
    ParamSpec("thrust_margin", 0.1, "fraction of (T_max - T_min) kept free at each end for the feedback (f2 block)", 0.0, 0.45),
    ParamSpec("tilt_max_deg", 35.0, "tilt limit via |g_xy| <= g sin(tilt_max) (f2 block) (deg)", 1.0, 80.0),
    ParamSpec("rate_max_dps", 300.0, "p, q limit (f3 block), capped at vehicle.gyro_range_dps (deg/s) (at most 300 deg/s: below the 400 deg/s gyro range)", 1.0, 2000.0),
    ParamSpec("moment_max_xy", 0.6, "roll/pitch moment authority for the pdot, qdot limit (N m) [T ~0.6]", 0.001, 50.0),
    ParamSpec("moment_max_z", 0.1, "yaw moment authority for the yaw-acceleration limit (N m) [T ~0.1]", 0.0001, 10.0),
    ParamSpec("angacc_fraction", 0.5, "fraction of the angular-acceleration authority the reference may use", 0.01, 1.0),
    ParamSpec("thrust_rate_max", 50.0, "Tdot limit (f3 block) (N/s) [A]", 0.1, 1e4),
    ParamSpec("thrust_acc_max", 1500.0, "Tddot limit (f4 block) (N/s^2) [A]", 1.0, 1e6),
    ParamSpec("yaw_omega", 2.0, "heading reference natural frequency (rad/s) [A]", 0.05, 20.0),
    ParamSpec("yaw_zeta", 1.0, "heading reference damping", 0.3, 3.0),
    ParamSpec("yaw_rate_max_dps", 90.0, "heading reference rate limit (deg/s) [A]", 1.0, 1000.0),
    ParamSpec("pch_enabled", False, "pseudo-control hedging (thesis §2.2.3): hedge() slows the reference"),
    ParamSpec("pch_gain", 1.0, "scale of the hedge signal", 0.0, 2.0),
    ParamSpec("pch_order", 3, "derivative level of the hedge signal: 2 accel (RD2), 3 jerk (RD3, b2), 4 snap (RD4)", 2, 4),
    ParamSpec("pch_timeout", 0.1, "a hedge signal older than this is dropped (s)", 0.001, 10.0),
    ParamSpec("capture_min", [-100.0, -100.0, -60.0], "capture volume lower corner, NED (m); goals outside are rejected", -1e5, 1e5),
    ParamSpec("capture_max", [100.0, 100.0, 1.0], "capture volume upper corner, NED (m)", -1e5, 1e5),
    ParamSpec("rate_hz", 500.0, "nominal step rate of the reference model (Hz)", 1.0, 10000.0),
    ParamSpec("max_substep", 0.01, "steps with a larger dt are subdivided (s)", 1e-4, 0.1),
]


class ReferenceModel4:
    """4th-order position + 2nd-order heading reference model (see module docstring).

    ``params``: dict validated against :data:`REFERENCE_PARAMS` (None: defaults).
    ``vehicle``: :class:`~quad_common.vehicle.VehicleParams` (mass, inertia, thrust range, gyro range, max speed).
    """

    def __init__(self, params: dict | None = None, vehicle: VehicleParams | None = None):
        self.vehicle = vehicle = vehicle if vehicle is not None else VehicleParams()
        p = validate(REFERENCE_PARAMS, params or {})
        self.params = p
        cmin, cmax = p["capture_min"], p["capture_max"]
        if any(lo >= hi for lo, hi in zip(cmin, cmax)):
            raise ParamError("reference: capture_min must be below capture_max on every axis")
        self._cmin, self._cmax = tuple(cmin), tuple(cmax)
        w = p["omega"]
        self.k3 = 4.0 * w
        self.k23 = 1.5 * w
        self.k12 = 2.0 * w / 3.0
        self.k01 = 0.25 * w
        self.strict = p["strict_limits"]
        self.nonlinear = p["nonlinear_limits"]
        m = self.mass = float(vehicle.mass)
        g = G0
        # ---- linear limits (per W axis) -------------------------------------------------
        self.v_lim = (p["v_max_xy"], p["v_max_xy"], p["v_max_z"])
        self.a_lim = (p["a_max_xy"], p["a_max_xy"], p["a_max_z"])
        self.j_lim = (p["j_max_xy"], p["j_max_xy"], p["j_max_z"])
        self.s_lim = (p["s_max_xy"], p["s_max_xy"], p["s_max_z"])
        self.speed_max = p["speed_max"] if p["speed_max"] > 0.0 else float(vehicle.max_speed)
        # ---- nonlinear limits (f2..f4) --------------------------------------------------
        span = vehicle.thrust_max - vehicle.thrust_min
        self.thrust_lo = vehicle.thrust_min + p["thrust_margin"] * span
        self.thrust_hi = vehicle.thrust_max - p["thrust_margin"] * span
        if not self.thrust_lo < m * g < self.thrust_hi:
            raise ParamError(f"reference: hover thrust {m * g:.2f} N outside the usable thrust range "
                             f"[{self.thrust_lo:.2f}, {self.thrust_hi:.2f}] N (vehicle thrust limits / thrust_margin)")
        self.tilt_max = math.radians(p["tilt_max_deg"])
        self.gxy_max = g * math.sin(self.tilt_max)
        self.rate_max = math.radians(min(p["rate_max_dps"], vehicle.gyro_range_dps))
        ixx, iyy, izz = (float(x) for x in vehicle.inertia)
        f = p["angacc_fraction"]
        self.pdot_max = f * p["moment_max_xy"] / ixx
        self.qdot_max = f * p["moment_max_xy"] / iyy
        self.yaw_acc_max = f * p["moment_max_z"] / izz
        self.tdot_max = p["thrust_rate_max"]
        self.tddot_max = p["thrust_acc_max"]
        # effective per-axis limits for braking and prediction (hover linearisation of f2..f4)
        if self.nonlinear:
            a_nl = (g * math.tan(self.tilt_max),) * 2 + (min(self.thrust_hi / m - g, g - self.thrust_lo / m),)
            j_nl = (self.rate_max * g,) * 2 + (self.tdot_max / m,)
            s_nl = (min(self.pdot_max, self.qdot_max) * g,) * 2 + (self.tddot_max / m,)
        else:
            a_nl = j_nl = s_nl = (math.inf,) * 3
        self._a_eff = tuple(min(x, y) for x, y in zip(self.a_lim, a_nl))
        self._j_eff = tuple(min(x, y) for x, y in zip(self.j_lim, j_nl))
        self._s_eff = tuple(min(x, y) for x, y in zip(self.s_lim, s_nl))
        bf = p["braking_fraction"]
        v_eff = tuple(min(x, self.speed_max) for x in self.v_lim)
        self._ab = tuple(bf * min(a, math.sqrt(j * v)) for a, j, v in zip(self._a_eff, self._j_eff, v_eff))
        self._jb = tuple(bf * min(j, math.sqrt(s * a)) for j, s, a in zip(self._j_eff, self._s_eff, self._a_eff))
        self._sb = tuple(bf * s for s in self._s_eff)
        # ---- heading --------------------------------------------------------------------
        self.heading = SecondOrderReference(p["yaw_omega"], p["yaw_zeta"], math.radians(p["yaw_rate_max_dps"]),
                                            self.yaw_acc_max, wrap=True, braking=True,
                                            braking_fraction=bf)
        # ---- PCH ------------------------------------------------------------------------
        self.pch_enabled = p["pch_enabled"]
        self.pch_gain = p["pch_gain"]
        self.pch_order = p["pch_order"]
        self.pch_timeout = p["pch_timeout"]
        self.max_substep = p["max_substep"]
        self.out = RefState()
        self.reset([0.0, 0.0, 0.0])

    # ------------------------------------------------------------------------------------
    @property
    def limits(self) -> dict:
        """Effective limits, in the form :func:`quad_reference.trajectories.check_limits` takes."""
        return {
            "v_max": list(self.v_lim), "a_max": list(self.a_lim), "j_max": list(self.j_lim), "s_max": list(self.s_lim),
            "speed_max": self.speed_max, "thrust_min": self.thrust_lo, "thrust_max": self.thrust_hi,
            "tilt_max": self.tilt_max, "rate_max": self.rate_max, "angacc_max": [self.pdot_max, self.qdot_max],
            "thrust_rate_max": self.tdot_max, "thrust_acc_max": self.tddot_max,
            "capture_min": list(self._cmin), "capture_max": list(self._cmax), "mass": self.mass,
            "nonlinear": self.nonlinear,
        }

    def validate_goal(self, r) -> tuple:
        """Return r as a float 3-tuple, or raise ValueError if it is not finite or outside the capture volume."""
        try:
            x, y, z = (float(c) for c in r)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"reference goal must be 3 numbers, got {r!r}") from exc
        for name, c, lo, hi in zip("xyz", (x, y, z), self._cmin, self._cmax):
            if not math.isfinite(c):
                raise ValueError(f"reference goal {name} = {c!r} is not finite")
            if c < lo or c > hi:
                raise ValueError(f"reference goal {name} = {c:.3f} m (NED) is outside the capture volume "
                                 f"[{lo:.3f}, {hi:.3f}] m (parameters capture_min / capture_max)")
        return x, y, z

    @staticmethod
    def _vec3(name, v):
        if v is None:
            return (0.0, 0.0, 0.0)
        try:
            x, y, z = (float(c) for c in v)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"reference {name} must be 3 numbers, got {v!r}") from exc
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
            raise ValueError(f"reference {name} must be finite, got {v!r}")
        return x, y, z

    def reset(self, r, v=None, a=None, j=None, yaw: float = 0.0, yaw_rate: float = 0.0, t: float = 0.0) -> RefState:
        """Engage from the current (estimated) state without a jump; the goal becomes ``r`` (hold).

        ``v``, ``a``, ``j`` default to zero (``v=0`` etc.); the states are taken as given (not
        validated against the capture volume) so the output starts exactly at the vehicle.
        """
        self._r = list(self._vec3("r", r))
        self._v = list(self._vec3("v", v))
        self._a = list(self._vec3("a", a))
        self._j = list(self._vec3("j", j))
        self._s = [0.0, 0.0, 0.0]
        self._s_fresh = False
        self._rc = tuple(self._r)
        self._vc = (0.0, 0.0, 0.0)
        self._ac = (0.0, 0.0, 0.0)
        self._jc = (0.0, 0.0, 0.0)
        self._sc = (0.0, 0.0, 0.0)
        self._ff_feasible = True
        self._vh = (0.0, 0.0, 0.0)
        self._vh_age = math.inf
        self.hedge_rejected = 0
        yaw = float(yaw)
        yaw_rate = float(yaw_rate)
        if not (math.isfinite(yaw) and math.isfinite(yaw_rate)):
            raise ValueError("reference reset: yaw and yaw_rate must be finite")
        self.heading.reset(yaw, yaw_rate)
        self.t = float(t)
        self._update_snap()
        self._write_out()
        return self.out

    def set_goal(self, r_c, yaw_c: float | None = None) -> None:
        """Position (and optional heading) command; clears the trajectory feed-forward. Raises ValueError if rejected."""
        rc = self.validate_goal(r_c)
        if yaw_c is not None and not math.isfinite(float(yaw_c)):
            raise ValueError(f"reference yaw goal must be finite, got {yaw_c!r}")
        self._rc = rc
        self._vc = self._ac = self._jc = self._sc = (0.0, 0.0, 0.0)
        self._ff_feasible = True
        if yaw_c is not None:
            self.heading.set_command(float(yaw_c), 0.0)
        self._update_snap()

    def set_trajectory_sample(self, r_c, v_c=None, a_c=None, yaw_c=None, yaw_rate_c=None, j_c=None,
                              s_c=None) -> None:
        """Trajectory command with feed-forward (Fig. 6.13): ``v_d += v_c``, ``a_d += a_c``.

        ``j_c`` and ``s_c`` (optional, not in the thesis) are fed forward at the jerk and snap levels the
        same way (``j_d += j_c``, ``s += s_c``, before the limit blocks): with all four the model follows a
        trajectory whose derivatives are consistent without lag; without them it lags a curving trajectory
        (the jerk of a 3 m/s figure-eight is several m/s^3). A sample outside the limits
        (:meth:`_within_limits`) is fed as v_c and a_c only and limited as a whole (``strict_limits``).
        Raises ValueError (state unchanged) for a position outside the capture volume or a non-finite value.
        """
        rc = self.validate_goal(r_c)
        vc = self._vec3("v_c", v_c)
        ac = self._vec3("a_c", a_c)
        jc = self._vec3("j_c", j_c)
        sc = self._vec3("s_c", s_c)
        yr = 0.0 if yaw_rate_c is None else float(yaw_rate_c)
        if yaw_c is not None and not (math.isfinite(float(yaw_c)) and math.isfinite(yr)):
            raise ValueError("reference yaw command must be finite")
        self._ff_feasible = self._within_limits(vc, ac, jc, sc)
        if not self._ff_feasible:       # an infeasible sample: v_c and a_c only (Fig. 6.13), limited as a whole
            jc = sc = (0.0, 0.0, 0.0)
        self._rc, self._vc, self._ac, self._jc, self._sc = rc, vc, ac, jc, sc
        if yaw_c is not None:
            self.heading.set_command(float(yaw_c), yr)
        self._update_snap()

    def _within_limits(self, vc, ac, jc, sc) -> bool:
        """The feed-forward sample is inside the linear limits (per axis, and the speed limit) and the
        hover-linearised nonlinear ones (``_a_eff``, ``_j_eff``, ``_s_eff``)."""
        for i in range(3):
            if (abs(vc[i]) > self.v_lim[i] or abs(ac[i]) > self._a_eff[i] or abs(jc[i]) > self._j_eff[i]
                    or abs(sc[i]) > self._s_eff[i]):
                return False
        return vc[0] * vc[0] + vc[1] * vc[1] + vc[2] * vc[2] <= self.speed_max * self.speed_max

    def hedge(self, v_h, order: int | None = None) -> bool:
        """PCH reaction deficit v_h (W, 3-vector) at derivative level ``order`` (default pch_order).

        Returns False (and counts ``hedge_rejected``) if PCH is disabled, v_h is not finite or the
        order is not the configured one.
        """
        order = self.pch_order if order is None else int(order)
        try:
            x, y, z = (float(c) for c in v_h)
        except (TypeError, ValueError):
            self.hedge_rejected += 1
            return False
        if not self.pch_enabled or order != self.pch_order or not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
            self.hedge_rejected += 1
            return False
        k = self.pch_gain
        self._vh = (k * x, k * y, k * z)
        self._vh_age = 0.0
        self._update_snap()
        return True

    # ------------------------------------------------------------------------------------
    def _limit_accel(self, ax, ay, az, m_wb, m_bw, t_r):
        """Linear box then f2 block: convert, limit T and |g_xy|, convert back (6.112/6.113)."""
        al = self.a_lim
        ax = sat(ax, -al[0], al[0]); ay = sat(ay, -al[1], al[1]); az = sat(az, -al[2], al[2])
        if not self.nonlinear:
            return ax, ay, az
        g_z = G0 * m_wb[8]
        gx, gy, td = accel_to_thrust_gravity_f(ax, ay, az, m_bw, 0.0, 0.0, g_z, self.mass)
        changed = False
        if td > self.thrust_hi:
            td = self.thrust_hi; changed = True
        elif td < self.thrust_lo:
            td = self.thrust_lo; changed = True
        n2 = gx * gx + gy * gy
        gm = self.gxy_max
        if n2 > gm * gm:
            sc = gm / math.sqrt(n2)
            gx *= sc; gy *= sc; changed = True
        if not changed:
            return ax, ay, az
        return thrust_gravity_to_accel_f(gx, gy, td, 0.0, 0.0, g_z, m_wb, self.mass)

    def step(self, dt: float) -> RefState:
        """Advance by dt (s) and return the reused :class:`RefState` (r, v, a, j, s, yaw...).

        ``dt <= 0`` holds the state (the output unchanged); a ``dt`` above ``MAX_STEP`` advances by
        ``MAX_STEP`` (a gap is not integrated in one go); a non-finite ``dt`` raises ValueError."""
        if not math.isfinite(dt):
            raise ValueError(f"ReferenceModel4.step: dt must be finite, got {dt!r}")
        if not dt > 0.0:
            return self.out
        if dt > MAX_STEP:
            dt = MAX_STEP
        n = 1
        if dt > self.max_substep:
            n = int(math.ceil(dt / self.max_substep))
            dt = dt / n
        for _ in range(n):
            self._step(dt)
        self._update_snap()
        self._write_out()
        return self.out

    def _snap(self) -> tuple:
        """The snap the cascade commands at the current state and commands (levels 1-4 with their limit
        blocks): the snap held over the next step, reported as the state's own (``out.s``)."""
        m = self.mass
        r, v, a, j = self._r, self._v, self._a, self._j
        k3, k23, k12, k01 = self.k3, self.k23, self.k12, self.k01
        strict = self.strict
        nonlin = self.nonlinear
        # -- reference plant quantities (all from the reference states, §6.3.2.3) --------------
        hd = self.heading
        if nonlin:
            ax0, ay0, az0 = a
            mw = attitude_from_reference_accel_f(ax0, ay0, az0, hd.x)
            mb = (mw[0], mw[3], mw[6], mw[1], mw[4], mw[7], mw[2], mw[5], mw[8])
            fz = az0 - G0
            t_r = m * math.sqrt(ax0 * ax0 + ay0 * ay0 + fz * fz)
            p_r, q_r, td_r = jerk_to_rates_f(j[0], j[1], j[2], mb, t_r, m)
            m22 = mw[8] if mw[8] > 0.1 else 0.1
            r_r = (hd.xdot * (1.0 - mw[6] * mw[6]) - mw[7] * q_r) / m22
        # -- PCH signal ---------------------------------------------------------------------
        vh = self._vh
        hord = self.pch_order if self._vh_age <= self.pch_timeout else 0
        # -- level 1: position -> v_d ---------------------------------------------------------
        rc, vc = self._rc, self._vc
        vl = self.v_lim
        vd = [0.0, 0.0, 0.0]
        for i in range(3):
            e = rc[i] - r[i]
            u = sqrt_gain(e, k01, self._ab[i]) if strict else k01 * e
            vd[i] = sat(u + vc[i], -vl[i], vl[i])
        n2 = vd[0] * vd[0] + vd[1] * vd[1] + vd[2] * vd[2]
        sm = self.speed_max
        if n2 > sm * sm:
            sc = sm / math.sqrt(n2)
            vd[0] *= sc; vd[1] *= sc; vd[2] *= sc
        # -- level 2: v_d -> a_d -------------------------------------------------------------
        ac = self._ac
        ad = [0.0, 0.0, 0.0]
        for i in range(3):
            e = vd[i] - v[i]
            u = sqrt_gain(e, k12, self._jb[i]) if strict else k12 * e
            ad[i] = u + ac[i]
        if hord == 2:
            ad[0] -= vh[0]; ad[1] -= vh[1]; ad[2] -= vh[2]
        if strict:
            # limit the predicted settled velocity (lead on the velocity limit). A trajectory sample within
            # the limits: the lead is on the feedback part only (its a_c is its own acceleration, which its
            # v_c inside the limits already holds: counting it again clips a feasible trajectory); else on
            # the whole command, so an infeasible trajectory is held inside the limits as a goal is
            ff2 = ac if self._ff_feasible else (0.0, 0.0, 0.0)
            ap = [0.0, 0.0, 0.0]
            vt = [0.0, 0.0, 0.0]
            vp = [0.0, 0.0, 0.0]
            for i in range(3):
                ap[i], vp[i] = predict_settled(v[i], a[i], j[i], k3, k23, self._j_eff[i], self._s_eff[i])
                vt[i] = sat(vp[i] + (ad[i] - ff2[i]) / k12, -vl[i], vl[i])
            n2 = vt[0] * vt[0] + vt[1] * vt[1] + vt[2] * vt[2]
            if n2 > sm * sm:
                sc = sm / math.sqrt(n2)
                vt[0] *= sc; vt[1] *= sc; vt[2] *= sc
            for i in range(3):
                ad[i] = k12 * (vt[i] - vp[i]) + ff2[i]
        if nonlin:
            ad = self._limit_accel(ad[0], ad[1], ad[2], mw, mb, t_r)
        else:
            al = self.a_lim
            ad = (sat(ad[0], -al[0], al[0]), sat(ad[1], -al[1], al[1]), sat(ad[2], -al[2], al[2]))
        # -- level 3: a_d -> j_d ---------------------------------------------------------------
        jc = self._jc
        jd = [0.0, 0.0, 0.0]
        for i in range(3):
            e = ad[i] - a[i]
            u = sqrt_gain(e, k23, self._sb[i]) if strict else k23 * e
            jd[i] = u + jc[i]
        if hord == 3:
            jd[0] -= vh[0]; jd[1] -= vh[1]; jd[2] -= vh[2]
        if strict:
            # limit the predicted settled acceleration (same box + f2 block); a feasible sample's jerk
            # feed-forward j_c is not led against (as a_c above)
            ff3 = jc if self._ff_feasible else (0.0, 0.0, 0.0)
            u0, u1, u2 = jd[0] - ff3[0], jd[1] - ff3[1], jd[2] - ff3[2]
            if nonlin:
                at = self._limit_accel(ap[0] + u0 / k23, ap[1] + u1 / k23, ap[2] + u2 / k23, mw, mb, t_r)
            else:
                al = self.a_lim
                at = (sat(ap[0] + u0 / k23, -al[0], al[0]), sat(ap[1] + u1 / k23, -al[1], al[1]),
                      sat(ap[2] + u2 / k23, -al[2], al[2]))
            jd[0] = k23 * (at[0] - ap[0]) + ff3[0]
            jd[1] = k23 * (at[1] - ap[1]) + ff3[1]
            jd[2] = k23 * (at[2] - ap[2]) + ff3[2]
        jl = self.j_lim
        jx = sat(jd[0], -jl[0], jl[0]); jy = sat(jd[1], -jl[1], jl[1]); jz = sat(jd[2], -jl[2], jl[2])
        if nonlin:   # f3 block: p, q, Tdot limits (6.114/6.115)
            pd, qd, tdd = jerk_to_rates_f(jx, jy, jz, mb, t_r, m)
            rm, tm = self.rate_max, self.tdot_max
            if pd > rm or pd < -rm or qd > rm or qd < -rm or tdd > tm or tdd < -tm:
                jx, jy, jz = rates_to_jerk_f(sat(pd, -rm, rm), sat(qd, -rm, rm), sat(tdd, -tm, tm), mw, t_r, m)
        # -- level 4: snap ---------------------------------------------------------------------
        sc = self._sc
        sx = k3 * (jx - j[0]) + sc[0]; sy = k3 * (jy - j[1]) + sc[1]; sz = k3 * (jz - j[2]) + sc[2]
        if hord == 4:
            sx -= vh[0]; sy -= vh[1]; sz -= vh[2]
        sl = self.s_lim
        sx = sat(sx, -sl[0], sl[0]); sy = sat(sy, -sl[1], sl[1]); sz = sat(sz, -sl[2], sl[2])
        if nonlin:   # f4 block: pdot, qdot, Tddot limits (6.116/6.117)
            pa, qa, ta = snap_to_angacc_f(sx, sy, sz, mb, t_r, td_r, p_r, q_r, r_r, m)
            pm, qm, tm = self.pdot_max, self.qdot_max, self.tddot_max
            if pa > pm or pa < -pm or qa > qm or qa < -qm or ta > tm or ta < -tm:
                sx, sy, sz = angacc_to_snap_f(sat(pa, -pm, pm), sat(qa, -qm, qm), sat(ta, -tm, tm), mw, t_r, td_r,
                                              p_r, q_r, r_r, m)
        return sx, sy, sz

    def _step(self, dt: float) -> None:
        """Hold the snap commanded at the step's start over ``dt`` and integrate it exactly."""
        sx, sy, sz = self._s if self._s_fresh else self._snap()
        self._s_fresh = False
        if self._vh_age <= self.pch_timeout:
            self._vh_age += dt
        r, v, a, j = self._r, self._v, self._a, self._j
        # -- exact integration of the held snap (states stay consistent) ---------------------
        h2 = dt * dt * 0.5
        h3 = h2 * dt / 3.0
        h4 = h3 * dt * 0.25
        for i, si in ((0, sx), (1, sy), (2, sz)):
            ji, ai, vi = j[i], a[i], v[i]
            r[i] += vi * dt + ai * h2 + ji * h3 + si * h4
            v[i] = vi + ai * dt + ji * h2 + si * h3
            a[i] = ai + ji * dt + si * h2
            j[i] = ji + si * dt
        self.heading.step(dt)
        self.t += dt

    def _update_snap(self) -> None:
        """Report the snap of the current state and commands (the one the next step holds, so ``out.s`` is
        ``(j_next - j) / dt`` like every other derivative of the chain, not the snap of the step before);
        kept for that step. A new command (goal, trajectory sample, hedge) refreshes it; ``out.s`` is
        written here, the other outputs by :meth:`_write_out`."""
        s, o = self._s, self.out
        s[:] = self._snap()
        o.s[0] = s[0]; o.s[1] = s[1]; o.s[2] = s[2]
        self._s_fresh = True

    def _write_out(self) -> None:
        o = self.out
        r, v, a, j = self._r, self._v, self._a, self._j
        o.r[0] = r[0]; o.r[1] = r[1]; o.r[2] = r[2]
        o.v[0] = v[0]; o.v[1] = v[1]; o.v[2] = v[2]
        o.a[0] = a[0]; o.a[1] = a[1]; o.a[2] = a[2]
        o.j[0] = j[0]; o.j[1] = j[1]; o.j[2] = j[2]
        hd = self.heading
        o.yaw = hd.x
        o.yaw_rate = hd.xdot
        o.yaw_acc = hd.xddot       # the heading's acceleration of the step made (SecondOrderReference.accel: of now)
        o.t = self.t

    # ------------------------------------------------------------------------------------
    def nonlinear_state(self) -> dict:
        """Physical reference states from the current linear ones (thesis §6.3.2.3, last paragraph).

        Returns M_WB (9-tuple, row-major), thrust T, thrust rate Tdot, body rates (p, q, r),
        gravity vector components (g_x, g_y, g_z), angular accelerations (pdot, qdot) and Tddot
        implied by the last snap.
        """
        m = self.mass
        ax, ay, az = self._a
        hd = self.heading
        mw = attitude_from_reference_accel_f(ax, ay, az, hd.x)
        mb = (mw[0], mw[3], mw[6], mw[1], mw[4], mw[7], mw[2], mw[5], mw[8])
        t_r = m * math.sqrt(ax * ax + ay * ay + (az - G0) ** 2)
        p_r, q_r, td_r = jerk_to_rates_f(*self._j, mb, t_r, m)
        m22 = mw[8] if mw[8] > 0.1 else 0.1
        r_r = (hd.xdot * (1.0 - mw[6] * mw[6]) - mw[7] * q_r) / m22
        pa, qa, ta = snap_to_angacc_f(*self._s, mb, t_r, td_r, p_r, q_r, r_r, m)
        return {"M_WB": mw, "thrust": t_r, "thrust_rate": td_r, "rates": (p_r, q_r, r_r),
                "g_B": (G0 * mw[6], G0 * mw[7], G0 * mw[8]), "ang_accel": (pa, qa), "thrust_acc": ta}
