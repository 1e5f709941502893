"""Flight safety supervisor used by the controller nodes (pure logic, no ROS).

* Arming state machine: explicit :meth:`Supervisor.arm` (refused while a required input is
  stale or invalid) and :meth:`Supervisor.disarm` (always accepted, motors stop at once).
* Input monitoring: state estimate, inner-loop command and IMU, each with a timeout parameter;
  a non-finite sample is rejected (counted) and does not refresh its input, so a NaN source goes
  stale after its timeout like a silent one.
* Fallback when a required input is stale while armed, or the estimate too uncertain
  (``flight_max_pos_std``: position aiding lost, the observer coasting) (states numbered as
  ``quad_interfaces/msg/ControllerStatus``):

  1. ``FALLBACK_HOVER``: hover on the last good estimate. The attitude and the velocity of the
     last good estimate are propagated with the gyro and the accelerometer (dead reckoning); the
     command brakes the horizontal velocity (``a_d = -hold_velocity_gain v``, at most
     ``hold_accel_max``; the dead-reckoned one leaks to zero with ``hold_velocity_tau``) by
     tilting the body z axis onto ``g - a_d`` (for ``a_d = 0`` it levels the gravity vector,
     ``g_x, g_y -> 0`` through ``g_dot = g x omega``, eq. 4.46) and holds the vertical speed at
     zero. If the inputs recover within ``fallback_hover_time`` (and ``recover`` is set), normal flight resumes,
     unless this is the ``max_fallbacks``-th fallback within ``fallback_window`` (inputs unreliable: it lands).
     Velocities come from the estimate only while it is valid (fresh, and its position std below
     ``anchor_pos_std_fraction`` of ``flight_max_pos_std``); an estimate that is fresh but too uncertain
     (an observer coasting without vision dead-reckons with its own errors) still gives the attitude (the
     AHRS needs no position aiding), while the velocities are dead-reckoned from the last valid one.
     Without a valid estimate ("blind") the vertical thrust is capped at the hover thrust learned in
     normal flight (``blind_thrust_margin`` above it), the cap falling in the descent
     (``blind_descent_ramp``), so the fallback never climbs on a drifting dead-reckoned vertical speed,
     and the touchdown is also detected by the ground carrying
     part of the weight (``blind_support_g``: specific force above what the commanded thrust gives).
  2. ``DESCENT``: controlled descent at ``descent_rate`` (PI on the vertical speed) until the
     ground is detected, or until the inputs have been fresh again for ``recover_in_descent_s``
     (a restarted node is back: normal flight resumes, provided the estimate passes the in-flight
     checks, see :meth:`Supervisor.recovery_estimate_problem`, and the vehicle has not touched down:
     once it sank at the descent rate and stopped, it stays on the ground). The ground is detected when the
     thrust integrator winds below ``land_thrust_fraction`` of the hover thrust while the vertical
     speed stays below ``land_speed`` for ``land_detect_time`` (or ``descent_max_time`` elapses).
  3. ``LANDED``: rotors at ``idle_rotor_speed`` for ``idle_time``, then ``DISARMED``.

* :func:`sanitize_rotor_command`: the last gate before the motors; always 4 finite values in
  [0, 1]. :meth:`Supervisor.gate` applies it with the state (zeros when disarmed, idle when landed).
"""
from __future__ import annotations

import math

import numpy as np

from quad_common.finite_check import seq_finite as _finite
from quad_common.params import ParamSpec, validate
from quad_common.rotations import G0, cos_tilt, dcm_from_quat, quat_integrate, quat_normalize
from quad_common.types import MODE_RATES, InnerCommand, NavState
from quad_common.vehicle import VehicleParams

DISARMED, ARMED, FALLBACK_HOVER, DESCENT, LANDED = 0, 1, 2, 3, 4
STATE_NAMES = {DISARMED: "DISARMED", ARMED: "ARMED", FALLBACK_HOVER: "FALLBACK_HOVER", DESCENT: "DESCENT",
               LANDED: "LANDED"}

SUPERVISOR_PARAMS = [
    ParamSpec("estimate_timeout", 0.1, "state estimate older than this is stale (s)", 0.001, 10.0),
    ParamSpec("command_timeout", 0.05, "inner-loop command older than this is stale (s)", 0.001, 10.0),
    ParamSpec("imu_timeout", 0.02, "IMU sample older than this is stale (s)", 0.001, 10.0),
    ParamSpec("require_estimate", True, "the state estimate is a required input"),
    ParamSpec("require_command", True, "the inner-loop command is a required input"),
    ParamSpec("require_imu", True, "the IMU is a required input"),
    ParamSpec("fallback_hover_time", 1.0, "level hover after an input went stale before descending (s)", 0.0, 60.0),
    ParamSpec("recover", True, "resume normal flight if the inputs recover during the fallback hover"),
    ParamSpec("recover_in_descent_s", 0.5, "resume normal flight when the inputs have been fresh again for this "
              "long during the descent (a restarted node is back; needs recover); 0 = descend and land anyway (s)",
              0.0, 60.0),
    ParamSpec("recover_max_speed", 3.0, "in-flight recovery only on an estimate with |v| below this (m/s)", 0.1, 100.0),
    ParamSpec("max_fallbacks", 5, "this many fallbacks within fallback_window mean the inputs are unreliable "
              "(a loop that cannot keep up, a flapping link): from the next one on there is no recovery, the "
              "vehicle descends and lands; 0 = no limit", 0, 1000),
    ParamSpec("fallback_window", 10.0, "the window of max_fallbacks (s)", 0.1, 600.0),
    ParamSpec("descent_rate", 0.5, "controlled descent speed (m/s)", 0.05, 5.0),
    ParamSpec("descent_max_time", 60.0, "descent longer than this goes to LANDED anyway (s)", 1.0, 600.0),
    ParamSpec("hold_velocity_gain", 1.0, "fallback: horizontal velocity braking gain (1/s); 0 = level only", 0.0, 10.0),
    ParamSpec("hold_accel_max", 2.0, "fallback: largest horizontal braking acceleration (m/s^2)", 0.0, 5.0),
    ParamSpec("hold_velocity_tau", 2.0, "fallback: the dead-reckoned horizontal velocity leaks to zero with this "
              "time constant (s), so an accelerometer bias cannot build a velocity to 'brake' (b * tau at most)",
              0.05, 60.0),
    ParamSpec("level_gain", 4.0, "fallback levelling gain on the gravity vector (1/s)", 0.1, 50.0),
    ParamSpec("vz_gain", 3.0, "fallback vertical-speed proportional gain (1/s)", 0.1, 50.0),
    ParamSpec("vz_integral_gain", 2.0, "fallback vertical-speed integral gain (1/s^2)", 0.0, 50.0),
    ParamSpec("land_thrust_fraction", 0.7, "ground detected when the thrust is below this fraction of hover", 0.05, 1.0),
    ParamSpec("land_speed", 0.2, "ground detected only while |v_z| is below this (m/s)", 0.01, 5.0),
    ParamSpec("land_detect_time", 0.5, "ground-detection conditions must hold this long (s)", 0.01, 10.0),
    ParamSpec("idle_time", 1.0, "rotors idle this long after landing before disarming (s)", 0.0, 60.0),
    ParamSpec("idle_rotor_speed", 0.0, "normalised rotor speed while LANDED", 0.0, 0.5),
    ParamSpec("arm_max_speed", 0.5, "pre-arm check: a fresh estimate must show the vehicle at rest, |v| below "
              "this (m/s); 0 disables", 0.0, 100.0),
    ParamSpec("arm_max_pos_std", 0.0, "pre-arm check: the estimate's position std (largest axis, from its "
              "covariance) must be below this (m); 0 disables (sensor-dependent: set per profile)", 0.0, 1000.0),
    ParamSpec("flight_max_pos_std", 0.0, "in flight: an estimate whose position std (largest axis) is above this "
              "counts as invalid, as a stale one does (fallback hover on dead reckoning, then descent, recovery when "
              "it is back below), so a vehicle that lost its position aiding does not fly its mission on dead "
              "reckoning (a vision observer coasting passes 0.7 m after 2 s, 1.4 m after 3 s); back to normal flight "
              "below half of it; 0 disables (m)",
              0.0, 1000.0),
    ParamSpec("anchor_pos_std_fraction", 0.2, "an estimate anchors the fallback's dead-reckoned velocities (and counts "
              "as valid for the fallback) only while its position std is below this fraction of flight_max_pos_std "
              "(a coasting observer's velocity error grows with its position std); when flight_max_pos_std is 0 every "
              "fresh estimate does", 0.01, 1.0),
    ParamSpec("blind_thrust_margin", 0.02, "fallback without a valid estimate (stale, or its position std above "
              "anchor_pos_std_fraction of flight_max_pos_std): the vertical thrust is capped at (1 + this) of the "
              "hover thrust learned in normal flight (falling with blind_descent_ramp in the descent), so a "
              "dead-reckoned vertical speed that drifts (an accelerometer bias integrated) cannot make the "
              "fallback climb", 0.0, 0.5),
    ParamSpec("blind_descent_ramp", 0.01, "blind descent: the thrust cap (1 + blind_thrust_margin of the learned hover "
              "thrust at the start) falls by this fraction of it per second of descent, down to land_thrust_fraction "
              "of it (a dead-reckoned vertical speed drifts without bound; this brings the vehicle down whatever the "
              "drift) (1/s)",
              0.0, 1.0),
    ParamSpec("blind_support_g", 0.15, "blind descent touchdown: the ground carries at least this share of the weight "
              "(specific force along body z above what the commanded thrust gives in the air, in g) for "
              "land_detect_time", 0.02, 1.0),
    ParamSpec("hover_learn_tau", 2.0, "time constant of the hover thrust learned in normal flight (the vertical "
              "component of the commanded thrust, low-passed while it is above land_thrust_fraction of the "
              "model's hover thrust) (s)", 0.05, 60.0),
]


def sanitize_rotor_command(n, fallback: float = 0.0, out=None) -> np.ndarray:
    """4 finite rotor speeds in [0, 1]: non-finite entries -> ``fallback``, the rest clipped.

    Anything that is not a 4-sequence of numbers yields ``fallback`` on every rotor.
    """
    fb = float(fallback) if math.isfinite(float(fallback)) else 0.0
    fb = 0.0 if fb < 0.0 else 1.0 if fb > 1.0 else fb
    o = np.empty(4) if out is None else out
    try:
        vals = [float(x) for x in n]
        if len(vals) != 4:
            raise ValueError
    except (TypeError, ValueError):
        o[:] = fb
        return o
    for i, x in enumerate(vals):
        if not math.isfinite(x):
            x = fb
        o[i] = 0.0 if x < 0.0 else 1.0 if x > 1.0 else x
    return o


class Supervisor:
    """Arming, input monitoring and fallback (see module doc)."""

    def __init__(self, vehicle: VehicleParams, params: dict | None = None):
        p = validate(SUPERVISOR_PARAMS, params or {}, allow_unknown=True)
        self.p = p
        self.vehicle = vehicle
        self.mass = float(vehicle.mass)
        self.hover_thrust = float(vehicle.hover_thrust)
        self.t_min, self.t_max = float(vehicle.thrust_min), float(vehicle.thrust_max)
        self.state = DISARMED
        self.reason = "disarmed at start"
        self.t_state = 0.0
        self.t_est = -math.inf
        self.t_cmd = -math.inf
        self.t_imu = -math.inf
        self.nav: NavState | None = None
        self.pos_std: float | None = None
        self.cmd: InnerCommand | None = None
        self.rejected = {"estimate": 0, "command": 0, "imu": 0}
        self.stale_events = 0
        self._fallback_times: list[float] = []   # ARMED -> fallback, within fallback_window
        self.unreliable = False    # max_fallbacks reached: the current fallback lands (cleared on arming)
        self.state_changed = False
        # dead-reckoned attitude and vertical speed for the fallback (properties q, v_z, v_h): propagated
        # from the last estimate by the IMU samples since, lazily (``_pending``, integrated when read)
        self._q = np.array([1.0, 0.0, 0.0, 0.0])
        self._v_z = 0.0
        self._v_h = np.zeros(2)     # dead-reckoned horizontal velocity (NED x, y)
        self._pending: list = []    # (gyro, accel, dt) not yet integrated
        self.omega = np.zeros(3)
        self._gyro = None
        self._t_imu_prev = None
        self._t_int = 0.0        # vertical-speed integrator (N)
        self._land_timer = 0.0
        self._fresh_since = None   # DESCENT: since when every required input is fresh again
        self._vz_fb = 0.0          # vertical speed the fallback law last used (NED, m/s)
        self._vz_fb_fresh = False  # ... and whether it came from a fresh estimate (else dead-reckoned)
        self._sink_src = None      # DESCENT: the source the touchdown detector watches
        self._sinking = False      # DESCENT: reached the descent speed...
        self.nav_valid = False     # the last estimate may anchor the velocities (position std within limits)
        self.hover_learned = self.hover_thrust   # vertical thrust of normal flight, low-passed (N)
        self._t_cmd_learn = None
        self._fz_lp = -G0          # specific force along body z, low-passed over ~50 ms (m/s^2)
        self._touched = False      # ... and stopped again: on the ground
        self._fb_cmd = InnerCommand(mode=MODE_RATES, thrust=self.hover_thrust)
        self._rotor = np.zeros(4)

    # ------------------------------------------------------------------ inputs
    def feed_estimate(self, nav: NavState, t: float, pos_std: float | None = None) -> bool:
        """``pos_std``: the estimate's position standard deviation (m, largest axis) when it has one."""
        if not (_finite(nav.r) and _finite(nav.v) and _finite(nav.q) and _finite(nav.omega)) or \
                not float(np.dot(nav.q, nav.q)) > 0.25:
            self.rejected["estimate"] += 1
            return False
        self.nav = nav
        self.pos_std = pos_std if pos_std is not None and math.isfinite(pos_std) else None
        self.t_est = float(t)
        lim = self.p["flight_max_pos_std"]
        self.nav_valid = not (lim > 0.0 and self.pos_std is not None
                              and self.pos_std > self.p["anchor_pos_std_fraction"] * lim)
        if self.nav_valid:
            self._pending.clear()       # the dead reckoning starts again from this estimate
            self._v_z = float(nav.v[2])
            self._v_h[0], self._v_h[1] = float(nav.v[0]), float(nav.v[1])
        else:
            # too uncertain to anchor velocities (a coasting observer): keep dead-reckoning them from the
            # last valid estimate (the samples so far with the attitude they were taken in), only the
            # attitude is taken over
            self._catch_up()
        self._q = quat_normalize(np.asarray(nav.q, dtype=float))
        self.omega = np.array(nav.omega, dtype=float)
        return True

    def feed_command(self, cmd: InnerCommand, t: float) -> bool:
        fields = (cmd.rates, cmd.rates_dot, cmd.g_xy, cmd.q, cmd.ang_accel)
        if not (all(_finite(a) for a in fields) and _finite((cmd.thrust, cmd.thrust_rate, cmd.yaw_rate))):
            self.rejected["command"] += 1
            return False
        self.cmd = cmd
        t = float(t)
        if self.state == ARMED:
            # the hover thrust of normal flight: vertical component of the commanded thrust, low-passed while
            # airborne-like (above the ground-detection fraction: not the ramp on the ground)
            cz = cos_tilt(self._q)
            tv = float(cmd.thrust) * cz
            h = t - self._t_cmd_learn if self._t_cmd_learn is not None else 0.0
            if 0.0 < h < 0.5 and cz > 0.5 and tv > self.p["land_thrust_fraction"] * self.hover_thrust:
                self.hover_learned += min(h / self.p["hover_learn_tau"], 1.0) * (tv - self.hover_learned)
            self._t_cmd_learn = t
        self.t_cmd = t
        return True

    def feed_imu(self, gyro, accel, t: float) -> bool:
        """Gyro (rad/s) and specific force (m/s^2) in FRD; propagates the fallback attitude / v_z."""
        if not (_finite(gyro) and _finite(accel)) or len(gyro) != 3 or len(accel) != 3:
            self.rejected["imu"] += 1
            return False
        t = float(t)
        g = np.asarray(gyro, dtype=float)
        dt = t - self._t_imu_prev if self._t_imu_prev is not None else 0.0
        if 0.0 < dt < 0.1:
            self._fz_lp += min(dt / 0.05, 1.0) * (float(accel[2]) - self._fz_lp)
            if self.t_est < t:
                # integrated only when the fallback reads it (most samples are superseded by the next
                # estimate first: 12 of the rate loop's ~140 us per sample saved); bounded if nobody reads
                self._pending.append((g.tolist(), np.array(accel, dtype=float), dt))   # copies: callers reuse
                if len(self._pending) > self.MAX_PENDING:
                    self._catch_up()
        self._t_imu_prev = t
        self.omega = g
        self.t_imu = t
        return True

    #: IMU samples kept for the lazy dead reckoning before they are integrated anyway
    MAX_PENDING = 64

    def _catch_up(self) -> None:
        """Integrate the pending IMU samples into the dead-reckoned attitude and velocity, in order."""
        if not self._pending:
            return
        tau = self.p["hold_velocity_tau"]
        q, v_h = self._q, self._v_h
        for g, accel, dt in self._pending:
            q = quat_integrate(q, g, dt)
            a = dcm_from_quat(q) @ np.asarray(accel, dtype=float)      # specific force in W
            self._v_z += (float(a[2]) + G0) * dt
            leak = 1.0 - min(dt / tau, 1.0)
            v_h[0] = (v_h[0] + float(a[0]) * dt) * leak
            v_h[1] = (v_h[1] + float(a[1]) * dt) * leak
        self._q = q
        self._pending.clear()

    @property
    def q(self) -> np.ndarray:
        """Dead-reckoned attitude q_NED_FRD."""
        self._catch_up()
        return self._q

    @q.setter
    def q(self, value) -> None:
        self._catch_up()
        self._q = np.asarray(value, dtype=float)

    @property
    def v_z(self) -> float:
        """Dead-reckoned vertical speed (NED, m/s)."""
        self._catch_up()
        return self._v_z

    @v_z.setter
    def v_z(self, value: float) -> None:
        self._catch_up()
        self._v_z = float(value)

    @property
    def v_h(self) -> np.ndarray:
        """Dead-reckoned horizontal velocity (NED x, y; leaky)."""
        self._catch_up()
        return self._v_h

    # ------------------------------------------------------------------ checks
    def stale_inputs(self, t: float) -> list:
        """The required inputs that are stale (or, the estimate, too uncertain: ``flight_max_pos_std``)."""
        p = self.p
        out = []
        fresh = t - self.t_est <= p["estimate_timeout"]
        if p["require_estimate"] and not fresh:
            out.append("estimate")
        lim = p["flight_max_pos_std"]
        if self.state != ARMED:
            lim *= 0.5              # hysteresis: back to normal flight only on an estimate well inside the limit
        if lim > 0.0 and fresh and self.pos_std is not None and self.pos_std > lim:
            # also where the estimate is not a required input (the rate loop: the position loop upstream
            # flies on it, so a fresh but uncertain estimate steers the vehicle away)
            out.append(f"estimate (position std {self.pos_std:.2f} m > {lim:g} m, flight_max_pos_std)")
        if p["require_command"] and t - self.t_cmd > p["command_timeout"]:
            out.append("command")
        if p["require_imu"] and t - self.t_imu > p["imu_timeout"]:
            out.append("imu")
        return out

    def _set(self, state: int, t: float, reason: str) -> None:
        if state != self.state:
            self.state_changed = True
        self.state = state
        self.t_state = float(t)
        self.reason = reason

    def arm(self, t: float) -> bool:
        """Explicit arming; refused (False, ``reason`` says why) while a required input is stale."""
        if self.state == ARMED:
            return True
        if self.state != DISARMED:
            self.reason = f"arm refused: in state {STATE_NAMES[self.state]}"
            return False
        stale = self.stale_inputs(t)
        if stale:
            self.reason = f"arm refused: stale or invalid input(s) {stale}"
            return False
        bad = self.prearm_estimate_problem(t)
        if bad:
            self.reason = f"arm refused: {bad}"
            return False
        self._fallback_times.clear()
        self.unreliable = False
        self._set(ARMED, t, "armed")
        return True

    def prearm_estimate_problem(self, t: float) -> str | None:
        """Pre-arm checks on a fresh state estimate (an estimator that diverged on the ground, e.g. with
        its aiding rejected, must not be flown: the controller would chase its error): the vehicle at
        rest (``arm_max_speed``) and the estimate converged (``arm_max_pos_std``). None = fine, or no
        fresh estimate to judge (whether one is required is ``require_estimate``'s business)."""
        p = self.p
        if self.nav is None or t - self.t_est > p["estimate_timeout"]:
            return None
        speed = float(np.linalg.norm(self.nav.v))
        if p["arm_max_speed"] > 0.0 and speed > p["arm_max_speed"]:
            return f"estimate not at rest (|v| = {speed:.2f} m/s > arm_max_speed {p['arm_max_speed']})"
        if p["arm_max_pos_std"] > 0.0 and self.pos_std is not None and self.pos_std > p["arm_max_pos_std"]:
            return (f"estimate not converged (position std {self.pos_std:.3f} m > arm_max_pos_std "
                    f"{p['arm_max_pos_std']})")
        return None

    def recovery_estimate_problem(self, t: float) -> str | None:
        """In-flight checks before leaving the descent for normal flight: a fresh estimate that has
        converged (``arm_max_pos_std``) and whose speed is plausible (``recover_max_speed``). None = fine."""
        p = self.p
        if self.nav is None or t - self.t_est > p["estimate_timeout"]:
            return "no fresh estimate" if p["require_estimate"] else None
        speed = float(np.linalg.norm(self.nav.v))
        if speed > p["recover_max_speed"]:
            return f"estimate speed {speed:.2f} m/s > recover_max_speed {p['recover_max_speed']}"
        if p["arm_max_pos_std"] > 0.0 and self.pos_std is not None and self.pos_std > p["arm_max_pos_std"]:
            return f"estimate not converged (position std {self.pos_std:.3f} m)"
        return None

    def resume_in_flight(self, t: float, thrust: float | None = None) -> None:
        """In-air restart: this rate loop replaces one that died while flying (the bring-up restarted
        it and its resume record says so). Start in ``FALLBACK_HOVER`` (level, vertical speed held) from
        ``thrust`` (the last commanded thrust, N; hover if unknown); the normal recovery then hands back
        to the outer loop once every input is fresh."""
        self.cmd = None
        self._enter_fallback(t, "resumed in flight after a restart")
        if thrust is not None and math.isfinite(thrust):
            th = min(max(float(thrust), self.t_min), self.t_max)
            self._t_int = th - self.hover_thrust
            self.hover_learned = th     # the best knowledge of the hover thrust this process has

    def disarm(self, t: float, reason: str = "disarm requested") -> None:
        """Always accepted: rotors stop at once."""
        self._set(DISARMED, t, reason)

    def update(self, t: float, dt: float = 0.0) -> int:
        """Advance the state machine to time ``t``; returns the state."""
        self.state_changed = False
        p = self.p
        s = self.state
        if s == ARMED:
            stale = self.stale_inputs(t)
            if stale:
                self.stale_events += 1
                w = self._fallback_times
                w.append(t)
                while w and w[0] < t - p["fallback_window"]:
                    w.pop(0)
                if 0 < p["max_fallbacks"] <= len(w):
                    self.unreliable = True
                self._enter_fallback(t, f"stale or invalid input(s) {stale}" + (
                    f"; {len(w)} fallbacks in {p['fallback_window']:g} s: inputs unreliable, landing"
                    if self.unreliable else ""))
        elif s == FALLBACK_HOVER:
            stale = self.stale_inputs(t)
            if not stale and p["recover"] and not self.unreliable:
                self._set(ARMED, t, "inputs recovered")
            elif t - self.t_state >= p["fallback_hover_time"]:
                self._land_timer = 0.0
                self._set(DESCENT, t, "descending after fallback hover")
        elif s == DESCENT:
            # touched down (it was sinking and is not any more): landed is final, no take-off on recovery.
            # Judged on one vertical-speed source: a restarted estimator comes back with v = 0 while the
            # dead reckoning said "sinking" - that switch is not a touchdown (seen: no recovery, landed).
            if self._vz_fb_fresh != self._sink_src:
                self._sink_src = self._vz_fb_fresh
                self._sinking = False
            if self._vz_fb > 0.5 * p["descent_rate"]:
                self._sinking = True
            elif self._sinking and abs(self._vz_fb) < p["land_speed"]:
                self._touched = True
            fresh = p["recover"] and p["recover_in_descent_s"] > 0.0 and not self._touched \
                and not self.unreliable and not self.stale_inputs(t)
            self._fresh_since = (self._fresh_since if self._fresh_since is not None else t) if fresh else None
            if fresh and t - self._fresh_since >= p["recover_in_descent_s"]:
                bad = self.recovery_estimate_problem(t)
                if bad is None:
                    self._fresh_since = None
                    self._set(ARMED, t, "inputs recovered during the descent")
                    return self.state
                self.reason = f"descending: not recovering, {bad}"
            if t - self.t_state >= p["descent_max_time"]:
                self._set(LANDED, t, "descent time-out")
            elif self._land_timer >= p["land_detect_time"]:
                self._set(LANDED, t, "ground detected")
        elif s == LANDED:
            if t - self.t_state >= p["idle_time"]:
                self._set(DISARMED, t, "disarmed after landing")
        return self.state

    def _enter_fallback(self, t: float, reason: str) -> None:
        # the thrust integrator starts from the hover thrust learned in normal flight: the fallback's aim is
        # a hover, and the last command can be anything (a manoeuvre, or the minimum in a loop that went
        # wrong: a fallback started there dropped 3 m before its integrator caught up)
        self._t_int = self.hover_learned - self.hover_thrust
        self._land_timer = 0.0
        self._sinking = self._touched = False
        self._sink_src = None
        self._set(FALLBACK_HOVER, t, reason)

    @property
    def flying(self) -> bool:
        return self.state in (ARMED, FALLBACK_HOVER, DESCENT)

    @property
    def following(self) -> bool:
        """The rate loop flies the outer loop's commands (ARMED). This is the ``armed`` topic the position
        controller reads: during the fallback it keeps its state reset to the vehicle's, so it takes over
        again without a bump when the supervisor recovers."""
        return self.state == ARMED

    # ------------------------------------------------------------------ fallback law
    def fallback_command(self, t: float, dt: float) -> InnerCommand:
        """MODE_RATES command for FALLBACK_HOVER / DESCENT (horizontal braking, vertical-speed hold /
        descent).

        Uses the last good estimate when it is fresh, the dead-reckoned attitude and velocity otherwise.
        The returned object is reused on every call.
        """
        p = self.p
        fresh = t - self.t_est <= p["estimate_timeout"] and self.nav is not None and self.nav_valid
        q = self.q
        v_z = float(self.nav.v[2]) if fresh else self.v_z
        vx, vy = (float(self.nav.v[0]), float(self.nav.v[1])) if fresh else (self.v_h[0], self.v_h[1])
        self._vz_fb = v_z
        self._vz_fb_fresh = fresh
        m = dcm_from_quat(q)
        # braking acceleration (NED, horizontal), the body z axis turned onto u = g - a_d (u_B = M_BW u)
        kv, amax = p["hold_velocity_gain"], p["hold_accel_max"]
        ax, ay = -kv * vx, -kv * vy
        an = math.hypot(ax, ay)
        if an > amax > 0.0:
            ax, ay = ax * amax / an, ay * amax / an
        elif amax <= 0.0:
            ax = ay = 0.0
        gx = -ax * m[0, 0] - ay * m[1, 0] + G0 * m[2, 0]
        gy = -ax * m[0, 1] - ay * m[1, 1] + G0 * m[2, 1]
        gz = -ax * m[0, 2] - ay * m[1, 2] + G0 * m[2, 2]
        gz_b = max(gz, 0.2 * G0)
        k = p["level_gain"]
        cmd = self._fb_cmd
        cmd.mode = MODE_RATES
        cmd.rates[0] = -k * gy / gz_b
        cmd.rates[1] = k * gx / gz_b
        cmd.rates[2] = 0.0
        cmd.rates_dot[:] = 0.0
        vz_d = p["descent_rate"] if self.state == DESCENT else 0.0
        e = vz_d - v_z                      # NED: positive = should sink faster
        if dt > 0.0:
            self._t_int -= self.mass * p["vz_integral_gain"] * e * dt
            lo = self.t_min - self.hover_thrust
            hi = self.t_max - self.hover_thrust
            self._t_int = lo if self._t_int < lo else hi if self._t_int > hi else self._t_int
        a_z_d = p["vz_gain"] * e            # desired downward acceleration
        cz = max(m[2, 2], 0.2)              # tilt compensation: cos of the body z axis from the vertical
        thrust = (self.mass * (G0 - a_z_d) + self._t_int) / cz
        if not fresh:
            # blind: no more vertical thrust than the hover thrust of normal flight (+ the margin), so a
            # drifting dead-reckoned v_z cannot make it climb; the integrator does not wind past the cap
            m_ = p["blind_thrust_margin"]
            if self.state == DESCENT:
                # the dead-reckoned v_z drifts without bound: the cap falls with the time spent descending
                # blind (down to land_thrust_fraction of the hover), so the vehicle comes down whatever the
                # drift, and the touchdown shows as the ground carrying part of the weight (below)
                ramp = p["blind_descent_ramp"] * max(0.0, t - self.t_state)
                cap = max((1.0 + m_ - ramp) * self.hover_learned, p["land_thrust_fraction"] * self.hover_learned)
            else:
                cap = (1.0 + m_) * self.hover_learned
            if thrust * cz > cap:
                thrust = cap / cz
                self._t_int = min(self._t_int, cap - self.mass * (G0 - a_z_d))
        thrust = self.t_min if thrust < self.t_min else self.t_max if thrust > self.t_max else thrust
        cmd.thrust = thrust
        cmd.thrust_rate = 0.0
        cmd.t = float(t)
        if self.state == DESCENT and dt > 0.0:
            low = thrust <= p["land_thrust_fraction"] * self.hover_thrust
            slow = abs(v_z) < p["land_speed"]
            # blind, the dead-reckoned v_z drifts: the touchdown shows as the ground carrying part of the
            # weight, the specific force above what the commanded thrust gives in the air (calibrated by
            # the hover thrust learned in flight: hover_learned <-> g)
            supported = (not fresh and self.hover_learned > 0.0
                         and -self._fz_lp - G0 * thrust * cz / self.hover_learned > p["blind_support_g"] * G0)
            self._land_timer = self._land_timer + dt if ((low and slow) or supported) else 0.0
        return cmd

    def select_command(self, t: float, dt: float) -> InnerCommand | None:
        """The command the rate loop should use now: the last good one when ARMED, the fallback
        command in FALLBACK_HOVER / DESCENT, ``None`` when the rotors must idle or stop."""
        if self.state == ARMED:
            return self.cmd
        if self.state in (FALLBACK_HOVER, DESCENT):
            return self.fallback_command(t, dt)
        return None

    def gate(self, n) -> np.ndarray:
        """Final rotor command for the state: zeros when DISARMED, idle when LANDED, else sanitized."""
        if self.state == DISARMED:
            self._rotor[:] = 0.0
            return self._rotor
        if self.state == LANDED:
            self._rotor[:] = self.p["idle_rotor_speed"]
            return self._rotor
        return sanitize_rotor_command(n, fallback=0.0, out=self._rotor)
