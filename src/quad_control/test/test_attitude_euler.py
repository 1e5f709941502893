"""Classical NDI attitude control with Euler angles (thesis §5.2)."""
import math

import numpy as np
import pytest

from quad_common.rotations import euler_from_quat, quat_from_euler
from quad_common.types import MODE_ATTITUDE, InnerCommand
from quad_common.vehicle import VehicleParams
from quad_control.attitude_euler import EulerNDI, euler_inverse_kinematics
from quad_control.gains import design_b2
from quad_control.ideal_model import IdealQuad, euler_trajectory
from quad_control.rate_rd1 import RateController


@pytest.mark.parametrize("t", [0.4, 1.9, 3.3])
def test_inverse_kinematics_5_6_matches_finite_difference(t):
    """(5.6) with the true Euler second derivatives returns the true angular acceleration."""
    h = 1e-5
    _, w, e, ed, edd = euler_trajectory(t)
    wdot = (euler_trajectory(t + h)[1] - euler_trajectory(t - h)[1]) / (2 * h)
    out = euler_inverse_kinematics(math.sin(e[0]), math.cos(e[0]), math.sin(e[1]), math.cos(e[1]),
                                   ed[0], ed[1], ed[2], edd[0], edd[1], edd[2])
    assert np.allclose(out, wdot, atol=1e-6)


def _run(cmd_euler, t_end=3.0, yaw0=0.0):
    vp = VehicleParams()
    sim = IdealQuad(vp)
    sim.reset(yaw=yaw0)
    law = EulerNDI()
    rc = RateController(vp, gains=design_b2({}, vp.tau_motor), attitude_law=law)
    rc.l1.set_enabled(False)
    cmd = InnerCommand(mode=MODE_ATTITUDE, thrust=vp.hover_thrust)
    out = []
    for k in range(int(t_end / 1e-3)):
        cmd.q = quat_from_euler(*cmd_euler(k * 1e-3))
        rc.set_command(cmd)
        sim.step(rc.step(sim.state.omega, 1e-3, q=sim.state.q).n)
        out.append(euler_from_quat(sim.state.q))
    return np.degrees(np.array(out))


def test_closed_loop_bank_pitch_step():
    e = _run(lambda t: (math.radians(12), math.radians(-8), 0.0) if t > 0.2 else (0.0, 0.0, 0.0), 1.5)
    assert e[-1, 0] == pytest.approx(12.0, abs=0.2)
    assert e[-1, 1] == pytest.approx(-8.0, abs=0.2)
    assert abs(e[-1, 2]) < 0.5
    assert e[:, 0].max() < 12.6          # critically damped reference: no real overshoot


def test_heading_wraps_the_short_way():
    """Command from +170 deg to -170 deg: the vehicle turns 20 deg through 180, not 340 deg."""
    e = _run(lambda t: (0.0, 0.0, math.radians(-170.0)), 4.0, yaw0=math.radians(170.0))
    psi = np.unwrap(np.radians(e[:, 2]))
    assert math.degrees(psi[-1]) == pytest.approx(190.0, abs=1.0)
    assert math.degrees(psi.max()) < 191.5 and math.degrees(psi.min()) > 169.0


def test_non_finite_inputs_raise():
    law = EulerNDI()
    cmd = InnerCommand(mode=MODE_ATTITUDE)
    q = np.array([1.0, 0.0, 0.0, 0.0])
    cmd.q = np.array([np.nan, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError):
        law.angular_accel(cmd, q, np.zeros(3), 1e-3)
    cmd.q = q.copy()
    assert np.all(np.isfinite(law.angular_accel(cmd, q, np.zeros(3), 1e-3)))
