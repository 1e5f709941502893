"""TruthLoop: the flight core (position loop + inner loop with supervisor, RD1, L1, allocation) on true states,
the thesis's simulation setting (§6.4) and what the thesis bench's design comparisons fly."""
import numpy as np
import pytest

from quad_common.types import NavState
from quad_common.vehicle import VehicleParams
from quad_control.designs import DesignStack, closed_loop
from quad_control.ideal_model import IdealQuad
from quad_control.supervisor import ARMED
from quad_control.truth_loop import TruthLoop
from quad_reference.trajectories import circle

VP = VehicleParams()


def _fly(stack, t_end=4.0):
    plant = IdealQuad(VP)
    plant.reset(r=(1.0, 0.0, -2.0))
    traj = circle((0.0, 0.0, -2.0), 1.0, 1.0, laps=0.35, t_ramp=1.0, t0=1.0)
    return closed_loop(stack, plant, lambda t: traj.sample(t), t_end)


@pytest.mark.parametrize("design", ["b2", "b1g", "a", "g2"])
def test_truth_loop_flies_the_design_as_its_law_alone_does(design):
    core = TruthLoop(VP, design, l1=False)
    log = _fly(core)
    ref = _fly(DesignStack(design, VP))
    assert core.inner.state == ARMED                   # the supervisor handed over to the design
    assert core.inner.status()["faults"] == 0
    e = log.pos_error
    assert e.max() < 0.1, e.max()
    # the supervisor, freshness checks and gyro-bias learning change nothing on a healthy flight: the same
    # path to rounding (a 0.005 rad/s gyro offset in the loop moves it by about 1e-3 m)
    assert np.abs(log.r - ref.r).max() < 1e-12
    assert np.abs(log.rates_cmd - ref.rates_cmd).max() < 1e-9


def test_truth_loop_follows_a_goal_through_its_reference_generator():
    core = TruthLoop(VP, "b2", l1=True)
    plant = IdealQuad(VP)
    plant.reset(r=(0.0, 0.0, -2.0))
    s = plant.state
    nav = NavState(r=s.r.copy(), v=s.v.copy(), q=s.q.copy(), omega=s.omega.copy(), f_b=s.f_b.copy(), t=0.0)
    core.reset(nav)
    ok, why = core.outer.set_goal((1.0, 0.5, -2.5), 0.0)
    assert ok, why
    for k in range(6000):
        nav.t = k * 1e-3
        plant.step(core.step(nav, None, 1e-3))
        s = plant.state
        nav.r[:], nav.v[:], nav.q[:], nav.omega[:], nav.f_b[:] = s.r, s.v, s.q, s.omega, s.f_b
    assert np.linalg.norm(plant.state.r - (1.0, 0.5, -2.5)) < 0.02
