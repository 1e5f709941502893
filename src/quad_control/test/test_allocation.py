"""Control allocation (thesis §5.1, eqs. 5.1-5.4; R-28)."""
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from quad_common.vehicle import VehicleParams, mixing_matrix
from quad_control.allocation import ControlAllocator

VP = VehicleParams()


@pytest.mark.parametrize("layout", ["plus", "x"])
def test_round_trip_inside_limits(layout):
    vp = VP.replace(rotor_layout=layout)
    alloc = ControlAllocator(vp)
    B = mixing_matrix(vp)
    rng = np.random.default_rng(1)
    for _ in range(200):
        u = np.array([rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), rng.uniform(-0.02, 0.02),
                      rng.uniform(4.0, 10.0)])
        res = alloc.allocate(*u)
        assert not (res.sat_roll_pitch or res.sat_thrust or res.sat_yaw)
        np.testing.assert_allclose(res.achieved, u, atol=1e-12)
        np.testing.assert_allclose(B @ res.forces, u, atol=1e-12)
        # n = (F/k_n)^(1/p) and back
        np.testing.assert_allclose(vp.k_n * res.n ** vp.rotor_exponent, res.forces, rtol=1e-12)


def test_plus_inverse_is_thesis_5_1():
    alloc = ControlAllocator(VP)
    R, km = VP.arm_length, VP.k_m
    thesis = 0.25 * np.array([[0, 2 / R, -1 / km, 1], [-2 / R, 0, 1 / km, 1], [0, -2 / R, -1 / km, 1],
                              [2 / R, 0, 1 / km, 1]])
    np.testing.assert_allclose(alloc.B_inv, thesis, rtol=1e-12, atol=1e-12)


def test_moment_limit_is_5_2():
    alloc = ControlAllocator(VP)
    lmax = (VP.thrust_max / 4 - VP.thrust_min / 4) * VP.arm_length      # 0.51 N m (thesis §1.2.2)
    assert alloc.roll_moment_max == pytest.approx(lmax)
    assert alloc.pitch_moment_max == pytest.approx(lmax)
    assert lmax == pytest.approx(0.51)


def test_priority_roll_pitch_over_thrust_over_yaw():
    alloc = ControlAllocator(VP)
    # roll demand beyond L_max: clipped to L_max, thrust and yaw adapt around it
    res = alloc.allocate(2.0, 0.0, 0.0, 7.0)
    assert res.sat_roll_pitch and res.achieved[0] == pytest.approx(0.51)
    # at L_max the roll pair spans the whole rotor range: the thrust is forced to (T_min + T_max)/2
    assert res.sat_thrust and res.achieved[3] == pytest.approx(0.5 * (VP.thrust_min + VP.thrust_max))
    # large roll + high thrust: thrust is reduced, roll is kept
    res = alloc.allocate(0.4, 0.0, 0.0, 13.5)
    assert res.achieved[0] == pytest.approx(0.4)
    assert res.sat_thrust and not res.sat_roll_pitch
    assert res.achieved[3] < 13.5
    # (5.3): T < T_max - |2L/R| (with the rotor minimum added)
    assert res.achieved[3] <= VP.thrust_max - 2 * 0.4 / VP.arm_length + 1e-9
    # yaw has the lowest priority: roll, pitch and thrust achieved exactly, yaw clipped
    res = alloc.allocate(0.3, -0.2, 0.09, 6.0)
    assert res.sat_yaw and not res.sat_thrust and not res.sat_roll_pitch
    np.testing.assert_allclose(res.achieved[[0, 1, 3]], [0.3, -0.2, 6.0], atol=1e-12)
    assert abs(res.achieved[2]) < 0.09
    # yaw moment limit N_max
    res = alloc.allocate(0.0, 0.0, 5.0, 7.0)
    assert res.sat_yaw and res.achieved[2] == pytest.approx(0.1)


def test_x_layout_pair_scaling_keeps_direction():
    alloc = ControlAllocator(VP.replace(rotor_layout="x"))
    res = alloc.allocate(3.0, 3.0, 0.0, 7.0)
    assert res.sat_roll_pitch
    assert res.achieved[0] == pytest.approx(res.achieved[1])
    assert res.forces.min() >= alloc.f_min - 1e-12 and res.forces.max() <= alloc.f_max + 1e-12
    # the pair uses the full span
    assert res.forces.max() - res.forces.min() == pytest.approx(alloc.f_max - alloc.f_min)


big = st.floats(-1e3, 1e3, allow_nan=False)


@settings(max_examples=300, deadline=None)
@given(L=big, M=big, N=big, T=st.floats(-100, 100, allow_nan=False), layout=st.sampled_from(["plus", "x"]))
def test_never_a_rotor_force_outside_its_range(L, M, N, T, layout):
    alloc = ControlAllocator(VP.replace(rotor_layout=layout))
    res = alloc.allocate(L, M, N, T)
    assert np.all(res.forces >= VP.thrust_min / 4 - 1e-12)
    assert np.all(res.forces <= VP.thrust_max / 4 + 1e-12)
    assert np.all(np.isfinite(res.n)) and np.all(res.n >= 0) and np.all(res.n <= 1)
    assert VP.thrust_min - 1e-9 <= res.achieved[3] <= VP.thrust_max + 1e-9
    # achieved moments never exceed the demand's magnitude, and keep its sign
    for i, d in enumerate((L, M, N)):
        assert abs(res.achieved[i]) <= abs(d) + 1e-9
        assert res.achieved[i] * d >= -1e-12


def test_controller_exponent_override():
    alloc = ControlAllocator(VP, {"rotor_exponent": 1.5})
    res = alloc.allocate(0.0, 0.0, 0.0, 6.0)
    np.testing.assert_allclose(res.n, (1.5 / VP.k_n) ** (1 / 1.5), rtol=1e-12)
    assert VP.rotor_exponent == 2.0      # the vehicle object itself is untouched


def test_non_finite_rejected():
    alloc = ControlAllocator(VP)
    with pytest.raises(ValueError):
        alloc.allocate(math.nan, 0.0, 0.0, 5.0)
    with pytest.raises(ValueError):
        alloc.allocate(0.0, 0.0, 0.0, math.inf)


def test_idle_is_zero():
    alloc = ControlAllocator(VP)
    alloc.allocate(0.1, 0.1, 0.0, 5.0)
    res = alloc.idle()
    assert np.all(res.n == 0.0) and np.all(res.achieved == 0.0)
