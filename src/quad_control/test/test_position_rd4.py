"""Design a, non-cascaded RD4 with double dynamic extension (thesis §6.1.3)."""
import numpy as np
import pytest

from quad_common.types import MODE_ANG_ACCEL, NavState, RefState
from quad_common.vehicle import VehicleParams
from quad_control.designs import DesignStack, closed_loop
from quad_control.gains import cascade_ratios, pole_placement
from quad_control.ideal_model import IdealQuad
from quad_control.designs.a import PositionRD4
from quad_reference.trajectories import circle

VP = VehicleParams()


def test_gains_all_poles_at_minus_omega():
    """(6.106)/(6.107): k3 = 4w, k2/k3 = 3w/2, k1/k2 = 2w/3, k0/k1 = w/4."""
    ctrl = PositionRD4(VP, {"omega_xy": 2.0, "omega_z": 3.0})
    assert [c[0] for c in ctrl.c] == pytest.approx([0.5, 4.0 / 3.0, 3.0, 8.0])
    assert [c[2] for c in ctrl.c] == pytest.approx([0.75, 2.0, 4.5, 12.0])
    assert cascade_ratios(pole_placement(2.0, 4)) == pytest.approx([0.5, 4.0 / 3.0, 3.0, 8.0])


def test_hover_trim_is_an_equilibrium():
    ctrl = PositionRD4(VP)
    nav = NavState(r=np.array([0.0, 0.0, -2.0]))
    cmd = ctrl.step(nav, RefState(r=np.array([0.0, 0.0, -2.0])), 1e-3)
    assert cmd.mode == MODE_ANG_ACCEL
    assert np.allclose(cmd.ang_accel, 0.0, atol=1e-9)
    assert cmd.thrust == pytest.approx(VP.hover_thrust, abs=1e-9)


def test_gentle_circle_ideal_tracks_better_than_b1():
    """Full reference feed-forward (snap): on a gentle circle in the ideal simulation the RD4 error
    is far below the RD2 (b1) error (AT-15 trend)."""
    traj = circle((0.0, 0.0, -2.0), 1.0, 1.0, laps=0.5, t_ramp=1.0)
    err = {}
    for design in ("a", "b1g"):
        sim = IdealQuad(VP)
        sim.reset(r=(1.0, 0.0, -2.0))
        err[design] = closed_loop(DesignStack(design, VP), sim, lambda t: traj.sample(t), traj.duration).pos_error
    assert err["a"].max() < 0.01
    assert err["a"].max() < 0.3 * err["b1g"].max()


def test_limits_and_rejection():
    ctrl = PositionRD4(VP)
    nav = NavState(r=np.array([0.0, 0.0, -2.0]))
    for _ in range(50):
        cmd = ctrl.step(nav, RefState(r=np.array([30.0, -20.0, -10.0])), 1e-3)
        assert VP.thrust_min <= cmd.thrust <= VP.thrust_max
        assert np.all(np.abs(cmd.rates[:2]) <= np.radians(300.0) + 1e-9)
    n_ok = ctrl.rejected
    cmd = ctrl.step(NavState(q=np.array([np.nan, 0, 0, 0])), RefState(), 1e-3)
    assert ctrl.rejected == n_ok + 1 and np.all(np.isfinite(cmd.ang_accel))
