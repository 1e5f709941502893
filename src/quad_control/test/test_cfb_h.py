"""Design h, Command-Filtered Backstepping on the NDI-RD3 model (thesis §6.2.3)."""
import math

import numpy as np
import pytest

from quad_common.types import NavState, RefState
from quad_common.vehicle import VehicleParams
from quad_control.designs.g2 import BacksteppingG2
from quad_control.designs.h import CommandFilteredBacksteppingH, cfb_virtual_controls
from quad_control.designs import DesignStack, closed_loop
from quad_control.ideal_model import IdealQuad
from quad_reference.trajectories import circle

VP = VehicleParams()
A1, A2, A3 = (1.6, 1.4, 1.2), (3.0, 2.5, 3.5), (4.4, 4.1, 2.0)


def _traj(t):
    """Consistent states (r, v, a), a reference with derivatives and compensator histories with
    xi1_dot = -A1 xi1 + xi2 (6.99) exactly."""
    r = np.array([math.sin(t), math.cos(0.5 * t), 0.1 * t * t])
    v = np.array([math.cos(t), -0.5 * math.sin(0.5 * t), 0.2 * t])
    a = np.array([-math.sin(t), -0.25 * math.cos(0.5 * t), 0.2])
    rr = np.array([1.2 * math.sin(0.8 * t), 0.3, -0.5 * math.cos(t)])
    vr = np.array([0.96 * math.cos(0.8 * t), 0.0, 0.5 * math.sin(t)])
    ar = np.array([-0.768 * math.sin(0.8 * t), 0.0, 0.5 * math.cos(t)])
    jr = np.array([-0.6144 * math.cos(0.8 * t), 0.0, -0.5 * math.sin(t)])
    xi1 = np.array([0.1 * math.sin(2 * t), 0.05 * math.cos(t), -0.02 * t])
    xi1d = np.array([0.2 * math.cos(2 * t), -0.05 * math.sin(t), -0.02])
    xi2 = xi1d + np.array(A1) * xi1
    return rr, vr, ar, jr, r, v, a, xi1, xi2


def _levels(t):
    rr, vr, ar, jr, r, v, a, xi1, xi2 = _traj(t)
    return cfb_virtual_controls(rr - r, vr - v, ar - a, vr, ar, jr, v, a, xi1, xi2, A1, A2, A3)


@pytest.mark.parametrize("t", [0.2, 1.1, 2.5])
def test_alpha2_dot_matches_finite_difference(t):
    """The analytic alpha2_dot of the sequential form (6.100), including xi1_dot, is the derivative of alpha2."""
    h = 1e-5
    fd = (np.array(_levels(t + h)[1]) - np.array(_levels(t - h)[1])) / (2 * h)
    assert np.allclose(_levels(t)[2], fd, atol=1e-6)


def test_first_step_equals_g2_and_compensators_start_at_zero():
    """With xi = 0 (after reset) h's command is exactly g2's."""
    nav = NavState(r=np.array([0.1, -0.2, -2.0]), v=np.array([0.3, 0.0, 0.1]))
    ref = RefState(r=np.array([0.0, 0.0, -2.0]), v=np.array([0.5, 0.2, 0.0]), a=np.array([0.1, 0.0, 0.0]),
                   j=np.array([0.0, 0.3, 0.0]))
    ch, cg = CommandFilteredBacksteppingH(VP), BacksteppingG2(VP)
    a, b = ch.step(nav, ref, 1e-3), cg.step(nav, ref, 1e-3)
    assert np.allclose(a.ang_accel, b.ang_accel, atol=1e-12) and a.thrust == b.thrust


def test_compensators_absorb_the_rate_limit():
    """A saturating position step: xi3 is driven by the filtered minus the raw rate command (6.99),
    and the compensated error feeds back (xi's non-zero); without saturation they stay small."""
    ch = CommandFilteredBacksteppingH(VP, {"rate_limit_dps": 20.0})
    nav = NavState(r=np.array([0.0, 0.0, -2.0]))
    ref = RefState(r=np.array([3.0, 0.0, -2.0]))
    for _ in range(50):
        ch.step(nav, ref, 1e-3)
    assert ch.sat_rates
    assert np.abs(ch.xi3).max() > 1e-3 and np.abs(ch.xi1).max() > 0.0


def test_gentle_circle_ideal_same_as_g2():
    traj = circle((0.0, 0.0, -2.0), 1.0, 1.0, laps=0.5, t_ramp=1.0)
    res = {}
    for design in ("h", "g2"):
        sim = IdealQuad(VP)
        sim.reset(r=(1.0, 0.0, -2.0))
        res[design] = closed_loop(DesignStack(design, VP), sim, lambda t: traj.sample(t), traj.duration)
    eh, eg = res["h"].pos_error, res["g2"].pos_error
    assert eh.max() < 0.02
    assert 0.5 < eh.max() / eg.max() < 2.0
    # the compensators are active (filter lag) but bounded; their size is reported by bench/thesis.py
    xt = np.abs(res["h"].xi3_term).max()
    assert 0.0 < xt < np.abs(res["h"].ang_accel[:, :2]).max()
