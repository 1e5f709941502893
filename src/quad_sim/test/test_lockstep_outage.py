"""Lockstep while a node of the chain is missing (killed, restarting): the simulator goes on after
``lockstep_timeout`` but no faster than the wall clock, and races again once the node is back.

The scheduler core (quad_sim.lockstep) is driven with a fake wall clock, so the pacing is checked
exactly, independent of the machine's load."""
import pytest

from quad_common.vehicle import VehicleParams
from quad_sim.lockstep import LockstepScheduler, SimSink
from quad_sim.simulator import Simulator


class FakeClock:
    def __init__(self):
        self.t = 1000.0

    def __call__(self):
        return self.t


class CountingSink(SimSink):
    def __init__(self):
        self.imu = 0
        self.warnings = []

    def sample(self, rec):
        self.imu += hasattr(rec, "gyro")

    def warn(self, text):
        self.warnings.append(text)


@pytest.fixture
def sched():
    clock = FakeClock()
    sim = Simulator(VehicleParams(), {}, seed=0)
    sim.reset(r=(0.0, 0.0, -1.0), landed=False)
    s = LockstepScheduler(sim, {"clock_mode": "lockstep", "lockstep_window": 1, "lockstep_timeout": 0.5},
                          sink=CountingSink(), wall=clock)
    return s, clock


def _answer_all(s):
    """The rate loop has answered every sample (the newest command answers the sim's time)."""
    s.got_command = True
    s.cmd_stamp = s.sim.t + 1.0


def test_lockstep_runs_in_real_time_while_the_estimator_is_missing(sched):
    s, clock = sched
    _answer_all(s)
    s.got_odom, s.odom_t = True, s.sim.t                   # the estimator keeps up
    t0 = s.sim.t
    for _ in range(50):                                    # lockstep: one IMU period per call, no wall time
        s._maybe_advance()
        s.odom_t = s.sim.t
        _answer_all(s)
    assert s.sim.t - t0 == pytest.approx(0.05, abs=1.5e-3)
    assert s.sink.imu == pytest.approx(50, abs=1)
    # the estimator goes silent: the sim waits for it ...
    t1 = s.sim.t
    s._maybe_advance()
    s._maybe_advance()
    assert s.sim.t - t1 < 0.01
    # ... until lockstep_timeout, then goes on, paced to the wall clock however fast the rate loop answers
    clock.t += 0.6
    s.tick()
    assert s.lockstep_timeouts == 1 and s._outage is not None
    assert s.sink.warnings and "lockstep" in s.sink.warnings[0]
    t2 = s.sim.t
    for _ in range(20):                                    # 20 wall ms in 1 ms ticks, answers at once
        clock.t += 0.001
        _answer_all(s)
        s.tick()
        for _ in range(5):                                 # extra command arrivals cannot outrun the clock
            _answer_all(s)
            s._maybe_advance()
    assert 0.015 <= s.sim.t - t2 <= 0.0225, s.sim.t - t2
    # the estimator is back: lockstep again, without the wall clock
    s.estimate_stamp(s.sim.t)
    t3 = s.sim.t
    for _ in range(30):
        _answer_all(s)
        s.odom_t = s.sim.t
        s._maybe_advance()
    assert s._outage is None
    assert s.sim.t - t3 == pytest.approx(0.03, abs=1.5e-3)


def test_a_node_that_never_published_is_not_an_outage(sched):
    """A timeout while no estimator or position loop was being waited on (only the rate loop late)
    leaves the lockstep as it was: one step per timeout, no wall-clock pacing afterwards."""
    s, clock = sched
    _answer_all(s)
    clock.t += 0.6
    s.tick()
    assert s.lockstep_timeouts == 1 and s._outage is None
    t0 = s.sim.t
    for _ in range(10):
        _answer_all(s)
        s._maybe_advance()
    assert s.sim.t - t0 == pytest.approx(0.01, abs=1.5e-3)


def test_command_answers_advance_one_imu_period_and_realtime_paces_to_the_wall():
    clock = FakeClock()
    sim = Simulator(VehicleParams(), {}, seed=0)
    s = LockstepScheduler(sim, {"clock_mode": "lockstep"}, sink=CountingSink(), wall=clock)
    s.tick()                                               # before the first command: real time
    clock.t += 0.01
    s.tick()
    assert sim.t == pytest.approx(0.01, abs=1.5e-3)
    for _ in range(20):                                    # every answer: exactly one IMU period
        s.command([0.0] * 4, False, s.last_imu_t)
    assert sim.t == pytest.approx(0.03, abs=1.5e-3)
    s.command([0.0] * 4, False, s.last_imu_t - 0.5)        # an old answer: no advance
    assert sim.t == pytest.approx(0.03, abs=1.5e-3)
    rt = LockstepScheduler(Simulator(VehicleParams(), {}, seed=0), {"clock_mode": "realtime", "speed": 2.0},
                           wall=clock)
    clock.t += 0.05
    rt.tick()
    assert rt.sim.t == pytest.approx(0.1, abs=1.5e-3)
    assert rt.status()["clock_mode"] == "realtime"
