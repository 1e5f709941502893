"""L1 adaptive augmentation of the rate loop (thesis §7.2, eqs. 7.1-7.9; thesis ch. 7, R-21).

Plant model (7.1): ``omega_dot = omega_dot_d + Delta f_omega``; command split (7.2):
``omega_dot_d = omega_dot_b + omega_dot_a``.

Per control step ``T_s`` (thesis §7.2 "discrete loop"):

1. predictor error (7.5) ``omega_tilde = omega_hat - omega`` (gyro ``omega``);
2. piecewise-constant adaptation (7.7)
   ``Delta f_hat = (1 - e^{K_sp T_s})^-1 K_sp e^{K_sp T_s} omega_tilde`` (diagonal, one constant
   gain per axis for fixed ``T_s``; ~ ``-1/T_s`` for ``|k T_s| << 1``);
3. adaptive command (7.8) ``omega_dot_a = -C(s) Delta f_hat`` with the first-order low pass
   ``C(s) = w_c / (s + w_c)`` (exact discretisation) and a per-axis limit;
4. the caller forms ``omega_dot_d = omega_dot_b + omega_dot_a`` (7.2), allocates, and
5. propagates the predictor (7.4) ``omega_hat_dot = omega_dot_d + Delta f_hat + K_sp omega_tilde``
   over ``T_s`` with the exact solution for held inputs (:meth:`L1RateAugmentation.propagate`).

What the predictor is fed with: the angular acceleration the allocation actually achieved
(``I^-1 (M_achieved - omega x I omega)``), so that rotor saturation is not learned as a
disturbance; optionally (``actuator_model``) through the first-order motor lag of the
controller model, so that the motor transient is not learned either.

Switching at run time is bumpless: the predictor always runs; when the augmentation is off the
input of C(s) is zero, so ``omega_dot_a`` decays (or, when switched on, rises) continuously with
the filter's time constant. :meth:`reset` re-initialises the predictor on the measured rate
(used on arming / touchdown).

Hot path: Python floats only.
"""
from __future__ import annotations

import math

import numpy as np

from quad_common.params import ParamSpec, validate

L1_PARAMS = [
    ParamSpec("enabled", True, "L1 augmentation switched on (run-time switchable, bumpless)"),
    ParamSpec("ksp", [-20.0, -20.0, -10.0], "state-predictor gain K_sp diagonal (negative, 1/s), eq. 7.4 (in the "
              "flight core: gains.l1_ksp)", -1000.0, -0.01),
    ParamSpec("omega_c", 10.0, "bandwidth of the low pass C(s) = w/(s+w) (rad/s), eq. 7.8 (in the flight core: "
              "gains.l1_omega_c, designed with the rate loop's margins)", 0.1, 200.0),
    ParamSpec("adaptive_limit", [150.0, 150.0, 15.0], "per-axis limit of omega_dot_a (rad/s^2); about L_max/I_xx, N_max/I_zz", 0.0, 1e4),
    ParamSpec("actuator_model", True, "feed the predictor through the controller model's first-order motor lag"),
    ParamSpec("sample_time", 0.001, "nominal control step T_s for the adaptation gain (s), eq. 7.7; other dt re-derive it", 1e-5, 0.1),
]

#: the ``l1`` parameter block of the flight core (the rate controller node's ``l1.*``): :data:`L1_PARAMS` without
#: ``ksp`` and ``omega_c``, which the gains block owns (``gains.l1_ksp``, ``gains.l1_omega_c``): the filter
#: bandwidth is designed and margin-checked together with the rate-loop bandwidth (quad_control.gains), so a
#: second value here could only silently override the checked one
L1_BLOCK_PARAMS = [s for s in L1_PARAMS if s.name not in ("ksp", "omega_c")]


class L1RateAugmentation:
    """The L1 element of the rate loop (three decoupled axes, eqs. 7.4-7.8)."""

    def __init__(self, params: dict | None = None, tau_motor: float = 0.03):
        p = validate(L1_PARAMS, params or {}, allow_unknown=True)
        self.enabled = bool(p["enabled"])
        self.ksp = tuple(float(k) for k in p["ksp"])
        self.omega_c = float(p["omega_c"])
        self.limit = tuple(float(x) for x in p["adaptive_limit"])
        self.actuator_model = bool(p["actuator_model"])
        if not tau_motor > 0.0:
            raise ValueError("L1: tau_motor must be > 0")
        self.tau_motor = float(tau_motor)
        self._dt = -1.0
        self._set_dt(float(p["sample_time"]))
        self.omega_hat = [0.0, 0.0, 0.0]
        self.sigma_hat = [0.0, 0.0, 0.0]     # Delta f_hat (7.7)
        self.adaptive = [0.0, 0.0, 0.0]      # omega_dot_a (7.8)
        self.error = [0.0, 0.0, 0.0]         # omega_tilde (7.5)
        self._act = [0.0, 0.0, 0.0]          # lagged achieved angular acceleration
        self._initialised = False
        self._hold = False                   # the last adapt() had no valid step: propagate() skips

    # ------------------------------------------------------------------ gains for a step size
    def _set_dt(self, dt: float) -> None:
        if not dt > 0.0 or not math.isfinite(dt):
            raise ValueError(f"L1: step must be positive and finite, got {dt!r}")
        self._dt = dt
        self.adapt_gain = tuple(adaptation_gain(k, dt) for k in self.ksp)
        self._e = tuple(math.exp(k * dt) for k in self.ksp)
        self._phi = tuple((math.exp(k * dt) - 1.0) / k for k in self.ksp)
        self._cf = 1.0 - math.exp(-self.omega_c * dt)
        self._ca = 1.0 - math.exp(-dt / self.tau_motor)

    def set_enabled(self, on: bool) -> None:
        """Switch the augmentation on/off at run time (bumpless, see module doc)."""
        self.enabled = bool(on)

    def reset(self, omega=None) -> None:
        """Predictor on the measured rate, estimate and adaptive command zero."""
        w = [0.0, 0.0, 0.0] if omega is None else [float(x) for x in omega]
        self.omega_hat[:] = w
        self.sigma_hat[:] = [0.0, 0.0, 0.0]
        self.adaptive[:] = [0.0, 0.0, 0.0]
        self.error[:] = [0.0, 0.0, 0.0]
        self._act[:] = [0.0, 0.0, 0.0]
        self._initialised = omega is not None

    # ------------------------------------------------------------------ the step
    def adapt(self, p: float, q: float, r: float, dt: float) -> list:
        """Steps 1-3: update the estimate from the measured rates; returns ``omega_dot_a`` (list of 3).

        ``p, q, r`` are Python floats (rad/s). Call :meth:`propagate` after the allocation.
        """
        if dt != self._dt:
            if not (dt > 0.0 and math.isfinite(dt)):
                # zero or non-finite step: no adaptation and no predictor step (propagate skips); the
                # adaptive term is held
                self._hold = True
                return self.adaptive
            self._set_dt(dt)
        self._hold = False
        wh = self.omega_hat
        if not self._initialised:
            wh[0], wh[1], wh[2] = p, q, r
            self._initialised = True
        e0 = wh[0] - p; e1 = wh[1] - q; e2 = wh[2] - r
        err = self.error
        err[0] = e0; err[1] = e1; err[2] = e2
        g = self.adapt_gain
        s = self.sigma_hat
        s[0] = g[0] * e0; s[1] = g[1] * e1; s[2] = g[2] * e2
        a = self.adaptive
        cf = self._cf
        lim = self.limit
        if self.enabled:
            for i in range(3):
                v = a[i] + cf * (-s[i] - a[i])
                li = lim[i]
                a[i] = li if v > li else -li if v < -li else v
        else:
            for i in range(3):
                a[i] -= cf * a[i]
        return a

    def propagate(self, p: float, q: float, r: float, wd0: float, wd1: float, wd2: float) -> None:
        """Step 5: propagate the predictor (7.4) with the commanded/achieved ``omega_dot_d``.

        Exact solution over ``T_s`` for held inputs and a held measured rate:
        ``omega_hat+ = omega + e^{K T} omega_tilde + (e^{K T} - 1)/K (omega_dot_d + Delta f_hat)``.
        """
        if self._hold:
            return
        if self.actuator_model:
            act = self._act
            ca = self._ca
            act[0] += ca * (wd0 - act[0]); act[1] += ca * (wd1 - act[1]); act[2] += ca * (wd2 - act[2])
            wd0, wd1, wd2 = act
        e, ph, s, err, wh = self._e, self._phi, self.sigma_hat, self.error, self.omega_hat
        wh[0] = p + e[0] * err[0] + ph[0] * (wd0 + s[0])
        wh[1] = q + e[1] * err[1] + ph[1] * (wd1 + s[1])
        wh[2] = r + e[2] * err[2] + ph[2] * (wd2 + s[2])

    # ------------------------------------------------------------------ reporting
    def report(self) -> dict:
        """Adaptive term (7.8), estimate (7.7) and predictor error (7.5) as arrays (rad/s^2, rad/s)."""
        return {"enabled": self.enabled, "adaptive": np.array(self.adaptive), "estimate": np.array(self.sigma_hat),
                "predictor_error": np.array(self.error)}


def adaptation_gain(k: float, ts: float) -> float:
    """Scalar piecewise-constant adaptation gain of (7.7): ``(1 - e^{k Ts})^-1 k e^{k Ts}`` (k < 0)."""
    if not k < 0.0:
        raise ValueError(f"L1: K_sp must be negative (Hurwitz), got {k!r}")
    e = math.exp(k * ts)
    return k * e / (1.0 - e)
