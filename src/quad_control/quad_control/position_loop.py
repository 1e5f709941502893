"""The position loop of the flight core: the selected position design (default b2, RD3 NDI, thesis
§6.1.2) + heading (§6.1.4) + estimate freshness + the setpoint watchdog, ROS-free. What the
``position_controller`` node runs.

Per estimate (:meth:`PositionLoop.step`):

* a stale estimate (older than ``estimate_timeout`` at ``t``, or from the future) is refused: no
  command, so the inner loop's supervisor takes over (level hover, then controlled descent);
* at most ``rate_hz`` steps, ``dt`` from the estimate stamps (clamped to [0.1 ms, 50 ms]);
* while disarmed the design is kept reset to the vehicle (no wind-up on the ground, no bump at take-off);
* the specific force of the acceleration feedback: ``specific_force_source = observer`` uses the
  estimate's filtered acceleration, ``f_B = M_BW (a_W - g_W)`` (eq. 4.22 inverted), when the caller
  gives it, else the estimate's specific force (accelerometer);
* armed, the reference passes the :class:`~quad_control.setpoint_watchdog.SetpointWatchdog` (hold, then
  land without reference); ``disarm_request`` is set once when it landed.

Parameters (nested dict, the node's names)::

    {"design": "b2", "rate_hz": 500.0, "estimate_timeout": 0.1, "specific_force_source": "observer",
     <watchdog keys>, "gains": {...}, "position": {...}, "heading": {...}}
"""
from __future__ import annotations

import math

import numpy as np

from quad_common.params import ParamError, ParamSpec, validate
from quad_common.rotations import G0, dcm_from_quat
from quad_common.types import InnerCommand, NavState, RefState
from quad_common.vehicle import VehicleParams

from .designs import POSITION_DESIGNS, make_position_controller, position_specs
from .gains import GAINS_SPECS, design_b2
from .heading import HEADING_SPECS
from .setpoint_watchdog import LANDED, NORMAL, STATE_NAMES, WATCHDOG_SPECS, SetpointWatchdog

POSITION_LOOP_SPECS = [
    ParamSpec("design", "b2", "position control design (thesis §6): b2 RD3+RD1 (default), b1g/b1e RD2+RD2 with "
              "gravity vector / Euler angles, a RD4, g1/g2 backstepping, h command-filtered backstepping",
              choices=POSITION_DESIGNS, read_only=True),
    ParamSpec("rate_hz", 500.0, "maximum control rate (Hz); one step per fresh estimate", 10.0, 2000.0),
    ParamSpec("estimate_timeout", 0.1, "estimate older than this (sim s) is stale: stop commanding", 0.001, 10.0),
    ParamSpec("specific_force_source", "observer", "specific force for the acceleration feedback: 'observer' = "
              "M_BW (a_W - g_W) from the estimate's acceleration (filtered, bias-corrected) while the estimator is "
              "aided, else the accelerometer; 'accelerometer' = always the estimate's specific force",
              choices=("observer", "accelerometer")),
] + WATCHDOG_SPECS

FUTURE_TOLERANCE = 0.05     # an estimate stamped more than this (s) after ``t`` is refused
DT_MIN, DT_MAX = 1e-4, 0.05  # step period clamp (s)


def position_loop_blocks(design: str) -> dict:
    """Parameter blocks of the position loop for ``design``: {prefix: specs}."""
    return {"gains": GAINS_SPECS, "position": position_specs(design), "heading": HEADING_SPECS}


class PositionLoop:
    """Selected design + heading + freshness + setpoint watchdog (see the module doc)."""

    def __init__(self, vehicle: VehicleParams, params: dict | None = None):
        from .inner_loop import nest_params
        self.vehicle = vehicle
        params = dict(params or {})
        top, given = nest_params(params, ("gains", "position", "heading"))
        cfg = validate(POSITION_LOOP_SPECS, top, allow_unknown=True)
        self.cfg = cfg
        self.design = cfg["design"]
        specs = position_loop_blocks(self.design)
        self.blocks = {k: validate(s, given.get(k, {})) for k, s in specs.items()}
        try:
            self._build()
            self.watchdog = SetpointWatchdog({sp.name: cfg[sp.name] for sp in WATCHDOG_SPECS}, vehicle)
        except ParamError:
            raise
        except ValueError as e:
            raise ParamError(str(e)) from e
        self._use_accel = cfg["specific_force_source"] == "observer"
        self.period = 1.0 / cfg["rate_hz"]
        self.reset()

    def _build(self) -> None:
        self.gains = design_b2(self.blocks["gains"], self.vehicle.tau_motor)
        self.ctrl = make_position_controller(self.design, self.vehicle, self.blocks["position"], gains=self.gains,
                                             heading_params=self.blocks["heading"])

    # ------------------------------------------------------------------ life cycle
    def reset(self, nav: NavState | None = None, t: float | None = None) -> None:
        """Disarmed, no reference; the design reset to ``nav``'s specific force if given."""
        self.armed = False
        self.ref = RefState()
        self.have_ref = False
        self.t_ref = -math.inf
        self.t_last: float | None = None
        self.have_f = nav is not None
        self._nav = NavState()
        self.nav = NavState() if nav is None else nav
        self.cmd: InnerCommand | None = None
        self.disarm_request = False
        self.rejected = 0
        self.last_refusal = ""
        self.watchdog.reset()
        self.watchdog_changed = False
        self.ctrl.reset(self.nav.f_b if self.have_f else None, None)

    def set_param(self, block: str, name: str, value) -> None:
        """Change one block parameter while disarmed (raises ValueError and keeps the old design)."""
        if block not in self.blocks:
            raise ValueError(f"unknown position-loop parameter block {block!r}")
        if self.armed:
            raise ValueError("controller parameters can only be changed while disarmed")
        old_b, old = self.blocks, (self.gains, self.ctrl)
        self.blocks = {k: dict(v) for k, v in old_b.items()}
        self.blocks[block] = validate(position_loop_blocks(self.design)[block], {**old_b[block], name: value})
        try:
            self._build()
        except ValueError:
            self.blocks = old_b
            self.gains, self.ctrl = old
            raise

    def set_armed(self, armed: bool) -> None:
        """The inner loop's ``following`` flag: on arming the design restarts from the estimate."""
        if armed and not self.armed:
            self.ctrl.reset(self.nav.f_b if self.have_f else None, None)
            self.t_last = None
            if self.watchdog.state == LANDED:
                self.watchdog.reset()
            self.disarm_request = False
        self.armed = bool(armed)

    def feed_reference(self, ref: RefState, t: float) -> bool:
        """A reference (from the reference generator) received at ``t``; refused if non-finite."""
        vals = (ref.r, ref.v, ref.a, ref.j, ref.s)
        try:
            ok = all(np.all(np.isfinite(x)) for x in vals) and all(
                math.isfinite(x) for x in (ref.yaw, ref.yaw_rate, ref.yaw_acc, t))
        except TypeError:
            ok = False
        if not ok:
            self.rejected += 1
            self.last_refusal = "reference non-finite"
            return False
        self.ref = ref
        self.have_ref = True
        self.t_ref = float(t)
        return True

    def fresh(self, nav: NavState, t: float) -> bool:
        """The estimate is usable at ``t`` (not stale, not from the future)."""
        return not (t - nav.t > self.cfg["estimate_timeout"] or nav.t > t + FUTURE_TOLERANCE)

    # ------------------------------------------------------------------ the step
    def step(self, nav: NavState, t: float | None = None, a_w=None) -> InnerCommand | None:
        """One step on the estimate ``nav`` at time ``t`` (default ``nav.t``) -> the inner command (owned by
        the design, updated in place), or None (stale estimate, no reference yet, or rate-limited).

        ``a_w``: the estimator's filtered acceleration (NED, m/s^2) when it has one: with
        ``specific_force_source = observer`` the design's specific force is ``M_BW (a_W - g_W)``."""
        now = nav.t if t is None else float(t)
        if not self.fresh(nav, now):
            self.rejected += 1
            self.last_refusal = "stale or future stamp"
            return None
        own = self._nav            # a copy: the caller's estimate is not altered
        own.r[:] = nav.r
        own.v[:] = nav.v
        own.q[:] = nav.q
        own.omega[:] = nav.omega
        own.f_b[:] = nav.f_b
        own.t = nav.t
        nav = own
        if self._use_accel and a_w is not None:
            a = np.asarray(a_w, dtype=float)
            if a.shape == (3,) and np.all(np.isfinite(a)):
                nav.f_b[:] = dcm_from_quat(nav.q).T @ (a - (0.0, 0.0, G0))
        self.have_f = True
        self.nav = nav
        if not self.have_ref:
            return None
        ts = nav.t          # step on the estimate's own time stamp
        tl = self.t_last
        if tl is not None and ts - tl < self.period - 1e-6:
            return None
        dt = self.period if tl is None else min(max(ts - tl, DT_MIN), DT_MAX)
        self.t_last = ts
        ctrl = self.ctrl
        if not self.armed:
            ctrl.reset(nav.f_b, None)
        w = self.watchdog
        before = w.state
        ref = w.select(now, self.ref, self.t_ref, nav.r, nav.v, dt,
                       thrust=self.cmd.thrust if self.cmd is not None else None) if self.armed else self.ref
        self.watchdog_changed = w.state != before
        if self.watchdog_changed and w.state == LANDED:
            self.disarm_request = True
        cmd = ctrl.step(nav, ref, dt)
        cmd.t = nav.t
        self.cmd = cmd
        return cmd

    # ------------------------------------------------------------------ reporting
    @property
    def setpoint_state(self) -> int:
        return self.watchdog.state

    def status(self) -> dict:
        st = dict(self.ctrl.status()) if hasattr(self.ctrl, "status") else {}
        st.update({"design": self.design, "armed": self.armed, "have_reference": self.have_ref,
                   "setpoints": STATE_NAMES[self.watchdog.state], "setpoint_reason": self.watchdog.reason,
                   "setpoint_stale_events": self.watchdog.events, "disarm_request": self.disarm_request,
                   "loop_rejected": self.rejected, "setpoints_normal": self.watchdog.state == NORMAL,
                   "thrust": float(self.cmd.thrust) if self.cmd is not None else float("nan")})
        if self.cmd is None:
            st["thrust"] = float(self.vehicle.hover_thrust)
        return st
