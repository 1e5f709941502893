"""Safety supervisor: arming, stale / NaN inputs, fallback hover -> descent -> landed -> disarmed."""
import math

import numpy as np
import pytest

from quad_common.rotations import quat_from_euler
from quad_common.types import MODE_RATES, InnerCommand, NavState
from quad_common.vehicle import VehicleParams
from quad_control.supervisor import (ARMED, DESCENT, DISARMED, FALLBACK_HOVER, LANDED, Supervisor,
                                     sanitize_rotor_command)

VP = VehicleParams()


def feed_all(sup, t, nav=None, cmd=None):
    sup.feed_estimate(nav or NavState(r=np.array([0, 0, -1.0])), t)
    sup.feed_command(cmd or InnerCommand(thrust=VP.hover_thrust), t)
    sup.feed_imu(np.zeros(3), np.array([0, 0, -9.81]), t)


@pytest.mark.parametrize("n, expect", [
    ([0.5, 0.2, 0.1, 0.9], [0.5, 0.2, 0.1, 0.9]),
    ([math.nan, 2.0, -1.0, math.inf], [0.0, 1.0, 0.0, 0.0]),
    ([0.1, 0.2], [0.0, 0.0, 0.0, 0.0]),
    (None, [0.0, 0.0, 0.0, 0.0]),
    (["a", 1, 2, 3], [0.0, 0.0, 0.0, 0.0]),
])
def test_sanitize_rotor_command(n, expect):
    out = sanitize_rotor_command(n)
    assert out.shape == (4,) and np.all(np.isfinite(out))
    np.testing.assert_array_equal(out, expect)
    assert np.all(sanitize_rotor_command([math.nan] * 4, fallback=math.nan) == 0.0)


def test_arming_requires_fresh_inputs_and_disarm_stops():
    sup = Supervisor(VP)
    assert sup.state == DISARMED
    assert not sup.arm(0.0) and "stale" in sup.reason
    feed_all(sup, 1.0)
    assert sup.arm(1.0) and sup.state == ARMED
    np.testing.assert_array_equal(sup.gate([0.5, 0.5, 0.5, 0.5]), [0.5] * 4)
    sup.disarm(1.1)
    assert sup.state == DISARMED
    np.testing.assert_array_equal(sup.gate([0.5, 0.5, 0.5, 0.5]), [0.0] * 4)
    assert sup.select_command(1.1, 0.001) is None


def test_nan_inputs_rejected_and_go_stale():
    sup = Supervisor(VP, {"estimate_timeout": 0.05})
    feed_all(sup, 0.0)
    sup.arm(0.0)
    t = 0.0
    for k in range(100):
        t = 0.001 * (k + 1)
        sup.feed_estimate(NavState(r=np.array([math.nan, 0, 0])), t)
        sup.feed_command(InnerCommand(thrust=VP.hover_thrust), t)
        sup.feed_imu(np.zeros(3), np.array([0, 0, -9.81]), t)
        sup.update(t)
    assert sup.rejected["estimate"] == 100
    assert sup.state == FALLBACK_HOVER and "estimate" in sup.reason
    assert not sup.feed_command(InnerCommand(rates=np.array([math.nan, 0, 0])), t)
    assert not sup.feed_imu([0, 0, math.inf], [0, 0, -9.81], t)


def test_fallback_recovers_if_inputs_return():
    sup = Supervisor(VP, {"command_timeout": 0.02, "fallback_hover_time": 1.0})
    feed_all(sup, 0.0)
    sup.arm(0.0)
    for k in range(1, 50):                     # command missing for 49 ms
        t = 0.001 * k
        sup.feed_estimate(NavState(r=np.array([0, 0, -1.0])), t)
        sup.feed_imu(np.zeros(3), np.array([0, 0, -9.81]), t)
        sup.update(t)
    assert sup.state == FALLBACK_HOVER and sup.stale_events == 1
    cmd = sup.select_command(t, 0.001)
    assert cmd.mode == MODE_RATES and cmd.thrust == pytest.approx(VP.hover_thrust, rel=0.02)
    feed_all(sup, 0.05)
    sup.update(0.05)
    assert sup.state == ARMED


def test_fallback_levels_the_attitude():
    sup = Supervisor(VP)
    q = quat_from_euler(0.2, -0.1, 0.5)           # banked right, nose down
    feed_all(sup, 0.0, nav=NavState(r=np.array([0, 0, -1.0]), q=q))
    sup.arm(0.0)
    sup.update(1.0)                                 # everything stale
    assert sup.state == FALLBACK_HOVER
    cmd = sup.fallback_command(1.0, 0.001)
    assert cmd.rates[0] < 0.0 and cmd.rates[1] > 0.0    # roll left, pitch up
    # tilt-compensated hover thrust
    assert cmd.thrust == pytest.approx(VP.hover_thrust / (math.cos(0.2) * math.cos(0.1)), rel=0.01)


def test_stale_inputs_lead_to_controlled_descent_landing_and_disarm():
    """Closed loop with the simulator: the position loop stops, the rate loop lands the vehicle."""
    sim_mod = pytest.importorskip("quad_sim.simulator")
    from quad_control.rate_rd1 import RateController
    sim = sim_mod.Simulator(VP, {"vision_profile": "none"}, seed=3)
    sim.reset(r=(0.0, 0.0, -1.5), landed=False)
    sup = Supervisor(VP, {"fallback_hover_time": 1.0, "descent_rate": 0.6, "idle_time": 0.5})
    rc = RateController(VP)
    dt = sim.dt
    hover_cmd = InnerCommand(mode=MODE_RATES, thrust=VP.hover_thrust)
    states, z, vz, tilt = [], [], [], []
    t = 0.0
    for k in range(12000):
        t = k * dt
        st = sim.state
        imu = [m for m in sim.measurements if hasattr(m, "gyro")]
        if imu:
            sup.feed_imu(imu[-1].gyro, imu[-1].accel, t)
            gyro = imu[-1].gyro
        else:
            gyro = st.omega
        if t < 0.5:                                  # healthy: estimate + command
            sup.feed_estimate(NavState(r=st.r, v=st.v, q=st.q, omega=st.omega, f_b=st.f_b, t=t), t)
            sup.feed_command(hover_cmd, t)
            if k == 1:                               # first IMU sample arrived at k = 1
                assert sup.arm(t)
        sup.update(t, dt)
        cmd = sup.select_command(t, dt)
        if cmd is not None:
            rc.set_command(cmd)
            n = rc.step(gyro, dt).n
        else:
            n = rc.allocator.idle().n
        n = sup.gate(n)
        assert np.all(np.isfinite(n)) and np.all((n >= 0) & (n <= 1))
        sim.step(n)
        states.append(sup.state)
        z.append(st.r[2]); vz.append(st.v[2])
        tilt.append(2 * math.asin(min(1.0, math.hypot(st.q[1], st.q[2]))))
        if sup.state == DISARMED and k > 100:
            break
    states = np.array(states)
    seen = [s for i, s in enumerate(states) if i == 0 or s != states[i - 1]]
    assert seen == [DISARMED, ARMED, FALLBACK_HOVER, DESCENT, LANDED, DISARMED]
    i_desc = int(np.argmax(states == DESCENT))
    i_land = int(np.argmax(states == LANDED))
    # level hover: altitude held within 0.2 m during the fallback hover
    assert np.max(np.abs(np.array(z[:i_desc]) + 1.5)) < 0.2
    # controlled descent at about the set rate (dead-reckoned vertical speed)
    vz_mid = np.array(vz[i_desc + 800:i_desc + 1800])
    assert np.mean(vz_mid) == pytest.approx(0.6, abs=0.15)
    assert max(tilt) < math.radians(10)
    assert z[i_land] > -0.1                          # landed means on the ground
    assert sim.state.on_ground


def test_prearm_refuses_a_moving_or_unconverged_estimate():
    """An estimator that diverged on the ground (its vision rejected, seen once in a loaded bench run:
    odometry climbing at 2 m/s while the vehicle sat on the ground) must not be armed and flown."""
    sup = Supervisor(VP, {"arm_max_pos_std": 0.1})
    feed_all(sup, 1.0, nav=NavState(r=np.array([0, 0, -0.4]), v=np.array([0.0, 0.0, -2.0])))
    assert not sup.arm(1.0) and "not at rest" in sup.reason and sup.state == DISARMED
    sup.feed_estimate(NavState(r=np.array([0, 0, -0.05])), 1.01, pos_std=0.3)
    assert not sup.arm(1.01) and "not converged" in sup.reason
    feed_all(sup, 1.02, nav=NavState(r=np.array([0, 0, -0.05])))
    sup.feed_estimate(NavState(r=np.array([0, 0, -0.05])), 1.02, pos_std=0.005)
    assert sup.arm(1.02) and sup.state == ARMED
    # disabled checks, and an estimate gone stale, leave arming to the staleness rules
    free = Supervisor(VP, {"arm_max_speed": 0.0, "require_estimate": False})
    feed_all(free, 1.0, nav=NavState(v=np.array([3.0, 0.0, 0.0])))
    assert free.arm(1.0)
    late = Supervisor(VP, {"require_estimate": False})
    feed_all(late, 1.0, nav=NavState(v=np.array([3.0, 0.0, 0.0])))
    late.feed_command(InnerCommand(thrust=VP.hover_thrust), 2.0)
    late.feed_imu(np.zeros(3), np.array([0, 0, -9.81]), 2.0)
    assert late.arm(2.0)


def _descend(sup, t0, t1, feed_est=False, nav=None, cmd=None):
    """Step the supervisor at 1 kHz with the IMU; the estimate if feed_est, the command if cmd (default:
    with the estimate)."""
    cmd = feed_est if cmd is None else cmd
    t = t0
    while t < t1:
        t += 0.001
        sup.feed_imu(np.zeros(3), np.array([0, 0, -9.81]), t)
        if feed_est:
            sup.feed_estimate(nav or NavState(r=np.array([0, 0, -1.0])), t)
        if cmd:
            sup.feed_command(InnerCommand(thrust=VP.hover_thrust), t)
        sup.update(t, 0.001)
        sup.select_command(t, 0.001)
    return t


def test_descent_recovers_when_a_restarted_node_is_back():
    """A node restarted mid-flight comes back after the fallback hover: normal flight resumes once
    every input has been fresh for recover_in_descent_s; 'following' (the armed topic) says so."""
    sup = Supervisor(VP, {"fallback_hover_time": 0.5, "recover_in_descent_s": 0.3})
    feed_all(sup, 0.0)
    sup.arm(0.0)
    assert sup.following
    t = _descend(sup, 0.0, 1.0)                            # estimate and command gone for 1 s
    assert sup.state == DESCENT and sup.flying and not sup.following
    t = _descend(sup, t, t + 0.25, feed_est=True)          # back, but not yet for 0.3 s
    assert sup.state == DESCENT
    t = _descend(sup, t, t + 0.1, feed_est=True)
    assert sup.state == ARMED and sup.following and "recovered" in sup.reason


def test_descent_does_not_recover_on_a_bad_estimate_or_when_disabled():
    fast = NavState(r=np.array([0, 0, -1.0]), v=np.array([5.0, 0.0, 0.0]))
    sup = Supervisor(VP, {"fallback_hover_time": 0.5, "recover_in_descent_s": 0.3, "recover_max_speed": 3.0})
    feed_all(sup, 0.0)
    sup.arm(0.0)
    t = _descend(sup, 0.0, 1.0)
    t = _descend(sup, t, t + 1.0, feed_est=True, nav=fast)  # a restarted estimator not converged: 5 m/s
    assert sup.state == DESCENT and "recover_max_speed" in sup.reason
    off = Supervisor(VP, {"fallback_hover_time": 0.5, "recover_in_descent_s": 0.0})
    feed_all(off, 0.0)
    off.arm(0.0)
    t = _descend(off, 0.0, 1.0)
    _descend(off, t, t + 1.0, feed_est=True)
    assert off.state == DESCENT


@pytest.mark.parametrize("stopped_first", [True, False], ids=["touched_down", "estimate_back_at_rest"])
def test_descent_touchdown_is_final_but_an_estimate_back_at_rest_is_not_a_touchdown(stopped_first):
    """Dead-reckoned descent at the descent rate. touched_down: the dead reckoning then says stopped (on
    the ground) - a node coming back does not make the vehicle take off again. estimate_back_at_rest:
    the AHRS died and the observer re-initialises after the gap with v = 0 while the vehicle still sinks;
    that switch of the vertical-speed source is not a touchdown, normal flight resumes."""
    sup = Supervisor(VP, {"fallback_hover_time": 0.2, "recover_in_descent_s": 0.1})
    feed_all(sup, 0.0)
    sup.arm(0.0)
    t = _descend(sup, 0.0, 0.5)
    assert sup.state == DESCENT
    sup.v_z = 0.5                                            # dead-reckoned: sinking at the descent rate
    t = _descend(sup, t, t + 0.1)
    assert sup._sinking                                      # noqa: SLF001
    if stopped_first:
        sup.v_z = 0.0                                        # stopped: on the ground
        t = _descend(sup, t, t + 0.1)
    t = _descend(sup, t, t + 0.5, feed_est=True)             # estimate and command back, at rest (v = 0)
    if stopped_first:
        assert sup.state in (DESCENT, LANDED)
    else:
        assert sup.state == ARMED and "recovered" in sup.reason


def test_flapping_inputs_latch_a_landing():
    """The command goes stale again and again (a loop that cannot keep up): the max_fallbacks-th fallback
    within fallback_window does not recover, it descends and lands; re-arming clears it. Fewer fallbacks,
    or the same number spread over a longer time, recover each time."""
    sup = Supervisor(VP, {"fallback_hover_time": 0.5, "max_fallbacks": 3, "fallback_window": 5.0})
    feed_all(sup, 0.0)
    sup.arm(0.0)

    def glitch(t):                        # the command 60 ms late once, then fresh again for 0.5 s
        t = _descend(sup, t, t + 0.06, feed_est=True, cmd=False)
        assert sup.state == FALLBACK_HOVER
        return _descend(sup, t, t + 0.5, feed_est=True, cmd=True)

    t = glitch(0.0)
    assert sup.state == ARMED
    t = glitch(t)
    assert sup.state == ARMED and not sup.unreliable
    t = _descend(sup, t, t + 0.06, feed_est=True, cmd=False)        # the 3rd within 5 s
    assert sup.unreliable and "unreliable" in sup.reason
    t = _descend(sup, t, t + 2.0, feed_est=True, cmd=True)             # fresh again: no recovery
    assert sup.state == DESCENT
    sup.disarm(t)
    feed_all(sup, t)
    assert sup.arm(t) and not sup.unreliable
    slow = Supervisor(VP, {"fallback_hover_time": 0.5, "max_fallbacks": 3, "fallback_window": 1.0})
    feed_all(slow, 0.0)
    slow.arm(0.0)
    t = 0.0
    for _ in range(4):                    # one every ~0.56 s: never 3 within 1 s
        t = _descend(slow, t, t + 0.06, feed_est=True, cmd=False)
        t = _descend(slow, t, t + 0.5, feed_est=True, cmd=True)
        assert slow.state == ARMED and not slow.unreliable


def test_resume_in_flight_starts_in_the_fallback_hover_and_recovers():
    """In-air restart: the new rate loop starts level-hovering from the last thrust, then hands back to
    the outer loop once its inputs are fresh."""
    sup = Supervisor(VP, {"fallback_hover_time": 2.0})
    sup.resume_in_flight(5.0, thrust=VP.hover_thrust * 1.1)
    assert sup.state == FALLBACK_HOVER and sup.flying and not sup.following
    cmd = sup.select_command(5.0, 0.0)
    assert cmd.thrust == pytest.approx(VP.hover_thrust * 1.1, rel=0.02)
    feed_all(sup, 5.01)
    sup.update(5.01)
    assert sup.state == ARMED and sup.following


def test_fallback_brakes_the_horizontal_velocity():
    """Moving north at 1 m/s when the command goes stale: the fallback tilts back (pitch up, nose
    north) to brake, at most hold_accel_max, instead of only levelling."""
    sup = Supervisor(VP, {"hold_velocity_gain": 1.0, "hold_accel_max": 2.0, "arm_max_speed": 0.0})
    feed_all(sup, 0.0, nav=NavState(r=np.array([0, 0, -1.0]), v=np.array([1.0, 0.0, 0.0])))
    sup.arm(0.0)
    sup.update(1.0)
    assert sup.state == FALLBACK_HOVER
    cmd = sup.fallback_command(1.0, 0.001)      # level attitude, dead-reckoned v = 1 m/s north
    assert cmd.rates[1] > 0.0 and abs(cmd.rates[0]) < 1e-9      # pitch up: thrust tilts south
    level = Supervisor(VP, {"hold_velocity_gain": 0.0, "arm_max_speed": 0.0})
    feed_all(level, 0.0, nav=NavState(r=np.array([0, 0, -1.0]), v=np.array([1.0, 0.0, 0.0])))
    level.arm(0.0)
    level.update(1.0)
    assert abs(level.fallback_command(1.0, 0.001).rates[1]) < 1e-9


def test_fallback_hover_holds_position_better_with_braking():
    """Closed loop on the simulator: the estimate and command stop while drifting at 0.5 m/s; with
    braking the vehicle stops in about half the distance of level-only."""
    sim_mod = pytest.importorskip("quad_sim.simulator")
    drift = {}
    for kv in (1.0, 0.0):
        sim = sim_mod.Simulator(VP, {"vision_profile": "none"}, seed=4)
        sim.reset(r=(0.0, 0.0, -1.5), landed=False, v=(0.5, 0.0, 0.0))
        sup = Supervisor(VP, {"fallback_hover_time": 10.0, "hold_velocity_gain": kv, "arm_max_speed": 0.0})

        def feed(k, t, st):
            if k < 2:
                sup.feed_estimate(NavState(r=st.r, v=st.v, q=st.q, omega=st.omega, t=t), t)
                sup.feed_command(InnerCommand(mode=MODE_RATES, thrust=VP.hover_thrust), t)
                if k == 1:
                    assert sup.arm(t)
        _supervised_flight(sim, sup, 4000, feed)
        drift[kv] = (abs(sim.state.r[0]), abs(sim.state.v[0]))
    # measured: 0.71 m / 0.07 m/s braking, 1.34 m / 0.20 m/s level only (rotor drag slows it too)
    assert drift[1.0][1] < 0.15 and drift[1.0][0] < 0.6 * drift[0.0][0], drift


def test_lazy_dead_reckoning_equals_integrating_every_sample():
    """The fallback's dead reckoning is integrated only when read (Supervisor._catch_up): reading it
    after every IMU sample or once at the end gives the same attitude and velocities, and the samples
    before a new estimate are dropped with it in both cases."""
    rng = np.random.default_rng(5)
    a, b = Supervisor(VP, {}), Supervisor(VP, {})
    for s in (a, b):
        feed_all(s, 0.0)
    t = 0.0
    for k in range(300):
        t += 0.001
        g, f = rng.normal(0, 0.5, 3), np.array([0.0, 0.0, -9.81]) + rng.normal(0, 0.3, 3)
        for s in (a, b):
            s.feed_imu(g, f, t)
        _ = a.v_z, a.q, a.v_h                       # a reads after every sample, b never
        if k == 100:                                 # a new estimate: both start again from it
            nav = NavState(r=np.array([0, 0, -1.0]), v=np.array([0.1, -0.2, 0.3]))
            for s in (a, b):
                s.feed_estimate(nav, t - 0.0005)
    assert np.allclose(a.q, b.q, atol=1e-12) and abs(a.v_z - b.v_z) < 1e-12
    assert np.allclose(a.v_h, b.v_h, atol=1e-12)
    assert abs(b.v_z - 0.3) > 1e-3                  # it did integrate the 199 samples since the estimate
    assert len(b._pending) == 0                      # noqa: SLF001 - read: integrated


def test_an_estimate_too_uncertain_in_flight_falls_back_and_recovers():
    """flight_max_pos_std: an estimate that is fresh but whose position std grew past the limit (the
    observer coasting without vision) is treated as invalid: fallback hover, and normal flight again once
    the std is back below; without the parameter (0) nothing happens."""
    nav = NavState(r=np.array([0, 0, -1.0]))
    for lim, expect, required in ((1.0, FALLBACK_HOVER, True), (1.0, FALLBACK_HOVER, False), (0.0, ARMED, True)):
        # required False: the rate loop's configuration (the position loop upstream needs the estimate)
        sup = Supervisor(VP, {"flight_max_pos_std": lim, "require_estimate": required})
        t = 0.0
        for k in range(20):
            t = 0.001 * k
            feed_all(sup, t, nav=nav)
            sup.feed_estimate(nav, t, pos_std=0.01)
            sup.update(t)
        assert sup.arm(t) and sup.update(t) == ARMED
        for k in range(1, 400):                       # coasting: the std grows 0.01 -> 2 m
            t += 0.001
            feed_all(sup, t, nav=nav)
            sup.feed_estimate(nav, t, pos_std=0.01 + 0.005 * k)
            sup.update(t)
            if sup.state != ARMED:
                break
        assert sup.state == expect, (lim, sup.reason)
        if lim == 0.0:
            continue
        assert "position std" in sup.reason and 1.0 < sup.pos_std < 1.02
        for std, state in ((0.7, FALLBACK_HOVER), (0.3, ARMED)):    # recovery only below half the limit
            for k in range(5):                        # aiding back: the std drops, the fallback recovers
                t += 0.001
                feed_all(sup, t, nav=nav)
                sup.feed_estimate(nav, t, pos_std=std)
                sup.update(t)
            assert sup.state == state, (std, sup.reason)
        assert sup.reason == "inputs recovered"


def _supervised_flight(sim, sup, steps, feed, stop_disarmed=False):
    """Fly ``sim`` under ``sup`` and an RD1 rate loop for ``steps`` physics steps; ``feed(k, t, state)``
    gives the estimate and command inputs of step k. Returns (supervisor state, true altitude) per step."""
    from quad_control.rate_rd1 import RateController
    rc = RateController(VP)
    dt = sim.dt
    gyro = np.zeros(3)
    states, z = [], []
    for k in range(steps):
        t = k * dt
        st = sim.state
        for m in sim.measurements:
            if hasattr(m, "gyro"):
                sup.feed_imu(m.gyro, m.accel, t)
                gyro = m.gyro
        feed(k, t, st)
        sup.update(t, dt)
        cmd = sup.select_command(t, dt)
        n = rc.allocator.idle().n if cmd is None else (rc.set_command(cmd), rc.step(gyro, dt).n)[1]
        sim.step(sup.gate(n))
        states.append(sup.state)
        z.append(float(st.r[2]))
        if stop_disarmed and sup.state == DISARMED and k > 100:
            break
    return np.array(states), np.array(z)


def _fly_coasting_estimate(sup_params, drift_accel):
    """Closed loop on the simulator: the estimate stays fresh but coasts after 1 s (its position std
    grows past flight_max_pos_std, its vertical velocity drifts by ``drift_accel`` m/s^2, as an observer
    without vision dead-reckons); the outer-loop command goes on as a hover. Returns (supervisor states,
    true altitudes NED, sim)."""
    sim_mod = pytest.importorskip("quad_sim.simulator")
    sim = sim_mod.Simulator(VP, {"vision_profile": "none"}, seed=6)
    sim.reset(r=(0.0, 0.0, -2.0), landed=False)
    sup = Supervisor(VP, dict({"flight_max_pos_std": 1.0, "fallback_hover_time": 1.0, "arm_max_speed": 0.0},
                              **sup_params))
    hover_cmd = InnerCommand(mode=MODE_RATES, thrust=VP.hover_thrust)

    def feed(k, t, st):
        tc = max(0.0, t - 1.0)                       # coasting since t = 1 s
        v = np.array(st.v, dtype=float)
        v[2] -= drift_accel * tc                     # positive: the estimate believes it sinks slower than it does
        sup.feed_estimate(NavState(r=st.r, v=v, q=st.q, omega=st.omega, t=t), t, pos_std=0.005 + 0.5 * tc)
        sup.feed_command(hover_cmd, t)
        if k == 1:
            assert sup.arm(t)
    states, z = _supervised_flight(sim, sup, 40000, feed, stop_disarmed=True)
    return states, z, sim


@pytest.mark.parametrize("drift", [-0.3, 0.3])
def test_a_coasting_estimate_does_not_steer_the_fallback_and_it_lands(drift):
    """The estimate is fresh but too uncertain (flight_max_pos_std) and its vertical velocity drifts at
    0.3 m/s^2 (a coasting observer with an accelerometer error): the fallback takes the attitude from it
    but dead-reckons the velocities from the last valid estimate, caps its blind vertical thrust at the
    hover thrust it learned, detects the touchdown by the ground carrying the weight, and lands. Flying
    the estimate's velocity (the fallback before) climbed to 210 m within 40 s when the estimate believed
    it sank faster (drift -0.3), and sat on the ground in DESCENT with the rotors running for the rest of
    the 40 s when it believed it sank slower (+0.3)."""
    states, z, sim = _fly_coasting_estimate({}, drift)
    seen = [s for i, s in enumerate(states) if i == 0 or s != states[i - 1]]
    assert seen == [DISARMED, ARMED, FALLBACK_HOVER, DESCENT, LANDED, DISARMED], seen
    assert z.min() > -2.3, z.min()                   # never climbed more than 0.3 m
    assert sim.state.on_ground
