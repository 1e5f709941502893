"""The in-process simulation loop: the plant (``quad_sim.simulator.Simulator``) + the flight stack
(:class:`quad_bringup.flight_stack.FlightStack`) in one process, deterministic by seed (ROS-free).

What every in-process benchmark, the thesis reproduction, the adapters' checks and the Monte-Carlo
campaign fly. The plant is configured as the ``simulator`` node is (``config/<vehicle>.yaml`` +
``config/stack.yaml``: same sensor models, rates and delays), the stack as the nodes are, and
:func:`fly` flies a mission as ``./quad fly`` does (arm, take off, mission from
:mod:`quad_bringup.missions`, land, disarm).

One physics step of :meth:`SimLoop.step` (``dt`` = 1 ms by default)::

    sim.step(n held)  ->  records due at t: aiding samples -> FlightStack.push,
                                            IMU sample      -> FlightStack.step -> n (held until the next IMU)

so the rate loop answers each IMU sample before the plant moves on, as the simulator node's strict
lockstep does (``quad_sim.lockstep``). Disturbances and faults are :class:`Event` records (plain,
picklable): wind / gusts / turbulence, mass attach and release, impulse, sensor dropout, rotor thrust loss.

    res = fly("figure8", sensors="vicon", design="b2", l1=True, seed=3)
    res.metrics["rmse_m"], res.t, res.r, res.r_ref            # numpy arrays, NED
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from quad_common import frames as F
from quad_common.params import validate
from quad_common.types import ImuSample
from quad_common.vehicle import VEHICLE_PARAMS, VehicleParams
from quad_sim.simulator import SIM_PARAMS, Simulator

from . import missions
from .flight_stack import FlightStack, load_params

#: what ./quad fly does: take-off height (m), trajectory lead and tail (s), landing and timeouts (s)
TAKEOFF_TOL_M, TAKEOFF_TOL_MPS = 0.05, 0.1
TRAJ_LEAD_S, TRAJ_TAIL_S = 0.3, 2.0
LANDED_HEIGHT_M, LANDED_VZ_MPS = 0.12, 0.05
#: crash criteria: tilt beyond this (deg), ground contact faster than this (m/s, vertical), or farther
#: than this from the reference (m) while following it
CRASH_TILT_DEG, CRASH_IMPACT_MPS, CRASH_DISTANCE_M = 90.0, 2.0, 10.0
#: start heading: the simulator node's default ``initial_yaw`` (0, map ENU) in NED
START_YAW_NED = F.yaw_enu_to_ned(0.0)
#: goal heading of ./quad fly's take-off and landing goals (pi/2 in map ENU = north) in NED
GOAL_YAW_NED = F.yaw_enu_to_ned(math.pi / 2.0)

EVENT_KINDS = ("wind", "attach_mass", "release_mass", "poke", "dropout", "rotor_thrust", "perturb")
#: keys of ``fly``'s ``initial_error`` (the plant's ``Simulator.perturb``): m NED, rad (roll, pitch, yaw),
#: m/s NED, rad/s FRD
INITIAL_ERROR_KEYS = ("position", "attitude", "velocity", "rate")


@dataclass(frozen=True)
class Event:
    """A disturbance or fault at sim time ``t`` (s) after the mission's start (negative: before it).

    ``kind`` / ``args`` (keywords of the plant's method, NED / FRD, SI):

    * ``wind``: ``mean`` (m/s), ``turbulence_sigma`` (m/s per axis), ``gust`` (peak, m/s), ``gust_duration_s``
    * ``attach_mass``: ``mass_kg``, ``rotor`` (1..4), ``below_m``; ``release_mass``: none
    * ``poke``: ``impulse_Ns``, ``at_b`` (body point, m)
    * ``dropout``: ``sensor`` (imu, vision, gps, baro, mag, all), ``duration_s``
    * ``rotor_thrust``: ``rotor`` (1..4), ``fraction`` (0..1 of nominal thrust; 0 = rotor lost)
    * ``perturb``: ``position`` (m), ``attitude`` (roll, pitch, yaw, rad), ``velocity`` (m/s), ``rate``
      (rad/s): a step of the true state (``Simulator.perturb``)
    """
    t: float
    kind: str
    args: dict = field(default_factory=dict)

    def apply(self, sim: Simulator) -> None:
        a = dict(self.args)
        if self.kind == "wind":
            sim.set_wind(**a)
        elif self.kind == "attach_mass":
            sim.attach_mass(**a)
        elif self.kind == "release_mass":
            sim.release_mass()
        elif self.kind == "poke":
            sim.poke(**a)
        elif self.kind == "dropout":
            sim.set_dropout(**a)
        elif self.kind == "rotor_thrust":
            sim.set_rotor_thrust(**a)
        elif self.kind == "perturb":
            sim.perturb(**a)
        else:
            raise ValueError(f"unknown event kind {self.kind!r} (one of {', '.join(EVENT_KINDS)})")


def disturbance_events(disturbance: str, duration: float) -> list:
    """The ``./quad fly --disturbance`` scenarios as events over a mission of ``duration`` s: ``armmass``
    (180 g under rotor 1 at 30 % of the mission, cut off at 70 %, thesis §7.3), ``wind`` (3 m/s from the
    west, map ENU x), ``poke`` (0.3 N s east at 30 %, thesis §8.1.2.2), ``none``."""
    t_on, t_off = TRAJ_LEAD_S + 0.3 * duration, TRAJ_LEAD_S + 0.7 * duration
    if disturbance == "armmass":
        return [Event(t_on - TRAJ_LEAD_S, "attach_mass", {"mass_kg": 0.18, "rotor": 1}),
                Event(t_off - TRAJ_LEAD_S, "release_mass")]
    if disturbance == "wind":
        return [Event(-TRAJ_LEAD_S, "wind", {"mean": list(F.enu_to_ned((3.0, 0.0, 0.0)))})]
    if disturbance == "poke":
        return [Event(t_on - TRAJ_LEAD_S, "poke", {"impulse_Ns": list(F.enu_to_ned((0.3, 0.0, 0.0)))})]
    if disturbance == "none":
        return []
    raise ValueError(f"unknown disturbance {disturbance!r} (none, armmass, wind, poke)")


@dataclass
class FlightResult:
    """One flight. Time series (numpy arrays, one row per recorded IMU sample, world NED / body FRD, SI):
    ``t`` (s), ``r`` / ``v`` true position / velocity, ``q`` true attitude (q_WB, scalar first),
    ``r_est`` estimated position (NaN before the first estimate), ``r_ref`` reference-model position (NaN
    before it engaged), ``n`` rotor commands, ``state`` supervisor state (``quad_control.supervisor``),
    ``pos_std`` estimate position std (m, inf without one). ``phases``: [(t, name)]. ``mission_window``:
    (t0, t1) of the metrics. ``metrics``: rmse_m, max_err_m (|r - r_ref| over the mission window),
    max_tilt_deg, saturation_pct (armed samples with a rotor command at 0 or 1, %), failsafe_events
    (supervisor entries into the fallback hover / descent), crashed, cause ('' or why: a crash, or the
    arming / trajectory refused), wall_s, and cpu_s, samples, rotor_nan, rotor_min, rotor_max, sim_time_s,
    landed, and with the delayed-vision observer vision_delay_true_s, vision_delay_s, vision_delay_est_s, vision_delay_std_s,
    vision_delay_in_use (:meth:`SimLoop._vision_delay`). ``config``: the arguments of the flight. ``extra``: the rows of ``SimLoop.probe`` (or None)."""
    t: np.ndarray
    r: np.ndarray
    v: np.ndarray
    q: np.ndarray
    r_est: np.ndarray
    r_ref: np.ndarray
    n: np.ndarray
    state: np.ndarray
    pos_std: np.ndarray
    phases: list
    mission_window: tuple
    metrics: dict
    config: dict
    extra: np.ndarray | None = None


class Crash(Exception):
    """Raised inside the loop when the vehicle crashed (flipped, hit the ground, flew away)."""


class Abort(Exception):
    """The flight could not go on (arming or the trajectory refused): not a crash."""


def _vz(s) -> float:
    """World-down velocity from the plant's state vector (body velocity rotated by q_WB, third row)."""
    e0, e1, e2, e3 = s[6], s[7], s[8], s[9]
    return (2.0 * (e1 * e3 - e0 * e2) * s[3] + 2.0 * (e2 * e3 + e0 * e1) * s[4]
            + (e0 * e0 - e1 * e1 - e2 * e2 + e3 * e3) * s[5])


def _v_world(sim):
    """The plant's world velocity (NED, m/s) without a ``SimState`` snapshot: ds/dt at the current state,
    whose first three entries are M_WB v_B (what ``Simulator.state.v`` holds)."""
    d = sim._dyn
    if d.k1 is None:
        d.eval_k1(sim._wind_val)
    return d.k1[0:3]


def _speed(sim) -> float:
    vx, vy, vz = _v_world(sim)
    return math.sqrt(vx * vx + vy * vy + vz * vz)


class SimLoop:
    """Plant + flight stack, stepped together (see the module doc).

    ``stack``: a :class:`FlightStack`; ``sim``: a :class:`Simulator`; ``events``: :class:`Event` s with
    absolute times (``schedule`` adds more); ``record_every``: keep every N-th IMU sample's row.
    ``probe``: None or a callable ``probe(loop) -> tuple of floats`` evaluated with every kept row (what a
    benchmark wants besides the standard series: FlightResult.extra).
    """

    def __init__(self, stack: FlightStack, sim: Simulator, events=(), record_every: int = 10):
        self.stack, self.sim = stack, sim
        self.events = sorted(events, key=lambda e: e.t)
        self.record_every = max(1, int(record_every))
        self.n = [0.0, 0.0, 0.0, 0.0]
        self.phases: list = []
        self._rows: list = []
        self._k = 0
        self.imu_steps = 0
        # tracking (every IMU sample inside the window) and health counters
        self.window: tuple | None = None
        self._err2 = 0.0
        self._err_max = 0.0
        self._err_n = 0
        self.max_tilt_deg = 0.0
        self._armed_n = 0
        self._sat_n = 0
        self.n_min, self.n_max = math.inf, -math.inf
        self.crash_check = True
        self.probe = None
        self._extra: list = []

    @property
    def t(self) -> float:
        return self.sim.t

    def schedule(self, event: Event) -> None:
        self.events.append(event)
        self.events.sort(key=lambda e: e.t)

    def phase(self, name: str) -> None:
        self.phases.append((self.sim.t, name))

    def step(self) -> None:
        """One physics step (see the module doc)."""
        sim, stack = self.sim, self.stack
        ev = self.events
        while ev and sim.t >= ev[0].t - 1e-9:
            ev.pop(0).apply(sim)
        sim.step(self.n)
        imu = None
        for m in sim.measurements:
            if type(m) is ImuSample:
                imu = m
            else:
                stack.push(m)
        if imu is not None:
            n = stack.step(imu)
            self.n = n
            self.imu_steps += 1
            self._account(imu.t, n)

    def _account(self, t: float, n) -> None:
        sim, stack = self.sim, self.stack
        s = sim._dyn.s          # the plant's state vector (x y z | u v w | q | p q r), read without a snapshot
        q1, q2 = s[7], s[8]
        cos_tilt = 1.0 - 2.0 * (q1 * q1 + q2 * q2)
        tilt = math.degrees(math.acos(max(-1.0, min(1.0, cos_tilt))))
        if tilt > self.max_tilt_deg:
            self.max_tilt_deg = tilt
        n0, n1, n2, n3 = float(n[0]), float(n[1]), float(n[2]), float(n[3])
        lo, hi = min(n0, n1, n2, n3), max(n0, n1, n2, n3)
        self.n_min, self.n_max = min(self.n_min, lo), max(self.n_max, hi)
        if stack.armed:
            self._armed_n += 1
            if lo <= 0.0 or hi >= 1.0:
                self._sat_n += 1
        ref = stack.reference
        w = self.window
        if ref is not None and w is not None and w[0] <= t <= w[1]:
            rr = ref.r
            e2 = (s[0] - rr[0]) ** 2 + (s[1] - rr[1]) ** 2 + (s[2] - rr[2]) ** 2
            self._err2 += e2
            self._err_n += 1
            if e2 > self._err_max:
                self._err_max = e2
        self._k += 1
        if self._k >= self.record_every:
            self._k = 0
            self._record(t, n, ref)
        if self.crash_check:
            self._check_crash(tilt, s, ref)

    def _record(self, t, n, ref) -> None:
        s = self.sim._dyn.s
        st = self.stack
        est = st.estimate
        nan3 = (math.nan, math.nan, math.nan)
        k = self.sim._dyn.k1    # ds/dt at s: k[0:3] is the world velocity M_WB v_B (SimState.v without a snapshot)
        self._rows.append((t, s[0], s[1], s[2], k[0], k[1], k[2], s[6], s[7], s[8], s[9],
                           *(est.r if est is not None else nan3), *(ref.r if ref is not None else nan3),
                           float(n[0]), float(n[1]), float(n[2]), float(n[3]), st.state, st.pos_std))
        if self.probe is not None:
            self._extra.append(tuple(self.probe(self)))

    def _check_crash(self, tilt: float, s, ref) -> None:
        if self.sim.diverged:
            raise Crash("the plant's integration diverged (quad_sim.simulator.Simulator.diverged)")
        if tilt > CRASH_TILT_DEG:
            raise Crash(f"flipped (tilt {tilt:.0f} deg)")
        if s[2] > -0.3 and self.stack.armed:
            vz = _vz(s)
            if vz > CRASH_IMPACT_MPS:
                raise Crash(f"ground impact at {vz:.1f} m/s")
        if ref is not None and self.stack.following:
            rr = ref.r
            d = math.sqrt((s[0] - rr[0]) ** 2 + (s[1] - rr[1]) ** 2 + (s[2] - rr[2]) ** 2)
            if d > CRASH_DISTANCE_M:
                raise Crash(f"flew away ({d:.1f} m from the reference)")

    def run(self, duration: float, until=None) -> bool:
        """Step for ``duration`` sim seconds, or until ``until()`` is true (checked every IMU period)."""
        t_end = self.sim.t + duration
        while self.sim.t < t_end - 1e-9:
            self.step()
            if until is not None and until():
                return True
        return until() if until is not None else True

    # ------------------------------------------------------------------ results
    def metrics(self) -> dict:
        rmse = math.sqrt(self._err2 / self._err_n) if self._err_n else None
        return {"rmse_m": rmse, "max_err_m": math.sqrt(self._err_max) if self._err_n else None,
                "samples": self._err_n, "max_tilt_deg": self.max_tilt_deg,
                "saturation_pct": 100.0 * self._sat_n / self._armed_n if self._armed_n else 0.0,
                "failsafe_events": self.stack.failsafe_events,
                "rotor_nan": False,          # FlightStack never returns NaN (the plant would refuse it)
                "rotor_min": self.n_min if math.isfinite(self.n_min) else None,
                "rotor_max": self.n_max if math.isfinite(self.n_max) else None,
                "sim_time_s": self.sim.t, **self._vision_delay()}

    def _vision_delay(self) -> dict:
        """The vision delay at the end of the flight (profiles with the delayed-vision observer): the plant's
        (``vision_delay_true_s``: the fixes' true delay behind their stamps, ``vision_stamp``), the one
        fused (``vision_delay_s``), the online estimate and its standard deviation (NaN while it has none),
        and whether the estimate is the one fused (``vision_delay.apply`` and the evidence rejected the
        configured value, quad_estimation.vision_delay)."""
        pos = getattr(self.stack.nav, "position", None)
        if pos is None:
            return {}
        de = pos.delay_est
        vis = self.sim.vision
        return {"vision_delay_true_s": float(vis.stamp_delay) if vis is not None else None,
                "vision_delay_s": float(pos.delay_in_use),
                "vision_delay_est_s": float(de.estimate), "vision_delay_std_s": float(de.std),
                "vision_delay_in_use": bool(de.applied)}

    def arrays(self) -> dict:
        a = np.array(self._rows, dtype=float) if self._rows else np.zeros((0, 23))
        return dict(t=a[:, 0], r=a[:, 1:4], v=a[:, 4:7], q=a[:, 7:11], r_est=a[:, 11:14], r_ref=a[:, 14:17],
                    n=a[:, 17:21], state=a[:, 21].astype(int), pos_std=a[:, 22])


def plant_vehicle_for(nominal: VehicleParams, plant=None) -> VehicleParams:
    """The plant's vehicle: ``plant`` itself (a :class:`VehicleParams`), or ``nominal`` with the fields of
    the dict ``plant`` replaced (``{"mass": 0.52, "inertia": [...], ...}``), validated against the ranges of
    ``quad_common.vehicle.VEHICLE_PARAMS`` (``ParamError`` outside them); None: ``nominal``. The thrust
    limits are the controller's allocation (thesis ch. 7), so their cross-check with k_n is not made here."""
    if plant is None:
        return nominal
    if isinstance(plant, VehicleParams):
        return plant
    unknown = sorted(set(plant) - set(nominal.__dict__))
    if unknown:
        raise ValueError(f"plant_vehicle: unknown vehicle field(s) {', '.join(unknown)}")
    d = validate(VEHICLE_PARAMS, {**nominal.__dict__, **dict(plant)})
    return VehicleParams(**d)


def initial_error_event(initial_error: dict | None) -> Event | None:
    """``fly``'s ``initial_error`` as the ``perturb`` event at the mission's start (None without one)."""
    if not initial_error:
        return None
    unknown = sorted(set(initial_error) - set(INITIAL_ERROR_KEYS))
    if unknown:
        raise ValueError(f"initial_error: unknown key(s) {', '.join(unknown)} (of {', '.join(INITIAL_ERROR_KEYS)})")
    return Event(0.0, "perturb", {k: [float(x) for x in v] for k, v in initial_error.items() if v is not None})


def make_sim(vehicle, params: dict, seed: int, sim_params: dict | None = None) -> Simulator:
    """The plant as the ``simulator`` node builds it: its node parameters (``params['simulator']``) restricted
    to the simulator's, then ``sim_params`` on top; resting level on the ground at the origin."""
    names = {s.name for s in SIM_PARAMS}
    cfg = {k: v for k, v in (params.get("simulator") or {}).items() if k in names}
    cfg.update(sim_params or {})
    sim = Simulator(vehicle, cfg, seed=seed)
    sim.reset(r=(0.0, 0.0, 0.0), yaw=START_YAW_NED, landed=True)
    return sim


def fly(mission: str = "figure8", sensors: str = "vicon", design: str = "b2", l1: bool = True,
        vehicle: str = "hummingbird", seed: int = 1, *, speed: float | None = None, laps: float = 1.0,
        altitude: float = 1.0, waypoints_file: str | None = None, disturbance: str = "none", events=(),
        sim_params: dict | None = None, overrides: dict | None = None, record_every: int = 10,
        trajectory=None, on_start=None, arm_at: float | None = None, plant_vehicle=None,
        initial_error: dict | None = None) -> FlightResult:
    """Fly one mission in-process as ``./quad fly`` does, deterministic by ``seed``.

    ``mission``: one of ``missions.MISSIONS`` (sized for ``sensors`` by ``missions.mission_size_speed``),
    or ``trajectory`` instead: a quad_reference trajectory (NED, flown as given) or a callable
    ``trajectory(hover_ned) -> trajectory`` built on the hover point reached after take-off.
    ``on_start(loop)``: called with the :class:`SimLoop` before the flight (probes, instrumentation).
    ``arm_at``: sim time (s) of the first arming attempt (None: as soon as estimates and rotor commands
    flow); the vehicle rests on the ground until then, the estimators running (a comparison with the ROS
    stack passes the sim time its arming succeeded: the same time at rest, the same sensor samples).
    ``events``: :class:`Event` s (times after the mission's start), added to the ``disturbance`` scenario.
    ``sim_params``: plant parameters over the node's (``quad_sim.simulator.SIM_PARAMS``, e.g. wind,
    turbulence); ``overrides``: {node: {param: value}} over the stack's configuration.

    ``plant_vehicle``: the vehicle the plant flies, a :class:`VehicleParams` or a dict of fields replaced
    in the nominal one (mass, inertia, cg_offset, arm_length, k_n, k_m, tau_motor, ...; see
    :func:`plant_vehicle_for`); the flight stack keeps the nominal ``vehicle`` (a model error, thesis
    §7.1). Per-rotor thrust and moment constants and rotor speed limits are plant parameters
    (``sim_params`` ``rotor_gain``, ``rotor_moment_gain``, ``rotor_speed_limit``).
    ``initial_error``: {``position``: m NED, ``attitude``: roll/pitch/yaw rad, ``velocity``: m/s NED,
    ``rate``: rad/s FRD}, errors of the state the mission starts from: the flight starts landed and
    takes off as ``./quad fly`` does, so the errors step the true state at the mission's start (the
    take-off hover is the mission's nominal initial state; the estimators and the controller recover
    from the step as from an initial-condition error).

    Never raises for a crash: the result says ``crashed`` and ``cause``."""
    wall0, cpu0 = time.perf_counter(), time.process_time()
    cfg = dict(mission=mission, sensors=sensors, design=design, l1=bool(l1), vehicle=vehicle, seed=int(seed),
               speed=speed, laps=laps, altitude=altitude, disturbance=disturbance)
    vp, params = load_params(sensors, design, l1, vehicle, seed=seed, overrides=overrides)
    plant = plant_vehicle_for(vp, plant_vehicle)
    init_event = initial_error_event(initial_error)
    if plant is not vp:
        cfg["plant_vehicle"] = dict(plant.__dict__)
    if init_event is not None:
        cfg["initial_error"] = dict(init_event.args)
    stack = FlightStack(vp, params, sensors, design, l1)
    sim = make_sim(plant, params, seed, sim_params)
    loop = SimLoop(stack, sim, record_every=record_every)
    if on_start is not None:
        on_start(loop)
    crashed, cause = False, ""
    t0 = t1 = sim.t
    try:
        # ---- arm: estimate and rotor commands flowing, then the supervisor's pre-arm checks (retried)
        loop.phase("arm")
        loop.run(60.0, until=lambda: stack.estimate is not None and loop.imu_steps > 10)
        if arm_at is not None and arm_at > sim.t:
            loop.run(arm_at - sim.t)
        t_end = sim.t + 10.0
        while True:
            ok, why = stack.arm()
            if ok:
                break
            if sim.t > t_end:
                raise Abort(f"arming refused: {why}")
            loop.run(0.2)
        # ---- take off to ``altitude`` above the start
        loop.phase("takeoff")
        x, y, z = sim.position()
        hover = (x, y, z - altitude)
        stack.set_goal(hover, GOAL_YAW_NED)

        def near(p, tol=TAKEOFF_TOL_M, vtol=TAKEOFF_TOL_MPS):
            return math.dist(sim.position(), p) < tol and _speed(sim) < vtol
        loop.run(15.0, until=lambda: near(hover))
        loop.run(1.0)
        # ---- mission
        if trajectory is None:
            size, spd = missions.mission_size_speed(sensors, speed)
            trajectory = missions.make_trajectory(mission, hover, speed=spd, waypoints_file=waypoints_file,
                                                  laps=laps, size=size)
        elif callable(trajectory) and not hasattr(trajectory, "sample"):
            trajectory = trajectory(np.array(hover))
        t_start = sim.t + TRAJ_LEAD_S
        ok, why = stack.set_trajectory(trajectory, t_start)
        if not ok:
            raise Abort(f"trajectory refused: {why}")
        extra = [init_event] if init_event is not None else []
        for e in extra + disturbance_events(disturbance, trajectory.duration) + list(events):
            loop.schedule(Event(t_start + e.t, e.kind, e.args))
        loop.phase("mission")
        loop.run(TRAJ_LEAD_S)
        t0 = sim.t
        loop.window = (t0, t0 + trajectory.duration + TRAJ_TAIL_S)
        loop.run(trajectory.duration + TRAJ_TAIL_S)
        t1 = sim.t
        # ---- land and disarm
        loop.phase("land")
        x, y, _ = sim.position()
        stack.set_goal((x, y, 0.0), GOAL_YAW_NED)
        loop.run(20.0, until=lambda: -sim.position()[2] < LANDED_HEIGHT_M
                 and abs(_v_world(sim)[2]) < LANDED_VZ_MPS)
        loop.run(0.5)
        loop.phase("disarm")
        stack.disarm()
        loop.run(0.3)
    except (Crash, Abort) as e:
        crashed, cause = isinstance(e, Crash), str(e)
        t1 = sim.t if loop.window is not None else t1
    m = loop.metrics()
    m.update(crashed=crashed, cause=cause, wall_s=time.perf_counter() - wall0, cpu_s=time.process_time() - cpu0,
             landed=bool(-sim.position()[2] < LANDED_HEIGHT_M and not stack.armed))
    a = loop.arrays()
    return FlightResult(t=a["t"], r=a["r"], v=a["v"], q=a["q"], r_est=a["r_est"], r_ref=a["r_ref"], n=a["n"],
                        state=a["state"], pos_std=a["pos_std"], phases=list(loop.phases),
                        mission_window=(t0, t1), metrics=m, config=cfg,
                        extra=np.array(loop._extra, dtype=float) if loop.probe is not None else None)


__all__ = ["SimLoop", "FlightResult", "Event", "EVENT_KINDS", "INITIAL_ERROR_KEYS", "fly", "make_sim",
           "disturbance_events", "plant_vehicle_for", "initial_error_event"]
