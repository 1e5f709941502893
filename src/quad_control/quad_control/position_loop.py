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

from quad_common.finite_check import rows_finite
from quad_common.params import ParamError, ParamSpec, validate
from quad_common.rotations import G0, dcm_from_quat
from quad_common.types import InnerCommand, NavState, RefState
from quad_common.vehicle import VehicleParams

from .core_params import nest_params, rebuild_block
from .designs import POSITION_DESIGNS, make_position_controller, position_specs
from .gains import GAINS_PARAMS, flight_gains
from .heading import HEADING_PARAMS
from .setpoint_watchdog import LANDED, NORMAL, STATE_NAMES, WATCHDOG_PARAMS, SetpointWatchdog

POSITION_LOOP_PARAMS = [
    ParamSpec("design", "b2", "position control design (thesis §6): b2 RD3+RD1 (default), b1g/b1e RD2+RD2 with "
              "gravity vector / Euler angles, a RD4, g1/g2 backstepping, h command-filtered backstepping",
              choices=POSITION_DESIGNS, read_only=True),
    ParamSpec("rate_hz", 500.0, "maximum control rate (Hz); one step per fresh estimate", 10.0, 2000.0),
    ParamSpec("estimate_timeout", 0.1, "estimate older than this (sim s) is stale: stop commanding", 0.001, 10.0),
    ParamSpec("specific_force_source", "observer", "specific force for the acceleration feedback: 'observer' = "
              "M_BW (a_W - g_W) from the estimate's acceleration (filtered, bias-corrected) while the estimator is "
              "aided, else the accelerometer; 'accelerometer' = always the estimate's specific force",
              choices=("observer", "accelerometer")),
    ParamSpec("sync_reference", True, "step on the estimate together with the reference computed for that same "
              "estimate stamp (the reference model steps on every estimate): the step waits for it, at most until "
              "the next estimate arrives; off: step on each estimate with the latest reference"),
] + WATCHDOG_PARAMS

FUTURE_TOLERANCE = 0.05     # an estimate stamped more than this (s) after ``t`` is refused
DT_MIN, DT_MAX = 1e-4, 0.05  # step period clamp (s)


def position_loop_blocks(design: str) -> dict:
    """Parameter blocks of the position loop for ``design``: {prefix: specs}."""
    return {"gains": GAINS_PARAMS, "position": position_specs(design), "heading": HEADING_PARAMS}


def _finite_vectors(*vecs) -> bool:
    """Every element of every vector is a finite number (float arrays read as Python floats in one call:
    ~6x faster per reference than ``np.all(np.isfinite(x))`` per vector). Raises TypeError for a non-number."""
    return rows_finite([a.tolist() if type(a) is np.ndarray else a for a in vecs])


class PositionLoop:
    """Selected design + heading + freshness + setpoint watchdog (see the module doc)."""

    def __init__(self, vehicle: VehicleParams, params: dict | None = None):
        self.vehicle = vehicle
        params = dict(params or {})
        top, given = nest_params(params, ("gains", "position", "heading"))
        cfg = validate(POSITION_LOOP_PARAMS, top, allow_unknown=True)
        self.cfg = cfg
        self.design = cfg["design"]
        specs = position_loop_blocks(self.design)
        self.blocks = {k: validate(s, given.get(k, {})) for k, s in specs.items()}
        try:
            self._build()
            self.watchdog = SetpointWatchdog({sp.name: cfg[sp.name] for sp in WATCHDOG_PARAMS}, vehicle)
        except ParamError:
            raise
        except ValueError as e:
            raise ParamError(str(e)) from e
        self._use_accel = cfg["specific_force_source"] == "observer"
        self.period = 1.0 / cfg["rate_hz"]
        self.reset()

    def _build(self) -> None:
        # the flight core's one gain design (gains.flight_gains): margin-checked on this loop's elements (the
        # position block; the l1 block the inner loop holds at its shipped defaults)
        g, el = flight_gains(self.blocks["gains"], self.vehicle.tau_motor, position_params=self.blocks["position"])
        ctrl = make_position_controller(self.design, self.vehicle, self.blocks["position"], gains=g,
                                        heading_params=self.blocks["heading"])
        self.gains, self.loop_elements, self.ctrl = g, el, ctrl

    # ------------------------------------------------------------------ life cycle
    def reset(self, nav: NavState | None = None, t: float | None = None, thrust: float | None = None) -> None:
        """Disarmed, no reference; the design reset to ``nav``'s specific force if given, its thrust model to
        ``thrust`` (N; None: the thrust that specific force measures, ``-m f_z``)."""
        self.armed = False
        self.ref = RefState()
        self.have_ref = False
        self.t_ref = -math.inf
        self.t_last: float | None = None
        self.have_f = nav is not None
        self._bufs = (NavState(), NavState())
        self._f_imu = (np.zeros(3), np.zeros(3))   # the accelerometer specific force of each buffer
        self._pending: NavState | None = None     # estimate waiting for its reference (sync_reference)
        self.nav = NavState() if nav is None else nav
        self.cmd: InnerCommand | None = None
        self._thrust = 0.0                        # last commanded thrust (the watchdog's landing check)
        self.disarm_request = False
        self.rejected = 0
        self.last_refusal = ""
        self.watchdog.reset()
        self.watchdog_changed = False
        self._reset_thrust = thrust
        self.ctrl.reset(self.nav.f_b if self.have_f else None, thrust)

    def set_param(self, block: str, name: str, value) -> None:
        """Change one block parameter while disarmed (raises ValueError and keeps the old design)."""
        if block not in self.blocks:
            raise ValueError(f"unknown position-loop parameter block {block!r}")
        if self.armed:
            raise ValueError("controller parameters can only be changed while disarmed")
        rebuild_block(self, position_loop_blocks(self.design)[block], block, name, value)

    def set_armed(self, armed: bool) -> None:
        """The inner loop's ``following`` flag: on arming the design restarts from the estimate."""
        if armed and not self.armed:
            # the thrust given to reset() (an in-air start) holds for the arming that follows it
            self.ctrl.reset(self.nav.f_b if self.have_f else None, self._reset_thrust)
            self._reset_thrust = None
            self.t_last = None
            if self.watchdog.state == LANDED:
                self.watchdog.reset()
            self.disarm_request = False
        self.armed = bool(armed)

    def feed_reference(self, ref: RefState, t: float) -> InnerCommand | None:
        """A reference (from the reference generator) received at ``t`` (copied; refused if non-finite).
        Returns the command of an estimate that was waiting for this reference (``sync_reference``), else
        None."""
        try:
            ok = _finite_vectors(ref.r, ref.v, ref.a, ref.j, ref.s) and all(
                math.isfinite(x) for x in (ref.yaw, ref.yaw_rate, ref.yaw_acc, ref.t, t))
        except TypeError:
            ok = False
        if not ok:
            self.rejected += 1
            self.last_refusal = "reference non-finite"
            return None
        own = self.ref
        own.r[:] = ref.r
        own.v[:] = ref.v
        own.a[:] = ref.a
        own.j[:] = ref.j
        own.s[:] = ref.s
        own.yaw, own.yaw_rate, own.yaw_acc, own.t = float(ref.yaw), float(ref.yaw_rate), float(ref.yaw_acc), \
            float(ref.t)
        self.have_ref = True
        self.t_ref = float(t)
        p = self._pending
        if p is not None and own.t >= p.t - 1e-6:
            self._pending = None
            return self._step(p, float(t))
        return None

    def fresh(self, nav: NavState, t: float) -> bool:
        """The estimate is usable at ``t`` (not stale, not from the future)."""
        return not (t - nav.t > self.cfg["estimate_timeout"] or nav.t > t + FUTURE_TOLERANCE)

    # ------------------------------------------------------------------ the step
    def step(self, nav: NavState, t: float | None = None, a_w=None) -> InnerCommand | None:
        """One step on the estimate ``nav`` (copied) at time ``t`` (default ``nav.t``) -> the inner command
        (owned by the design, updated in place), or None: stale estimate, no reference yet, rate-limited,
        or (``sync_reference``) waiting for the reference of this stamp (:meth:`feed_reference` then
        returns the command).

        ``a_w``: the estimator's filtered acceleration (NED, m/s^2) when it has one: with
        ``specific_force_source = observer`` the design's specific force is ``M_BW (a_W - g_W)``."""
        now = nav.t if t is None else float(t)
        if not self.fresh(nav, now):
            self.rejected += 1
            self.last_refusal = "stale or future stamp"
            return None
        own = self._bufs[1] if self._pending is self._bufs[0] else self._bufs[0]   # not the waiting one
        own.r[:] = nav.r
        own.v[:] = nav.v
        own.q[:] = nav.q
        own.omega[:] = nav.omega
        own.f_b[:] = nav.f_b
        own.t = float(nav.t)
        own.f_imu = None
        if self._use_accel and a_w is not None:
            # thesis 4.22 inverted: f_B = M_BW (a_W - g_W), with the estimator's filtered acceleration; the
            # accelerometer's own stays in f_imu (what b2's disturbance-rate estimate differentiates: the
            # observer's acceleration carries the vision's noise through its corrections)
            a = np.asarray(a_w, dtype=float)
            if a.shape == (3,) and np.all(np.isfinite(a)):
                imu = self._f_imu[0] if own is self._bufs[0] else self._f_imu[1]
                imu[:] = own.f_b
                own.f_imu = imu
                own.f_b[:] = dcm_from_quat(own.q).T @ (a - (0.0, 0.0, G0))
        self.have_f = True
        self.nav = own
        if not self.have_ref:
            return None
        if self.cfg["sync_reference"] and self.ref.t < own.t - 1e-6 and self.watchdog.state == NORMAL \
                and now - self.t_ref <= self.watchdog.p["reference_timeout"]:
            # the reference for this stamp is on its way: wait for it; an estimate still waiting when the
            # next one arrives steps now
            p, self._pending = self._pending, own
            return self._step(p, now) if p is not None else None
        self._pending = None
        return self._step(own, now)

    def _step(self, nav: NavState, now: float) -> InnerCommand | None:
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
        ref = w.select(now, self.ref, self.t_ref, nav.r, nav.v, dt, thrust=self._thrust) if self.armed else self.ref
        self.watchdog_changed = w.state != before
        if self.watchdog_changed and w.state == LANDED:
            self.disarm_request = True
        cmd = ctrl.step(nav, ref, dt)
        cmd.t = nav.t
        self.cmd = cmd
        self._thrust = float(cmd.thrust)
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
