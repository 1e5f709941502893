"""Rotation helpers against scipy.spatial.transform and their own inverses."""
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.spatial.transform import Rotation

from quad_common import rotations as R

angles = st.tuples(st.floats(-math.pi, math.pi), st.floats(-1.5, 1.5), st.floats(-math.pi, math.pi))
unit = st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(lambda v: np.linalg.norm(v) > 0.1)


def sp(q):  # scalar-first -> scipy
    return Rotation.from_quat([q[1], q[2], q[3], q[0]])


@settings(max_examples=200, deadline=None)
@given(angles)
def test_euler_matches_scipy_and_round_trips(e):
    phi, theta, psi = e
    q = R.quat_from_euler(phi, theta, psi)
    ref = Rotation.from_euler("ZYX", [psi, theta, phi])
    assert np.allclose(R.dcm_from_quat(q), ref.as_matrix(), atol=1e-12)
    # roll and yaw of +pi and -pi are one angle: compare on the circle
    d = np.asarray(R.euler_from_quat(q)) - np.asarray(e)
    assert np.allclose(np.angle(np.exp(1j * d)), 0.0, atol=1e-9), (R.euler_from_quat(q), e)
    assert math.isclose(R.yaw_from_quat(q), psi, abs_tol=1e-9) or abs(abs(psi) - math.pi) < 1e-9


@settings(max_examples=200, deadline=None)
@given(unit, unit)
def test_product_dcm_and_inverse(a, b):
    a, b = R.quat_normalize(np.array(a)), R.quat_normalize(np.array(b))
    assert np.allclose(R.dcm_from_quat(R.quat_mul(a, b)), (sp(a) * sp(b)).as_matrix(), atol=1e-12)
    assert np.allclose(R.quat_mul(a, R.quat_conj(a)), [1, 0, 0, 0], atol=1e-12)
    q2 = R.quat_from_dcm(R.dcm_from_quat(a))
    assert R.quat_angle_between(q2, a) < 1e-7


@settings(max_examples=100, deadline=None)
@given(unit)
def test_gravity_vector_eq_4_44(q):
    q = R.quat_normalize(np.array(q))
    assert np.allclose(R.gravity_body(q), R.dcm_from_quat(q).T @ [0, 0, R.G0], atol=1e-12)
    phi, theta, _ = R.euler_from_quat(q)
    assert np.allclose(R.gravity_body(q), R.G0 * np.array(
        [-math.sin(theta), math.cos(theta) * math.sin(phi), math.cos(theta) * math.cos(phi)]), atol=1e-6)


def test_rotvec_and_integration():
    v = np.array([0.3, -0.2, 0.5])
    q = R.quat_from_rotvec(v)
    assert np.allclose(q, np.roll(Rotation.from_rotvec(v).as_quat(), 1))
    assert np.allclose(R.rotvec_from_quat(q), v)
    # constant rate for 1 s: exact map and the thesis's first-order form (4.5) with norm feedback
    w = np.array([0.4, -0.3, 1.0])
    qa = np.array([1.0, 0, 0, 0])
    qb = qa.copy()
    for _ in range(1000):
        qa = R.quat_integrate(qa, w, 1e-3)
        qb = R.quat_integrate(qb, w, 1e-3, k_norm=100.0)
    assert R.quat_angle_between(qa, R.quat_from_rotvec(w)) < 1e-9
    assert R.quat_angle_between(qb, R.quat_from_rotvec(w)) < 1e-3
    assert abs(np.linalg.norm(qb) - 1.0) < 1e-6


def test_skew_and_wrap():
    a, b = np.array([1.0, 2, 3]), np.array([-0.5, 0.1, 2])
    assert np.allclose(R.skew(a) @ b, np.cross(a, b))
    assert R.wrap_pi(3 * math.pi) == pytest.approx(-math.pi)
    assert R.wrap_pi(0.1 - 2 * math.pi) == pytest.approx(0.1)


def test_normalize_rejects_bad():
    with pytest.raises(ValueError):
        R.quat_normalize(np.zeros(4))
    with pytest.raises(ValueError):
        R.quat_normalize(np.array([np.nan, 0, 0, 1]))


def test_float_kernels_equal_the_array_forms():
    """The per-sample float kernels give the array forms' results (bit for bit where the operations
    are the same; the matrix products to round-off)."""
    from quad_common.rotations import (dcm_from_quat, quat_from_rotvec, quat_from_rotvec_t, quat_mul, quat_mul_t,
                                       quat_normalize, rotate, rotate_t)
    rng = np.random.default_rng(7)
    for k in range(200):
        q = quat_normalize(rng.normal(size=4))
        v = rng.normal(size=3)
        w = rng.normal(size=3) * (1e-11 if k % 3 == 0 else 1.0)
        assert np.allclose(rotate(q, *v), dcm_from_quat(q) @ v, rtol=0.0, atol=1e-14)
        assert np.allclose(rotate_t(q, *v), dcm_from_quat(q).T @ v, rtol=0.0, atol=1e-14)
        assert np.array_equal(np.array(quat_from_rotvec_t(*w)), quat_from_rotvec(w))
        p = quat_normalize(rng.normal(size=4))
        assert np.array_equal(np.array(quat_mul_t(q, p)), quat_mul(q, p))


def test_rotor_speeds4_equals_rotor_speed_for_force():
    from quad_common.vehicle import VehicleParams
    rng = np.random.default_rng(3)
    for p in (2.0, 1.5, 1.0):
        vp = VehicleParams(rotor_exponent=p)
        for _ in range(500):
            f = rng.normal(1.5, 2.5, size=4)
            got, want = np.array(vp.rotor_speeds4(*f.tolist())), vp.rotor_speed_for_force(f)
            if p == 2.0:        # the square root on both paths: correctly rounded, the same bits
                assert np.array_equal(got, want)
            else:               # numpy's power may be a vectorised one (CPU-dependent): within 2 ulp of libm's
                assert np.all(np.abs(got - want) <= 2.0 * np.spacing(np.maximum(got, want))), (p, got - want)


def test_cos_tilt_is_the_dcm_element():
    """cos_tilt(q) = M_WB[2, 2]: the body z axis against the vertical, for any unit quaternion."""
    from quad_common.rotations import cos_tilt, dcm_from_quat, quat_normalize
    rng = np.random.default_rng(3)
    for _ in range(50):
        q = quat_normalize(rng.normal(size=4))
        assert abs(cos_tilt(q) - dcm_from_quat(q)[2, 2]) < 1e-12
