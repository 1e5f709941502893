"""Tests of quad_reference.flatness (thesis 6.112-6.118): round trips and kinematics."""
import math

import numpy as np
import pytest

from quad_common.rotations import G0, dcm_from_quat, quat_from_euler
from quad_reference.flatness import (
    accel_to_thrust_gravity, thrust_gravity_to_accel, jerk_to_rates, rates_to_jerk,
    snap_to_angacc, angacc_to_snap, attitude_from_reference_accel, thrust_guard)

MASS = 0.5
RNG = np.random.default_rng(7)


def _rand_att():
    return dcm_from_quat(quat_from_euler(*RNG.uniform([-1.2, -1.2, -math.pi], [1.2, 1.2, math.pi])))


def test_f2_round_trip():
    for _ in range(50):
        M = _rand_att()
        a = RNG.normal(0.0, 5.0, 3)
        f_x, f_y, g_z = RNG.normal(0.0, 1.0, 3)
        gx, gy, T = accel_to_thrust_gravity(a, M.T, f_x, f_y, g_z, MASS)
        a2 = thrust_gravity_to_accel(gx, gy, T, f_x, f_y, g_z, M, MASS)
        np.testing.assert_allclose(a2, a, atol=1e-12)


def test_f2_inverse_at_reference_state_gives_gravity_vector_and_thrust():
    # with M built from a itself, (6.112) returns the true g_x, g_y of that attitude and T = m|a - g_W|
    for _ in range(20):
        a = RNG.normal(0.0, 4.0, 3)
        yaw = RNG.uniform(-3, 3)
        M = attitude_from_reference_accel(a, yaw)
        gB = M.T @ np.array([0.0, 0.0, G0])
        gx, gy, T = accel_to_thrust_gravity(a, M.T, 0.0, 0.0, gB[2], MASS)
        assert gx == pytest.approx(gB[0], abs=1e-12)
        assert gy == pytest.approx(gB[1], abs=1e-12)
        assert T == pytest.approx(MASS * np.linalg.norm(a - [0, 0, G0]), rel=1e-12)


def test_f3_round_trips_both_ways():
    for _ in range(50):
        M = _rand_att()
        T = RNG.uniform(1.0, 14.0)
        p, q, Td = RNG.normal(0.0, 3.0, 3)
        j = rates_to_jerk(p, q, Td, M, T, MASS)
        assert jerk_to_rates(j, M.T, T, MASS) == pytest.approx((p, q, Td), abs=1e-10)
        j2 = RNG.normal(0.0, 20.0, 3)
        p2, q2, Td2 = jerk_to_rates(j2, M.T, T, MASS)
        np.testing.assert_allclose(rates_to_jerk(p2, q2, Td2, M, T, MASS), j2, atol=1e-10)


def test_f4_round_trips_both_ways():
    for _ in range(50):
        M = _rand_att()
        T = RNG.uniform(1.0, 14.0)
        Td = RNG.normal(0.0, 10.0)
        p, q, r = RNG.normal(0.0, 3.0, 3)
        pd, qd, Tdd = RNG.normal(0.0, 30.0, 3)
        s = angacc_to_snap(pd, qd, Tdd, M, T, Td, p, q, r, MASS)
        assert snap_to_angacc(s, M.T, T, Td, p, q, r, MASS) == pytest.approx((pd, qd, Tdd), abs=1e-9)
        s2 = RNG.normal(0.0, 100.0, 3)
        x = snap_to_angacc(s2, M.T, T, Td, p, q, r, MASS)
        np.testing.assert_allclose(angacc_to_snap(*x, M, T, Td, p, q, r, MASS), s2, atol=1e-9)


def test_thrust_guard_prevents_division_by_zero():
    M = np.eye(3)
    p, q, Td = jerk_to_rates([1.0, 1.0, 0.0], M, 0.0, MASS)
    tg = thrust_guard(MASS)
    assert tg == pytest.approx(0.05 * MASS * G0)
    assert (p, q) == pytest.approx((MASS / tg, -MASS / tg))
    for t in (0.0, -3.0):                  # zero and negative thrust: divided by the guard instead
        out = snap_to_angacc([1.0, 1.0, 0.0], M, t, 0.0, 0.0, 0.0, 0.0, MASS)
        assert tuple(out) == pytest.approx((MASS / tg, -MASS / tg, 0.0)), (t, out)


# ---- f3 / f4 against finite differences of the true rigid-body kinematics ------------------
def _euler(t):
    return (0.6 * math.sin(1.3 * t) + 0.1, 0.5 * math.sin(0.9 * t + 0.4) - 0.2, 1.5 * math.sin(0.5 * t) + 2.0)


def _thrust(t):
    return 6.0 + 2.0 * math.sin(1.7 * t)


def _M(t):
    return dcm_from_quat(quat_from_euler(*_euler(t)))


def _accel(t):
    # true drag-free translational kinematics (4.50): a = M_WB [0, 0, -T/m] + g_W
    return _M(t) @ np.array([0.0, 0.0, -_thrust(t) / MASS]) + np.array([0.0, 0.0, G0])


def _rates(t, h=1e-5):
    # body rates from the rotation matrix: [omega x] = M^T Mdot
    W = _M(t).T @ (_M(t + h) - _M(t - h)) / (2 * h)
    return np.array([W[2, 1], W[0, 2], W[1, 0]])


def _d1(f, t, h):
    return (-f(t + 2 * h) + 8 * f(t + h) - 8 * f(t - h) + f(t - 2 * h)) / (12 * h)


def _d2(f, t, h):
    return (-f(t + 2 * h) + 16 * f(t + h) - 30 * f(t) + 16 * f(t - h) - f(t - 2 * h)) / (12 * h * h)


@pytest.mark.parametrize("t", [0.0, 0.7, 1.9, 3.3])
def test_f3_f4_match_finite_differences_of_rigid_body_kinematics(t):
    M, T = _M(t), _thrust(t)
    p, q, r = _rates(t)
    Td = _d1(_thrust, t, 1e-3)
    Tdd = _d2(_thrust, t, 1e-3)
    pqr_dot = _d1(_rates, t, 1e-3)
    jerk_fd = _d1(_accel, t, 1e-3)
    snap_fd = _d2(_accel, t, 1e-3)
    jerk = rates_to_jerk(p, q, Td, M, T, MASS)
    snap = angacc_to_snap(pqr_dot[0], pqr_dot[1], Tdd, M, T, Td, p, q, r, MASS)
    np.testing.assert_allclose(jerk, jerk_fd, atol=1e-6 * (1 + np.abs(jerk_fd).max()))
    np.testing.assert_allclose(snap, snap_fd, atol=2e-5 * (1 + np.abs(snap_fd).max()))
    # and the inversions recover the true body quantities
    assert jerk_to_rates(jerk_fd, M.T, T, MASS) == pytest.approx((p, q, Td), abs=1e-5)
    assert snap_to_angacc(snap_fd, M.T, T, Td, p, q, r, MASS) == pytest.approx(
        (pqr_dot[0], pqr_dot[1], Tdd), abs=1e-3)


@pytest.mark.parametrize("t", [0.0, 0.7, 1.9, 3.3])
def test_attitude_from_reference_accel_recovers_zyx_attitude(t):
    # the attitude that produces a with heading psi is exactly the Z-Y-X attitude (|Phi|, |Theta| < 90 deg)
    a = _accel(t)
    psi = _euler(t)[2]
    np.testing.assert_allclose(attitude_from_reference_accel(a, psi), _M(t), atol=1e-12)


def test_attitude_from_reference_accel_zero_heading_is_thesis_matrix():
    ax, ay, az = 2.0, -3.0, 1.5
    fz = -math.sqrt(ax ** 2 + ay ** 2 + (az - G0) ** 2)
    axz = -math.sqrt(ax ** 2 + (az - G0) ** 2)
    expected = np.array([
        [(az - G0) / axz, -ax * ay / (axz * fz), ax / fz],
        [0.0, axz / fz, ay / fz],
        [-ax / axz, -ay * (az - G0) / (axz * fz), (az - G0) / fz]])
    M = attitude_from_reference_accel([ax, ay, az])
    np.testing.assert_allclose(M, expected, atol=1e-14)
    np.testing.assert_allclose(M @ M.T, np.eye(3), atol=1e-14)
    assert np.linalg.det(M) == pytest.approx(1.0)


def test_attitude_degenerate_cases_are_finite():
    M = attitude_from_reference_accel([0.0, 0.0, G0], 0.4)       # free fall
    np.testing.assert_allclose(M[2], [0, 0, 1], atol=1e-12)
    M = attitude_from_reference_accel([0.0, 5.0, G0], 0.0)       # thrust along -y: bank 90 deg
    np.testing.assert_allclose(M @ M.T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(M[:, 2], [0, -1, 0], atol=1e-12)
    M = attitude_from_reference_accel([float("nan"), 0.0, 0.0], 0.0)
    assert np.all(np.isfinite(M))
