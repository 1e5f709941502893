"""RD3 NDI position loop of design b2 (thesis eqs. 6.15-6.21, §6.3.2.3, §8.1.2.2)."""
import math

import numpy as np
import pytest

from quad_common.rotations import G0, dcm_from_quat, quat_from_euler, quat_integrate
from quad_reference.flatness import rates_to_jerk
from quad_common.types import MODE_RATES, NavState, RefState
from quad_common.vehicle import VehicleParams
from quad_control.gains import design_b2
from quad_control.designs.b2 import PositionControllerRD3

VP = VehicleParams()
M = VP.mass


def hover_nav(**kw):
    d = dict(r=np.array([0.0, 0.0, -1.0]), v=np.zeros(3), q=np.array([1.0, 0, 0, 0]), omega=np.zeros(3),
             f_b=np.array([0.0, 0.0, -G0]))
    d.update(kw)
    return NavState(**d)


def test_output_is_mode_rates_and_inversion_matches_6_19():
    pc = PositionControllerRD3(VP, {"accel_feedback": False})
    rng = np.random.default_rng(2)
    for _ in range(30):
        q = quat_from_euler(*rng.uniform(-0.4, 0.4, 3))
        T = rng.uniform(4.0, 7.0)
        a_model = dcm_from_quat(q) @ np.array([0.0, 0.0, -T / M]) + np.array([0.0, 0.0, G0])
        nav = hover_nav(q=q, v=rng.normal(0, 0.3, 3))
        ref = RefState(r=nav.r + rng.normal(0, 0.05, 3), v=nav.v + rng.normal(0, 0.1, 3),
                       a=a_model + rng.normal(0, 0.2, 3), j=rng.normal(0, 1.0, 3))
        pc.reset(thrust=T)
        t_before = pc.thrust_cmd
        cmd = pc.step(nav, ref, 0.001)
        assert cmd.mode == MODE_RATES
        assert not (pc.sat_rates or pc.sat_accel or pc.sat_jerk or pc.sat_thrust)
        # the model (6.19) with the commanded p, q, T_dot reproduces the pseudo-control jerk
        j = rates_to_jerk(cmd.rates[0], cmd.rates[1], cmd.thrust_rate, dcm_from_quat(q), t_before, M)
        np.testing.assert_allclose(j, pc.pseudo_control, rtol=1e-9, atol=1e-9)
        assert cmd.thrust == pytest.approx(t_before + cmd.thrust_rate * 0.001)


def test_pseudo_control_is_6_21():
    g = design_b2()
    pc = PositionControllerRD3(VP, {"accel_feedback": False}, gains=g)
    nav = hover_nav(v=np.array([0.1, -0.2, 0.05]))
    ref = RefState(r=np.array([0.05, 0.02, -1.03]), v=np.array([0.2, 0.0, 0.0]), a=np.array([0.1, 0.3, -0.2]),
                   j=np.array([0.5, -0.4, 0.1]))
    pc.reset()
    pc.step(nav, ref, 0.001)
    a = np.array([0.0, 0.0, -VP.hover_thrust / M + G0])     # model acceleration with T = m g
    expect = ref.j + np.array(g.K2) * (ref.a - a) + np.array(g.K1) * (ref.v - nav.v) + np.array(g.K0) * (ref.r - nav.r)
    np.testing.assert_allclose(pc.pseudo_control, expect, rtol=1e-9, atol=1e-12)


def ideal_plant_run(pc, r0, ref, t_end, dt=0.001):
    """Ideal RD3 plant: rates and thrust follow the command instantly (eq. 6.19 exactly)."""
    r, v, q = np.array(r0, float), np.zeros(3), np.array([1.0, 0, 0, 0])
    T = VP.hover_thrust
    pc.reset(thrust=T)
    out = []
    for _ in range(int(round(t_end / dt))):
        nav = NavState(r=r.copy(), v=v.copy(), q=q.copy(), omega=np.zeros(3),
                       f_b=np.array([0.0, 0.0, -T / M]))
        cmd = pc.step(nav, ref, dt)
        w = cmd.rates.copy()
        # integrate over dt with the held commands
        T_new = cmd.thrust
        a = dcm_from_quat(q) @ np.array([0.0, 0.0, -T / M]) + np.array([0, 0, G0])
        r = r + v * dt + 0.5 * a * dt * dt
        v = v + a * dt
        q = quat_integrate(q, w, dt)
        T = T_new
        out.append(r.copy())
    return np.array(out)


def test_ideal_closed_loop_has_the_placed_poles():
    w = 3.0
    g = design_b2({"pos_omega_xy": w, "pos_omega_z": w})
    pc = PositionControllerRD3(VP, {"accel_feedback": False}, gains=g)
    e0 = 0.05
    ref = RefState(r=np.array([0.0, 0.0, -1.0]))
    traj = ideal_plant_run(pc, (-e0, 0.0, -1.0 + e0), ref, 3.0)
    t = np.arange(1, len(traj) + 1) * 0.001
    e_theory = e0 * (1 + w * t + 0.5 * (w * t) ** 2) * np.exp(-w * t)      # (s + w)^3, e(0)=e0
    np.testing.assert_allclose(-traj[:, 0], e_theory, atol=0.03 * e0)
    np.testing.assert_allclose(traj[:, 2] + 1.0, e_theory, atol=0.03 * e0)
    assert abs(traj[-1, 1]) < 1e-6


def test_dynamic_extension_clamped_with_anti_windup():
    # measured acceleration stays at zero (the vehicle does not respond): the integrator runs into the clamp
    pc = PositionControllerRD3(VP, {"thrust_rate_limit": 50.0})
    pc.reset()
    nav = hover_nav()
    up = RefState(r=np.array([0.0, 0.0, -30.0]))       # far above: full thrust demanded
    ts = []
    for _ in range(400):
        cmd = pc.step(nav, up, 0.001)
        ts.append((cmd.thrust, cmd.thrust_rate))
    ts = np.array(ts)
    assert np.all(np.diff(ts[:, 0]) <= 50.0 * 0.001 + 1e-12)        # thrust-rate limit
    assert ts[-1, 0] == pytest.approx(VP.thrust_max)
    assert ts[-1, 1] == 0.0                                         # integrator stopped at the clamp
    assert pc.sat_thrust
    # demand reverses: the thrust leaves the clamp at once (no wind-up)
    down = RefState(r=np.array([0.0, 0.0, 30.0]))
    cmd = pc.step(nav, down, 0.001)
    assert cmd.thrust < VP.thrust_max and cmd.thrust_rate < 0.0
    for _ in range(1000):
        cmd = pc.step(nav, down, 0.001)
    assert cmd.thrust == pytest.approx(VP.thrust_min)
    # with the model acceleration (no accelerometer) the limited a_d (T_d <= T_max) makes the thrust
    # approach T_max without overshooting it
    pc = PositionControllerRD3(VP, {"accel_feedback": False})
    pc.reset()
    for _ in range(2000):
        cmd = pc.step(nav, up, 0.001)
        assert cmd.thrust <= VP.thrust_max
    assert cmd.thrust == pytest.approx(VP.thrust_max, abs=0.01)


def test_limits_rates_speed_tilt():
    pc = PositionControllerRD3(VP, {"accel_feedback": False, "rate_limit_dps": 150.0})
    pc.reset()
    nav = hover_nav(q=quat_from_euler(0.0, -0.3, 0.0))
    far = RefState(r=np.array([500.0, -300.0, -1.0]))
    sat_rates = False
    for _ in range(200):
        cmd = pc.step(nav, far, 0.001)
        sat_rates |= pc.sat_rates
        assert np.all(np.abs(cmd.rates[:2]) <= math.radians(150) + 1e-12)
    assert np.linalg.norm(pc.v_d) == pytest.approx(10.0)
    assert pc.sat_speed and sat_rates and pc.sat_accel
    # tilt limit: the limited a_d needs |g_xy| <= g sin(65 deg) with the current attitude
    m_bw = dcm_from_quat(nav.q).T
    g_xy = (m_bw @ pc.a_d)[:2]
    assert np.linalg.norm(g_xy) <= G0 * math.sin(math.radians(65)) + 1e-9


def test_accelerometer_conditioning():
    f_b = np.array([20.0, -3.0, -9.0])
    for scale, fz_src in ((1.0, "measured"), (0.5, "measured"), (1.0, "model")):
        pc = PositionControllerRD3(VP, {"accel_xy_scale": scale, "fz_source": fz_src})
        pc.reset(f_b=f_b, thrust=VP.hover_thrust)      # (without a thrust: the accelerometer's, -m f_z)
        nav = hover_nav(f_b=f_b)
        for _ in range(10):
            pc.step(nav, RefState(r=nav.r.copy()), 0.001)
        fz = -pc.thrust_cmd / M if fz_src == "model" else -9.0
        np.testing.assert_allclose(pc.accel_fb, [7.0 * scale, -3.0 * scale, fz + G0], atol=1e-9)


@pytest.mark.parametrize("omega", [None, 20.0])
def test_accelerometer_low_pass(omega):
    """The 2nd-order low-pass of the f_x feedback (§8.1.2.2): the default 60 rad/s and the thesis's 20 rad/s;
    zeta 0.7: half way after about 1.6 / omega, converged after 0.5 s."""
    pc = PositionControllerRD3(VP, {} if omega is None else {"accel_lpf_omega": omega})
    w = pc.params["accel_lpf_omega"]
    pc.reset()
    nav = hover_nav(f_b=np.array([2.0, 0.0, -G0]))
    out = []
    for _ in range(500):
        pc.step(nav, RefState(r=nav.r.copy()), 0.001)
        out.append(pc.accel_fb[0])
    out = np.array(out)
    k = int(round(1.6 / w / 0.001))
    assert 0.5 < out[k] < 1.5
    assert out[k // 3] < 0.5
    assert out[-1] == pytest.approx(2.0, abs=0.01)


def test_non_finite_input_rejected():
    pc = PositionControllerRD3(VP)
    nav = hover_nav()
    ref = RefState(r=np.array([0.0, 0.0, -1.0]))
    good = pc.step(nav, ref, 0.001)
    thrust = good.thrust
    bad = hover_nav(r=np.array([math.nan, 0.0, -1.0]))
    cmd = pc.step(bad, ref, 0.001)
    assert pc.rejected == 1 and cmd.thrust == thrust and cmd.thrust_rate == 0.0
    assert np.all(np.isfinite(cmd.rates))
    ref_bad = RefState(r=np.array([0.0, math.inf, -1.0]))
    pc.step(nav, ref_bad, 0.001)
    assert pc.rejected == 2


def test_heading_rate_in_command():
    pc = PositionControllerRD3(VP, heading_params={"mode": "pd"})
    nav = hover_nav()
    cmd = pc.step(nav, RefState(r=nav.r.copy(), yaw=0.2, yaw_rate=0.1, yaw_acc=0.3), 0.001)
    assert cmd.rates[2] == pytest.approx(0.1 + pc.gains.heading_k_psi * 0.2)
    assert cmd.rates_dot[2] == pytest.approx(0.3)


def test_fz_complementary_leads_and_converges():
    f_b = np.array([0.0, 0.0, -G0])
    nav = hover_nav(f_b=f_b)
    up = RefState(r=np.array([0.0, 0.0, -2.0]))          # climb: the thrust command rises
    out = {}
    for src in ("measured", "complementary"):
        pc = PositionControllerRD3(VP, {"fz_source": src})
        pc.reset(f_b=f_b)
        for _ in range(30):
            pc.step(nav, up, 0.001)
        out[src] = (pc.accel_fb[2], pc.thrust_cmd)
    # the measured value has not moved (constant accelerometer), the model part has (upwards = negative)
    assert out["measured"][0] == pytest.approx(0.0, abs=1e-12)
    assert out["complementary"][0] < -0.01
    # with a constant thrust the complementary value converges to the measured specific force
    pc = PositionControllerRD3(VP, {"fz_source": "complementary", "accel_feedback": True})
    pc.reset(f_b=f_b)
    hold = RefState(r=nav.r.copy())
    f_meas = np.array([0.0, 0.0, -G0 - 0.5])                 # 0.5 m/s^2 more than the model (e.g. a payload)
    for _ in range(3000):
        pc.step(hover_nav(f_b=f_meas), hold, 0.001)
    fz_used = pc.accel_fb[2] - G0
    assert fz_used == pytest.approx(f_meas[2], abs=1e-3)


# ---------------------------------------------------------------------------------------------
# known linear drag in the RD3 model (drag_compensation; 4.50 with F_aero,B = -D v_B)
# ---------------------------------------------------------------------------------------------
DRAG = [0.2233, 0.2233, 0.4354]          # N/(m/s): rotorpy's rotor drag at hover (quad_sim.rotorpy_crosscheck)
VPD = VehicleParams(drag_linear=DRAG)


def _skew(w):
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def drag_accel(q, v, T):
    """a = M_WB (f_D + [0, 0, -T/m]) + g with f_D = -(D/m) M_BW v (the drag model the loop inverts)."""
    Mwb = dcm_from_quat(q)
    f = -np.array(DRAG) / M * (Mwb.T @ v) + np.array([0.0, 0.0, -T / M])
    return Mwb @ f + np.array([0.0, 0.0, G0])


def drag_model_jerk(q, v, T, omega, tdot, h=1e-6):
    """Jerk of the drag model by central differences along omega (body), T_dot and v_dot = a."""
    from scipy.linalg import expm
    Mwb = dcm_from_quat(q)
    a = drag_accel(q, v, T)

    def acc_at(s):
        Ms = Mwb @ expm(_skew(omega) * s)
        f = -np.array(DRAG) / M * (Ms.T @ (v + a * s)) + np.array([0.0, 0.0, -(T + tdot * s) / M])
        return Ms @ f + np.array([0.0, 0.0, G0])
    return (acc_at(h) - acc_at(-h)) / (2.0 * h)


@pytest.mark.parametrize("comp", [True, False])
def test_drag_inversion_against_the_model(comp):
    """With drag_compensation the commanded (p, q, T_dot) give the pseudo-control jerk in the drag model
    (the drag rate j_D is inverted with 6.20); without it the drag rate stays as a jerk error ~ (d/m)|a|."""
    q = quat_from_euler(0.3, -0.25, 0.6)
    v = np.array([3.0, -2.0, 0.5])
    T = 6.5
    a = drag_accel(q, v, T)
    Mwb = dcm_from_quat(q)
    f_b = -np.array(DRAG) / M * (Mwb.T @ v) + np.array([0.0, 0.0, -T / M])
    ref = RefState(r=np.array([0.0, 0.0, -1.0]), v=v.copy(), a=a.copy(), j=np.array([0.8, -0.5, 0.3]))
    params = {"drag_compensation": comp, "fz_source": "model"}
    omega = np.array([0.0, 0.0, 0.4])
    for _ in range(8):       # fixed point: the drag rate uses the measured body rates
        pc = PositionControllerRD3(VPD, params)
        pc.reset(f_b=f_b, thrust=T)
        nav = NavState(r=ref.r.copy(), v=v.copy(), q=q.copy(), omega=omega.copy(), f_b=f_b.copy())
        cmd = pc.step(nav, ref, 0.001)
        omega = np.array([cmd.rates[0], cmd.rates[1], 0.4])
    assert not (pc.sat_rates or pc.sat_accel or pc.sat_jerk or pc.sat_thrust)
    j_model = drag_model_jerk(q, v, T, omega, cmd.thrust_rate)
    err = np.linalg.norm(j_model - np.array(pc.pseudo_control))
    if comp:
        # on track (a_d = a): the acceleration level sees the drag without filter lag, so j_d = j_r
        np.testing.assert_allclose(pc.pseudo_control, ref.j, atol=1e-9)
        assert err < 1e-5
    else:
        assert err > 0.3 * np.linalg.norm(DRAG[0] / M * a[:2])


def drag_plant_run(pc, traj, t_end, dt=0.001, drag=DRAG):
    """Ideal RD3 plant (rates and thrust follow the command) with the linear body drag of DRAG."""
    s0 = traj.sample(0.0)
    r, v = s0.r.copy(), s0.v.copy()
    q = np.array([1.0, 0, 0, 0])
    T = VP.hover_thrust
    pc.reset(thrust=T)
    err = []
    w = np.zeros(3)
    for k in range(int(round(t_end / dt))):
        ref = traj.sample(k * dt)
        f_b = -np.array(drag) / M * (dcm_from_quat(q).T @ v) + np.array([0.0, 0.0, -T / M])
        nav = NavState(r=r.copy(), v=v.copy(), q=q.copy(), omega=w, f_b=f_b)
        cmd = pc.step(nav, ref, dt)
        w = cmd.rates.copy()
        a = dcm_from_quat(q) @ f_b + np.array([0, 0, G0])
        r = r + v * dt + 0.5 * a * dt * dt
        v = v + a * dt
        q = quat_integrate(q, w, dt)
        T = cmd.thrust
        err.append(np.linalg.norm(r - ref.r))
    return np.array(err)


def test_drag_compensation_removes_the_circle_error():
    """Closed loop on an ideal plant with linear drag, 2 m circle at 0.3 Hz (3.8 m/s, |a| 7.1 m/s^2):
    without the drag model the unmodelled drag rate leaves ~(d/m)|a|/K0 = 0.12 m (0.10 measured); with it
    the error is the drag-free one (4 mm)."""
    from quad_reference.trajectories import circle
    traj = circle((0.0, 0.0, -1.5), 2.0, 2.0 * math.pi * 0.3 * 2.0, laps=3, t_ramp=2.0)
    e = {}
    for comp in (False, True):     # the thesis's jerk model (6.19): no disturbance-rate feed-forward
        pc = PositionControllerRD3(VPD, {"drag_compensation": comp, "disturbance_rate_gain": 0.0})
        err = drag_plant_run(pc, traj, 10.0)
        e[comp] = float(np.sqrt(np.mean(err[6000:] ** 2)))
    assert e[False] > 0.05
    assert e[True] < 0.1 * e[False]
    # without the drag model, the disturbance-rate feed-forward (opt-in) measures the drag rate instead
    pc = PositionControllerRD3(VPD, {"drag_compensation": False, "disturbance_rate_gain": 1.0})
    e_ff = float(np.sqrt(np.mean(drag_plant_run(pc, traj, 10.0)[6000:] ** 2)))
    assert e_ff < 0.2 * e[False]


def test_reset_without_a_thrust_starts_from_the_measured_one():
    """The dynamic-extension thrust restarts at what the accelerometer measures (-m f_z): the hover thrust at
    rest, the current thrust after an in-air restart on a turn (a hover-thrust start there dropped the thrust by a
    third at the hand-over); clamped to the thrust range; hover without a specific force."""
    pc = PositionControllerRD3(VP, {})
    pc.reset(f_b=np.array([0.0, 0.0, -G0]))
    assert pc.thrust_cmd == pytest.approx(M * G0)
    pc.reset(f_b=np.array([0.3, 0.0, -12.0]))
    assert pc.thrust_cmd == pytest.approx(M * 12.0)
    pc.reset(f_b=np.array([0.0, 0.0, -1e6]))
    assert pc.thrust_cmd == pytest.approx(VP.thrust_max)
    pc.reset(f_b=np.array([0.0, 0.0, 5.0]))
    assert pc.thrust_cmd == pytest.approx(VP.thrust_min)
    pc.reset()
    assert pc.thrust_cmd == pytest.approx(VP.hover_thrust)
