"""Ground contact: resting, take-off, landing without tunnelling or bounce, friction."""
import numpy as np
import pytest

from quad_common.rotations import euler_from_quat
from quad_common.vehicle import VehicleParams
from quad_sim.simulator import Simulator

PLANT_ONLY = {"imu_enabled": False, "vision_profile": "none", "gps_enabled": False, "baro_enabled": False,
              "mag_enabled": False}
G = 9.81


def make(vp=None, **kw):
    p = dict(PLANT_ONLY)
    p.update(kw)
    return Simulator(vp or VehicleParams(), p)


def test_starts_landed_and_rests():
    sim = make()
    assert sim.state.on_ground
    z0 = sim.state.r[2]
    assert -0.06 < z0 < -0.04  # gear height 5 cm, sub-mm spring deflection
    assert np.allclose(sim.state.acc, 0.0, atol=1e-9)
    for _ in range(2000):
        sim.step([0, 0, 0, 0])
    st = sim.state
    assert st.on_ground
    assert abs(st.r[2] - z0) < 1e-9 and np.linalg.norm(st.r[:2]) < 1e-12
    assert np.linalg.norm(st.v) < 1e-9
    assert np.allclose(st.f_b, [0, 0, -G], atol=1e-6)  # the accelerometer on the ground reads -g


def test_idle_thrust_below_weight_stays_on_ground_then_takes_off():
    vp = VehicleParams()
    sim = make(vp)
    sim.reset(r=(1.0, -2.0, 0.0), landed=True, yaw=0.5)
    n_h = sim.hover_rotor_speeds()
    for _ in range(1000):
        sim.step(0.8 * n_h)  # 64 % of the weight
    assert sim.state.on_ground and np.linalg.norm(sim.state.v) < 1e-6
    left_at = None
    for k in range(2000):
        sim.step(1.15 * n_h)  # 32 % more thrust than weight
        if left_at is None and not sim.state.on_ground:
            left_at = k
    st = sim.state
    assert left_at is not None and left_at < 200
    assert st.r[2] < -0.5 and st.v[2] < -1.0
    assert np.allclose(st.r[:2], [1.0, -2.0], atol=1e-6)  # straight up
    phi, theta, psi = euler_from_quat(st.q)
    assert abs(phi) < 1e-6 and abs(theta) < 1e-6 and psi == pytest.approx(0.5, abs=1e-6)


@pytest.mark.parametrize("h,vx", [(0.3, 0.0), (1.0, 1.0), (0.05, 0.0)])
def test_landing_no_tunnelling_no_bounce(h, vx):
    sim = make()
    rest = sim.state.r[2]
    sim.reset(r=(0.0, 0.0, rest - h), landed=False, n=[0, 0, 0, 0], v=(vx, 0.0, 0.0))
    touchdown = None
    zs, pen, contact = [], [], []
    for k in range(3000):
        sim.step([0, 0, 0, 0])
        zs.append(sim.state.r[2])
        pen.append(sim._dyn.gear_penetration())
        contact.append(sim.state.on_ground)
        if touchdown is None and sim.state.on_ground:
            touchdown = k
    zs = np.array(zs)
    assert touchdown is not None
    v_impact = np.sqrt(2 * G * h)
    assert max(pen) < 1.5 * v_impact / 200.0 + 1e-3  # compression ~ v / omega_n: no tunnelling
    # no bounce: after touchdown the gear never leaves the ground, R never rises above the touch-down height
    assert all(contact[touchdown:])
    assert np.min(zs[touchdown:]) > -0.05 - 1e-6
    st = sim.state
    assert st.on_ground and abs(st.r[2] - rest) < 1e-4 and np.linalg.norm(st.v) < 1e-3
    if vx > 0.0:
        # friction stopped the slide; it moved less than a free slide would have
        assert 0.0 < st.r[0] < vx * 3.0


def test_ground_can_be_disabled():
    sim = make(ground_enabled=False)
    sim.reset(r=(0, 0, -0.1), landed=False, n=[0, 0, 0, 0])
    for _ in range(500):
        sim.step([0, 0, 0, 0])
    assert sim.state.r[2] > 1.0 and not sim.state.on_ground


def test_reset_below_ground_rejected():
    sim = make()
    with pytest.raises(ValueError):
        sim.reset(r=(0, 0, 0.0), landed=False)
    sim.reset(r=(0, 0, -1.0), landed=False)
    assert not sim.state.on_ground
