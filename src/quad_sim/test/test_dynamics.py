"""Plant physics: free fall, hover trim, torque-free rotation, mixing signs, motor lag, drag, disturbances."""
import math

import numpy as np
import pytest

from quad_common.params import ParamError
from quad_common.rotations import dcm_from_quat, quat_from_euler
from quad_common.vehicle import VehicleParams, mixing_matrix
from quad_sim.simulator import SIM_PARAMS, Simulator, perturb_vehicle

PLANT_ONLY = {"imu_enabled": False, "vision_profile": "none", "gps_enabled": False, "baro_enabled": False,
              "mag_enabled": False}
G = 9.81


def make(vp=None, **kw):
    p = dict(PLANT_ONLY)
    p.update(kw)
    return Simulator(vp or VehicleParams(), p)


def test_specs_have_ranges_and_descriptions():
    names = [s.name for s in SIM_PARAMS]
    assert len(names) == len(set(names))
    for s in SIM_PARAMS:
        assert s.description
        if s.kind in (int, float):
            assert s.lo is not None and s.hi is not None and s.lo <= s.default <= s.hi, s.name
    assert Simulator(VehicleParams()).dt == 0.001


def test_unknown_or_bad_params_rejected():
    with pytest.raises(ParamError):
        Simulator(VehicleParams(), {"no_such_param": 1})
    with pytest.raises(ParamError):
        Simulator(VehicleParams(), {"vision_profile": "lidar"})
    with pytest.raises(ParamError):  # IMU faster than the physics
        Simulator(VehicleParams(), {"dt": 0.002})
    with pytest.raises(ParamError):  # contact too stiff for RK4 at this dt
        Simulator(VehicleParams(), {"dt": 0.005, "imu_rate_hz": 200.0, "ground_omega_n": 1000.0})


def test_free_fall_exact_and_zero_specific_force():
    sim = make(drag_enabled=False, ground_enabled=False)
    sim.reset(r=(1.0, 2.0, -100.0), landed=False, n=[0, 0, 0, 0], v=(1.0, -0.5, 0.0))
    for _ in range(1000):
        sim.step([0, 0, 0, 0])
    st = sim.state
    assert st.t == pytest.approx(1.0)
    assert np.allclose(st.r, [2.0, 1.5, -100.0 + 0.5 * G], atol=1e-9)
    assert np.allclose(st.v, [1.0, -0.5, G], atol=1e-9)
    assert np.allclose(st.acc, [0, 0, G], atol=1e-9)
    assert np.allclose(st.f_b, 0.0, atol=1e-9)


def test_hover_trim_holds_position():
    vp = VehicleParams()
    sim = make(vp, ground_enabled=False)
    sim.reset(r=(0, 0, -5), landed=False)
    n = sim.hover_rotor_speeds()
    assert np.allclose(n, math.sqrt(vp.mass * G / (4 * vp.k_n)), rtol=1e-12)
    for _ in range(2000):
        sim.step(n)
    st = sim.state
    assert np.linalg.norm(st.r - [0, 0, -5]) < 1e-9
    assert np.allclose(st.f_b, [0, 0, -G], atol=1e-9)


@pytest.mark.parametrize("cg", [(0.0, 0.0, 0.0), (0.01, -0.02, 0.03)])
def test_torque_free_rotation_conserves_angular_momentum(cg):
    vp = VehicleParams(inertia=[3.65e-3, 5.0e-3, 7.03e-3], cg_offset=list(cg))
    sim = make(vp, ground_enabled=False, drag_enabled=False)
    w0 = np.array([3.0, 0.5, -2.0])
    sim.reset(r=(0, 0, -1000), landed=False, n=[0, 0, 0, 0], omega=w0, v=(0.3, 0.0, -1.0))
    m, rg, I_R = sim.mass_properties()
    I_G = I_R - m * (float(rg @ rg) * np.eye(3) - np.outer(rg, rg))   # parallel axis theorem

    def momentum():
        st = sim.state
        M = dcm_from_quat(st.q)
        r_G = st.r + M @ rg
        v_G = st.v + M @ np.cross(st.omega, rg)
        return M @ (I_G @ st.omega), 0.5 * st.omega @ I_G @ st.omega, r_G, v_G

    H0, E0, rG0, vG0 = momentum()
    for _ in range(10000):
        sim.step([0, 0, 0, 0])
    H1, E1, rG1, vG1 = momentum()
    assert np.linalg.norm(H1 - H0) / np.linalg.norm(H0) < 1e-6
    assert abs(E1 - E0) / E0 < 1e-6
    # the CG flies the free-fall parabola even though the states are about R (eq. 4.1)
    t = sim.t
    assert np.allclose(rG1, rG0 + vG0 * t + 0.5 * np.array([0, 0, G]) * t * t, atol=1e-6)
    assert np.allclose(vG1, vG0 + np.array([0, 0, G]) * t, atol=1e-6)
    # the body really tumbled (not a trivial test)
    assert np.linalg.norm(sim.state.omega - w0) > 0.5


@pytest.mark.parametrize("layout", ["plus", "x"])
def test_mixing_signs_each_rotor(layout):
    vp = VehicleParams(rotor_layout=layout)
    B = mixing_matrix(vp)
    I = np.array(vp.inertia)
    for i in range(4):
        sim = make(vp, ground_enabled=False, drag_enabled=False)
        sim.reset(r=(0, 0, -10), landed=False)
        n = sim.hover_rotor_speeds()
        n[i] += 0.05  # held as the actual speed from the start
        sim.reset(r=(0, 0, -10), landed=False, n=n)
        dF = vp.k_n * (n[i] ** 2 - sim.hover_rotor_speeds()[i] ** 2)
        wd = sim.state.omega_dot
        expected = B[:3, i] * dF / I
        assert np.allclose(wd, expected, rtol=1e-9, atol=1e-12)
        for ax in range(3):
            if B[ax, i] != 0.0:
                assert np.sign(wd[ax]) == np.sign(B[ax, i])
            else:
                assert abs(wd[ax]) < 1e-9
        assert sim.state.f_b[2] == pytest.approx(-G - dF / vp.mass, rel=1e-12)
    if layout == "plus":  # thesis (4.39): rotor 1 front -> nose up; rotor 2 right -> roll left; 1,3 yaw -
        assert list(np.sign(B[0])) == [0, -1, 0, 1] and list(np.sign(B[1])) == [1, 0, -1, 0]
        assert list(np.sign(B[2])) == [-1, 1, -1, 1]


def test_motor_lag_first_order_step():
    vp = VehicleParams(tau_motor=0.03)
    sim = make(vp, ground_enabled=False)
    sim.reset(r=(0, 0, -10), landed=False, n=[0.2] * 4)
    cmd = [0.8, 0.6, 0.4, 0.2]
    ns = []
    for _ in range(100):
        sim.step(cmd)
        ns.append(sim.state.n.copy())
    t = np.arange(1, 101) * 0.001
    for i in range(4):
        exact = cmd[i] + (0.2 - cmd[i]) * np.exp(-t / vp.tau_motor)
        assert np.allclose(np.array(ns)[:, i], exact, atol=1e-12)
    # 63 % of the step after one time constant
    assert (ns[29][0] - 0.2) / 0.6 == pytest.approx(1 - math.exp(-1), abs=1e-9)


def test_command_validation_and_clipping():
    sim = make(ground_enabled=False)
    sim.reset(r=(0, 0, -10), landed=False)
    for bad in ([0.5, float("nan"), 0.5, 0.5], [0.5, 0.5, float("inf"), 0.5], [0.5, 0.5, 0.5], "abcd", None):
        with pytest.raises(ValueError):
            sim.step(bad)
    sim.step(np.array([2.0, -1.0, 0.5, 0.5]))
    n = sim.state.n
    assert n[0] > sim.hover_rotor_speeds()[0] and n[1] < sim.hover_rotor_speeds()[1]
    sim.reset(r=(0, 0, -10), landed=False, n=[1, 1, 1, 1])
    for _ in range(50):
        sim.step([5.0, 5.0, -3.0, -3.0])
    assert np.allclose(sim.state.n[:2], 1.0) and np.all(sim.state.n[2:] < 0.3)


def test_constant_speed_flight_shows_drag_specific_force():
    vp = VehicleParams()
    sim = make(vp, ground_enabled=False)
    sim.reset(r=(0, 0, -10), landed=False, v=(5.0, 0.0, 0.0))
    f = sim.state.f_b
    expected = -(vp.drag_linear[0] * 5.0 + vp.drag_quadratic[0] * 25.0) / vp.mass
    assert f[0] == pytest.approx(expected, rel=1e-12)
    assert f[0] < -1.0  # clearly visible
    # the same air-relative velocity from a head wind gives the same force
    sim2 = make(vp, ground_enabled=False, wind_mean=[-5.0, 0.0, 0.0])
    sim2.reset(r=(0, 0, -10), landed=False)
    assert np.allclose(sim2.state.f_b, f, atol=1e-12)
    sim3 = make(vp, ground_enabled=False, drag_enabled=False)
    sim3.reset(r=(0, 0, -10), landed=False, v=(5.0, 0.0, 0.0))
    assert abs(sim3.state.f_b[0]) < 1e-12
    # set_wind changes it at run time
    sim3 = make(vp, ground_enabled=False)
    sim3.reset(r=(0, 0, -10), landed=False)
    sim3.set_wind(mean=(-5.0, 0.0, 0.0))
    assert np.allclose(sim3.state.f_b, f, atol=1e-12)


def test_poke_changes_velocity_by_impulse_over_mass():
    vp = VehicleParams()
    sim = make(vp, ground_enabled=False, drag_enabled=False)
    sim.reset(r=(0, 0, -10), landed=False, yaw=0.7)
    sim.poke([0.0, 0.25, 0.0])
    assert np.allclose(sim.state.v, [0.0, 0.25 / vp.mass, 0.0], atol=1e-12)
    assert np.allclose(sim.state.omega, 0.0)
    # off-centre poke also spins the vehicle: +y impulse at the nose yaws it right (+r)
    sim.reset(r=(0, 0, -10), landed=False)
    sim.poke([0.0, 0.1, 0.0], at_b=[0.17, 0.0, 0.0])
    assert sim.state.omega[2] == pytest.approx(0.1 * 0.17 / vp.inertia[2], rel=1e-9)


def test_arm_mass_disturbance_and_release():
    vp = VehicleParams()  # plus layout: rotor 2 on the right arm
    sim = make(vp, ground_enabled=False, drag_enabled=False)
    sim.reset(r=(0, 0, -10), landed=False)
    n_hover = sim.hover_rotor_speeds()
    m0, rg0, I0 = sim.mass_properties()
    sim.attach_mass(0.18, rotor=2)
    m1, rg1, I1 = sim.mass_properties()
    assert m1 == pytest.approx(vp.mass + 0.18)
    assert np.allclose(rg1, [0.0, 0.18 * 0.17 / m1, 0.0])
    assert I1[0, 0] == pytest.approx(I0[0, 0] + 0.18 * 0.17 ** 2)
    assert I1[1, 1] == pytest.approx(I0[1, 1]) and I1[2, 2] == pytest.approx(I0[2, 2] + 0.18 * 0.17 ** 2)
    # with the old trim the vehicle rolls right (towards the mass) and sinks
    wd = sim.state.omega_dot
    assert wd[0] > 20.0 and abs(wd[1]) < 1e-9
    assert sim.state.acc[2] > 0.0
    # the new trim needs more thrust on rotor 2 and balances the moment exactly
    n_new = sim.hover_rotor_speeds()
    assert n_new[1] > n_hover[1] and n_new[1] > n_new[3]
    assert sum(vp.k_n * n_new ** 2) == pytest.approx(m1 * G)
    sim.reset(r=(0, 0, -10), landed=False, n=n_new)
    sim.attach_mass(0.18, rotor=2)
    for _ in range(1000):
        sim.step(n_new)
    assert np.linalg.norm(sim.state.omega) < 1e-9 and np.linalg.norm(sim.state.v) < 1e-9
    sim.release_mass()
    assert sim.attached_mass is None
    m2, rg2, I2 = sim.mass_properties()
    assert m2 == m0 and np.allclose(rg2, rg0) and np.allclose(I2, I0)
    assert sim.state.omega_dot[0] < -20.0  # the trim for the heavy vehicle now rolls it back left
    with pytest.raises(ValueError):
        sim.attach_mass(0.18, rotor=5)


def test_perturb_vehicle_scales():
    vp = VehicleParams()
    pv = perturb_vehicle(vp, mass=1.2, inertia=[1.1, 0.9, 1.0], k_n=0.8, k_m=1.5, p=1.5)
    assert pv.mass == pytest.approx(0.6) and pv.inertia == pytest.approx([4.015e-3, 3.312e-3, 7.03e-3])
    assert pv.k_n == pytest.approx(2.8) and pv.k_m == pytest.approx(vp.k_m * 1.5) and pv.rotor_exponent == 1.5
    assert vp.mass == 0.5  # original untouched
    assert perturb_vehicle(vp, inertia=2.0).inertia == pytest.approx([2 * x for x in vp.inertia])
    with pytest.raises(ValueError):
        perturb_vehicle(vp, mass=0.0)
    # the plant with a weaker k_n sinks at the nominal trim
    sim = make(pv, ground_enabled=False)
    sim.reset(r=(0, 0, -10), landed=False, n=Simulator(vp, PLANT_ONLY).hover_rotor_speeds())
    assert sim.state.acc[2] > 1.0


def test_rotor_gain_mismatch_creates_moment():
    sim = make(ground_enabled=False, rotor_gain=[1.05, 1.0, 1.0, 1.0])
    sim.reset(r=(0, 0, -10), landed=False, n=[0.6] * 4)
    assert sim.state.omega_dot[1] > 0.0  # rotor 1 (front) stronger: nose up (+q)


def test_rk4_fourth_order_convergence():
    """Halving dt shrinks the error of a tumbling, accelerating flight ~16x."""
    def final(dt):
        sim = make(ground_enabled=False, dt=dt)
        sim.reset(r=(0, 0, -50), landed=False, omega=(2.0, -1.0, 0.5), v=(1.0, 2.0, 0.0),
                  q=quat_from_euler(0.3, -0.2, 1.0), n=[0.5, 0.7, 0.6, 0.4])
        for _ in range(int(round(0.5 / dt))):
            sim.step([0.8, 0.3, 0.6, 0.5])
        return np.concatenate([sim.state.r, sim.state.q])

    ref = final(0.00025)
    e1 = np.linalg.norm(final(0.004) - ref)
    e2 = np.linalg.norm(final(0.002) - ref)
    assert 10.0 < e1 / e2 < 22.0


def test_hot_path_state_stays_python_floats():
    """numpy scalars leaking into the scalar state make every step several times slower."""
    sim = Simulator(VehicleParams(), {"gps_enabled": True, "turbulence_sigma": [1.0, 1.0, 0.5],
                                      "wind_mean": [1.0, 0.0, 0.0], "imu_position": [0.01, 0.0, 0.0],
                                      "gyro_bandwidth_hz": 80.0}, seed=3)
    sim.step(np.zeros(4))
    sim.reset(r=(0, 0, -1), landed=False, q=np.array([1.0, 0.0, 0.0, 0.0]), omega=np.array([0.1, 0.0, 0.0]),
              v=np.array([1.0, 0.0, 0.0]))
    sim.attach_mass(0.18, rotor=3)
    sim.poke(np.array([0.1, 0.0, 0.0]), at_b=np.array([0.1, 0.0, 0.0]))
    sim.set_wind(gust=np.array([0.0, 2.0, 0.0]))
    for _ in range(20):
        sim.step(sim.hover_rotor_speeds())
    d = sim._dyn
    vals = list(d.s) + list(d.k1) + list(d.n) + list(sim.wind.value) + list(sim._wind_val)
    assert {type(x) for x in vals} == {float}
