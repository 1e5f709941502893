"""EKF at its boundary: what the fuzz campaign found (tests/test_robustness_fuzz.py, seed 1: a
NavSatFix with COVARIANCE_TYPE_DIAGONAL_KNOWN and a negative variance made ``ekf_node._on_fix``
raise ``ValueError: math domain error`` from ``math.sqrt``) and finite-but-huge inputs (+-DBL_MAX),
which must be rejected before any inf/NaN reaches the state."""
import math
from types import SimpleNamespace

import numpy as np
import pytest
from sensor_msgs.msg import NavSatFix, NavSatStatus

from quad_estimation import health as H
from quad_estimation.ekf_full import FullStateEkf, gps_accuracy

DBL_MAX = 1.7976931348623157e308
ORIGIN = (48.2656, 11.6708, 480.0)


def started_ekf():
    ekf = FullStateEkf({"origin": list(ORIGIN)}, t0=0.0)
    for k in range(1, 201):
        assert ekf.predict(0.001 * k, (0.0, 0.0, 0.0), (0.0, 0.0, -9.81))
    return ekf


def state_finite(ekf) -> bool:
    return all(math.isfinite(x) for x in ekf._x) and bool(np.isfinite(ekf.P).all())


def fix_msg(t, cov):
    m = NavSatFix()
    m.header.frame_id = "gps"
    m.header.stamp.sec, m.header.stamp.nanosec = int(t), int(round((t - int(t)) * 1e9))
    m.status.status = NavSatStatus.STATUS_FIX
    m.latitude, m.longitude, m.altitude = ORIGIN
    m.position_covariance = [float(x) for x in cov]
    m.position_covariance_type = NavSatFix.COVARIANCE_TYPE_DIAGONAL_KNOWN
    return m


@pytest.mark.parametrize("cov", [(-1.0, 0, 0, 0, 1.0, 0, 0, 0, 4.0), (1.0, 0, 0, 0, 1.0, 0, 0, 0, -4.0),
                                 (-1e-9, 0, 0, 0, -1e-9, 0, 0, 0, -1e-9), (DBL_MAX, 0, 0, 0, DBL_MAX, 0, 0, 0, DBL_MAX)])
def test_fix_with_unusable_covariance_is_rejected_not_raised(cov):
    """The node's GPS callback on the message the fuzzer sent: rejected and counted, no exception."""
    from quad_estimation.ekf_node import EkfNode
    from quad_estimation.navigation import GpsNavigation

    rejected = []
    est = GpsNavigation({"ekf": {"origin": list(ORIGIN)}, "mag_wait": 0.0})
    for k in range(1, 202):
        est.push_imu(0.001 * k, (0.0, 0.0, 0.0), (0.0, 0.0, -9.81))
    assert est.started
    ekf = est.core
    node = SimpleNamespace(est=est, reject=lambda what, why: rejected.append(what))
    EkfNode._on_fix(node, fix_msg(0.2, cov))           # raised ValueError: math domain error before the fix
    est.push_imu(1.0, (0.0, 0.0, 0.0), (0.0, 0.0, -9.81))   # the fix waited for its velocity: fused alone now
    assert rejected == ["gps/fix"]
    assert state_finite(ekf)


def test_gps_accuracy_never_takes_the_root_of_a_bad_variance():
    assert gps_accuracy(None) == (None, None)
    assert gps_accuracy(np.diag([4.0, 1.0, 9.0])) == (2.0, 3.0)         # horizontal: the larger of E, N
    assert gps_accuracy(np.diag([-1.0, 1.0, 9.0])) == (None, 3.0)
    assert gps_accuracy(np.diag([1.0, 1.0, -9.0])) == (1.0, None)
    assert gps_accuracy(np.diag([math.nan, 1.0, math.inf])) == (None, None)
    assert gps_accuracy(np.diag([DBL_MAX, DBL_MAX, DBL_MAX])) == (None, None)


def test_largest_finite_inputs_never_reach_the_state():
    ekf = started_ekf()
    n0 = ekf.health.count(reason=H.NAN)
    t = 0.2
    for big in (DBL_MAX, -DBL_MAX, 1e300):
        t += 0.001
        assert not ekf.predict(t, (big, 0.0, 0.0), (0.0, 0.0, -9.81))
        assert not ekf.predict(t, (0.0, 0.0, 0.0), (0.0, big, -9.81))
        assert not ekf.update_baro(t, big)
        assert not ekf.update_gps(t, ORIGIN[0], ORIGIN[1], big)
        assert not ekf.update_vision(t, (big, 0.0, 0.0))
        ekf.update_gps(t, ORIGIN[0], ORIGIN[1], ORIGIN[2], v_ned=(big, 0.0, 0.0), h_acc_m=big, v_acc_m=big)
        ekf.update_mag(t, (big, big, big))
        assert state_finite(ekf)
    assert ekf.health.count(reason=H.NAN) > n0
    for k in range(1, 101):                     # and it keeps working on valid input
        assert ekf.predict(t + 0.001 * k, (0.0, 0.0, 0.0), (0.0, 0.0, -9.81))
    assert ekf.update_gps(t + 0.1, *ORIGIN, h_acc_m=1.0, v_acc_m=2.0)
    assert state_finite(ekf) and np.linalg.norm(ekf.r) < 1.0
