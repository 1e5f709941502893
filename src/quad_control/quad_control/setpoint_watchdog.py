"""What the position loop flies when the reference stream stops (pure core, no ROS).

The reference (thesis §6.3, from the ``reference_model`` node) is the position loop's only setpoint.
When it stops (the reference model died, the link to the ground station is gone):

1. ``HOLD`` after ``reference_timeout``: hover at the last reference position and heading, every
   derivative zero (a reference that was moving is not extrapolated);
2. ``LAND`` after ``land_after`` more seconds of silence: the held position descends at
   ``land_rate`` to ``ground_z`` (NED, the world frame's ground, 0 at the take-off site);
3. ``LANDED`` once the estimate has stayed within ``land_detect_height`` of the ground, slower than
   0.2 m/s, for ``land_detect_time``: the node then asks the rate loop to disarm (once).

A fresh reference during ``HOLD`` or ``LAND`` resumes normal flight at once; ``LANDED`` is final until
the vehicle is re-armed (:meth:`SetpointWatchdog.reset`).
"""
from __future__ import annotations

import math

import numpy as np

from quad_common.params import ParamSpec, validate
from quad_common.types import RefState

NORMAL, HOLD, LAND, LANDED = 0, 1, 2, 3
STATE_NAMES = {NORMAL: "NORMAL", HOLD: "HOLD", LAND: "LAND", LANDED: "LANDED"}

WATCHDOG_SPECS = [
    ParamSpec("reference_timeout", 0.5, "reference older than this is stale: hover at the last reference position (s)",
              0.001, 10.0),
    ParamSpec("land_after", 5.0, "hover this long on a stale reference, then land; 0 = hover until it returns (s)",
              0.0, 600.0),
    ParamSpec("land_rate", 0.3, "descent speed of the landing without reference (m/s)", 0.05, 3.0),
    ParamSpec("ground_z", 0.0, "ground height in the world frame (NED z, m; 0 = the take-off site)", -1e4, 1e4),
    ParamSpec("land_detect_height", 0.15, "landed when the estimate is this close to the ground... (m)", 0.01, 2.0),
    ParamSpec("land_detect_time", 1.0, "... and slow for this long (s)", 0.05, 30.0),
]


class SetpointWatchdog:
    def __init__(self, params: dict | None = None):
        self.p = validate(WATCHDOG_SPECS, params or {}, allow_unknown=True)
        self.held = RefState()
        self.state = NORMAL
        self.reason = "reference fresh"
        self.t_state = -math.inf
        self._t_slow = None
        self.events = 0                    # times the reference went stale while flying

    def reset(self) -> None:
        self.state, self.reason, self._t_slow = NORMAL, "reset", None

    def _set(self, state: int, t: float, reason: str) -> None:
        self.state, self.t_state, self.reason = state, float(t), reason

    def select(self, t: float, ref: RefState, t_ref: float, nav_r, nav_v, dt: float) -> RefState:
        """The reference to fly at time ``t`` given the last received ``ref`` (arrived at ``t_ref``) and the
        estimate (``nav_r``, ``nav_v``, NED). Returns ``ref`` itself while it is fresh, else the held one."""
        p = self.p
        stale = t - t_ref > p["reference_timeout"]
        if self.state == LANDED:
            return self.held
        if not stale:
            if self.state != NORMAL:
                self._set(NORMAL, t, "reference back")
            return ref
        if self.state == NORMAL:
            h = self.held
            h.r[:] = ref.r
            h.v[:] = 0.0
            h.a[:] = 0.0
            h.j[:] = 0.0
            h.s[:] = 0.0
            h.yaw, h.yaw_rate, h.yaw_acc = ref.yaw, 0.0, 0.0
            self.events += 1
            self._set(HOLD, t, f"reference stale for {t - t_ref:.2f} s: hovering at the last reference position")
        if self.state == HOLD and p["land_after"] > 0.0 and t - self.t_state >= p["land_after"]:
            self._set(LAND, t, "no reference: landing")
        if self.state == LAND:
            h = self.held
            g = p["ground_z"]
            if h.r[2] < g:
                h.r[2] = min(g, h.r[2] + p["land_rate"] * max(dt, 0.0))
                h.v[2] = p["land_rate"] if h.r[2] < g else 0.0
            else:
                h.v[2] = 0.0
            low = g - float(nav_r[2]) < p["land_detect_height"]
            slow = float(np.linalg.norm(nav_v)) < 0.2
            if low and slow:
                self._t_slow = t if self._t_slow is None else self._t_slow
                if t - self._t_slow >= p["land_detect_time"]:
                    self._set(LANDED, t, "landed without reference")
            else:
                self._t_slow = None
        self.held.t = t
        return self.held
