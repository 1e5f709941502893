"""What the position loop flies when the reference stream stops (pure core, no ROS).

The reference (thesis §6.3, from the ``reference_model`` node) is the position loop's only setpoint.
When it stops (the reference model died, the link to the ground station is gone):

1. ``HOLD`` after ``reference_timeout``: a local 4th-order reference model (thesis §6.3,
   ``quad_reference.reference_model4``, poles at ``-hold_omega``) engages from the last reference
   state (r, v, a, jerk, heading) with that position as its goal, so a reference that was moving
   brakes within the model's limits and returns to the point where the setpoints stopped;
2. ``LAND`` after ``land_after`` more seconds of silence: the model's goal moves to 10 cm below
   ``ground_z`` (NED, the world frame's ground, 0 at the take-off site), its vertical speed limited to
   ``land_rate``;
3. ``LANDED`` once the estimate has stayed slower than 0.2 m/s for ``land_detect_time`` either within
   ``land_detect_height`` of the ground or with the commanded thrust below ``land_thrust_fraction`` of
   the hover thrust (the ground pushes back: a take-off site that is not at ``ground_z``): the node then
   asks the rate loop to disarm (once).

A fresh reference during ``HOLD`` or ``LAND`` resumes normal flight at once; ``LANDED`` is final until
the vehicle is re-armed (:meth:`SetpointWatchdog.reset`).
"""
from __future__ import annotations

import math

import numpy as np

from quad_common.params import ParamSpec, validate
from quad_common.types import RefState
from quad_reference.reference_model4 import ReferenceModel4

NORMAL, HOLD, LAND, LANDED = 0, 1, 2, 3
STATE_NAMES = {NORMAL: "NORMAL", HOLD: "HOLD", LAND: "LAND", LANDED: "LANDED"}

WATCHDOG_PARAMS = [
    ParamSpec("reference_timeout", 0.5, "reference older than this is stale: hover at the last reference position (s)",
              0.001, 10.0),
    ParamSpec("land_after", 5.0, "hover this long on a stale reference, then land; 0 = hover until it returns (s)",
              0.0, 600.0),
    ParamSpec("land_rate", 0.3, "descent speed of the landing without reference (m/s)", 0.05, 3.0),
    ParamSpec("hold_omega", 2.0, "poles of the hold / landing reference model (rad/s)", 0.1, 10.0),
    ParamSpec("ground_z", 0.0, "ground height in the world frame (NED z, m; 0 = the take-off site)", -1e4, 1e4),
    ParamSpec("land_detect_height", 0.15, "landed when the estimate is this close to the ground... (m)", 0.01, 2.0),
    ParamSpec("land_detect_time", 1.0, "... and slow for this long (s)", 0.05, 30.0),
    ParamSpec("land_thrust_fraction", 0.7, "... or the commanded thrust below this fraction of the hover thrust",
              0.05, 1.0),
]


class SetpointWatchdog:
    def __init__(self, params: dict | None = None, vehicle=None):
        self.p = validate(WATCHDOG_PARAMS, params or {}, allow_unknown=True)
        self.model = ReferenceModel4({"omega": self.p["hold_omega"], "v_max_z": self.p["land_rate"],
                                      "capture_min": [-1e5] * 3, "capture_max": [1e5] * 3}, vehicle)
        self.held = self.model.out
        self.hover_thrust = float(vehicle.hover_thrust) if vehicle is not None else None
        self.state = NORMAL
        self.reason = "reference fresh"
        self.t_state = -math.inf
        self._t_slow = None
        self.events = 0                    # times the reference went stale while flying

    def reset(self) -> None:
        self.state, self.reason, self._t_slow = NORMAL, "reset", None

    def _set(self, state: int, t: float, reason: str) -> None:
        self.state, self.t_state, self.reason = state, float(t), reason

    def select(self, t: float, ref: RefState, t_ref: float, nav_r, nav_v, dt: float,
               thrust: float | None = None) -> RefState:
        """The reference to fly at time ``t`` given the last received ``ref`` (arrived at ``t_ref``), the
        estimate (``nav_r``, ``nav_v``, NED) and the last commanded ``thrust`` (N). Returns ``ref`` itself
        while it is fresh, else the held one."""
        p = self.p
        stale = t - t_ref > p["reference_timeout"]
        if self.state == LANDED:
            return self.held
        if not stale:
            if self.state != NORMAL:
                self._set(NORMAL, t, "reference back")
            return ref
        if self.state == NORMAL:
            self.model.reset(ref.r, ref.v, ref.a, ref.j, yaw=ref.yaw, yaw_rate=ref.yaw_rate, t=t)
            self.events += 1
            self._set(HOLD, t, f"reference stale for {t - t_ref:.2f} s: hovering at the last reference position")
            return self.held
        if self.state == HOLD and p["land_after"] > 0.0 and t - self.t_state >= p["land_after"]:
            r = self.model.out.r
            self.model.set_goal((r[0], r[1], p["ground_z"] + 0.1))     # 10 cm into the ground: contact
            self._set(LAND, t, "no reference: landing")
        if dt > 0.0:
            self.model.step(min(dt, 0.1))
        if self.state == LAND:
            low = p["ground_z"] - float(nav_r[2]) < p["land_detect_height"]
            if not low and thrust is not None and self.hover_thrust is not None:
                low = thrust < p["land_thrust_fraction"] * self.hover_thrust
            slow = float(np.linalg.norm(nav_v)) < 0.2
            if low and slow:
                self._t_slow = t if self._t_slow is None else self._t_slow
                if t - self._t_slow >= p["land_detect_time"]:
                    self._set(LANDED, t, "landed without reference")
            else:
                self._t_slow = None
        return self.held
