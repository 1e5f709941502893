"""Reference generator: goal and trajectory handling around the 4th-order reference model (thesis §6.3,
eqs. 6.106-6.107, limits of §6.3.2.3), ROS-free. What the ``reference_model`` node runs; the outer loop
of the flight core runs it in-process.

* It engages on the first estimate (:meth:`ReferenceGenerator.step`): the model starts from the
  estimated position, velocity and heading, so the reference does not jump.
* :meth:`set_goal` (position + heading, NED) and :meth:`set_trajectory` (a
  :class:`~quad_reference.trajectories.Trajectory`, e.g. a :class:`SampledTrajectory`, started at a
  given time) are checked against the capture volume and the speed limit and refused with a reason.
  A goal given before the model engaged is applied on engagement.
* A trajectory's samples are fed to the model as feed-forward (``set_trajectory_sample``: velocity and
  acceleration, Fig. 6.13, and the sample's jerk, snap and heading rate), a command (``is_command``) as
  goals; at its end the model holds its last position. With the full feed-forward the reference follows a
  smooth trajectory without lag, so the designs' jerk (RD3, b2) and snap (RD4, a) feed-forward are the
  trajectory's own.
* The model steps at the estimate's time stamps, at most ``rate_hz``; an estimate gap longer than
  ``MAX_GAP`` is not integrated in one go.
"""
from __future__ import annotations

import math

import numpy as np

from quad_common.params import ParamError, ParamSpec, validate
from quad_common.rotations import yaw_from_quat
from quad_common.types import NavState, RefState
from quad_common.vehicle import VehicleParams

from .reference_model4 import REFERENCE_PARAMS, ReferenceModel4
from .sampled_trajectory import SampledTrajectory

GENERATOR_PARAMS = [
    ParamSpec("odom_timeout", 0.5, "engage only on an odometry message younger than this (s)", 0.01, 10.0),
    ParamSpec("traj_speed_margin", 1.05, "reject trajectories faster than margin x the speed limit", 1.0, 2.0),
]

#: every parameter of the generator (flat, as the node declares them)
REFERENCE_GENERATOR_PARAMS = REFERENCE_PARAMS + GENERATOR_PARAMS

MAX_GAP = 0.1            # an estimate gap longer than this (s) is integrated as this long
_SPEED_PROBE_DT = 0.01   # sampling step of a trajectory's speed check (s)


class ReferenceGenerator:
    """Goal / trajectory handling + the 4th-order model (see the module doc).

    ``params``: flat dict of :data:`REFERENCE_GENERATOR_PARAMS` (unknown keys are ignored: the
    node's own). Raises :class:`ParamError` for a refused set.
    """

    def __init__(self, vehicle: VehicleParams | None = None, params: dict | None = None):
        self.vehicle = vehicle
        p = validate(REFERENCE_GENERATOR_PARAMS, params or {}, allow_unknown=True)
        self.p = p
        try:
            self.model = ReferenceModel4({s.name: p[s.name] for s in REFERENCE_PARAMS}, vehicle)
        except ParamError:
            raise
        except ValueError as e:
            raise ParamError(str(e)) from e
        self.min_dt = 1.0 / p["rate_hz"] - 1e-6
        self.goals_rejected = 0
        self.last_refusal = ""
        self.reset()

    # ------------------------------------------------------------------ life cycle
    def reset(self, nav: NavState | None = None, t: float | None = None) -> None:
        """Disengage (and engage at once from ``nav`` if given)."""
        self.engaged = False
        self.traj = None
        self.traj_t0: float | None = None
        self._fed_at = None                    # (trajectory, its t0, time) of the sample the model holds
        self.t_nav: float | None = None       # stamp of the last estimate seen
        self.pending_goal = None
        self.t_last: float | None = None
        self.ref: RefState | None = None
        if nav is not None:
            self._engage(nav, nav.t if t is None else t)

    def _engage(self, nav: NavState, t: float) -> bool:
        try:
            r, v, q = (np.asarray(x, dtype=float) for x in (nav.r, nav.v, nav.q))
            if not (np.all(np.isfinite(r)) and np.all(np.isfinite(v)) and np.all(np.isfinite(q))):
                return False
            self.model.reset(r, v=v, yaw=yaw_from_quat(q), t=float(t))
        except ValueError:
            return False
        self.engaged = True
        if self.pending_goal is not None:
            self._apply_goal(*self.pending_goal)
            self.pending_goal = None
        return True

    @property
    def speed_limit(self) -> float:
        return float(self.model.limits.get("speed_max") or (self.vehicle.max_speed if self.vehicle else 10.0))

    # ------------------------------------------------------------------ commands
    def _refuse(self, err: str) -> tuple[bool, str]:
        self.goals_rejected += 1
        self.last_refusal = err
        return False, err

    def set_goal(self, r, yaw: float | None = None) -> tuple[bool, str]:
        """Fly to ``r`` (NED, m) with heading ``yaw`` (rad; None keeps it). Ends a running trajectory.
        (False, reason) if refused (outside the capture volume, non-finite)."""
        try:
            rr = np.asarray(r, dtype=float).reshape(3)
            if not np.all(np.isfinite(rr)) or (yaw is not None and not math.isfinite(yaw)):
                raise ValueError("non-finite position or heading")
            self.model.validate_goal(rr)
        except (ValueError, TypeError) as e:
            return self._refuse(str(e))
        if not self.engaged:
            self.pending_goal = (rr, yaw)
            return True, "goal pending until the reference engages"
        return self._apply_goal(rr, yaw)

    def _apply_goal(self, r, yaw) -> tuple[bool, str]:
        try:
            self.model.set_goal(r, yaw)
        except ValueError as e:
            return self._refuse(str(e))
        self.traj = None
        return True, "goal accepted"

    def set_trajectory(self, traj, t0: float | None = None) -> tuple[bool, str]:
        """Follow ``traj`` (``sample(t) -> RefState``, ``duration``) from time ``t0`` (None or <= 0: the
        next estimate's stamp). Refused (False, reason) if faster than ``traj_speed_margin`` x the speed
        limit or leaving the capture volume anywhere."""
        try:
            dur = float(traj.duration)
            if not math.isfinite(dur) or dur < 0.0:
                raise ValueError(f"trajectory duration {dur!r} is not a finite non-negative number")
            vmax = self.speed_limit
            if isinstance(traj, SampledTrajectory):
                # the samples' feed-forward velocities (a position jump between samples is a step command:
                # the reference model smooths it within its own limits)
                pts = traj.r
                speed = traj.max_speed()
            else:
                ts = np.arange(0.0, dur + _SPEED_PROBE_DT, _SPEED_PROBE_DT)
                smp = [traj.sample(float(x)) for x in ts]
                pts = [s.r for s in smp]
                speed = max(float(np.linalg.norm(s.v)) for s in smp)
            if not math.isfinite(speed) or speed > vmax * self.p["traj_speed_margin"]:
                raise ValueError(f"trajectory speed {speed:.2f} m/s exceeds the limit {vmax:.2f} m/s")
            for r in pts:
                self.model.validate_goal(r)
        except (ValueError, IndexError, TypeError) as e:
            return self._refuse(str(e))
        self.traj = traj
        # start time: the given one, else the last estimate's stamp, else the next estimate's
        self.traj_t0 = t0 if t0 is not None and math.isfinite(t0) and t0 > 0.0 else self.t_nav
        return True, "trajectory accepted"

    def hedge(self, v_h) -> bool:
        """Pseudo-control hedging signal (thesis §2.2.3) from the position loop (NED)."""
        try:
            return bool(self.model.hedge(v_h))
        except (ValueError, TypeError):
            return False

    # ------------------------------------------------------------------ the step
    def step(self, nav: NavState, t: float | None = None) -> RefState | None:
        """One model step at the estimate's stamp (``t``, default ``nav.t``): the new reference, or None
        (not engaged yet, or less than 1/rate_hz since the last step)."""
        now = nav.t if t is None else t
        if not math.isfinite(now):
            return None
        self.t_nav = now
        if not self.engaged:
            if not self._engage(nav, now):
                return None
        if self.t_last is None:
            self.t_last = now
            return None
        dt = now - self.t_last
        if not dt >= self.min_dt:
            return None
        if dt > MAX_GAP:
            dt = MAX_GAP
        t_start = now - dt
        self.t_last = now
        traj = self.traj
        if traj is not None:
            if self.traj_t0 is None:
                self.traj_t0 = now
            # the sample at the start of this step: the model integrates its held feed-forward from there
            # (sampled at the end, the reference would lead the trajectory by one step, v dt); fed already
            # at the end of the step before (below) unless a gap, a new trajectory or round-off came between
            fed = self._fed_at
            if fed is None or fed[0] is not traj or fed[1] != self.traj_t0 or fed[2] != t_start:
                self._feed(traj, t_start)
            if self.traj is not None and now - self.traj_t0 > traj.duration:
                end = traj.sample(traj.duration)
                self.model.set_goal(end.r, end.yaw if math.isfinite(end.yaw) else None)   # hold the last position
                self.traj = None
        ref = self.model.step(dt)
        if self.traj is not None:
            # the sample at this step's end: the reported snap (the one of this instant, which the next
            # step holds) is made with the trajectory's feed-forward of now, not of the step's start
            self._feed(self.traj, now)
        ref.t = now
        self.ref = ref
        return ref

    def _feed(self, traj, t: float) -> None:
        """The trajectory's sample at ``t`` to the model (a command as a goal, else as feed-forward)."""
        smp = traj.sample(t - self.traj_t0)
        self._fed_at = (traj, self.traj_t0, t)
        try:
            if getattr(traj, "is_command", False):
                self.model.set_goal(smp.r, smp.yaw if math.isfinite(smp.yaw) else None)
            else:
                yaw = smp.yaw if math.isfinite(smp.yaw) else None
                self.model.set_trajectory_sample(smp.r, smp.v, smp.a, yaw,
                                                 smp.yaw_rate if yaw is not None else None, j_c=smp.j, s_c=smp.s)
        except ValueError as e:
            self._refuse(str(e))
            self.traj = None

    @property
    def saturated(self) -> bool:
        return bool(getattr(self.model, "saturated", False))

    @property
    def hedging(self) -> bool:
        return bool(getattr(self.model, "hedging", False))

    def status(self) -> dict:
        return {"engaged": self.engaged, "goals_rejected": self.goals_rejected, "last_refusal": self.last_refusal,
                "trajectory_active": self.traj is not None, "saturated": self.saturated, "hedging": self.hedging,
                "t": self.t_last}
