"""Reference stream stops: hover at the last reference, land after a timeout, then request disarm."""
import numpy as np
import pytest

from quad_common.types import RefState
from quad_common.vehicle import VehicleParams
from quad_control.setpoint_watchdog import HOLD, LAND, LANDED, NORMAL, SetpointWatchdog


def moving_ref():
    return RefState(r=np.array([1.0, 2.0, -1.5]), v=np.array([1.0, 0.0, 0.0]), a=np.array([0.5, 0, 0]), yaw=0.3,
                    yaw_rate=0.2)


def test_fresh_reference_passes_through():
    w = SetpointWatchdog()
    ref = moving_ref()
    assert w.select(1.0, ref, 0.9, ref.r, np.zeros(3), 0.002) is ref and w.state == NORMAL


def test_stale_reference_brakes_smoothly_back_to_the_last_position_and_resumes():
    w = SetpointWatchdog({"reference_timeout": 0.5, "land_after": 0.0})
    ref = moving_ref()
    h = w.select(1.6, ref, 1.0, ref.r, np.zeros(3), 0.002)
    assert w.state == HOLD and h is not ref and w.events == 1
    np.testing.assert_allclose(h.r, ref.r)                       # engages without a jump...
    np.testing.assert_allclose(h.v, ref.v)                       # ... from the moving reference's state
    t, r_prev, dv_max = 1.6, h.r.copy(), 0.0
    v_prev = h.v.copy()
    while t < 12.0:
        t += 0.002
        h = w.select(t, ref, 1.0, ref.r, np.zeros(3), 0.002)
        dv_max = max(dv_max, float(np.max(np.abs(h.v - v_prev))) / 0.002)
        v_prev = h.v.copy()
    assert w.state == HOLD
    np.testing.assert_allclose(h.r, ref.r, atol=0.01)            # back where the setpoints stopped, at rest
    assert np.linalg.norm(h.v) < 0.01 and h.yaw == pytest.approx(0.3, abs=0.01)
    assert dv_max < 6.5                                          # braked within the model's 6 m/s^2
    assert w.select(t, ref, t - 0.1, ref.r, np.zeros(3), 0.002) is ref and w.state == NORMAL


def test_lands_after_the_timeout_and_detects_touchdown():
    w = SetpointWatchdog({"reference_timeout": 0.5, "land_after": 2.0, "land_rate": 0.5,
                          "land_detect_time": 0.5})
    ref = RefState(r=np.array([1.0, 2.0, -1.5]))
    t, dt = 0.0, 0.01
    z = []
    est = ref.r.copy()
    while t < 20.0 and w.state != LANDED:
        t += dt
        h = w.select(t, ref, -0.6, est, np.zeros(3), dt)
        est = h.r.copy()                                             # a vehicle that follows the setpoint
        z.append(h.r[2])
        if t < 2.0:
            assert w.state == HOLD
    assert w.state == LANDED
    z = np.array(z)
    assert np.all(np.diff(z) >= -1e-9) and z[-1] > -0.15              # monotonic descent down to the ground
    assert np.max(np.diff(z)) <= 0.5 * dt * 1.01                      # at most land_rate
    np.testing.assert_allclose(est[:2], [1.0, 2.0], atol=1e-6)        # straight down
    # the estimate is still at 1.5 m: it must not count as landed until it really is low and slow
    w2 = SetpointWatchdog({"reference_timeout": 0.5, "land_after": 0.1, "land_detect_time": 0.2})
    for k in range(3000):
        w2.select(0.01 * k + 1.0, ref, 0.0, np.array([0, 0, -1.5]), np.zeros(3), 0.01)
    assert w2.state == LAND


def test_closed_loop_hold_then_land_on_the_simulator():
    """RD3 + RD1 on the simulator (true states): the reference stops mid-flight, the vehicle holds, then
    lands softly at the held position and the watchdog reports LANDED."""
    sim_mod = pytest.importorskip("quad_sim.simulator")
    from quad_common.types import NavState
    from quad_control.designs.b2 import PositionControllerRD3
    from quad_control.rate_rd1 import RateController
    vp = VehicleParams()
    sim = sim_mod.Simulator(vp, {"vision_profile": "none"}, seed=2)
    sim.reset(r=(0.0, 0.0, -1.0), landed=False)
    pc, rc = PositionControllerRD3(vp), RateController(vp)
    pc.reset()
    w = SetpointWatchdog({"land_after": 2.0, "land_rate": 0.4}, vp)
    ref = RefState(r=np.array([0.0, 0.0, -1.0]))
    dt = sim.dt
    gyro = np.zeros(3)
    xy, vz_touch = [], 0.0
    for k in range(15000):
        t = sim.t
        nav = sim.nav_state()
        t_ref = t if t < 1.0 else 1.0              # the reference stops at 1 s
        r = w.select(t, ref, t_ref, nav.r, nav.v, dt)
        for m in sim.measurements:
            if hasattr(m, "gyro"):
                gyro = m.gyro
        rc.set_command(pc.step(nav, r, dt))
        sim.step(rc.step(gyro, dt).n)
        xy.append(np.hypot(*sim.state.r[:2]))
        if not sim.state.on_ground:
            vz_touch = sim.state.v[2]
        if w.state == LANDED:
            break
    assert w.state == LANDED and sim.state.on_ground
    assert max(xy) < 0.05 and vz_touch < 0.6


def test_touchdown_above_ground_z_is_detected_by_the_thrust():
    """A take-off site 0.5 m above ground_z: the vehicle stops on the ground while its estimate is still
    0.5 m "up"; the low commanded thrust (the ground carries the weight) says it has landed."""
    vp = VehicleParams()
    w = SetpointWatchdog({"reference_timeout": 0.5, "land_after": 0.1, "land_detect_time": 0.3}, vp)
    ref = RefState(r=np.array([0.0, 0.0, -1.5]))
    est, t = np.array([0.0, 0.0, -0.5]), 1.0
    for k in range(300):                           # at rest on a roof, hover thrust: not landed
        t += 0.01
        w.select(t, ref, 0.0, est, np.zeros(3), 0.01, thrust=vp.hover_thrust)
    assert w.state == LAND
    for k in range(40):                            # the ground takes the weight
        t += 0.01
        w.select(t, ref, 0.0, est, np.zeros(3), 0.01, thrust=0.3 * vp.hover_thrust)
    assert w.state == LANDED
