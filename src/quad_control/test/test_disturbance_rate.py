"""The disturbance-force rate estimate of design b2 (quad_control.disturbance_rate): what it measures, how it
enters the inversion (6.20), and no exception / NaN for any finite input and accepted parameter set."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from quad_common.params import validate
from quad_common.rotations import G0, dcm_from_quat
from quad_common.types import NavState, RefState
from quad_common.vehicle import VehicleParams
from quad_control.designs.b2 import PositionControllerRD3
from quad_control.disturbance_rate import DISTURBANCE_RATE_PARAMS, DisturbanceRate

VP = VehicleParams()
M = VP.mass
I9 = tuple(np.eye(3).ravel().tolist())
DT = 0.001


def _core(**kw) -> DisturbanceRate:
    return DisturbanceRate(validate(DISTURBANCE_RATE_PARAMS, kw), M)


def test_rate_of_a_residual_ramp_is_measured_and_fed_forward():
    """A body-x specific-force residual growing at 2 m/s^3 (level, thrust matched): after the low pass has
    settled the estimate's rate is 2 m/s^3, fed forward with the gain; the thrust model leaves no z residual."""
    T = VP.hover_thrust
    for gain in (1.0, 0.5):
        c = _core(disturbance_rate_gain=gain)
        for k in range(1000):
            j = c.step((0.3 + 2.0 * k * DT, 0.0, -T / M), (0.0, 0.0, 0.0), T, (0.0, 0.0, 0.0), I9, DT)
        assert j[0] == pytest.approx(2.0 * gain, rel=1e-3)
        assert abs(j[1]) < 1e-9 and abs(j[2]) < 1e-9


def test_known_drag_and_rotation_enter_the_residual_and_its_world_rate():
    """The design's drag specific force is not a disturbance; a constant body residual on a turning body has
    the world rate M_WB (omega x d + d_dot) = M_WB (omega x d)."""
    T = VP.hover_thrust
    c = _core(disturbance_rate_gain=1.0)
    for _ in range(500):
        j = c.step((0.4, 0.0, -T / M), (0.4, 0.0, 0.0), T, (0.0, 0.0, 0.0), I9, DT)
    assert max(abs(x) for x in j) < 1e-9
    # a constant body residual on a body turning at r = 1 rad/s: omega x d = (0, 0.5, 0), d_dot = 0
    c = _core(disturbance_rate_gain=1.0)
    for _ in range(500):
        j = c.step((0.5, 0.0, -T / M), (0.0, 0.0, 0.0), T, (0.0, 0.0, 1.0), I9, DT)
    assert j == pytest.approx((0.0, 0.5, 0.0), abs=1e-6)


def test_off_returns_zero_and_the_limit_holds():
    c = _core(disturbance_rate_gain=0.0)
    assert c.step((100.0, -50.0, 3.0), (0.0, 0.0, 0.0), 1.0, (1.0, 2.0, 3.0), I9, DT) == (0.0, 0.0, 0.0)
    c = _core(disturbance_rate_gain=1.0, disturbance_rate_limit=1.0)
    c.step((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, (0.0, 0.0, 0.0), I9, DT)
    j = c.step((400.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, (0.0, 0.0, 0.0), I9, DT)
    assert math.sqrt(sum(x * x for x in j)) == pytest.approx(1.0)
    assert c.saturated


def _b2_rates(gain: float, f_b) -> np.ndarray:
    pc = PositionControllerRD3(VP, {"disturbance_rate_gain": gain})
    T = VP.hover_thrust
    pc.reset(thrust=T)
    nav = NavState(r=np.zeros(3), v=np.zeros(3), q=np.array([1.0, 0.0, 0.0, 0.0]), omega=np.zeros(3))
    ref = RefState()
    for k in range(400):
        nav.f_b[:] = f_b(k * DT)
        nav.t = k * DT
        cmd = pc.step(nav, ref, DT)
    return cmd.rates.copy(), pc.status()["disturbance_jerk"]


def test_b2_inverts_the_jerk_without_the_disturbance_rate():
    """(6.20) at hover: q_d = -(m / T) j_x. With the feed-forward on, the commanded pitch rate differs from the
    thesis's law by +(m / T) j_dist,x: the rate that turns the thrust against the growing disturbance."""
    T = VP.hover_thrust
    ramp = (lambda t: np.array([1.5 * t, 0.0, -T / M]))
    q_off, j_off = _b2_rates(0.0, ramp)
    q_on, j_on = _b2_rates(1.0, ramp)
    assert np.all(j_off == 0.0)
    assert j_on[0] == pytest.approx(1.5, rel=0.02)
    # the rest of the law sees the same inputs; the thrust integrator differs only by the rate's small effect
    assert q_on[1] - q_off[1] == pytest.approx(M / T * j_on[0], rel=0.05)


PHASES = (Phase.explicit, Phase.reuse, Phase.generate)
finite = st.floats(min_value=-1e300, max_value=1e300, allow_nan=False, allow_infinity=False)
small = st.floats(min_value=-1e3, max_value=1e3, allow_nan=False, allow_infinity=False)


@st.composite
def params(draw):
    out = {}
    for s in DISTURBANCE_RATE_PARAMS:
        out[s.name] = draw(st.floats(min_value=s.lo, max_value=s.hi, allow_nan=False))
    return out


@settings(max_examples=60, deadline=None, phases=PHASES, suppress_health_check=[HealthCheck.too_slow])
@given(p=params(), mass=st.floats(min_value=0.05, max_value=50.0),
       steps=st.lists(st.tuples(st.tuples(finite, finite, finite), st.tuples(small, small, small),
                                st.floats(min_value=0.0, max_value=1e3), st.tuples(finite, finite, finite),
                                st.tuples(small, small, small, small),
                                st.floats(min_value=1e-6, max_value=0.2)), min_size=1, max_size=6))
def test_finite_and_bounded_for_any_finite_input(p, mass, steps):
    c = DisturbanceRate(validate(DISTURBANCE_RATE_PARAMS, p), mass)
    for f_b, f_d, t_act, omega, q, dt in steps:
        qn = np.array(q, dtype=float)
        qn = qn / np.linalg.norm(qn) if np.linalg.norm(qn) > 1e-6 else np.array([1.0, 0.0, 0.0, 0.0])
        mwb = tuple(dcm_from_quat(qn).ravel().tolist())
        j = c.step(f_b, f_d, t_act, omega, mwb, dt)
        assert all(math.isfinite(x) for x in j)
        assert math.sqrt(sum(x * x for x in j)) <= p["disturbance_rate_limit"] * (1.0 + 1e-9)
        assert all(math.isfinite(x) for x in c.lpf.y) and all(math.isfinite(x) for x in c.lpf.ydot)


def test_hover_residual_of_gravity_only_is_zero():
    """At rest the accelerometer reads -g on body z and the thrust model holds m g: no disturbance."""
    c = _core()
    for _ in range(200):
        j = c.step((0.0, 0.0, -G0), (0.0, 0.0, 0.0), M * G0, (0.0, 0.0, 0.0), I9, DT)
    assert max(abs(x) for x in j) < 1e-9


def test_ground_contact_switches_the_feed_forward_off_and_it_resumes_without_a_step():
    """On the ground the thrust model below the weight leaves an upward residual (the ground's reaction) that
    follows the thrust command: with the residual beyond the contact threshold the output is zero and the
    estimate restarts; once the residual has stayed below it for the release time the feed-forward resumes from
    the residual of that moment with zero rate (no impulse from the step the filter saw at lift-off)."""
    c = _core(disturbance_rate_gain=1.0, disturbance_contact_threshold=5.0, disturbance_contact_release=0.3)
    # resting: accelerometer -g, thrust ramping from 30 % to 40 % of the weight (residual -6.9 .. -5.9 m/s^2)
    for k in range(300):
        T = M * G0 * (0.3 + 0.1 * k / 300)
        j = c.step((0.0, 0.0, -G0), (0.0, 0.0, 0.0), T, (0.0, 0.0, 0.0), I9, DT)
        assert j == (0.0, 0.0, 0.0)
    assert c.contact and c.contacts == 1 and c.status()["disturbance_contact"]
    # airborne: thrust matched, a constant 1 m/s^2 body-x residual; still off during the release time
    T = VP.hover_thrust
    for _ in range(299):
        j = c.step((1.0, 0.0, -T / M), (0.0, 0.0, 0.0), T, (0.0, 0.0, 0.0), I9, DT)
        assert j == (0.0, 0.0, 0.0)
    out = [c.step((1.0, 0.0, -T / M), (0.0, 0.0, 0.0), T, (0.0, 0.0, 0.0), I9, DT) for _ in range(50)]
    assert not c.contact
    assert max(abs(x) for j in out for x in j) < 1e-9        # constant residual: zero rate, no restart impulse
    # a growing residual is fed forward again
    for k in range(1000):
        j = c.step((1.0 + 2.0 * k * DT, 0.0, -T / M), (0.0, 0.0, 0.0), T, (0.0, 0.0, 0.0), I9, DT)
    assert j[0] == pytest.approx(2.0, rel=1e-3)


def test_a_downward_residual_is_not_contact():
    """A downdraft or payload (residual along +z, NED down) is a force the rotors can fight: no contact."""
    c = _core(disturbance_rate_gain=1.0)
    T = VP.hover_thrust
    for k in range(1000):
        j = c.step((0.0, 0.0, -T / M + 8.0 + 2.0 * k * DT), (0.0, 0.0, 0.0), T, (0.0, 0.0, 0.0), I9, DT)
    assert not c.contact
    assert j[2] == pytest.approx(2.0, rel=1e-3)


def test_b2_differentiates_the_accelerometer_not_the_observer_acceleration():
    """With the observer's acceleration as the feedback's specific force (position loop, ``f_b``), the
    disturbance-rate estimate reads the accelerometer (``NavState.f_imu``): a noisy observer acceleration (the
    vision's noise through its corrections) does not reach the rate commands through the feed-forward."""
    rng = np.random.default_rng(3)
    T = VP.hover_thrust
    out = {}
    for with_imu in (False, True):
        pc = PositionControllerRD3(VP, {"disturbance_rate_gain": 1.0})
        pc.reset(thrust=T)
        nav = NavState(r=np.zeros(3), v=np.zeros(3), q=np.array([1.0, 0.0, 0.0, 0.0]), omega=np.zeros(3))
        ref = RefState()
        js = []
        for k in range(600):
            nav.f_b[:] = (0.5 * rng.standard_normal(), 0.5 * rng.standard_normal(), -T / M)   # observer's
            nav.f_imu = np.array([0.0, 0.0, -T / M]) if with_imu else None                  # accelerometer
            nav.t = k * DT
            pc.step(nav, ref, DT)
            js.append(pc.status()["disturbance_jerk"].copy())
        out[with_imu] = float(np.sqrt(np.mean(np.square(js[100:]))))
    assert out[False] > 1.0            # the observer's noise, differentiated
    assert out[True] < 1e-9            # the accelerometer's constant specific force: no disturbance rate
