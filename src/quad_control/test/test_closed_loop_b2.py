"""Closed-loop design b2 (RD3 + RD1 + L1 + allocation) with the simulator (thesis §6.1.2, §7.3)."""
import math

import numpy as np
import pytest

from quad_common.types import NavState, RefState
from quad_common.vehicle import VehicleParams
from quad_control.designs.b2 import PositionControllerRD3
from quad_control.rate_rd1 import RateController

sim_mod = pytest.importorskip("quad_sim.simulator")
VP = VehicleParams()


def fly(ref_fn, t_end, l1=True, events=(), seed=0, imu=True, r0=(0.0, 0.0, -1.0)):
    """Truth r, v, q; IMU gyro and specific force (or truth if imu=False). Returns (t, r, ref r, n)."""
    sim = sim_mod.Simulator(VP, {"vision_profile": "none"}, seed=seed)
    sim.reset(r=r0, landed=False)
    rc = RateController(VP, l1_params={"enabled": l1})
    pc = PositionControllerRD3(VP)
    gyro, acc = np.zeros(3), np.array([0.0, 0.0, -9.81])
    log = []
    ev = list(events)
    for k in range(int(round(t_end / sim.dt))):
        t = k * sim.dt
        for te, f in ev:
            if abs(t - te) < 0.5 * sim.dt:
                f(sim)
        st = sim.state
        for m in sim.measurements:
            if hasattr(m, "gyro"):
                gyro, acc = m.gyro, m.accel
        if not imu:
            gyro, acc = st.omega, st.f_b
        ref = ref_fn(t)
        cmd = pc.step(NavState(r=st.r, v=st.v, q=st.q, omega=gyro, f_b=acc, t=t), ref, sim.dt)
        rc.set_command(cmd)
        res = rc.step(gyro, sim.dt)
        assert np.all(np.isfinite(res.n))
        log.append((t, st.r.copy(), ref.r.copy(), res.n.copy(), rc.l1.adaptive[:]))
        sim.step(res.n)
    return log


def test_hover_holds_position():
    hold = RefState(r=np.array([0.0, 0.0, -1.0]))
    log = fly(lambda t: hold, 3.0)
    err = np.array([np.linalg.norm(r - rr) for t, r, rr, n, a in log if t > 1.0])
    # IMU noise, bias and vibration: centimetre level (accelerometer bias -> K2 b / K0 offset)
    assert err.max() < 0.04
    assert np.sqrt(np.mean(err ** 2)) < 0.03


def test_hover_ideal_sensors_exact():
    hold = RefState(r=np.array([0.0, 0.0, -1.0]))
    log = fly(lambda t: hold, 2.0, imu=False)
    err = np.array([np.linalg.norm(r - rr) for t, r, rr, n, a in log])
    assert err.max() < 1e-6


def smooth_step(t, t0=0.5, T=2.0, d=1.0):
    """Septic smoothstep 35u^4 - 84u^5 + 70u^6 - 20u^7 from 0 to d over [t0, t0 + T]: value and 4 derivatives."""
    u = (t - t0) / T
    if u <= 0.0:
        return [0.0] * 5
    if u >= 1.0:
        return [d, 0.0, 0.0, 0.0, 0.0]
    coef = {4: 35.0, 5: -84.0, 6: 70.0, 7: -20.0}
    return [d * sum(c * math.perm(p, k) * u ** (p - k) for p, c in coef.items() if p >= k) / T ** k
            for k in range(5)]


def test_position_step_tracked():
    def ref(t):
        x, v, a, j, s = smooth_step(t)
        return RefState(r=np.array([x, 0.0, -1.0 - 0.5 * x]), v=np.array([v, 0, -0.5 * v]),
                        a=np.array([a, 0, -0.5 * a]), j=np.array([j, 0, -0.5 * j]), s=np.array([s, 0, -0.5 * s]))
    log = fly(ref, 4.0, imu=False)
    err = np.array([np.linalg.norm(r - rr) for t, r, rr, n, a in log])
    assert err.max() < 0.03                     # jerk feed-forward: tracking within 3 cm during the move
    t, r, rr, n, a = log[-1]
    np.testing.assert_allclose(r, [1.0, 0.0, -1.5], atol=0.01)


def test_l1_rejects_arm_mass_and_recovers_after_release():
    hold = RefState(r=np.array([0.0, 0.0, -1.0]))
    ev = [(1.0, lambda s: s.attach_mass(0.18, rotor=2)), (3.0, lambda s: s.release_mass())]
    on = fly(lambda t: hold, 4.5, l1=True, events=ev, imu=False)
    off = fly(lambda t: hold, 4.5, l1=False, events=ev, imu=False)
    e_on = np.array([np.linalg.norm(r - rr) for t, r, rr, n, a in on if t >= 1.0])
    e_off = np.array([np.linalg.norm(r - rr) for t, r, rr, n, a in off if t >= 1.0])
    assert np.sqrt(np.mean(e_on ** 2)) < 0.3 * np.sqrt(np.mean(e_off ** 2))
    # the roll estimate: the weight's moment m g R expressed with the controller's inertia model,
    # omega_dot_a = -m g R / I_xx (steady state: the commanded moment cancels the disturbance)
    a_att = np.array([a for t, r, rr, n, a in on if 2.5 < t < 3.0])
    expect = -0.18 * 9.81 * VP.arm_length / VP.inertia[0]
    assert a_att[:, 0].mean() == pytest.approx(expect, rel=0.1)
    # back to ~0 within 0.5 s of the release (thesis §7.3)
    a_rel = np.array([a for t, r, rr, n, a in on if 3.5 < t < 3.6])
    assert np.all(np.abs(a_rel[:, 0]) < 0.1 * abs(expect))
