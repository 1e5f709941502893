"""The simulator's scheduling: when the plant advances one physics step, in real time or in lockstep
with the flight stack (pure Python, no ROS; the ``simulator`` node converts and publishes).

Clock modes
    realtime  physics paced by the wall clock (``speed`` x real time).
    lockstep  after each IMU sample the plant waits until a rotor command stamped with that sample's
              time (or later) arrives, then advances one IMU period; a wait longer than
              ``lockstep_timeout`` (wall seconds) is counted and the plant goes on with the held
              command. Before the first command arrives it runs in real time, so nodes can discover
              each other. Once they publish, the position loop's command (``inner_cmd``) and the
              estimate (``nav_state``) must also keep within a few ms of the plant (``lockstep_sync_*``),
              so every node of the chain runs at the plant's pace however loaded the machine is.
A command older than ``cmd_timeout`` (sim time) is stale: the plant holds the last command and counts it.

    sched = LockstepScheduler(sim, params, sink)   # sink: see :class:`SimSink`
    sched.command(n, armed, stamp)                 # a rotor command (validated by the caller)
    sched.inner_stamp(t); sched.estimate_stamp(t)  # the chain's progress (lockstep sync)
    sched.tick()                                   # from a ~1 ms wall-clock timer

The scheduler decides what is due after each step (clock, sensor records, truth, the truth as the
estimate) and hands it to the sink; the sink only converts and publishes.
"""
from __future__ import annotations

import time

from quad_common.params import ParamSpec, validate
from quad_common.types import ImuSample

LOCKSTEP_PARAMS = [
    ParamSpec("clock_mode", "realtime", "realtime: wall-clock paced; lockstep: advance after each command",
              choices=("realtime", "lockstep")),
    ParamSpec("speed", 1.0, "real-time factor target in realtime mode", 0.05, 20.0),
    ParamSpec("lockstep_timeout", 0.5, "wall seconds to wait for a command in lockstep before going on", 0.001, 10.0),
    ParamSpec("cmd_timeout", 0.05, "a command older than this (sim s) is stale: hold the last one", 0.001, 5.0),
    ParamSpec("truth_rate", 100.0, "ground-truth odometry rate (Hz)", 1.0, 1000.0),
    ParamSpec("clock_rate", 1000.0, "/clock publication rate (Hz of sim time); nodes time their work from message "
              "stamps, so lockstep runs can publish it less often", 10.0, 1000.0),
    ParamSpec("lockstep_window", 1, "lockstep: IMU samples the sim may run ahead of the last answered one "
              "(1 = strict lockstep, the default; 2 pipelines sim and controllers at the price of one sample "
              "of actuation delay and 3-4x the figure-eight error over DDS)", 1, 10),
    ParamSpec("lockstep_sync_inner", True, "lockstep also waits for the position loop: inner_cmd may lag at most "
              "lockstep_max_lag behind the IMU"),
    ParamSpec("lockstep_max_lag", 0.002, "largest lag of inner_cmd behind sim time in lockstep (s); 0.002 = one "
              "period of the 500 Hz position loop (0.004 s already adds 60 % to the figure-eight error)",
              0.001, 1.0),
    ParamSpec("lockstep_sync_odom", True, "lockstep also waits for the state estimate: nav_state may lag at most "
              "lockstep_odom_max_lag behind sim time. Without it the estimators (AHRS -> observer) starve on a "
              "loaded machine while the sim and the rate loop run ahead (before the position loop publishes), "
              "and vision then arrives in their future (an observer 0.5 s behind diverges on the ground)"),
    ParamSpec("lockstep_odom_max_lag", 0.006, "largest lag of the estimate (nav_state) behind sim time in lockstep "
              "(s): the AHRS output period plus the observer's (500 Hz each) and one IMU sample", 0.001, 1.0),
    ParamSpec("truth_estimate", False, "also publish the truth as the estimate (nav_state, odom, imu/data): "
              "fly on true states"),
    ParamSpec("truth_estimate_rate", 500.0, "rate of the truth estimate (Hz)", 1.0, 1000.0),
    ParamSpec("sim_duration", 0.0, "stop the simulation after this sim time (s), 0 = run forever", 0.0, 1e6),
]

#: physics steps one lockstep advance may take at most while waiting for the next IMU sample
_MAX_STEPS_PER_SAMPLE = 100000
#: physics steps one real-time tick may take at most (beyond it the pacing restarts from now)
_MAX_STEPS_PER_TICK = 200


class SimSink:
    """What the scheduler hands out after a step (the node publishes; the defaults drop it)."""

    def clock(self, t: float) -> None: ...

    def sample(self, rec) -> None:
        """A sensor record of ``quad_common.types`` delivered at this step."""

    def truth(self, t: float, state) -> None:
        """Ground truth (``quad_sim.simulator.SimState``) at ``truth_rate``."""

    def truth_estimate(self, imu: ImuSample, state) -> None:
        """The truth as the estimate for this IMU sample (``truth_estimate``), at ``truth_estimate_rate``."""

    def deliver_now(self) -> None:
        """Real-time catch-up: deliver what was published so far before the next step."""

    def warn(self, text: str) -> None: ...


class LockstepScheduler:
    """Advances a :class:`quad_sim.simulator.Simulator` in real time or in lockstep with its consumers.

    ``params``: :data:`LOCKSTEP_PARAMS` (extra keys ignored). ``wall``: the wall clock (s), injectable
    for tests. Every stamp is sim time in seconds.
    """

    def __init__(self, sim, params: dict | None = None, sink: SimSink | None = None, wall=time.monotonic):
        names = {s.name for s in LOCKSTEP_PARAMS}
        self.cfg = validate(LOCKSTEP_PARAMS, {k: v for k, v in (params or {}).items() if k in names})
        self.sim = sim
        self.sink = sink or SimSink()
        self.wall = wall
        c = self.cfg
        self.lockstep = c["clock_mode"] == "lockstep"
        #: whether the caller should feed :meth:`inner_stamp` / :meth:`estimate_stamp`
        self.waits_on_inner = self.lockstep and c["lockstep_sync_inner"]
        self.waits_on_estimate = self.lockstep and c["lockstep_sync_odom"] and not c["truth_estimate"]
        self.n_cmd = [0.0, 0.0, 0.0, 0.0]
        self.cmd_stamp = -1.0            # sim time the held command answers
        self.cmd_received_at = -1.0      # sim time it arrived
        self.got_command = False
        self.inner_t = -1.0
        self.got_inner = False
        self.odom_t = -1.0
        self.got_odom = False
        self.stale_events = 0
        self.stale = False
        self.lockstep_timeouts = 0
        self.last_imu_t = -1.0
        self._clock_next = 0.0
        self._truth_next = 0.0
        self._est_next = 0.0
        # lockstep window in seconds: how far the plant may run ahead of the last answered sample
        imu_rate = getattr(sim, "cfg", {}).get("imu_rate_hz", 1000.0)
        self._window_s = (c["lockstep_window"] - 1) / imu_rate      # imu_rate >= 1 Hz (SENSOR_PARAMS)
        self._outage = None      # (wall, sim t, waited on inner_cmd, waited on nav_state) when a node went silent
        self._repace()

    # ------------------------------------------------------------------ inputs
    def command(self, n, armed: bool, stamp: float) -> None:
        """A rotor command (4 finite values in [0, 1], checked by the caller) answering the sample at ``stamp``."""
        self.n_cmd = [float(x) for x in n] if armed else [0.0, 0.0, 0.0, 0.0]
        self.cmd_stamp = float(stamp)
        self.cmd_received_at = self.sim.t
        self.got_command = True
        self._maybe_advance()

    def inner_stamp(self, stamp: float) -> None:
        """The position loop published a command for the estimate at ``stamp``."""
        self.inner_t = float(stamp)
        self.got_inner = True
        self._maybe_advance()

    def estimate_stamp(self, stamp: float) -> None:
        """The estimator published an estimate at ``stamp``."""
        self.odom_t = float(stamp)
        self.got_odom = True
        self._maybe_advance()

    def tick(self) -> None:
        """Wall-clock timer (~1 ms): real-time pacing, and the lockstep's timeout / outage handling."""
        c = self.cfg
        if self.finished:
            return
        if self.lockstep and self.got_command:
            if self._outage is not None:
                self._maybe_advance()       # a node of the chain is missing: the world runs in real time
            if self.wall() - self._last_advance > c["lockstep_timeout"]:
                self.lockstep_timeouts += 1
                if (self.got_inner or self.got_odom) and self._outage is None:
                    # a node it waited on went silent (killed, restarting): until it is back the sim runs at
                    # most in real time (x speed), as the vehicle does; racing ahead at the rate loop's pace
                    # would turn a restart's wall seconds into several times as many sim seconds of fallback
                    self._outage = (self.wall(), self.sim.t, self.got_inner, self.got_odom)
                self.got_inner = False      # stop waiting on the position loop until it is back
                self.got_odom = False       # and on the estimator (killed, or not started yet)
                if self.lockstep_timeouts == 1 or self.lockstep_timeouts % 100 == 0:
                    self.sink.warn(f"lockstep: no command within {c['lockstep_timeout']} s "
                                   f"({self.lockstep_timeouts} timeouts), going on with the held command")
                self.advance_to_next_imu()
            return
        target = self._sim0 + (self.wall() - self._wall0) * c["speed"]
        n = 0
        while self.sim.t < target and n < _MAX_STEPS_PER_TICK:
            imu_t = self.last_imu_t
            self.step_once()
            n += 1
            if self.last_imu_t != imu_t and self.sim.t < target:
                # catching up after a late tick: composed with the stack, the rate loop answers this IMU
                # sample before the next step (as it would between two ticks), instead of every catch-up
                # step flying the old command and all but the last sample going unanswered
                self.sink.deliver_now()
        if n == _MAX_STEPS_PER_TICK:  # fell behind: do not try to catch up unboundedly
            self._repace()

    # ------------------------------------------------------------------ stepping
    @property
    def finished(self) -> bool:
        d = self.cfg["sim_duration"]
        return d > 0.0 and self.sim.t >= d

    def ready(self) -> bool:
        """Lockstep: may the plant advance one IMU period now?"""
        c = self.cfg
        if self.cmd_stamp < self.last_imu_t - self._window_s - 1e-9:
            return False
        if self.got_inner and self.inner_t < self.sim.t - c["lockstep_max_lag"]:
            return False
        if self.got_odom and self.odom_t < self.sim.t - c["lockstep_odom_max_lag"]:
            return False
        o = self._outage
        if o is not None:
            wall0, sim0, inner, odom = o
            if (self.got_inner or not inner) and (self.got_odom or not odom):
                self._outage = None             # every node it waited on is back
            elif self.sim.t - sim0 >= (self.wall() - wall0) * c["speed"]:
                return False                    # paced to the wall clock (``tick``)
        return True

    def _maybe_advance(self) -> None:
        if not self.lockstep or not self.got_command:
            return
        n = 0
        while self.ready() and n < self.cfg["lockstep_window"]:
            if self.finished:
                return
            self.advance_to_next_imu()
            n += 1

    def advance_to_next_imu(self) -> None:
        """Advance physics until the next IMU sample has been handed out."""
        imu_t = self.last_imu_t
        guard = 0
        while self.last_imu_t == imu_t and guard < _MAX_STEPS_PER_SAMPLE:
            self.step_once()
            guard += 1
        self._repace()

    def _repace(self) -> None:
        self._last_advance = self._wall0 = self.wall()
        self._sim0 = self.sim.t

    def step_once(self) -> None:
        """One physics step with the held command; hand out what is due at the new time."""
        sim, c, sink = self.sim, self.cfg, self.sink
        stale = self.got_command and (sim.t - max(self.cmd_received_at, self.cmd_stamp)) > c["cmd_timeout"]
        if stale and not self.stale:
            self.stale_events += 1
            sink.warn(f"rotor command stale at t={sim.t:.3f}: holding the last command")
        self.stale = stale
        sim.step(self.n_cmd)
        t = sim.t
        if t >= self._clock_next - 1e-9:
            self._clock_next = t + 1.0 / c["clock_rate"]
            sink.clock(t)
        for rec in sim.measurements:
            if type(rec) is ImuSample:
                if c["truth_estimate"] and rec.t >= self._est_next - 1e-9:
                    self._est_next = rec.t + 1.0 / c["truth_estimate_rate"]
                    sink.truth_estimate(rec, sim.state)
                sink.sample(rec)
                self.last_imu_t = rec.t
            else:
                sink.sample(rec)
        if t >= self._truth_next:
            self._truth_next = t + 1.0 / c["truth_rate"]
            sink.truth(t, sim.state)

    def status(self) -> dict:
        return {"sim_time": round(self.sim.t, 3), "stale_events": self.stale_events, "stale": self.stale,
                "lockstep_timeouts": self.lockstep_timeouts, "clock_mode": self.cfg["clock_mode"]}
