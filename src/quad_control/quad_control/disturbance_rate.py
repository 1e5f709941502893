"""Rate of the unmodelled translational force, estimated from the accelerometer, for the jerk model of design b2.

The translational dynamics (thesis eq. (4.50)) ``a = (M_WB / m)(F_prop,B + F_aero,B) + g_W`` differentiated
give the RD3 jerk model (6.17)-(6.19) plus the rate of the aerodynamic / disturbance force
``d/dt (M_WB f_aero,B) = M_WB (Omega_WB f_aero,B + f_aero,B_dot)`` (Omega_WB of eq. (6.16)), the term the thesis
neglects ("mainly the disturbance force derivatives, which can be ignored", §6.2.3 at eq. (6.63)). The
acceleration feedback of §8.1.2.2 already measures the force itself, so b2 rejects a force disturbance ``d``
with the error dynamics of (6.21) driven by ``d_dot``: position error ``s / (s + w)^3 d`` for poles at ``-w``.
Fed forward in the inversion (6.20), an estimate ``d_hat_dot = F(s) d_dot`` leaves ``s (1 - F(s)) / (s + w)^3 d``:
for the 2nd-order low pass ``F`` of bandwidth ``w_f`` and damping ``zeta``, ``1 - F ~ 2 zeta s / w_f`` below
``w_f``, i.e. about ``2 zeta w / w_f`` of the error without it at the loop bandwidth.

Estimate (body frame FRD, SI): the specific-force residual ``e_B = f_B - f_D,B + [0, 0, T_act / m]`` (measured
specific force minus the model: the known linear drag ``f_D`` of the design, ``designs.base.AccelConditioner``,
and the thrust through the first-order motor-lag model ``T_act`` of the commanded thrust), through the
2nd-order low pass ``w_f^2 / (s^2 + 2 zeta w_f s + w_f^2)`` (``quad_common.filters.SecondOrderLowPass``, exact
discretisation), whose state gives ``d_hat_B`` and ``d_hat_B_dot``. Feed-forward (world NED)::

    j_dist,W = k M_WB (omega x d_hat_B + d_hat_B_dot),   |j_dist,W| <= disturbance_rate_limit

with ``k = disturbance_rate_gain`` (0 = off: the thesis's model (6.19)). Where the thrust model matches the
plant the residual holds only the disturbance and the loop is unchanged; the model error (sample hold,
computation delay, the accelerometer's own lag) closes a loop through the vertical channel, which
``quad_control.margins.vertical_loop`` models (the horizontal residual ``f_x, f_y`` does not depend on the
commands at hover: no change to the horizontal loop model).

Input: the accelerometer's specific force. Where the position loop feeds the acceleration feedback with the
observer's filtered acceleration (``position_loop`` ``specific_force_source = observer``) the design gets the
accelerometer's beside it (``NavState.f_imu``): the observer's acceleration carries the vision's noise through its
corrections (a webcam's 5 cm: 0.7 m/s^2 in hover where the accelerometer's own is 0.3), and its rate fed forward
turned that noise into rate commands until the webcam profile's hover diverged.

Ground contact: on the ground the residual holds the ground's reaction, not an aerodynamic force, and the
thrust no longer moves the vehicle, so the residual's rate is the thrust model's own rate: fed forward it closes
a positive loop on the thrust (a violent lift-off, rotors at their limits at touchdown). An unexplained upward
specific force beyond ``disturbance_contact_threshold`` (default 5 m/s^2: the ground carrying half the weight, a
force no updraft a small multirotor flies in exerts) switches the feed-forward off, the thesis's law, and keeps the
estimate restarting until the residual has stayed below the threshold for ``disturbance_contact_release``; it
then starts from the residual of that moment with zero rate (no step into the rate). A large enough updraft,
already compensated, looks the same and also falls back to the thesis's law.

Soft start: after every restart (arming, contact release, a non-finite state) the filter starts from one residual
sample with zero rate, and a residual that steps just after that sample (a start on a gusty trajectory) would give a
derivative impulse at once; the gain ramps from 0 to ``k`` over the filter's settling time ``4 / (zeta w_f)``.

Guards (no exception, no NaN for finite inputs): the residual is clipped to +-:data:`RESIDUAL_MAX` per axis
before the filter (bounded filter state), the body rates in ``omega x d_hat`` to +-:data:`OMEGA_MAX`, the output
components to +-limit before the norm limit (``n > limit > 0`` divides), a non-finite filter state (not reachable
from clipped inputs) resets the estimate to zero.
"""
from __future__ import annotations

import math

import numpy as np

from quad_common.filters import SecondOrderLowPass
from quad_common.params import ParamSpec

#: parameters of the position block (design b2), config/<vehicle>.yaml ``position_controller: position.*``
DISTURBANCE_RATE_PARAMS = [
    ParamSpec("disturbance_rate_gain", 1.0, "fraction of the estimated disturbance-force rate M_WB (omega x d + "
              "d_dot) fed forward in the inversion (6.20) of design b2 (the derivative of eq. 4.50's aerodynamic "
              "force, neglected in 6.19); 0 = off (the thesis's law)", 0.0, 1.0),
    ParamSpec("disturbance_lpf_omega", 60.0, "bandwidth of the 2nd-order low pass of the specific-force residual "
              "whose derivative is the disturbance-rate estimate (rad/s)", 5.0, 1000.0),
    ParamSpec("disturbance_lpf_zeta", 0.7, "damping of that low pass", 0.3, 2.0),
    ParamSpec("disturbance_rate_limit", 100.0, "limit on |j_dist| (m/s^3)", 0.1, 1e4),
    ParamSpec("disturbance_contact_threshold", 5.0, "unexplained upward specific force (m/s^2, body z residual) "
              "taken as ground contact: the feed-forward is off while it is exceeded", 0.2, 50.0),
    ParamSpec("disturbance_contact_release", 0.3, "time the residual must stay below the contact threshold before "
              "the feed-forward resumes (s)", 0.0, 10.0),
]

RESIDUAL_MAX = 500.0   # m/s^2 per axis: beyond any accelerometer range (50 g); bounds the filter state
OMEGA_MAX = 50.0       # rad/s per axis in omega x d_hat: beyond any gyro range (~2900 deg/s)
_DT_QUANTUM = 1e-4     # the low pass re-discretises when dt changes: dt quantised to 0.1 ms (as AccelConditioner)


class DisturbanceRate:
    """Disturbance-force rate estimate and feed-forward (module doc). ``step`` -> world jerk (m/s^3)."""

    def __init__(self, p: dict, mass: float):
        self.gain = float(p["disturbance_rate_gain"])
        self.limit = float(p["disturbance_rate_limit"])
        self.enabled = self.gain > 0.0
        self.inv_mass = 1.0 / float(mass)          # VehicleParams refuses a non-positive mass
        self.lpf = SecondOrderLowPass(float(p["disturbance_lpf_omega"]), float(p["disturbance_lpf_zeta"]), 3)
        self.contact_threshold = float(p["disturbance_contact_threshold"])
        self.contact_release = float(p["disturbance_contact_release"])
        self.jerk = (0.0, 0.0, 0.0)
        self.saturated = False
        # after a restart the estimate rests on a few samples (a first sample that was not representative, a
        # residual that stepped just after it, contact release): the gain ramps up over the low pass's settling
        # time 4 / (zeta w_f)
        self.ramp_s = 4.0 / (float(p["disturbance_lpf_zeta"]) * float(p["disturbance_lpf_omega"]))
        self._age = 0.0
        self.contact = False            # ground contact suspected: feed-forward off
        self.contacts = 0               # times contact was entered
        self._free_s = 0.0              # time since the residual last exceeded the contact threshold (s)
        self._fresh = True
        self._buf = np.zeros(3)

    def reset(self) -> None:
        """The estimate restarts at the next residual (d_hat = residual, d_hat_dot = 0)."""
        self._fresh = True
        self.jerk = (0.0, 0.0, 0.0)
        self.saturated = False

    @staticmethod
    def _clip(x: float, lim: float) -> float:
        return lim if x > lim else -lim if x < -lim else x

    def step(self, f_b, f_d, t_act: float, omega, mwb, dt: float) -> tuple:
        """``f_b``: measured specific force (B), ``f_d``: the design's drag specific force (B, zeros without a
        drag model), ``t_act``: the motor-lag thrust model (N), ``omega``: body rates, ``mwb``: M_WB flat
        row-major, ``dt`` > 0 (s). Returns ``j_dist,W`` (zeros when off)."""
        if not self.enabled:
            return self.jerk
        c, R = self._clip, RESIDUAL_MAX
        u = (float(f_b[0]) - f_d[0], float(f_b[1]) - f_d[1], float(f_b[2]) - f_d[2] + t_act * self.inv_mass)
        # inf - inf of extreme finite inputs is NaN: such an axis counts as no residual
        buf = self._buf
        buf[0], buf[1], buf[2] = (c(x, R) if x == x else 0.0 for x in u)
        # ground contact (module doc): the residual's vertical part is the ground's reaction
        if buf[2] < -self.contact_threshold:
            if not self.contact:
                self.contacts += 1
            self.contact = True
            self._free_s = 0.0
        elif self.contact:
            self._free_s += dt if dt > 0.0 else 0.0
            if self._free_s >= self.contact_release:
                self.contact = False
        if self.contact:
            self.reset()
            return self.jerk
        lpf = self.lpf
        if self._fresh:
            lpf.reset(buf)
            self._fresh = False
            self._age = 0.0
        self._age += dt if dt > 0.0 else 0.0
        lpf.step(buf, max(_DT_QUANTUM, round(dt / _DT_QUANTUM) * _DT_QUANTUM))
        d0, d1, d2 = lpf.y.tolist()
        e0, e1, e2 = lpf.ydot.tolist()
        if not all(math.isfinite(x) for x in (d0, d1, d2, e0, e1, e2)):
            self.reset()
            return self.jerk
        W = OMEGA_MAX
        p, q, r = c(float(omega[0]), W), c(float(omega[1]), W), c(float(omega[2]), W)
        b0 = q * d2 - r * d1 + e0
        b1 = r * d0 - p * d2 + e1
        b2 = p * d1 - q * d0 + e2
        w0, w1, w2, w3, w4, w5, w6, w7, w8 = mwb
        k, lim = self.gain, self.limit
        if self._age < self.ramp_s:
            k *= self._age / self.ramp_s         # ramp_s > 0: zeta, omega have positive lower bounds
        j0 = k * (w0 * b0 + w1 * b1 + w2 * b2)
        j1 = k * (w3 * b0 + w4 * b1 + w5 * b2)
        j2 = k * (w6 * b0 + w7 * b1 + w8 * b2)
        sat = abs(j0) > lim or abs(j1) > lim or abs(j2) > lim
        if sat:                             # components first: the norm of huge ones would overflow
            j0, j1, j2 = c(j0, lim), c(j1, lim), c(j2, lim)
        n = math.sqrt(j0 * j0 + j1 * j1 + j2 * j2)
        if n > lim:
            s = lim / n                     # n > lim > 0
            j0 *= s; j1 *= s; j2 *= s
            sat = True
        self.saturated = sat
        self.jerk = (j0, j1, j2)
        return self.jerk

    def status(self) -> dict:
        return {"disturbance_b": self.lpf.y.tolist(), "disturbance_rate_b": self.lpf.ydot.tolist(),
                "disturbance_jerk_w": list(self.jerk), "disturbance_rate_saturated": self.saturated,
                "disturbance_contact": self.contact, "disturbance_contacts": self.contacts}


__all__ = ["DisturbanceRate", "DISTURBANCE_RATE_PARAMS", "RESIDUAL_MAX", "OMEGA_MAX"]
