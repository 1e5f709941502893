"""Lockstep while a node of the chain is missing (killed, restarting): the simulator goes on after
``lockstep_timeout`` but no faster than the wall clock, and races again once the node is back.

The node is driven in-process with a fake wall clock (``time.monotonic`` of the node's module), so the
pacing is checked exactly, independent of the machine's load."""
import pytest


class FakeClock:
    def __init__(self):
        self.t = 1000.0

    def __call__(self):
        return self.t


@pytest.fixture
def sim_node(monkeypatch):
    import rclpy
    from rclpy.parameter import Parameter

    from quad_sim import simulator_node

    clock = FakeClock()
    monkeypatch.setattr(simulator_node.time, "monotonic", clock)
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx)
    node = simulator_node.SimulatorNode(context=ctx, parameter_overrides=[
        Parameter("clock_mode", value="lockstep"), Parameter("lockstep_window", value=1),
        Parameter("lockstep_timeout", value=0.5), Parameter("initial_position", value=[0.0, 0.0, 1.0])])
    try:
        yield node, clock
    finally:
        node.destroy_node()
        rclpy.shutdown(context=ctx)


def _answer_all(node):
    """The rate loop has answered every sample (the newest command answers the sim's time)."""
    node.got_command = True
    node.cmd_stamp = node.sim.t + 1.0


def test_lockstep_runs_in_real_time_while_the_estimator_is_missing(sim_node):
    node, clock = sim_node
    _answer_all(node)
    node.got_odom, node.odom_stamp = True, node.sim.t      # the estimator keeps up
    t0 = node.sim.t
    for _ in range(50):                                    # lockstep: one IMU period per call, no wall time
        node._maybe_advance()
        node.odom_stamp = node.sim.t
        _answer_all(node)
    assert node.sim.t - t0 == pytest.approx(0.05, abs=1.5e-3)
    # the estimator goes silent: the sim waits for it ...
    t1 = node.sim.t
    node._maybe_advance()
    node._maybe_advance()
    assert node.sim.t - t1 < 0.01
    # ... until lockstep_timeout, then goes on, paced to the wall clock however fast the rate loop answers
    clock.t += 0.6
    node._tick()
    assert node.lockstep_timeouts == 1 and node._outage is not None
    t2 = node.sim.t
    for _ in range(20):                                    # 20 wall ms in 1 ms ticks, answers at once
        clock.t += 0.001
        _answer_all(node)
        node._tick()
        for _ in range(5):                                 # extra command arrivals cannot outrun the clock
            _answer_all(node)
            node._maybe_advance()
    assert 0.015 <= node.sim.t - t2 <= 0.0225, node.sim.t - t2
    # the estimator is back: lockstep again, without the wall clock
    node._on_odom_sync(_nav_msg(node.sim.t))
    t3 = node.sim.t
    for _ in range(30):
        _answer_all(node)
        node.odom_stamp = node.sim.t
        node._maybe_advance()
    assert node._outage is None
    assert node.sim.t - t3 == pytest.approx(0.03, abs=1.5e-3)


def test_a_node_that_never_published_is_not_an_outage(sim_node):
    """A timeout while no estimator or position loop was being waited on (only the rate loop late)
    leaves the lockstep as it was: one step per timeout, no wall-clock pacing afterwards."""
    node, clock = sim_node
    _answer_all(node)
    clock.t += 0.6
    node._tick()
    assert node.lockstep_timeouts == 1 and node._outage is None
    t0 = node.sim.t
    for _ in range(10):
        _answer_all(node)
        node._maybe_advance()
    assert node.sim.t - t0 == pytest.approx(0.01, abs=1.5e-3)


def _nav_msg(t):
    from quad_interfaces.msg import NavigationState

    from quad_common.timeutil import fill_stamp
    m = NavigationState()
    fill_stamp(m.header.stamp, t)
    return m
