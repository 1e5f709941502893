"""The outer loop of the flight core: reference generator (4th-order reference model, thesis §6.3) +
position loop (the selected design, default b2 RD3 NDI §6.1.2, + heading §6.1.4), ROS-free.

One call per estimate: :meth:`OuterLoop.step` steps the reference model at the estimate's stamp and then
the position design on the same estimate with that reference, which is what the ``reference_model`` and
``position_controller`` nodes compute together (``sync_reference`` on). The result is the
:class:`InnerCommand` for :meth:`quad_control.inner_loop.InnerLoop.feed_command`, or None when no new
command is due (rate limit, stale estimate, reference not engaged yet): the inner loop keeps flying the
last one until its command timeout.

Parameters (nested, the node names of ``config/*.yaml``)::

    {"reference_model": {<ReferenceGenerator keys>},
     "position_controller": {"design": "b2", ..., "gains": {...}, "position": {...}, "heading": {...}}}
"""
from __future__ import annotations


from quad_common.types import InnerCommand, NavState
from quad_common.vehicle import VehicleParams
from quad_reference.reference_generator import ReferenceGenerator

from .position_loop import PositionLoop


class OuterLoop:
    """Reference generator + position loop; see the module doc."""

    def __init__(self, vehicle: VehicleParams, params: dict | None = None):
        params = params or {}
        self.vehicle = vehicle
        self.reference = ReferenceGenerator(vehicle, params.get("reference_model"))
        self.position = PositionLoop(vehicle, params.get("position_controller"))
        self.design = self.position.design

    # ------------------------------------------------------------------ life cycle
    def reset(self, nav: NavState | None = None, t: float | None = None, thrust: float | None = None) -> None:
        """Disarmed; the reference engages from ``nav`` (if given, else from the next estimate); the position
        design's thrust model starts at ``thrust`` (N; None: from ``nav``'s specific force)."""
        self.reference.reset(nav, t)
        self.position.reset(nav, t, thrust)

    def set_armed(self, armed: bool) -> None:
        """The inner loop's ``following`` flag (the ``armed`` topic)."""
        self.position.set_armed(armed)

    def set_goal(self, r, yaw: float | None = None) -> tuple[bool, str]:
        """Fly to ``r`` (NED, m) with heading ``yaw`` (rad, None keeps it): (accepted, reason)."""
        return self.reference.set_goal(r, yaw)

    def set_trajectory(self, traj, t0: float | None = None) -> tuple[bool, str]:
        """Follow ``traj`` (``sample(t)``, ``duration``) from ``t0`` (None: now): (accepted, reason)."""
        return self.reference.set_trajectory(traj, t0)

    @property
    def disarm_request(self) -> bool:
        """Set once the setpoint watchdog landed the vehicle without reference: disarm the inner loop."""
        return self.position.disarm_request

    # ------------------------------------------------------------------ the step
    def step(self, nav: NavState, t: float | None = None, a_w=None) -> InnerCommand | None:
        """Reference model step + position design step on the estimate ``nav`` at ``t`` (default
        ``nav.t``). ``a_w``: the estimator's filtered acceleration (NED), see :class:`PositionLoop`."""
        now = nav.t if t is None else t
        ref = self.reference.step(nav, nav.t)
        waited = self.position.feed_reference(ref, now) if ref is not None else None
        cmd = self.position.step(nav, now, a_w)
        return cmd if cmd is not None else waited

    def status(self) -> dict:
        return {"reference": self.reference.status(), "position": self.position.status(), "design": self.design}


__all__ = ["OuterLoop"]
