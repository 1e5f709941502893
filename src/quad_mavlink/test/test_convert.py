"""MAVLink field conversions: units, range checks, setpoint writers that never emit NaN, and the
ENU/FLU side through quad_common.msg_conv (the bridge's one frame path)."""
import math

import numpy as np
import pytest

from quad_common import msg_conv as C
from quad_common.rotations import quat_from_euler
from quad_mavlink import convert as CV
from quad_mavlink.mav import mavlink as ML

NAN = float("nan")


def _hires(acc=(0.1, -0.2, -9.8), gyr=(0.01, 0.02, -0.03), mag=(0.2, 0.01, 0.4), p_hpa=955.0, fu=0x3F):
    return ML.MAVLink_highres_imu_message(123456789, *acc, *gyr, *mag, p_hpa, 0.0, 0.0, 20.0, fu, 0)


def test_highres_imu_fields_and_update_bits():
    t, g, a, m, p, ok = CV.imu_from_highres(_hires())
    assert (t, ok, m, p) == (123456789, True, None, None)
    assert a == pytest.approx((0.1, -0.2, -9.8), abs=1e-6) and g == pytest.approx((0.01, 0.02, -0.03), abs=1e-7)
    r = CV.imu_from_highres(_hires(fu=0x3F | CV.HIRES_MAG | CV.HIRES_ABS_PRESSURE))
    assert r[3] == pytest.approx((0.2e-4, 0.01e-4, 0.4e-4), rel=1e-6)     # gauss -> tesla
    assert r[4] == pytest.approx(95500.0)                                 # hPa -> Pa
    assert CV.imu_from_highres(_hires(fu=CV.HIRES_MAG))[5] is False       # magnetometer-only update


@pytest.mark.parametrize("kw", [dict(acc=(NAN, 0, 0)), dict(gyr=(0, 0, 1e4)), dict(acc=(0, 0, float("inf"))),
                                dict(mag=(1e3, 0, 0), fu=0x1FF), dict(p_hpa=-5.0, fu=0x23F)])
def test_highres_imu_rejects_non_finite_and_out_of_range(kw):
    assert CV.imu_from_highres(_hires(**kw)) is None


def test_scaled_and_raw_imu_units():
    m = ML.MAVLink_scaled_imu_message(2500, 0, 0, -1000, 1000, 0, 0, 500, 0, 0, 0)
    t, g, a, mag, _, ok = CV.imu_from_scaled(m)
    assert t == 2_500_000 and ok
    assert a[2] == pytest.approx(-9.80665) and g[0] == pytest.approx(1.0) and mag[0] == pytest.approx(0.5e-4)
    r = CV.imu_from_raw(ML.MAVLink_raw_imu_message(77, 0, 0, -1000, 0, 0, 0, 0, 0, 0, 0, 0))
    assert r[0] == 77 and r[3] is None and r[2][2] == pytest.approx(-9.80665)


def test_attitude_quaternion_and_local_position():
    q = quat_from_euler(0.1, -0.2, 1.0)
    m = ML.MAVLink_attitude_quaternion_message(1500, *[float(x) for x in q], 0.1, 0.2, 0.3, [0, 0, 0, 0])
    t, qq, w = CV.attitude_from_quaternion(m)
    assert t == 1500 and np.allclose(qq, q, atol=1e-6) and w == pytest.approx((0.1, 0.2, 0.3))
    bad = ML.MAVLink_attitude_quaternion_message(1, 0.5, 0.0, 0.0, 0.0, 0, 0, 0, [0, 0, 0, 0])
    assert CV.attitude_from_quaternion(bad) is None
    lp = CV.local_position(ML.MAVLink_local_position_ned_message(9, 1.0, 2.0, -3.0, 0.1, 0.2, -0.3))
    assert lp == (9, pytest.approx((1, 2, -3)), pytest.approx((0.1, 0.2, -0.3)))
    assert CV.local_position(ML.MAVLink_local_position_ned_message(9, NAN, 0, 0, 0, 0, 0)) is None


def test_odometry_body_velocity_is_rotated_to_ned():
    q = [float(x) for x in quat_from_euler(0.0, 0.0, math.pi / 2)]   # heading east
    m = ML.MAVLink_odometry_message(42, CV.MAV_FRAME_LOCAL_NED, CV.MAV_FRAME_BODY_FRD, 1, 2, -3, q, 2.0, 0, 0,
                                    0, 0, 0.5, [NAN] * 21, [NAN] * 21, 0, 0, 0)
    t, r, qq, v, w = CV.odometry(m)
    assert t == 42 and v == pytest.approx((0.0, 2.0, 0.0), abs=1e-6) and w[2] == pytest.approx(0.5)
    m.frame_id = 8            # MAV_FRAME_BODY_NED: unsupported
    assert CV.odometry(m) is None


def test_gps_raw_int():
    m = ML.MAVLink_gps_raw_int_message(5_000_000, 3, 482656000, 116708000, 480500, 80, 120, 100, 9000, 12,
                                       0, 1500, 3000, 0, 0, 0)
    t, fix, lat, lon, alt, h, v, vel = CV.gps_from_raw_int(m)
    assert (t, fix) == (5_000_000, 3)
    assert (lat, lon, alt) == pytest.approx((48.2656, 11.6708, 480.5))
    assert (h, v) == pytest.approx((1.5, 3.0))
    assert vel == pytest.approx((0.0, 1.0, 0.0), abs=1e-9)          # 1 m/s, course 90 deg = east
    m.lat = 950000000
    assert CV.gps_from_raw_int(m) is None
    m2 = ML.MAVLink_gps_raw_int_message(1, 3, 0, 0, 0, 80, 120, 65535, 65535, 8)
    assert CV.gps_from_raw_int(m2)[5] is None and CV.gps_from_raw_int(m2)[7] == (0.0, 0.0, 0.0)


def test_pressure_and_battery():
    assert CV.pressure_from_scaled(ML.MAVLink_scaled_pressure_message(10, 955.5, 0, 2000, 0)) == (10, 95550.0)
    assert CV.pressure_from_scaled(ML.MAVLink_scaled_pressure_message(10, NAN, 0, 2000, 0)) is None
    s = ML.MAVLink_sys_status_message(0, 0, 0, 0, 11800, 650, 87, 0, 0, 0, 0, 0, 0)
    assert CV.battery_from_sys_status(s) == pytest.approx((11.8, 6.5, 0.87))
    s = ML.MAVLink_sys_status_message(0, 0, 0, 0, 65535, -1, -1, 0, 0, 0, 0, 0, 0)
    assert all(math.isnan(x) for x in CV.battery_from_sys_status(s))


def test_setpoint_writers_never_emit_nan():
    assert CV.normalized_thrust(7.0, 14.0) == 0.5
    assert CV.normalized_thrust(20.0, 14.0) == 1.0 and CV.normalized_thrust(-1.0, 14.0) == 0.0
    tm, q, p, qq, r, thr = CV.rates_target((0.1, -0.2, 0.3), 0.4)
    assert tm == 128 and q == (1.0, 0.0, 0.0, 0.0) and (p, qq, r, thr) == (0.1, -0.2, 0.3, 0.4)
    with pytest.raises(ValueError):
        CV.attitude_target((2.0, 0.0, 0.0, 0.0), 0.4)                       # |q| = 2: not an attitude
    for bad in (lambda: CV.normalized_thrust(NAN, 14.0), lambda: CV.rates_target((NAN, 0, 0), 0.5),
                lambda: CV.rates_target((0, 0, 0), NAN), lambda: CV.attitude_target((NAN, 0, 0, 1), 0.5),
                lambda: CV.actuator_controls([0.5, NAN, 0.5, 0.5]), lambda: CV.actuator_controls([0.5] * 3)):
        with pytest.raises(ValueError):
            bad()
    assert CV.actuator_controls([1.2, -0.1, 0.5, 0.25]) == [1.0, 0.0, 0.5, 0.25, 0.0, 0.0, 0.0, 0.0]
    assert CV.controls_to_rotors([0.5, 0.5, 0.5, 0.5, 0, 0, 0, 0]) == [0.5] * 4
    assert CV.controls_to_rotors([0.5, NAN, 0.5, 0.5]) is None
    assert CV.controls_to_rotors([0.5, -0.5, 0.5, 0.5]) is None


def test_attitude_writer_normalises():
    tm, q, *_ = CV.attitude_target((-0.98, 0.0, 0.0, -0.1), 0.3)
    n = math.hypot(0.98, 0.1)
    assert tm == 7 and q == pytest.approx((0.98 / n, 0.0, 0.0, 0.1 / n))     # unit norm, w >= 0
    assert CV.vision_fields((1, 2, -3), quat_from_euler(0.0, 0.0, 0.5))[3:] == pytest.approx((0.0, 0.0, 0.5))


def test_ned_telemetry_reaches_ros_as_enu_flu():
    """The bridge publishes through msg_conv: a NED/FRD sample lands ENU/FLU on the topics."""
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import Imu

    imu = C.imu_to_msg(Imu(), 1.0, (0.1, 0.2, 0.3), (0.0, 0.0, -9.81))
    assert (imu.angular_velocity.y, imu.angular_velocity.z) == pytest.approx((-0.2, -0.3))
    assert imu.linear_acceleration.z == pytest.approx(9.81)               # FLU up on the ground
    od = C.odom_to_msg(Odometry(), 1.0, (1.0, 2.0, -3.0), (0.0, 0.0, 0.0), quat_from_euler(0, 0, 0), (0, 0, 0))
    p = od.pose.pose.position
    assert (p.x, p.y, p.z) == pytest.approx((2.0, 1.0, 3.0))
