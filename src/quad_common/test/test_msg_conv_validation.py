"""msg_conv readers at the node boundary: frame ids (the REP-105 frames every publisher of the repo
stamps), plausible ranges (+-DBL_MAX is finite but must not pass), covariances, reasons."""
import math

import numpy as np
import pytest
from geometry_msgs.msg import AccelStamped, PoseStamped, TwistStamped, Vector3Stamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import FluidPressure, Imu, MagneticField, NavSatFix, NavSatStatus
from trajectory_msgs.msg import MultiDOFJointTrajectory

from quad_common import msg_conv as C
from quad_common.rotations import quat_from_euler
from quad_interfaces.msg import InnerLoopCommand, ReferenceState, RotorCommand
from quad_common.types import InnerCommand, RefState

DBL_MAX = 1.7976931348623157e308


def imu(frame="base_link"):
    m = C.imu_to_msg(Imu(), 1.0, (0.01, 0.02, 0.03), (0.0, 0.0, -9.81))
    m.header.frame_id = frame
    return m


def odom(frame="map", child="base_link"):
    m = C.odom_to_msg(Odometry(), 1.0, (1.0, 2.0, -3.0), (0.1, 0.0, 0.0), quat_from_euler(0.0, 0.0, 0.3), (0, 0, 0))
    m.header.frame_id, m.child_frame_id = frame, child
    return m


def fix(cov=(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 4.0), frame="gps"):
    m = NavSatFix()
    m.header.frame_id = frame
    m.status.status = NavSatStatus.STATUS_FIX
    m.latitude, m.longitude, m.altitude = 48.2656, 11.6708, 480.0
    m.position_covariance = [float(x) for x in cov]
    m.position_covariance_type = NavSatFix.COVARIANCE_TYPE_DIAGONAL_KNOWN
    return m


def test_writers_stamp_the_frames_the_readers_accept():
    """What the stack publishes through msg_conv (simulator, estimators, controllers, MAVLink bridge)
    is read back: nothing legitimate is rejected by the frame check."""
    assert C.imu_from_msg(imu()) is not None
    assert C.odom_from_msg(odom()) is not None
    assert C.pose_from_msg(C.pose_to_msg(PoseStamped(), 1.0, (1.0, 2.0, -1.0), quat_from_euler(0, 0, 0))) is not None
    assert C.ref_from_msg(C.ref_to_msg(ReferenceState(), RefState())) is not None
    assert C.inner_from_msg(C.inner_to_msg(InnerLoopCommand(), InnerCommand(thrust=5.0))) is not None
    assert C.magnetic_from_msg(C.magnetic_to_msg(MagneticField(), 1.0, (2e-5, 0.0, 4e-5))) is not None
    assert C.navsatfix_from_msg(fix()) is not None              # the simulator and the bridge stamp "gps"
    b = FluidPressure(fluid_pressure=95000.0)
    b.header.frame_id = "base_link"
    assert C.pressure_from_msg(b) == (0.0, 95000.0)
    for typ, frame in ((AccelStamped, "map"), (TwistStamped, "map"), (Vector3Stamped, "map"),
                       (MultiDOFJointTrajectory, "map")):
        m = typ()
        m.header.frame_id = frame
        assert C.frame_error(m) is None


@pytest.mark.parametrize("frame", ["NED", "odom", "world", "base_link_frd", "map_ned", "/map", " map "])
def test_wrong_frame_rejected_with_reason(frame):
    assert C.pose_from_msg(C.pose_to_msg(PoseStamped(), 1.0, (0, 0, 0), (1, 0, 0, 0), frame=frame)) is None
    assert C.take_reason() == C.WRONG_FRAME
    assert C.odom_from_msg(odom(frame=frame)) is None
    assert C.take_reason() == C.WRONG_FRAME
    b = frame if frame != "map" else "x"
    assert C.imu_from_msg(imu(frame=b)) is None
    assert C.take_reason() == C.WRONG_FRAME
    m = AccelStamped()
    m.header.frame_id = frame
    assert C.frame_error(m) == C.WRONG_FRAME


def test_wrong_child_frame_and_empty_frames():
    assert C.odom_from_msg(odom(child="odom")) is None
    assert C.take_reason() == C.WRONG_CHILD_FRAME
    # empty = unspecified: accepted as the topic's documented frame
    assert C.odom_from_msg(odom(frame="", child="")) is not None
    assert C.imu_from_msg(imu(frame="")) is not None
    assert C.frame_error(RotorCommand()) is None                 # rotor speeds: no frame to check


@pytest.mark.parametrize("value", [DBL_MAX, -DBL_MAX, 1e300, 1e19, math.inf, math.nan])
def test_huge_and_non_finite_values_rejected(value):
    m = imu()
    m.linear_acceleration.x = value
    assert C.imu_from_msg(m) is None
    assert C.take_reason() == (C.NON_FINITE if not math.isfinite(value) else C.OUT_OF_RANGE)
    o = odom()
    o.pose.pose.position.y = value
    assert C.odom_from_msg(o) is None
    c = C.inner_to_msg(InnerLoopCommand(), InnerCommand(thrust=5.0))
    c.thrust = abs(value) if math.isfinite(value) else value
    assert C.inner_from_msg(c) is None
    r = C.ref_to_msg(ReferenceState(), RefState())
    r.snap.z = value
    assert C.ref_from_msg(r) is None
    mag = C.magnetic_to_msg(MagneticField(), 1.0, (2e-5, 0.0, 4e-5))
    mag.magnetic_field.x = value
    assert C.magnetic_from_msg(mag) is None
    v = Vector3Stamped()
    v.vector.x = value
    assert C.vector3_stamped_ned(v.vector) is None
    f = fix()
    f.altitude = value
    assert C.navsatfix_from_msg(f) is None
    o = odom()
    o.pose.pose.orientation.w = value
    assert C.odom_from_msg(o) is None


def test_navsatfix_covariance_validated():
    """A negative or non-finite variance (the EKF node took its square root) rejects the fix."""
    for cov in ((-1.0, 0, 0, 0, 1.0, 0, 0, 0, 4.0), (1.0, 0, 0, 0, 1.0, 0, 0, 0, -1e-9),
                (1.0, math.nan, 0, 0, 1.0, 0, 0, 0, 4.0), (DBL_MAX, 0, 0, 0, 1.0, 0, 0, 0, 4.0)):
        assert C.navsatfix_from_msg(fix(cov)) is None
        assert C.take_reason() == C.BAD_COVARIANCE
    f = fix((-1.0, 0, 0, 0, 1.0, 0, 0, 0, 4.0))
    f.position_covariance_type = NavSatFix.COVARIANCE_TYPE_UNKNOWN     # not claimed: not used, not checked
    assert C.navsatfix_from_msg(f)[4] is None


def test_pressure_range():
    for p in (0.0, -1.0, 50.0, 3e5, DBL_MAX, math.nan):
        assert C.pressure_from_msg(FluidPressure(fluid_pressure=p)) is None


def test_reason_cleared_on_read():
    assert C.imu_from_msg(imu(frame="NED")) is None
    assert C.take_reason() == C.WRONG_FRAME
    assert C.take_reason() is None


def test_writers_publish_unit_quaternions():
    """A core quaternion off unit norm by 0.5 % (found in the EKF's odom at 1000 fuzz messages per
    topic) is published normalised."""
    q = (1.005, 0.0, 0.0, 0.0)
    o = C.odom_to_msg(Odometry(), 1.0, (0, 0, 0), (0, 0, 0), q, (0, 0, 0))
    p = o.pose.pose.orientation
    assert abs(math.sqrt(p.x ** 2 + p.y ** 2 + p.z ** 2 + p.w ** 2) - 1.0) < 1e-12
    m = C.imu_to_msg(Imu(), 1.0, (0, 0, 0), (0, 0, -9.81), q_ned_frd=(0.0, 0.0, 0.0, 0.995))
    assert abs(math.sqrt(m.orientation.x ** 2 + m.orientation.y ** 2 + m.orientation.z ** 2
                         + m.orientation.w ** 2) - 1.0) < 1e-12


def test_nav_state_round_trip_frames_and_validity():
    """NavigationState: world vectors ENU, body vectors FLU, acceleration only when valid, stds."""
    from quad_interfaces.msg import NavigationState

    q = quat_from_euler(0.1, -0.2, 0.3)
    m = C.nav_to_msg(NavigationState(), 2.5, (1.0, 2.0, -3.0), (0.1, -0.2, 0.3), q, (0.01, 0.02, 0.03),
                     (0.5, -0.4, -9.7), a_ned=(0.2, 0.0, -0.1), pos_std=0.02, vel_std=0.03)
    assert (m.position.x, m.position.y, m.position.z) == (2.0, 1.0, 3.0)          # ENU: up
    assert (m.velocity.x, m.velocity.y, m.velocity.z) == pytest.approx((-0.2, 0.1, -0.3))
    assert (m.specific_force.y, m.specific_force.z) == pytest.approx((0.4, 9.7))    # FLU
    nav, a, std = C.nav_from_msg(m)
    assert np.allclose(nav.r, (1.0, 2.0, -3.0)) and np.allclose(nav.v, (0.1, -0.2, 0.3))
    assert np.allclose(nav.q, q) and np.allclose(nav.omega, (0.01, 0.02, 0.03))
    assert np.allclose(nav.f_b, (0.5, -0.4, -9.7)) and np.allclose(a, (0.2, 0.0, -0.1))
    assert std == pytest.approx(0.02) and nav.t == pytest.approx(2.5)
    # not aided: no acceleration; unknown std
    m2 = C.nav_to_msg(NavigationState(), 2.5, (0, 0, 0), (0, 0, 0), q, (0, 0, 0), (0, 0, -9.8))
    _, a2, std2 = C.nav_from_msg(m2)
    assert a2 is None and std2 is None and m2.position_std == -1.0
    # rejected: non-finite, absurd, wrong child frame, bad quaternion, NaN std
    for field, value in (("position.x", math.nan), ("velocity.z", DBL_MAX), ("specific_force.y", math.inf),
                         ("acceleration.x", math.nan), ("angular_velocity.x", 1e3), ("orientation.w", 0.0),
                         ("position_std", math.nan), ("child_frame_id", "odom")):
        bad = C.nav_to_msg(NavigationState(), 2.5, (1.0, 2.0, -3.0), (0, 0, 0), q, (0, 0, 0), (0, 0, -9.8),
                           a_ned=(0.0, 0.0, 0.0))
        if field == "orientation.w":
            bad.orientation.x = bad.orientation.y = bad.orientation.z = bad.orientation.w = 0.0
        elif "." in field:
            setattr(getattr(bad, field.split(".")[0]), field.split(".")[1], value)
        else:
            setattr(bad, field, value)
        assert C.nav_from_msg(bad) is None, field
        assert C.take_reason() is not None, field
