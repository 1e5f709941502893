"""The flight stack: navigation + outer loop + inner loop in one object, one call per IMU sample (ROS-free,
SI units, world NED, body FRD). What the in-process simulation loop, the benchmarks, the adapters and a
MAVLink vehicle run; the ROS 2 nodes run the same three cores connected by topics.

Data flow of one IMU sample (:meth:`FlightStack.step`), wired the way the topics connect the nodes::

    aiding samples (vision, GPS, baro, mag) ---- push() ------------------------------+
                                                                                      v
    ImuSample --+--> Navigation.push (AHRS + delayed-vision observer, or EKF)  --> estimate (NavState, pos_std)
                |        (ahrs / position_observer / ekf nodes)                        | (nav_state topic)
                |                                                                      v
                |    InnerLoop.feed_estimate (freshness, fallback attitude, bias)  <---+
                |    OuterLoop.step: ReferenceGenerator (4th-order model, §6.3) at the estimate's stamp,
                |        then PositionLoop (the design, default b2 RD3 NDI §6.1.2, + heading)
                |        (reference_model + position_controller nodes) --> InnerCommand (inner_cmd topic)
                |    InnerLoop.feed_command  <-----------------------------------------+
                v
           InnerLoop.step (supervisor, RD1 rate loop + L1 + allocation, §6.1.2, §7, §5.1)
                (rate_controller node) --> n[4] in [0, 1] (rotor_cmd topic)
           following flag -> OuterLoop.set_armed (armed topic); watchdog's landing -> InnerLoop.disarm (arm service)

In the ROS stack each arrow is a message, and the rate loop answers an IMU sample before the estimate
and the command made from that same sample reach it (one to two IMU samples later); in-process the
command is made from the estimate of this sample, before the rate loop steps on it.

Parameters are nested by node name, exactly as ``config/<vehicle>.yaml`` and ``config/stack.yaml``
(with its ``profile_params``) give them to the nodes: :func:`load_params` is that loader.
"""
from __future__ import annotations

import math

import numpy as np
import yaml

from quad_common.types import ImuSample, NavState
from quad_common.vehicle import VehicleParams
from quad_control.inner_loop import InnerLoop
from quad_control.outer_loop import OuterLoop
from quad_control.supervisor import DESCENT, FALLBACK_HOVER

from .stack import StackOptions, config_dir, load_stack

#: nodes whose parameters the flight stack reads (the simulator's go to the plant)
STACK_NODES = ("ahrs", "position_observer", "ekf", "reference_model", "position_controller", "rate_controller")
PROFILES = ("vicon", "webcam", "gps")


def _nest(into: dict, key: str, value) -> None:
    """Set ``key`` (dotted ``a.b`` = nested) in ``into``; nested dicts merge."""
    head, _, rest = key.partition(".")
    if rest:
        _nest(into.setdefault(head, {}), rest, value)
    elif isinstance(value, dict):
        sub = into.setdefault(head, {})
        for k, v in value.items():
            _nest(sub, k, v)
    else:
        into[head] = value


def load_params(profile: str = "vicon", design: str = "b2", l1: bool = True, vehicle: str = "hummingbird",
                seed: int = 1, overrides: dict | None = None) -> tuple[VehicleParams, dict]:
    """(vehicle model, {node: nested params}) as the stack's nodes get them: ``config/<vehicle>.yaml`` (the
    ``/**`` vehicle block and each node's section), then ``config/stack.yaml``'s node parameters with the
    profile's substitutions and ``profile_params`` (through :func:`quad_bringup.stack.load_stack`), then
    ``overrides`` ({node: {param: value}}, dotted names allowed). The ``simulator`` entry is the plant's."""
    doc = yaml.safe_load((config_dir() / f"{vehicle}.yaml").read_text()) or {}
    shared = ((doc.get("/**") or {}).get("ros__parameters") or {})
    vp = VehicleParams.from_dict(shared.get("vehicle", {}), prefix="")
    opts = StackOptions(sensors=profile, design=design, l1=l1, vehicle=vehicle, seed=seed, clock="lockstep")
    params: dict = {}
    for name, spec in load_stack(opts).items():
        node: dict = {}
        for k, v in ((doc.get(name) or {}).get("ros__parameters") or {}).items():
            _nest(node, k, v)
        for k, v in spec["params"].items():
            if k != "use_sim_time":
                _nest(node, k, v)
        for k, v in ((overrides or {}).get(name) or {}).items():
            _nest(node, k, v)
        params[name] = node
    return vp, params


class FlightStack:
    """Navigation + outer loop + inner loop (see the module doc).

    ``params``: {node: nested params} (:func:`load_params`); ``profile``: ``vicon`` / ``webcam`` (AHRS +
    delayed-vision observer) or ``gps`` (EKF); ``design``: a position design of
    ``quad_control.designs`` (default b2); ``l1``: the L1 augmentation of the rate loop. ``design`` and
    ``l1`` override what ``params`` say. Raises ``ParamError`` for a refused parameter set; after that no
    call raises or returns NaN.
    """

    def __init__(self, vehicle: VehicleParams, params: dict | None = None, profile: str = "vicon",
                 design: str = "b2", l1: bool = True):
        from quad_estimation.navigation import Navigation

        if profile not in PROFILES:
            raise ValueError(f"unknown sensor profile {profile!r} (one of {', '.join(PROFILES)})")
        p = {k: dict(v) for k, v in (params or {}).items()}
        p.setdefault("rate_controller", {}).update(design=design, l1_enabled=bool(l1))
        p.setdefault("position_controller", {})["design"] = design
        self.vehicle, self.params, self.profile, self.design = vehicle, p, profile, design
        self.nav = Navigation(vehicle, p, profile)
        est_node = "ekf" if profile == "gps" else "position_observer"
        # the estimator node's nav_state rate (its ``rate_hz``, default 500 Hz; range >= 1 Hz)
        self._est_period = 1.0 / float(p.get(est_node, {}).get("rate_hz", 500.0)) - 1e-6
        self.outer = OuterLoop(vehicle, p)
        self.inner = InnerLoop(vehicle, p["rate_controller"])
        self.reset()

    @classmethod
    def from_config(cls, profile: str = "vicon", design: str = "b2", l1: bool = True, vehicle: str = "hummingbird",
                    overrides: dict | None = None) -> "FlightStack":
        """The stack as ``./quad fly`` configures the nodes (:func:`load_params`)."""
        vp, params = load_params(profile, design, l1, vehicle, overrides=overrides)
        return cls(vp, params, profile, design, l1)

    # ------------------------------------------------------------------ life cycle
    def reset(self) -> None:
        """On the ground, disarmed, nothing estimated yet."""
        for core in (self.nav, self.outer, self.inner):
            core.reset()
        self.estimate: NavState | None = None    # the newest estimate
        self.pos_std = math.inf
        self.a_w = None                           # the estimator's world acceleration while aided (NED)
        self.t = None                             # stamp of the last IMU sample
        self.cmd = None                           # the newest inner-loop command
        self._t_est = None
        self._following = False
        self._disarm_sent = False
        self.failsafe_events = 0
        self.out = self.inner.out

    # ------------------------------------------------------------------ inputs
    def push(self, sample) -> None:
        """An aiding sample (``VisionSample``, ``GpsSample``, ``BaroSample``, ``MagSample`` of
        ``quad_common.types``); an ``ImuSample`` is stepped (:meth:`step`)."""
        if type(sample) is ImuSample:
            self.step(sample)
        else:
            self.nav.push(sample)

    def step(self, imu: ImuSample) -> np.ndarray:
        """One IMU sample through navigation, outer and inner loop -> n[4] in [0, 1] (never NaN)."""
        nav, inner = self.nav, self.inner
        nav.push(imu)
        t = imu.t
        if self._t_est is None or t - self._t_est >= self._est_period:     # the estimator node's output rate
            res = nav.estimate(t)
            if res.valid:       # the estimator node publishes nav_state once its estimate is valid
                self._t_est = t
                est = res.nav
                self.estimate, self.pos_std, self.a_w = est, float(res.pos_std), res.accel_world
                inner.feed_estimate(est, est.t, self.pos_std if math.isfinite(self.pos_std) else None)
                if inner.uses_attitude:
                    a = res.attitude
                    inner.feed_attitude(a.t, a.q, a.omega)
                cmd = self.outer.step(est, t, res.accel_world)
                if cmd is not None:
                    inner.feed_command(cmd, cmd.t)
                    self.cmd = cmd
        out = inner.step(imu)
        self.t = out.t
        if out.state_changed and out.state in (FALLBACK_HOVER, DESCENT):
            self.failsafe_events += 1
        if out.following != self._following:       # the armed topic
            self._following = out.following
            self.outer.set_armed(out.following)
            self._disarm_sent = False
        if self.outer.disarm_request and not self._disarm_sent:
            self._disarm_sent = True                # the watchdog landed without reference: disarm
            inner.disarm(out.t)
        return out.n

    # ------------------------------------------------------------------ mission helpers
    def arm(self, t: float | None = None) -> tuple[bool, str]:
        """Arm the inner loop (refused while an input is stale or the estimate has not converged)."""
        ok, why = self.inner.arm(self.t if t is None else t)
        if ok:
            self._disarm_sent = False
        return ok, why

    def disarm(self, t: float | None = None) -> None:
        self.inner.disarm(self.t if t is None else t)

    def set_goal(self, r_ned, yaw: float | None = None) -> tuple[bool, str]:
        """Fly to ``r_ned`` (m) with heading ``yaw`` (rad, NED; None keeps it)."""
        return self.outer.set_goal(r_ned, yaw)

    def set_trajectory(self, traj, t0: float | None = None) -> tuple[bool, str]:
        """Follow a ``quad_reference`` trajectory (``sample(t)``, ``duration``) from sim time ``t0``."""
        return self.outer.set_trajectory(traj, t0)

    def land(self) -> tuple[bool, str]:
        """Descend to the ground (r_D = 0) below the current estimate, keeping the heading."""
        e = self.estimate
        if e is None:
            return False, "no estimate"
        return self.set_goal((float(e.r[0]), float(e.r[1]), 0.0), None)

    @property
    def reference(self):
        """The newest reference (``RefState``) of the reference model, or None before it engaged."""
        return self.outer.reference.ref

    @property
    def armed(self) -> bool:
        return self.inner.out.armed

    @property
    def following(self) -> bool:
        return self.inner.following

    @property
    def state(self) -> int:
        return self.inner.state

    def status(self) -> dict:
        return {"t": self.t, "profile": self.profile, "design": self.design, "pos_std": self.pos_std,
                "failsafe_events": self.failsafe_events, "navigation": self.nav.status(),
                "outer": self.outer.status(), "inner": self.inner.status()}


__all__ = ["FlightStack", "load_params", "STACK_NODES", "PROFILES"]
