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
    is far below the RD2 (b1) error (the trend of the thesis's design comparison, §6.4)."""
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


def test_default_gains_are_the_closed_loop_of_b2():
    """Default gains: the RD4 polynomial of b2's closed loop, s^4 + K_omega (s^3 + K2 s^2 + K1 s + K0) (RD3
    position gains around the rate loop (6.24)), the thesis's rule for a non-cascaded design against a
    cascaded one (Table 3.1) - not all four poles at b2's position bandwidth (a slower loop)."""
    from quad_control.gains import design_b2
    g = design_b2({}, VP.tau_motor)
    ctrl = PositionRD4(VP, gains=g)
    for axis, kw in ((0, g.K_omega[1]), (1, g.K_omega[0])):
        r_v, v_a, a_j, k3 = (ctrl.c[lv][axis] for lv in range(4))
        k2, k1, k0 = k3 * a_j, k3 * a_j * v_a, k3 * a_j * v_a * r_v
        assert [k3, k2, k1, k0] == pytest.approx([kw, kw * g.K2[axis], kw * g.K1[axis], kw * g.K0[axis]])
    assert ctrl.c[3][2] == pytest.approx(min(g.K_omega[0], g.K_omega[1]))


def test_ideal_step_tracks_better_than_b2():
    """Ideal simulation (no sensor errors, motors with the vehicle's lag), a fast 4th-order reference step
    (the Fig. 6.12 kind): with the same closed-loop polynomial the RD4 design, fed the reference snap, has a
    smaller position error than b2 (thesis §6.4.2, Fig. 6.17)."""
    from quad_reference.reference_model4 import ReferenceModel4
    from quad_reference.trajectories import StepCommand, feed
    cmd = StepCommand((0.0, 0.0, -5.0), (5.0, 0.0, -5.0), 0.2)
    model = ReferenceModel4(dict(v_max_xy=10.0, a_max_xy=15.0, j_max_xy=60.0, s_max_xy=400.0, nonlinear_limits=False), VP)
    model.reset((0.0, 0.0, -5.0))
    dt, n = 1e-3, 3500
    table = []
    for k in range(n + 2):
        o = model.out
        table.append(RefState(r=o.r.copy(), v=o.v.copy(), a=o.a.copy(), j=o.j.copy(), s=o.s.copy(), t=k * dt))
        feed(model, cmd, k * dt)
        model.step(dt)
    err = {}
    for design in ("a", "b2"):
        sim = IdealQuad(VP)
        sim.reset(r=(0.0, 0.0, -5.0))
        stack = DesignStack(design, VP, params={"accel_lpf_omega": 1000.0})
        err[design] = closed_loop(stack, sim, lambda t: table[min(int(round(t / dt)), n + 1)], n * dt).pos_error.max()
    assert err["a"] < 0.6 * err["b2"], err
