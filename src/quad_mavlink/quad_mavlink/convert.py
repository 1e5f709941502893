"""MAVLink fields <-> the project's core quantities (SI, world NED, body FRD, q_WB scalar first).

MAVLink already uses NED/FRD (MAV_FRAME_LOCAL_NED, MAV_FRAME_BODY_FRD) and the same scalar-first
quaternion ``q_NED<-FRD`` as the cores, so this module only changes units, checks ranges and
builds setpoint fields. The ENU/FLU side of the bridge goes through ``quad_common.msg_conv`` (and
so ``quad_common.frames``) in the node; nothing frame-related beyond NED/FRD lives here.

Readers return ``None`` for a message that must be rejected (non-finite value, quaternion far
from unit norm, value out of its physical range); the caller counts it. Writers raise
``ValueError`` on a non-finite input, so a NaN never reaches a setpoint message.
"""
from __future__ import annotations

import math

import numpy as np

from quad_common.rotations import dcm_from_quat, euler_from_quat, quat_normalize

G_STD = 9.80665          # MAVLink milli-g use standard gravity
GAUSS = 1e-4             # tesla per gauss
ACC_MAX = 1000.0         # m/s^2: physical plausibility bounds of the readers
GYRO_MAX = 50.0          # rad/s
MAG_MAX = 1e-2           # tesla
UINT16_MAX = 65535

# HIGHRES_IMU.fields_updated bits
HIRES_ACC = 0x007
HIRES_GYRO = 0x038
HIRES_MAG = 0x1C0
HIRES_ABS_PRESSURE = 0x200
HIRES_TEMPERATURE = 0x1000

# SET_ATTITUDE_TARGET.type_mask bits
ATT_IGNORE_ROLL_RATE, ATT_IGNORE_PITCH_RATE, ATT_IGNORE_YAW_RATE = 1, 2, 4
ATT_IGNORE_THRUST, ATT_IGNORE_ATTITUDE = 64, 128
TYPE_MASK_RATES = ATT_IGNORE_ATTITUDE                                   # 128
TYPE_MASK_ATTITUDE = ATT_IGNORE_ROLL_RATE | ATT_IGNORE_PITCH_RATE | ATT_IGNORE_YAW_RATE   # 7

MAV_FRAME_LOCAL_NED = 1
MAV_FRAME_BODY_FRD = 12
MAV_FRAME_LOCAL_FRD = 20


def _fin(*xs) -> bool:
    for x in xs:
        if not math.isfinite(x):
            return False
    return True


def _vec_ok(v, bound) -> bool:
    return _fin(*v) and max(abs(v[0]), abs(v[1]), abs(v[2])) <= bound


def unit_quat(q):
    """Normalised scalar-first quaternion (w >= 0, ``quat_normalize``) as a float tuple, or None if
    non-finite or |q| is not within 0.1 of 1 (the tolerance of ``msg_conv``'s quaternion reader)."""
    w, x, y, z = (float(c) for c in q)
    if not _fin(w, x, y, z) or abs(math.sqrt(w * w + x * x + y * y + z * z) - 1.0) > 0.1:
        return None
    n = quat_normalize((w, x, y, z))
    return (float(n[0]), float(n[1]), float(n[2]), float(n[3]))


# ================================================================== vehicle -> core (readers)
def imu_from_highres(m):
    """HIGHRES_IMU -> (t_us, gyro, accel, mag_T or None, pressure_pa or None, imu_valid) or None.

    The IMU part is valid only when all six acc/gyro bits of ``fields_updated`` are set; the
    magnetometer / pressure parts only when their bits are set (sensor updates at lower rates).
    """
    fu = int(m.fields_updated)
    acc = (float(m.xacc), float(m.yacc), float(m.zacc))
    gyr = (float(m.xgyro), float(m.ygyro), float(m.zgyro))
    imu_valid = (fu & (HIRES_ACC | HIRES_GYRO)) == (HIRES_ACC | HIRES_GYRO)
    if imu_valid and not (_vec_ok(acc, ACC_MAX) and _vec_ok(gyr, GYRO_MAX)):
        return None
    mag = None
    if (fu & HIRES_MAG) == HIRES_MAG:
        mag = (float(m.xmag) * GAUSS, float(m.ymag) * GAUSS, float(m.zmag) * GAUSS)
        if not _vec_ok(mag, MAG_MAX):
            return None
    p = None
    if fu & HIRES_ABS_PRESSURE:
        p = float(m.abs_pressure) * 100.0
        if not (_fin(p) and 1.0 <= p <= 2.0e5):
            return None
    return int(m.time_usec), gyr, acc, mag, p, imu_valid


def _scaled(m, t_us):
    acc = (m.xacc * 1e-3 * G_STD, m.yacc * 1e-3 * G_STD, m.zacc * 1e-3 * G_STD)
    gyr = (m.xgyro * 1e-3, m.ygyro * 1e-3, m.zgyro * 1e-3)
    mag = (m.xmag * 1e-3 * GAUSS, m.ymag * 1e-3 * GAUSS, m.zmag * 1e-3 * GAUSS)
    if not (_vec_ok(acc, ACC_MAX) and _vec_ok(gyr, GYRO_MAX)):
        return None
    has_mag = any(mag)
    return t_us, gyr, acc, (mag if has_mag else None), None, True


def imu_from_scaled(m):
    """SCALED_IMU (mG, mrad/s, mgauss; time_boot_ms) -> same tuple as :func:`imu_from_highres`."""
    return _scaled(m, int(m.time_boot_ms) * 1000)


def imu_from_raw(m):
    """RAW_IMU read with ArduPilot's scaling (it fills RAW_IMU in mG, mrad/s, mgauss)."""
    return _scaled(m, int(m.time_usec))


def attitude_from_quaternion(m):
    """ATTITUDE_QUATERNION -> (t_ms, q_NED_FRD, omega_FRD) or None."""
    q = unit_quat((m.q1, m.q2, m.q3, m.q4))
    w = (float(m.rollspeed), float(m.pitchspeed), float(m.yawspeed))
    if q is None or not _vec_ok(w, GYRO_MAX):
        return None
    return int(m.time_boot_ms), q, w


def local_position(m):
    """LOCAL_POSITION_NED -> (t_ms, r_NED, v_NED) or None."""
    r = (float(m.x), float(m.y), float(m.z))
    v = (float(m.vx), float(m.vy), float(m.vz))
    if not (_vec_ok(r, 1e7) and _vec_ok(v, 1e3)):
        return None
    return int(m.time_boot_ms), r, v


def odometry(m):
    """ODOMETRY (frame LOCAL_NED/LOCAL_FRD, child BODY_FRD or LOCAL_NED) -> (t_us, r, q, v_NED, omega) or None."""
    if int(m.frame_id) not in (MAV_FRAME_LOCAL_NED, MAV_FRAME_LOCAL_FRD):
        return None
    q = unit_quat(m.q)
    r = (float(m.x), float(m.y), float(m.z))
    v = (float(m.vx), float(m.vy), float(m.vz))
    w = (float(m.rollspeed), float(m.pitchspeed), float(m.yawspeed))
    if q is None or not (_vec_ok(r, 1e7) and _vec_ok(v, 1e3) and _vec_ok(w, GYRO_MAX)):
        return None
    child = int(m.child_frame_id)
    if child == MAV_FRAME_BODY_FRD:
        vw = dcm_from_quat(np.array(q)) @ np.array(v)
        v = (float(vw[0]), float(vw[1]), float(vw[2]))
    elif child != MAV_FRAME_LOCAL_NED:
        return None
    return int(m.time_usec), r, q, v, w


def gps_from_raw_int(m):
    """GPS_RAW_INT -> (t_us, fix_type, lat_deg, lon_deg, alt_m, h_acc_m or None, v_acc_m or None, v_ned) or None.

    ``v_ned`` from ground speed and course (vertical 0: GPS_RAW_INT carries no vertical speed);
    ``(0, 0, 0)`` when either is unknown (UINT16_MAX).
    """
    lat, lon, alt = m.lat * 1e-7, m.lon * 1e-7, m.alt * 1e-3
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0 and -1e5 < alt < 1e6):
        return None
    h = getattr(m, "h_acc", 0) * 1e-3 or None
    v = getattr(m, "v_acc", 0) * 1e-3 or None
    vel, cog = int(m.vel), int(m.cog)
    if vel == UINT16_MAX or cog == UINT16_MAX:
        vn = ve = 0.0
    else:
        c = math.radians(cog * 0.01)
        vn, ve = vel * 0.01 * math.cos(c), vel * 0.01 * math.sin(c)
    return int(m.time_usec), int(m.fix_type), lat, lon, alt, h, v, (vn, ve, 0.0)


def pressure_from_scaled(m):
    """SCALED_PRESSURE -> (t_ms, static pressure Pa) or None."""
    p = float(m.press_abs) * 100.0
    if not (_fin(p) and 1.0 <= p <= 2.0e5):
        return None
    return int(m.time_boot_ms), p


def battery_from_sys_status(m):
    """SYS_STATUS -> (voltage V, current A (discharge > 0), remaining fraction); NaN where unknown."""
    volt = m.voltage_battery * 1e-3 if m.voltage_battery != UINT16_MAX else math.nan
    cur = m.current_battery * 1e-2 if m.current_battery != -1 else math.nan
    rem = m.battery_remaining * 1e-2 if 0 <= m.battery_remaining <= 100 else math.nan
    return volt, cur, rem


def mocap_from_att_pos_mocap(m):
    """ATT_POS_MOCAP -> (t_us, r_NED, q_NED_FRD) or None."""
    q = unit_quat(m.q)
    r = (float(m.x), float(m.y), float(m.z))
    if q is None or not _vec_ok(r, 1e7):
        return None
    return int(m.time_usec), r, q


# ================================================================== core -> setpoint fields (writers)
def normalized_thrust(thrust_n: float, full_scale_n: float) -> float:
    """Thrust demand (N) -> normalised thrust in [0, 1] (PX4 offboard / ArduPilot GUID_OPTIONS=8)."""
    t = float(thrust_n)
    if not (math.isfinite(t) and full_scale_n > 0.0):
        raise ValueError(f"non-finite thrust {thrust_n!r}")
    x = t / full_scale_n
    return 0.0 if x < 0.0 else 1.0 if x > 1.0 else x


def rates_target(rates_frd, thrust_norm: float) -> tuple:
    """SET_ATTITUDE_TARGET fields (type_mask, q, p, q_rate, r, thrust) for body rates + thrust."""
    p, q, r = (float(x) for x in rates_frd)
    if not _fin(p, q, r, thrust_norm):
        raise ValueError("non-finite rate setpoint")
    return TYPE_MASK_RATES, (1.0, 0.0, 0.0, 0.0), p, q, r, float(thrust_norm)


def attitude_target(q_ned_frd, thrust_norm: float) -> tuple:
    """SET_ATTITUDE_TARGET fields for an attitude quaternion + thrust (rates ignored)."""
    q = unit_quat(q_ned_frd)
    if q is None or not _fin(thrust_norm):
        raise ValueError("invalid attitude setpoint")
    return TYPE_MASK_ATTITUDE, q, 0.0, 0.0, 0.0, float(thrust_norm)


def actuator_controls(n) -> list:
    """SET_ACTUATOR_CONTROL_TARGET.controls: rotors 1..4 (vehicle layout order) in [0, 1], rest 0."""
    vals = [float(x) for x in n]
    if len(vals) != 4 or not _fin(*vals):
        raise ValueError(f"rotor command must be 4 finite numbers, got {n!r}")
    return [0.0 if x < 0.0 else 1.0 if x > 1.0 else x for x in vals] + [0.0, 0.0, 0.0, 0.0]


def controls_to_rotors(controls):
    """Vehicle side of :func:`actuator_controls`: 4 rotor speeds in [0, 1], or None if invalid."""
    vals = [float(x) for x in list(controls)[:4]]
    if len(vals) != 4 or not _fin(*vals) or min(vals) < -1e-6 or max(vals) > 1.0 + 1e-6:
        return None
    return [0.0 if x < 0.0 else 1.0 if x > 1.0 else x for x in vals]


def mocap_fields(r_ned, q_ned_frd) -> tuple:
    """ATT_POS_MOCAP fields (q, x, y, z)."""
    q = unit_quat(q_ned_frd)
    r = tuple(float(x) for x in r_ned)
    if q is None or not _fin(*r):
        raise ValueError("invalid mocap pose")
    return q, r[0], r[1], r[2]


def vision_fields(r_ned, q_ned_frd) -> tuple:
    """VISION_POSITION_ESTIMATE fields (x, y, z, roll, pitch, yaw)."""
    q, x, y, z = mocap_fields(r_ned, q_ned_frd)
    phi, theta, psi = (float(a) for a in euler_from_quat(q))
    return x, y, z, phi, theta, psi


def usec(t_s: float) -> int:
    return int(round(t_s * 1e6))


def msec(t_s: float) -> int:
    return int(round(t_s * 1e3))
