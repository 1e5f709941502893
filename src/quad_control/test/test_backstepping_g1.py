"""Design g1, Backstepping with the gravity-vector parameterisation (thesis §6.2.1)."""
import math

import numpy as np
import pytest

from quad_common.rotations import G0, dcm_from_quat, gravity_body
from quad_common.types import NavState, RefState
from quad_common.vehicle import VehicleParams
from quad_control.designs.g1 import BacksteppingG1, g1_virtual_controls
from quad_control.designs import DesignStack, closed_loop
from quad_control.ideal_model import IdealQuad, euler_trajectory
from quad_reference.trajectories import circle

VP = VehicleParams()
A1, A2, A3 = (1.6, 1.4, 1.2), (3.0, 2.5, 3.5), (4.4, 4.1, 0.0)
FX, FY = 0.3, -0.2          # constant disturbance specific force (its derivative is neglected, 6.63)


def _state(t):
    """Consistent r, v, a (world) and q, omega histories plus a reference with its derivatives."""
    w = 0.9
    r = np.array([math.sin(w * t), 0.5 * math.cos(1.3 * t), -2.0 + 0.2 * math.sin(0.7 * t)])
    v = np.array([w * math.cos(w * t), -0.65 * math.sin(1.3 * t), 0.14 * math.cos(0.7 * t)])
    a = np.array([-w * w * math.sin(w * t), -0.845 * math.cos(1.3 * t), -0.098 * math.sin(0.7 * t)])
    rr = r + np.array([0.1 * math.cos(t), 0.2, -0.05 * t])
    vr = v + np.array([-0.1 * math.sin(t), 0.0, -0.05])
    ar = a + np.array([-0.1 * math.cos(t), 0.0, 0.0])
    jr = np.array([-w ** 3 * math.cos(w * t), 1.0985 * math.sin(1.3 * t), -0.0686 * math.cos(0.7 * t)]) + \
        np.array([0.1 * math.sin(t), 0.0, 0.0])
    q, om, *_ = euler_trajectory(t)
    return rr, vr, ar, jr, r, v, a, q, om


def _controls(t):
    rr, vr, ar, jr, r, v, a, q, om = _state(t)
    mbw = tuple(dcm_from_quat(q).T.ravel().tolist())
    gx, gy, gz = gravity_body(q)
    return g1_virtual_controls(rr, vr, ar, jr, r, v, a, mbw, om, FX, FY, gx, gy, gz, A1, A2, A3)


@pytest.mark.parametrize("t", [0.3, 1.4, 2.7])
def test_alpha1_and_alpha2_derivatives_match_finite_difference(t):
    """(6.59), (6.62)/(6.63) with M_BW_dot = -Omega M_BW (SPEC §8 item 22): the analytic derivatives of
    the virtual controls equal finite differences along a consistent trajectory."""
    h = 1e-5
    cp, cm, c = _controls(t + h), _controls(t - h), _controls(t)
    fd_a2 = (np.array(cp["alpha2"]) - np.array(cm["alpha2"])) / (2 * h)
    assert np.allclose(c["alpha2_dot"], fd_a2, atol=1e-6)
    fd_va = (np.array(cp["v_a"]) - np.array(cm["v_a"])) / (2 * h)
    assert np.allclose(c["v_a_dot"], fd_va, atol=1e-6)
    # alpha1_dot (6.59) = alpha1 derivative
    rr, vr, ar, jr, r, v, a, q, om = _state(t)
    a1dot = ar + np.array(A1) * (vr - v)
    fd_a1 = (np.array(cp["alpha1"]) - np.array(cm["alpha1"])) / (2 * h)
    assert np.allclose(a1dot, fd_a1, atol=1e-6)


def test_thrust_channel_is_direct():
    """u1 = alpha2_hat(3) = -T/m: at hover the thrust is the weight without any integrator."""
    ctrl = BacksteppingG1(VP)
    nav = NavState(r=np.array([0.0, 0.0, -2.0]))
    cmd = ctrl.step(nav, RefState(r=np.array([0.0, 0.0, -2.0])), 1e-3)
    assert cmd.thrust == pytest.approx(VP.mass * G0, rel=1e-6)
    assert np.allclose(cmd.ang_accel, 0.0, atol=1e-9)


def test_gentle_circle_ideal_and_small_backstepping_term():
    traj = circle((0.0, 0.0, -2.0), 1.0, 1.0, laps=0.5, t_ramp=1.0)
    sim = IdealQuad(VP)
    sim.reset(r=(1.0, 0.0, -2.0))
    log = closed_loop(DesignStack("g1", VP), sim, lambda t: traj.sample(t), traj.duration)
    assert log.pos_error.max() < 0.02
    # [G3^T z3; 0] stays small next to the angular-acceleration command (thesis §6.2.1)
    assert np.abs(log.bs_term).max() < 0.2 * np.abs(log.ang_accel[:, :2]).max()


def test_singularity_guard_and_rejection():
    ctrl = BacksteppingG1(VP)
    q = np.array([math.cos(math.pi / 4), 0.0, math.sin(math.pi / 4), 0.0])   # 90 deg pitch: g_z = 0
    cmd = ctrl.step(NavState(q=q, r=np.array([0.0, 0.0, -2.0])), RefState(r=np.array([0.0, 0.0, -2.0])), 1e-3)
    assert np.all(np.isfinite(cmd.ang_accel)) and np.isfinite(cmd.thrust)
    ctrl.step(NavState(v=np.array([np.inf, 0.0, 0.0])), RefState(), 1e-3)
    assert ctrl.rejected == 1
