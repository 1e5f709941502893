"""The flight core on true states (ROS-free): the outer loop's position loop (or the whole outer loop with its
reference generator) + the inner loop, one call per control sample, with the plant's true position,
velocity and attitude as the estimate and its IMU's gyro and accelerometer (or the true rates and specific
force) in the loop. The setting of the thesis's design simulations (§6.4: true states fed back, the rate
loop on the gyro); what the thesis bench's closed-loop comparisons fly (through
``quad_control.designs.stack.closed_loop``) and what ``quad_bringup.adapters.FlatOutputController`` runs
behind the controller interface of other simulators.

One call (:meth:`TruthLoop.update`), wired as :class:`quad_bringup.flight_stack.FlightStack` wires the
cores (without the navigation)::

    nav (true) -> InnerLoop.feed_estimate
               -> OuterLoop.step (reference model + design)    or, with a given reference,
                  PositionLoop.feed_reference + PositionLoop.step (the design on that reference)
               -> InnerLoop.feed_command
    ImuSample  -> InnerLoop.step (supervisor, RD1 + L1 + allocation) -> n[4]
    following flag -> OuterLoop.set_armed

The loop starts as after an in-air restart (:meth:`InnerLoop.resume_in_flight`: level hover from the given
thrust), handing over to the position design at its first command (the next sample).
"""
from __future__ import annotations

from quad_common.types import ImuSample, NavState, RefState
from quad_common.vehicle import VehicleParams

from .inner_loop import InnerLoop, InnerOutput
from .outer_loop import OuterLoop


class TruthLoop:
    """Outer loop + inner loop on true states (see the module doc).

    ``design`` / ``l1`` / ``attitude_law``: the position design, the L1 augmentation and the ch. 5 attitude
    law of the gravity-vector designs; ``params``: {node: nested params} over the cores' defaults (the node
    names of ``config/*.yaml``: ``reference_model``, ``position_controller``, ``rate_controller``);
    ``position_params``: the design's own block (``position_controller.position``); ``rate_hz``: the
    position loop's rate (one step per call at the control rate by default, as the thesis's 1 ms T_s).
    Raises ``ParamError`` for a refused parameter set.
    """

    def __init__(self, vehicle: VehicleParams, design: str = "b2", l1: bool = True, attitude_law: str = "gravity_a",
                 params: dict | None = None, position_params: dict | None = None, rate_hz: float = 1000.0):
        p = {k: dict(v) for k, v in (params or {}).items()}
        pc = p.setdefault("position_controller", {})
        pc["design"] = design
        pc.setdefault("rate_hz", rate_hz)
        if position_params:
            pc["position"] = dict(pc.get("position") or {}, **position_params)
        rc = p.setdefault("rate_controller", {})
        rc.update(design=design, l1_enabled=bool(l1))
        rc.setdefault("attitude_law", attitude_law)
        self.vehicle, self.design, self.params = vehicle, design, p
        self.outer = OuterLoop(vehicle, p)
        self.inner = InnerLoop(vehicle, rc)
        self._following = False
        self.out: InnerOutput = self.inner.out

    # what the closed-loop driver and the benches read
    @property
    def position(self):
        """The position design (``quad_control.designs`` object: its ``bs_term``, ``xi3_term``...)."""
        return self.outer.position.ctrl

    @property
    def rate(self):
        """The rate loop (``RateController``: ``thrust``, ``omega_dot_d``, ``l1``)."""
        return self.inner.ctrl

    @property
    def attitude(self):
        return self.inner.attitude_law

    @property
    def cmd(self):
        """The newest inner-loop command of the position design (None before the first)."""
        return self.outer.position.cmd

    # ------------------------------------------------------------------ life cycle
    def reset(self, nav: NavState, thrust: float | None = None, t: float | None = None) -> None:
        """In the air at ``nav`` (true state) from ``thrust`` (N; None: the inner loop from the hover thrust, the
        position design from the thrust ``nav``'s specific force measures), at ``t`` (default ``nav.t``)."""
        t = float(nav.t if t is None else t)
        self.outer.reset(nav, t, thrust)
        self.inner.reset()
        self.inner.feed_estimate(nav, t, 0.0)
        self.inner.resume_in_flight(t, self.vehicle.hover_thrust if thrust is None else thrust)
        self._following = False
        self.outer.set_armed(False)

    # ------------------------------------------------------------------ the step
    def update(self, nav: NavState, imu: ImuSample, ref: RefState | None = None) -> InnerOutput:
        """One control sample at ``imu.t``: ``nav`` the true state (stamped ``imu.t``), ``ref`` a reference to
        fly (None: the outer loop's reference generator, set by ``outer.set_goal`` / ``set_trajectory``)."""
        t = imu.t
        inner, outer = self.inner, self.outer
        inner.feed_estimate(nav, t, 0.0)
        if ref is None:
            cmd = outer.step(nav, t)
        else:
            outer.position.feed_reference(ref, t)
            cmd = outer.position.step(nav, t)
        if cmd is not None:
            inner.feed_command(cmd, cmd.t)
        out = inner.step(imu)
        if out.following != self._following:       # the armed topic
            self._following = out.following
            outer.set_armed(out.following)
        self.out = out
        return out

    def step(self, nav: NavState, ref: RefState, dt: float, omega=None, q=None):
        """``closed_loop``'s call: one sample at ``nav.t`` on the gyro ``omega`` (default ``nav.omega``) and
        the accelerometer ``nav.f_b`` -> n[4]. (``dt``, ``q``: the plant's step and attitude, implied.)"""
        imu = ImuSample(t=float(nav.t), gyro=nav.omega if omega is None else omega, accel=nav.f_b)
        return self.update(nav, imu, ref).n

    def status(self) -> dict:
        return {"outer": self.outer.status(), "inner": self.inner.status(), "following": self._following}


__all__ = ["TruthLoop"]
