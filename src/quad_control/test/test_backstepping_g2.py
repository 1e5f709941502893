"""Design g2, Backstepping with command filter on the NDI-RD3 model (thesis §6.2.2)."""
import math

import numpy as np
import pytest

from quad_common.types import NavState, RefState
from quad_common.vehicle import VehicleParams
from quad_control.designs.g2 import BacksteppingG2, backstepping_gains, expand_gains
from quad_control.designs.h import cfb_virtual_controls
from quad_control.designs import DesignStack, closed_loop
from quad_control.gains import design_b2, pole_placement
from quad_control.ideal_model import IdealQuad
from quad_reference.trajectories import circle

VP = VehicleParams()


@pytest.mark.parametrize("w", [2.0, 3.0, 5.0])
def test_gain_relation_triple_pole_closed_form(w):
    """K_a = A1+A2+A3, K_v = sum of pairs + 2, K_r = A1 A2 A3 + A1 + A3 (expansion of (6.84)-(6.94)); for (s+w)^3 the
    Backstepping gains are (w - sqrt2, w, w + sqrt2)."""
    k0, k1, k2 = pole_placement(w, 3)
    a = backstepping_gains(k0, k1, k2)
    assert a == pytest.approx((w - math.sqrt(2), w, w + math.sqrt(2)))
    assert expand_gains(*a) == pytest.approx((k2, k1, k0))


def test_gain_relation_numeric():
    k2, k1, k0 = expand_gains(4.0, 2.0, 1.0)           # (7, 16, 13): not a triple pole
    a = backstepping_gains(k0, k1, k2)
    assert min(a) > 0.0
    assert expand_gains(*a) == pytest.approx((k2, k1, k0), rel=1e-8)
    # the b2 gains with a damped pole pair (pos_zeta = 0.7) have no positive Backstepping equivalent
    k0, k1, k2 = pole_placement(3.0, 3, zeta=0.7)
    with pytest.raises(ValueError):
        backstepping_gains(k0, k1, k2)
    with pytest.raises(ValueError):
        backstepping_gains(1.0, 1.0, 1.0)      # w = 1/3 < sqrt 2


def test_expansion_equals_sequential_form():
    """(6.87)-(6.94): the K-form pseudo-control is the sequential Backstepping law expanded."""
    rng = np.random.default_rng(3)
    A1, A2, A3 = (tuple(rng.uniform(0.5, 5.0, 3)) for _ in range(3))
    z1, z1d, z1dd, vr, ar, jr = (rng.normal(size=3) for _ in range(6))
    v = vr - z1d
    a = ar - z1dd
    _, _, _, _, z3, vj, _ = cfb_virtual_controls(z1, z1d, z1dd, vr, ar, jr, v, a, [0.0] * 3, [0.0] * 3, A1, A2, A3)
    ka, kv, kr = zip(*(expand_gains(A1[i], A2[i], A3[i]) for i in range(3)))
    vk = jr + np.array(ka) * z1dd + np.array(kv) * z1d + np.array(kr) * z1
    assert np.allclose(vj, vk, atol=1e-12)
    assert np.allclose(z3, z1dd + (np.array(A1) + A2) * z1d + (np.array(A1) * A2 + 1.0) * z1, atol=1e-12)


def test_same_pseudo_control_as_b2_outer_loop():
    """With the default gains the g2 jerk command equals the b2 RD3 law (6.21) for the same errors."""
    ctrl = BacksteppingG2(VP)
    g = design_b2({}, VP.tau_motor)
    assert ctrl.bs.Ka == pytest.approx(g.K2) and ctrl.bs.Kv == pytest.approx(g.K1) and ctrl.bs.Kr == pytest.approx(g.K0)


def test_gentle_circle_ideal_and_b2_equivalence():
    """Thesis §6.4.3: g2 = b2 + the Backstepping term [G3^T(1:2,:) z3; 0]. Without the term g2 flies
    exactly the b2 trajectory (b2 with the thesis's jerk model (6.19): no disturbance-rate feed-forward); with
    it the error stays of the same magnitude."""
    traj = circle((0.0, 0.0, -2.0), 1.0, 1.0, laps=0.5, t_ramp=1.0)
    res = {}
    for name, design, p in (("g2", "g2", {}), ("g2_noterm", "g2", {"backstepping_term": False}), ("b2", "b2", {"disturbance_rate_gain": 0.0})):
        sim = IdealQuad(VP)
        sim.reset(r=(1.0, 0.0, -2.0))
        res[name] = closed_loop(DesignStack(design, VP, p), sim, lambda t: traj.sample(t), traj.duration)
    assert np.max(np.abs(res["g2_noterm"].r - res["b2"].r)) < 1e-9
    e2, eb = res["g2"].pos_error, res["b2"].pos_error
    assert e2.max() < 0.02
    assert 0.5 < e2.max() / eb.max() < 2.0
    assert np.abs(res["g2"].bs_term).max() > 0.0


def test_hover_equilibrium_and_rejection():
    ctrl = BacksteppingG2(VP)
    nav = NavState(r=np.array([0.0, 0.0, -2.0]))
    cmd = ctrl.step(nav, RefState(r=np.array([0.0, 0.0, -2.0])), 1e-3)
    assert np.allclose(cmd.ang_accel, 0.0, atol=1e-9)
    assert cmd.thrust == pytest.approx(VP.hover_thrust)
    ctrl.step(NavState(omega=np.array([0.0, np.nan, 0.0])), RefState(), 1e-3)
    assert ctrl.rejected == 1 and np.all(np.isfinite(cmd.ang_accel))
