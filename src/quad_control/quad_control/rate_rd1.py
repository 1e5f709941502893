"""RD1 NDI rate loop with L1 augmentation and allocation (thesis §6.1.2 eqs. 6.22-6.24, §7.2,
§5.1; thesis eq. (5.7), ch. 7).

Per step (1 kHz capable, Python floats only):

* ``MODE_RATES`` (design b2): rate reference filter (6.22) ``omega_f_dot = K_f (omega_d - omega_f)``
  and the law (6.23) ``omega_dot_b = omega_f_dot + K_omega (omega_f - omega) + omega_dot_ff``.
  (6.23) prints ``K_omega (omega_d - omega)``; only the filtered form ``omega_f - omega`` reduces
  to (6.24) ``omega_dot_b = K_omega (omega_d - omega)`` for ``K_f = K_omega`` as the thesis states,
  so that reading is implemented. ``omega_dot_ff`` is the command's ``rates_dot`` feed-forward
  (zero from the b2 position loop unless it is enabled there). ``omega_d`` is limited to
  ``rate_limit`` (p, q, default 300 deg/s, thesis §6.1.2 / R-16) and ``yaw_rate_limit``.
* ``MODE_ANG_ACCEL``: ``omega_dot_b`` = the command's ``ang_accel`` (designs a, g1, g2, h).
* ``MODE_GRAVITY`` / ``MODE_ATTITUDE``: ``omega_dot_b = attitude_law.angular_accel(cmd, q, omega, dt)``
  (chapter 5 laws, another module); a clear ``ValueError`` if no attitude law was given.

Then the L1 term (7.2) ``omega_dot_d = omega_dot_b + omega_dot_a``, the inertial decoupling (5.7)
``M_d = I omega_dot_d + omega x I omega`` (inertia of the controller model; CG offset not
modelled: it is an inversion error for the L1 element), and allocation (5.1)-(5.4). The L1
predictor is then propagated with the achieved angular acceleration
``I^-1 (M_achieved - omega x I omega)`` (see l1_rate.py).

Thrust between position-loop updates: the command's ``thrust`` is extrapolated with its
``thrust_rate`` (dynamic-extension derivative) for up to ``thrust_extrapolation_max`` seconds.

Robustness: a non-finite gyro sample or command is rejected (counted in ``rejected``) and the
last good output is held; the output rotor speeds are always finite and in [0, 1].
"""
from __future__ import annotations

import math

import numpy as np

from quad_common.finite_check import seq_finite
from quad_common.params import ParamSpec, validate
from quad_common.types import (MODE_ANG_ACCEL, MODE_ATTITUDE, MODE_GRAVITY, MODE_RATES,
                               AllocationResult, InnerCommand)
from quad_common.vehicle import VehicleParams

from .allocation import ControlAllocator
from .gains import B2Gains, design_b2
from .l1_rate import L1RateAugmentation

RATE_PARAMS = [
    ParamSpec("rate_limit_dps", 300.0, "limit on the commanded p, q (deg/s); gyro range is 400 deg/s (R-16)", 10.0, 2000.0),
    ParamSpec("yaw_rate_limit_dps", 200.0, "limit on the commanded r (deg/s)", 5.0, 2000.0),
    ParamSpec("ang_accel_limit", [400.0, 400.0, 50.0], "limit on the baseline omega_dot_b per axis (rad/s^2)", 1.0, 1e5),
    ParamSpec("thrust_extrapolation_max", 0.02, "max time the thrust is extrapolated with thrust_rate (s)", 0.0, 0.5),
    ParamSpec("use_feedforward", True, "add the command's rates_dot feed-forward in MODE_RATES"),
]


class RateController:
    """Design b2 inner loop: RD1 NDI rate control + L1 + allocation.

    ``gains`` default to :func:`gains.design_b2` with default parameters; ``attitude_law`` is an
    object with ``angular_accel(cmd, q, omega, dt) -> array(3)`` for MODE_GRAVITY / MODE_ATTITUDE.
    """

    def __init__(self, vehicle: VehicleParams, params: dict | None = None, gains: B2Gains | None = None,
                 l1: L1RateAugmentation | None = None, allocator: ControlAllocator | None = None,
                 attitude_law=None, l1_params: dict | None = None, allocation_params: dict | None = None):
        p = validate(RATE_PARAMS, params or {}, allow_unknown=True)
        self.vehicle = vehicle
        self.gains = gains if gains is not None else design_b2({}, vehicle.tau_motor)
        self.allocator = allocator if allocator is not None else ControlAllocator(vehicle, allocation_params)
        if l1 is None:
            # the gains own K_sp and C(s)'s bandwidth (checked with the rate loop's margins): they win
            lp = {**(l1_params or {}), "ksp": list(self.gains.l1_ksp), "omega_c": self.gains.l1_omega_c}
            l1 = L1RateAugmentation(lp, vehicle.tau_motor)
        self.l1 = l1
        self.attitude_law = attitude_law
        self.rate_limit = math.radians(p["rate_limit_dps"])
        self.yaw_rate_limit = math.radians(p["yaw_rate_limit_dps"])
        self.ang_accel_limit = tuple(p["ang_accel_limit"])
        self.thrust_extrap_max = p["thrust_extrapolation_max"]
        self.use_ff = p["use_feedforward"]
        I = vehicle.inertia
        self._I = (float(I[0]), float(I[1]), float(I[2]))
        self._Kw = tuple(float(k) for k in self.gains.K_omega)
        self._Kf = tuple(float(k) for k in self.gains.K_f)
        self._kf_dt = -1.0
        self._af = (0.0, 0.0, 0.0)
        self.cmd = InnerCommand(thrust=vehicle.hover_thrust)
        self._cmd_age = 0.0
        self.omega_f = [0.0, 0.0, 0.0]
        self._filter_init = False
        self._last_mode = MODE_RATES
        self.omega_dot_b = [0.0, 0.0, 0.0]   # baseline (6.23)
        self.omega_dot_d = [0.0, 0.0, 0.0]   # sent to (5.7)
        self.moments = [0.0, 0.0, 0.0]
        self.thrust = float(vehicle.hover_thrust)
        self.sat_rates = False
        self.rejected = 0
        self._have_output = False
        self.result: AllocationResult = self.allocator.result

    # ------------------------------------------------------------------ inputs
    def set_command(self, cmd: InnerCommand) -> bool:
        """Accept a new inner-loop command; a command with non-finite fields is rejected (False)."""
        vals = (cmd.thrust, cmd.thrust_rate)
        if cmd.mode == MODE_RATES:
            arrs = (cmd.rates, cmd.rates_dot)
        elif cmd.mode == MODE_ANG_ACCEL:
            arrs = (cmd.ang_accel,)
        elif cmd.mode == MODE_GRAVITY:
            arrs = (cmd.g_xy, cmd.g_xy_dot, cmd.g_xy_ddot)
            vals = vals + (cmd.yaw_rate,)
        elif cmd.mode == MODE_ATTITUDE:
            arrs = (cmd.q,)
            vals = vals + (cmd.yaw_rate,)
        else:
            raise ValueError(f"RateController: unknown inner-loop mode {cmd.mode!r}")
        if not all(math.isfinite(v) for v in vals) or not all(seq_finite(a) for a in arrs):
            self.rejected += 1
            return False
        if cmd.mode in (MODE_GRAVITY, MODE_ATTITUDE) and self.attitude_law is None:
            raise ValueError(
                f"RateController: mode {'MODE_GRAVITY' if cmd.mode == MODE_GRAVITY else 'MODE_ATTITUDE'} needs an "
                f"attitude law (pass attitude_law=... with angular_accel(cmd, q, omega, dt))")
        self.cmd = cmd
        self._cmd_age = 0.0
        return True

    def reset(self, omega=None, thrust: float | None = None) -> None:
        """Re-initialise filters and the L1 predictor (on arming / touchdown)."""
        w = [0.0, 0.0, 0.0] if omega is None else [float(x) for x in omega]
        self.omega_f[:] = w
        self._filter_init = omega is not None
        self.l1.reset(omega)
        if thrust is not None:
            self.thrust = float(thrust)

    # ------------------------------------------------------------------ the step
    def step(self, omega, dt: float, q=None) -> AllocationResult:
        """One control step with the gyro rates ``omega`` (rad/s, FRD) -> rotor command.

        ``q`` (q_WB) is needed only by the attitude-law modes. Returns the allocator's result
        object (updated in place).
        """
        if isinstance(omega, np.ndarray):
            w = omega.tolist()
        else:
            w = [float(x) for x in omega]
        p, qq, r = w
        if not (math.isfinite(p) and math.isfinite(qq) and math.isfinite(r)) or not dt > 0.0:
            self.rejected += 1
            return self._hold()
        cmd = self.cmd
        Kw = self._Kw
        mode = cmd.mode
        last_mode = self._last_mode
        self._last_mode = mode
        if mode == MODE_RATES:
            rd = _floats(cmd.rates)
            lim = self.rate_limit
            ylim = self.yaw_rate_limit
            sat = False
            for i in (0, 1):
                if rd[i] > lim:
                    rd[i] = lim; sat = True
                elif rd[i] < -lim:
                    rd[i] = -lim; sat = True
            if rd[2] > ylim:
                rd[2] = ylim; sat = True
            elif rd[2] < -ylim:
                rd[2] = -ylim; sat = True
            self.sat_rates = sat
            wf = self.omega_f
            if not self._filter_init:
                wf[0], wf[1], wf[2] = rd
                self._filter_init = True
            elif last_mode != MODE_RATES:
                # entering the rates mode from another mode: start the filter at the measured rates
                wf[0], wf[1], wf[2] = p, qq, r
            if dt != self._kf_dt:
                self._kf_dt = dt
                self._af = tuple(1.0 - math.exp(-k * dt) for k in self._Kf)
            af = self._af
            wb = self.omega_dot_b
            ff = _floats(cmd.rates_dot) if self.use_ff else (0.0, 0.0, 0.0)
            meas = (p, qq, r)
            for i in range(3):
                # exact discretisation of (6.22); omega_f_dot is the mean derivative over the step
                d = af[i] * (rd[i] - wf[i])
                wf[i] += d
                wb[i] = d / dt + Kw[i] * (wf[i] - meas[i]) + ff[i]
        elif mode == MODE_ANG_ACCEL:
            a = _floats(cmd.ang_accel)
            wb = self.omega_dot_b
            wb[0], wb[1], wb[2] = a
            self.sat_rates = False
        else:
            if self.attitude_law is None:
                raise ValueError("RateController: MODE_GRAVITY / MODE_ATTITUDE need an attitude law")
            if q is None:
                raise ValueError("RateController: the attitude-law modes need the attitude q")
            a = self.attitude_law.angular_accel(cmd, q, omega if isinstance(omega, np.ndarray) else np.array(w), dt)
            wb = self.omega_dot_b
            wb[0], wb[1], wb[2] = float(a[0]), float(a[1]), float(a[2])
            self.sat_rates = False
            if not (math.isfinite(wb[0]) and math.isfinite(wb[1]) and math.isfinite(wb[2])):
                self.rejected += 1
                return self._hold()
        al = self.ang_accel_limit
        for i in range(3):
            if wb[i] > al[i]:
                wb[i] = al[i]
            elif wb[i] < -al[i]:
                wb[i] = -al[i]
        # ---- L1 (7.2): omega_dot_d = omega_dot_b + omega_dot_a
        l1 = self.l1
        ad = l1.adapt(p, qq, r, dt)
        wdd = self.omega_dot_d
        wdd[0] = wb[0] + ad[0]; wdd[1] = wb[1] + ad[1]; wdd[2] = wb[2] + ad[2]
        # ---- inertial decoupling (5.7): M = I wdot + w x I w
        Ix, Iy, Iz = self._I
        hx, hy, hz = Ix * p, Iy * qq, Iz * r
        gx = qq * hz - r * hy
        gy = r * hx - p * hz
        gz = p * hy - qq * hx
        L = Ix * wdd[0] + gx
        M = Iy * wdd[1] + gy
        N = Iz * wdd[2] + gz
        mo = self.moments
        mo[0] = L; mo[1] = M; mo[2] = N
        # ---- thrust (extrapolated between position-loop updates)
        age = self._cmd_age
        T = cmd.thrust
        if age > 0.0 and cmd.thrust_rate != 0.0:
            T += cmd.thrust_rate * (age if age < self.thrust_extrap_max else self.thrust_extrap_max)
        self._cmd_age = age + dt
        self.thrust = T
        res = self.allocator.allocate(L, M, N, T)
        # ---- L1 predictor with the achieved angular acceleration
        ach = res.achieved.tolist()
        l1.propagate(p, qq, r, (ach[0] - gx) / Ix, (ach[1] - gy) / Iy, (ach[2] - gz) / Iz)
        self._have_output = True
        return res

    def _hold(self) -> AllocationResult:
        if not self._have_output:
            # nothing good yet: a level, hover-thrust demand with zero moments
            return self.allocator.allocate(0.0, 0.0, 0.0, self.thrust)
        return self.result

    # ------------------------------------------------------------------ reporting
    def status(self) -> dict:
        res = self.result
        d = {"omega_dot_b": np.array(self.omega_dot_b), "omega_dot_d": np.array(self.omega_dot_d),
             "moments": np.array(self.moments), "thrust": self.thrust, "sat_rates": self.sat_rates,
             "sat_roll_pitch": res.sat_roll_pitch, "sat_thrust": res.sat_thrust, "sat_yaw": res.sat_yaw,
             "rejected": self.rejected}
        rep = self.l1.report()
        d["l1_enabled"] = rep["enabled"]
        d["l1_adaptive"] = rep["adaptive"]
        d["l1_estimate"] = rep["estimate"]
        d["l1_predictor_error"] = rep["predictor_error"]
        return d


def _floats(v) -> list:
    return v.tolist() if isinstance(v, np.ndarray) else [float(x) for x in v]


