"""TfTree / Transform / SensorMount: lookups along the tree against scipy, mounts, lever arm."""
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from quad_common.tf_tree import SensorMount, TfTree, Transform, quat_from_mount_params


def _sp(q):
    return Rotation.from_quat([q[1], q[2], q[3], q[0]])


def _rand_q(rng):
    x = Rotation.random(random_state=rng).as_quat()
    return np.array([x[3], x[0], x[1], x[2]])


def test_lookup_composes_chain_and_inverse():
    rng = np.random.default_rng(3)
    tree = TfTree()
    qa, ta = _rand_q(rng), rng.normal(size=3)
    qb, tb = _rand_q(rng), rng.normal(size=3)
    qc, tc = _rand_q(rng), rng.normal(size=3)
    assert tree.set_transform("map", "base_link", qa, ta)
    assert tree.set_transform("base_link", "imu_link", qb, tb, static=True)
    assert tree.set_transform("map", "world", qc, tc, static=True)
    p = rng.normal(size=3)
    # map -> imu_link: p_map = A (B p_imu)
    expect = _sp(qa).apply(_sp(qb).apply(p) + tb) + ta
    np.testing.assert_allclose(tree.lookup("map", "imu_link").point(p), expect, atol=1e-12)
    # world -> imu_link goes through the common ancestor map
    p_map = expect
    expect_w = _sp(qc).inv().apply(p_map - tc)
    np.testing.assert_allclose(tree.lookup("world", "imu_link").point(p), expect_w, atol=1e-12)
    # and back
    np.testing.assert_allclose(tree.lookup("imu_link", "world").point(expect_w), p, atol=1e-12)


def test_unconnected_loop_and_invalid_refused():
    tree = TfTree()
    assert tree.set_transform("a", "b", (1, 0, 0, 0), (0, 0, 0))
    assert tree.lookup("a", "zzz") is None
    assert not tree.set_transform("b", "a", (1, 0, 0, 0), (0, 0, 0))      # would close a loop
    assert not tree.set_transform("a", "c", (0, 0, 0, 0), (0, 0, 0))      # no rotation
    assert not tree.set_transform("a", "c", (1, 0, 0, 0), (math.nan, 0, 0))
    assert not tree.set_transform("", "c", (1, 0, 0, 0), (0, 0, 0))
    assert tree.rejected == 4
    assert tree.lookup("a", "a").is_identity()


def test_mount_params_rpy_and_quaternion_agree():
    q1 = quat_from_mount_params(rpy_deg=(0.0, 0.0, 90.0))
    s = math.sqrt(0.5)
    q2 = quat_from_mount_params(quat=(s, 0.0, 0.0, s))
    np.testing.assert_allclose(q1, q2, atol=1e-12)
    with pytest.raises(ValueError):
        quat_from_mount_params(quat=(math.nan, 0, 0, 1))


def test_rotated_imu_reads_like_aligned_one():
    """An IMU yawed 90 deg (or upside down) reports the body vector once its mount is applied."""
    rng = np.random.default_rng(1)
    for rpy in ((0.0, 0.0, 90.0), (180.0, 0.0, 0.0), (12.0, -40.0, 133.0)):
        mount = SensorMount.from_params(rpy_deg=rpy)
        v_body = rng.normal(size=3)
        v_sensor = mount.tf.R.T @ v_body          # what the sensor measures
        np.testing.assert_allclose(mount.vector_to_body(v_sensor), v_body, atol=1e-12)


def test_lever_arm_centripetal_and_tangential_terms_removed():
    r = np.array([0.1, -0.05, 0.02])
    mount = SensorMount.from_params(lever_arm=r)
    f0 = np.array([0.0, 0.0, 9.81])
    w0 = np.array([0.5, -1.0, 3.0])
    wdot = np.array([2.0, 1.0, -4.0])
    dt = 0.001
    out = None
    for k in range(5):
        t = k * dt
        w = w0 + wdot * t
        f_sensor = f0 + np.cross(wdot, r) + np.cross(w, np.cross(w, r))
        out = mount.specific_force_to_body(f_sensor, w, t)
    np.testing.assert_allclose(out, f0, atol=1e-9)


def test_lever_arm_bounded_on_rate_spikes():
    """Rate spikes (1e3 rad/s within 1 ms, finite differences of 1e6-2e6 rad/s^2): the tangential term uses
    the difference limited to WDOT_MAX per axis, on both signs, so it is at most sqrt(3) WDOT_MAX |r|; the
    centripetal term of the spike's rates is removed in full; a rate change within the limit is used as it
    is, and a sample after an out-of-range interval keeps the last one."""
    r = np.array([0.1, -0.05, 0.02])
    mount = SensorMount.from_params(lever_arm=r)
    lim = SensorMount.WDOT_MAX
    assert lim == 200.0
    f = np.array([0.3, -0.2, 9.81])
    mount.specific_force_to_body(f, (0.0, 0.0, 0.0), 0.0)
    for t, w, wdot in ((0.001, (1e3, -1e3, 1e3), (lim, -lim, lim)),           # (1e6, -1e6, 1e6) rad/s^2
                       (0.002, (-1e3, 1e3, 0.0), (-lim, lim, -lim)),          # (-2e6, 2e6, -1e6)
                       (0.0025, (-1e3, 1e3, 0.05), (0.0, 0.0, 100.0)),        # within the limit
                       (0.5, (2.0, 1.0, 0.0), (0.0, 0.0, 100.0))):            # after 0.5 s: held
        w = np.array(w)
        out = mount.specific_force_to_body(f, w, t)
        tangential = f - out - np.cross(w, np.cross(w, r))
        np.testing.assert_allclose(tangential, np.cross(wdot, r), rtol=1e-9, atol=1e-12 * np.dot(w, w))
        assert np.linalg.norm(tangential) <= math.sqrt(3) * lim * np.linalg.norm(r) * (1 + 1e-9)
