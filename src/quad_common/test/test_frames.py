"""NED/FRD <-> ENU/FLU conversions: round trips and consistency of vectors with attitudes."""
import math

import numpy as np
from hypothesis import given, settings, strategies as st

from quad_common import frames as F
from quad_common import rotations as R

vec = st.lists(st.floats(-1e3, 1e3), min_size=3, max_size=3).map(np.array)
quat = st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(lambda v: np.linalg.norm(v) > 0.1).map(
    lambda v: R.quat_normalize(np.array(v)))


@settings(max_examples=200, deadline=None)
@given(vec, quat)
def test_round_trips_and_consistency(v, q):
    assert np.allclose(F.enu_to_ned(F.ned_to_enu(v)), v)
    assert np.allclose(F.flu_to_frd(F.frd_to_flu(v)), v)
    qe = F.quat_ned_frd_to_enu_flu(q)
    assert R.quat_angle_between(F.quat_enu_flu_to_ned_frd(qe), q) < 1e-9
    # rotating a body vector then converting == converting then rotating
    assert np.allclose(R.dcm_from_quat(qe) @ F.frd_to_flu(v), F.ned_to_enu(R.dcm_from_quat(q) @ v), atol=1e-9)


def test_known_values():
    assert np.allclose(F.ned_to_enu([1, 2, 3]), [2, 1, -3])
    assert np.allclose(F.frd_to_flu([1, 2, 3]), [1, -2, -3])
    # level, nose north in NED == yaw +90 deg in ENU
    qe = F.quat_ned_frd_to_enu_flu(np.array([1.0, 0, 0, 0]))
    assert math.isclose(R.yaw_from_quat(qe), math.pi / 2, abs_tol=1e-12)
    assert math.isclose(F.yaw_ned_to_enu(0.0), math.pi / 2)
    assert math.isclose(F.yaw_enu_to_ned(F.yaw_ned_to_enu(0.7)), 0.7)
    assert F.xyzw(np.array([1.0, 2, 3, 4])) == (2.0, 3.0, 4.0, 1.0)
    assert np.allclose(F.wxyz(2, 3, 4, 1), [1, 2, 3, 4])


def test_covariance_conversion():
    p = np.diag([1.0, 4.0, 9.0])
    assert np.allclose(F.cov3_world(p), np.diag([4.0, 1.0, 9.0]))
    p[0, 1] = p[1, 0] = 0.5
    assert np.allclose(F.cov3_body(p)[0, 1], -0.5)


def test_attitude_conversions_equal_the_quaternion_products():
    """The written-out conversions are exactly Q_ENU_NED ⊗ q ⊗ Q_FRD_FLU (and back, scalar part >= 0),
    for arrays and tuples, including the sign convention and a scalar part of zero."""
    rng = np.random.default_rng(7)
    qs = [q / np.linalg.norm(q) for q in rng.normal(size=(200, 4))]
    qs += [np.array([0.0, 1.0, 0.0, 0.0]), np.array([_s := np.sqrt(0.5), 0.0, 0.0, -_s])]
    for q in qs:
        prod = R.quat_mul(R.quat_mul(F.Q_ENU_NED, q), F.Q_FRD_FLU)
        assert np.allclose(F.quat_ned_frd_to_enu_flu(q), prod, atol=1e-15)
        assert np.allclose(F.quat_ned_frd_to_enu_flu(tuple(q)), prod, atol=1e-15)
        back = F.quat_enu_flu_to_ned_frd(q)
        assert np.allclose(back, prod if prod[0] >= 0.0 else -prod, atol=1e-15) and back[0] >= 0.0


def test_body_covariance_equals_the_transform():
    p = np.random.default_rng(3).normal(size=(3, 3))
    assert np.allclose(F.cov3_body(p), F.T_BODY @ p @ F.T_BODY.T, atol=0.0)
    assert np.allclose(F.cov3_body(p.ravel().tolist()), F.T_BODY @ p @ F.T_BODY.T, atol=0.0)
