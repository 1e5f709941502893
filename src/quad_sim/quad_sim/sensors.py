"""Sensor records and sensor error models of the simulator (thesis §4.1 §4.1, Tables 8.1/8.2, §8.2).

thesis §4.1, Tables 8.1-8.2: every sensor model includes misalignment, scale-factor error, bias (constant turn-on
part + random walk, which stands in for the temperature-dependent drift), limited bandwidth,
saturation, noise, quantisation and digital sampling. Nonlinearity of the scale factor is not
modelled (no data, docs/thesis.md E-03: the IMU data-sheet is missing).

Records (what :attr:`quad_sim.simulator.Simulator.measurements` holds), vectors as numpy arrays:

* :class:`ImuSample` (t, gyro[3] rad/s FRD, accel[3] specific force m/s^2 FRD)
* :class:`VisionSample` (t_capture, t_delivery, r[3] NED m of the reference point, yaw rad)
* :class:`GpsSample` (t_capture, t_delivery, lat_deg, lon_deg, alt_m, v_ned[3], h_acc_m, v_acc_m)
* :class:`BaroSample` (t, pressure_pa)
* :class:`MagSample` (t, field_b[3] tesla FRD)

The constant errors (biases, scale factors, misalignments) are drawn at reset from the seeded
``STREAM_INIT`` generator with the ``*_std`` parameters; the drawn values are attributes of the
models (e.g. ``sim.imu.gyro_bias``) so tests and estimators can compare against truth.
"""
from __future__ import annotations

import math
from collections import deque


import numpy as np

from quad_common.geodesy import ned_to_geodetic, pressure_from_altitude
from quad_common.imu_lever_arm import lever_arm_force
from quad_common.params import ParamSpec
from quad_common.rotations import wrap_pi

from .random_streams import NormalPool


# sensor records live in quad_common.types (shared by the simulator, estimators and adapters)
from quad_common.types import BaroSample, GpsSample, ImuSample, MagSample, VisionSample  # noqa: E402,F401

SENSOR_NAMES = ("imu", "vision", "gps", "baro", "mag")


def _mag_field_default():
    F, inc, dec = 48e-6, math.radians(64.0), math.radians(3.0)
    return [F * math.cos(inc) * math.cos(dec), F * math.cos(inc) * math.sin(dec), F * math.sin(inc)]


_GYRO_Q = 2.0 * math.radians(400.0) / 65536.0      # 16 bit over +-400 deg/s
_ACC_Q = 2.0 * 8.0 * 9.81 / 65536.0                # 16 bit over +-8 g

SENSOR_PARAMS = [
    # ---- IMU
    ParamSpec("imu_enabled", True, "simulate the IMU (gyro + accelerometer)"),
    ParamSpec("imu_rate_hz", 1000.0, "IMU output rate (Hz), <= 1/dt; 1 kHz like the control loop [A]", 1.0, 1000.0),
    ParamSpec("imu_position", [0.0, 0.0, 0.0], "IMU location relative to R, body FRD (m) (lever arm) [A]", -0.5, 0.5),
    ParamSpec("imu_misalignment_std", 0.002, "std of the small-angle sensor-axis misalignment, per axis (rad) [A]", 0.0, 0.1),
    ParamSpec("gyro_noise_std", 0.003, "gyro white noise std per sample (rad/s) [A]", 0.0, 1.0),
    ParamSpec("gyro_bias_std", 0.00194, "std of the constant gyro bias (rad/s); 400 deg/h drift [T] (§6.1.4)", 0.0, 0.5),
    ParamSpec("gyro_bias_walk", 1e-4, "gyro bias random walk (rad/s/sqrt(s)) [A]", 0.0, 0.1),
    ParamSpec("gyro_scale_std", 0.002, "std of the gyro scale-factor error (fraction) [A]", 0.0, 0.2),
    ParamSpec("gyro_quant", _GYRO_Q, "gyro quantisation step (rad/s, 0 = off); 16 bit over +-400 deg/s [A]", 0.0, 0.1),
    ParamSpec("gyro_bandwidth_hz", 0.0, "gyro first-order bandwidth (Hz, 0 = unlimited) [A]", 0.0, 500.0),
    ParamSpec("accel_noise_std", 0.05, "accelerometer white noise std per sample at rest (m/s^2) [A]", 0.0, 10.0),
    ParamSpec("accel_vibration_std", 0.8,
              "extra accel noise std at full rotor speed, scaled by mean(n^2) (m/s^2); ~0.3 in hover (Table 8.2 w_a) [A]",
              0.0, 20.0),
    ParamSpec("accel_bias_std", 0.05, "std of the constant accelerometer bias (m/s^2) [A]", 0.0, 5.0),
    ParamSpec("accel_bias_walk", 0.002, "accelerometer bias random walk (m/s^2/sqrt(s)) [A]", 0.0, 1.0),
    ParamSpec("accel_scale_std", 0.003, "std of the accelerometer scale-factor error (fraction) [A]", 0.0, 0.2),
    ParamSpec("accel_quant", _ACC_Q, "accelerometer quantisation step (m/s^2, 0 = off); 16 bit over +-8 g [A]", 0.0, 1.0),
    ParamSpec("accel_range", 8.0 * 9.81, "accelerometer saturation (m/s^2) [A]", 1.0, 2000.0),
    ParamSpec("accel_bandwidth_hz", 0.0, "accelerometer first-order bandwidth (Hz, 0 = unlimited) [A]", 0.0, 500.0),
    # ---- vision (Table 8.1)
    ParamSpec("vision_profile", "vicon", "optical tracking system: VICON, webcam or none (Table 8.1)",
              choices=("vicon", "webcam", "none")),
    ParamSpec("vision_stamp", "capture", "time a vision fix is stamped with: 'capture' (when the camera system "
              "captured it, e.g. a VICON timecode) or 'arrival' (when it was delivered, capture + latency, as a driver "
              "that stamps at reception does: the flight stack then has to know or estimate the delay, thesis §8.1.1)",
              choices=("capture", "arrival")),
    ParamSpec("vision_volume_center", [0.0, 0.0], "north/east centre of the capture volume on the ground (m) [A]",
              -1000.0, 1000.0),
    ParamSpec("vicon_rate_hz", 100.0, "VICON update rate (Hz) [T] Table 8.1", 1.0, 1000.0),
    ParamSpec("vicon_latency_s", 0.04, "VICON latency (s) [T] Table 8.1", 0.0, 1.0),
    ParamSpec("vicon_pos_noise_m", 0.001, "VICON position noise std per axis (m); 'millimeter' [T]", 0.0, 1.0),
    ParamSpec("vicon_yaw_noise_rad", 0.002, "VICON heading noise std (rad) [A]", 0.0, 1.0),
    ParamSpec("vicon_volume", [3.0, 7.0, 2.0], "VICON capture volume x-y-z (m), z from the ground up [T] Table 8.1",
              0.01, 1000.0),
    ParamSpec("webcam_rate_hz", 25.0, "webcam update rate (Hz) [T] Table 8.1", 1.0, 1000.0),
    ParamSpec("webcam_latency_s", 0.1, "webcam latency (s), ~60 ms of it image processing [T] Table 8.1", 0.0, 1.0),
    ParamSpec("webcam_pos_noise_m", 0.05, "webcam position noise std per axis (m); accuracy 5-10 cm [T]", 0.0, 2.0),
    ParamSpec("webcam_yaw_noise_rad", 0.03, "webcam heading noise std (rad) [A]", 0.0, 1.0),
    ParamSpec("webcam_volume", [1.0, 2.0, 1.5], "webcam capture volume x-y-z (m), z from the ground up [T] Table 8.1",
              0.01, 1000.0),
    ParamSpec("webcam_max_speed", 2.0, "speed above which the webcam edges blur (m/s) [T] §8.1", 0.1, 50.0),
    ParamSpec("webcam_blur_noise_gain", 1.0, "noise multiplier increase per m/s above webcam_max_speed [A]", 0.0, 100.0),
    ParamSpec("webcam_blur_drop_per_mps", 0.5, "detection-loss probability per m/s above webcam_max_speed [A]", 0.0, 100.0),
    # ---- GPS (§8.2)
    ParamSpec("gps_enabled", False, "simulate GPS (outdoor system, §8.2)"),
    ParamSpec("gps_rate_hz", 5.0, "GPS rate (Hz) [T] §8.2", 0.1, 50.0),
    ParamSpec("gps_latency_s", 0.1, "GPS latency t_delivery - t_capture (s) [A]", 0.0, 2.0),
    ParamSpec("gps_origin_lat", 48.2656, "latitude of the world-frame origin (deg) (Garching) [A]", -89.0, 89.0),
    ParamSpec("gps_origin_lon", 11.6708, "longitude of the world-frame origin (deg) [A]", -180.0, 180.0),
    ParamSpec("gps_origin_alt", 480.0, "altitude of the world-frame origin (m); also the baro reference [A]",
              -400.0, 9000.0),
    ParamSpec("gps_h_sigma", 2.0, "std of the slowly varying horizontal error per axis (m); 3-5 m accuracy [T]",
              0.0, 100.0),
    ParamSpec("gps_v_sigma", 4.0, "std of the slowly varying vertical error (m); altitude worse [T]", 0.0, 100.0),
    ParamSpec("gps_tau", 30.0, "correlation time of the GPS position error (Gauss-Markov) (s) [A]", 0.1, 10000.0),
    ParamSpec("gps_white_h", 0.3, "white horizontal position noise per axis (m) [A]", 0.0, 50.0),
    ParamSpec("gps_white_v", 0.6, "white vertical position noise (m) [A]", 0.0, 50.0),
    ParamSpec("gps_vel_noise", 0.1, "GPS velocity noise std per axis (m/s) [A]", 0.0, 10.0),
    ParamSpec("gps_reacquire_jump", True,
              "re-draw the correlated error after a dropout (re-acquisition jump, thesis §4.1, Tables 8.1-8.2) [A]"),
    # ---- barometer
    ParamSpec("baro_enabled", True, "simulate the static-pressure sensor"),
    ParamSpec("baro_rate_hz", 50.0, "barometer rate (Hz) [A]", 1.0, 1000.0),
    ParamSpec("baro_noise_pa", 1.0, "pressure white noise std (Pa), ~8 cm [A]", 0.0, 100.0),
    ParamSpec("baro_bias_std_pa", 10.0, "std of the constant pressure bias (Pa), ~0.8 m [A]", 0.0, 1000.0),
    ParamSpec("baro_bias_walk_pa", 0.1, "pressure bias random walk (Pa/sqrt(s)) [A]", 0.0, 100.0),
    ParamSpec("baro_quant_pa", 0.0, "pressure quantisation step (Pa, 0 = off) [A]", 0.0, 100.0),
    # ---- magnetometer
    ParamSpec("mag_enabled", True, "simulate the 3-axis magnetometer"),
    ParamSpec("mag_rate_hz", 50.0, "magnetometer rate (Hz) [A]", 1.0, 1000.0),
    ParamSpec("mag_field_ned", _mag_field_default(),
              "Earth field in NED (T); default 48 uT, inclination 64 deg, declination 3 deg (Munich) [A]", -1e-4, 1e-4),
    ParamSpec("mag_noise_t", 2e-7, "magnetometer white noise std per axis (T) [A]", 0.0, 1e-5),
    ParamSpec("mag_bias_std_t", 1e-6, "std of the residual hard-iron bias per axis (T) [A]", 0.0, 1e-4),
    ParamSpec("mag_scale_std", 0.01, "std of the scale-factor (soft-iron) error per axis (fraction) [A]", 0.0, 0.3),
]


# ---------------------------------------------------------------------------- helpers
def _axes_matrix(rng, scale_std: float, mis_std: float) -> tuple:
    """diag(1 + s) (I - [d x]): scale-factor and small-angle misalignment, as 9 floats (row major)."""
    s = rng.standard_normal(3) * scale_std
    d = rng.standard_normal(3) * mis_std
    M = np.diag(1.0 + s) @ np.array([[1.0, d[2], -d[1]], [-d[2], 1.0, d[0]], [d[1], -d[0], 1.0]])
    return tuple(float(x) for x in M.ravel())



#: a quantisation step below this is no quantisation: a reading divided by it would overflow the integer
#: rounding (OverflowError), and a sensor resolves nothing that fine
_QUANT_MIN = 1e-12


def _quant_step(q) -> float:
    """The quantisation step in use: the parameter, or 0 (off) below :data:`_QUANT_MIN`."""
    q = float(q)
    return q if q >= _QUANT_MIN else 0.0

class _Periodic:
    """Sampling clock + dropout window shared by the sensor models."""

    def __init__(self, rate_hz: float, t0: float):
        self.period = 1.0 / float(rate_hz)
        self.next_t = t0 + self.period
        self.dropout_until = -math.inf

    def due(self, t: float) -> bool:
        if t < self.next_t - 1e-9:
            return False
        self.next_t += self.period
        if self.next_t <= t:
            self.next_t = t + self.period
        return True


# ---------------------------------------------------------------------------- IMU
class ImuModel(_Periodic):
    """Gyro + accelerometer at the IMU location (thesis §4.1, §4.2.1, Table 8.2)."""

    def __init__(self, cfg: dict, gyro_range_rad: float, init_rng, rng, t0: float, dt: float):
        super().__init__(cfg["imu_rate_hz"], t0)
        self.dt = dt
        self.gyro_bias = [float(x) for x in init_rng.standard_normal(3) * cfg["gyro_bias_std"]]
        self.accel_bias = [float(x) for x in init_rng.standard_normal(3) * cfg["accel_bias_std"]]
        self.gyro_axes = _axes_matrix(init_rng, cfg["gyro_scale_std"], cfg["imu_misalignment_std"])
        self.accel_axes = _axes_matrix(init_rng, cfg["accel_scale_std"], cfg["imu_misalignment_std"])
        self.g_noise = float(cfg["gyro_noise_std"])
        self.a_noise = float(cfg["accel_noise_std"])
        self.a_vib = float(cfg["accel_vibration_std"])
        self.g_walk = float(cfg["gyro_bias_walk"]) * math.sqrt(self.period)
        self.a_walk = float(cfg["accel_bias_walk"]) * math.sqrt(self.period)
        self.g_q = _quant_step(cfg["gyro_quant"])
        self.a_q = _quant_step(cfg["accel_quant"])
        self.g_range = float(gyro_range_rad)
        self.a_range = float(cfg["accel_range"])
        self.lever = [float(x) for x in cfg["imu_position"]]
        self.has_lever = any(self.lever)
        bwg, bwa = float(cfg["gyro_bandwidth_hz"]), float(cfg["accel_bandwidth_hz"])
        self.g_lp = 1.0 - math.exp(-2.0 * math.pi * bwg * dt) if bwg > 0.0 else 1.0
        self.a_lp = 1.0 - math.exp(-2.0 * math.pi * bwa * dt) if bwa > 0.0 else 1.0
        self.filtered = self.g_lp < 1.0 or self.a_lp < 1.0
        self._yg = None
        self._ya = None
        self._pool = NormalPool(rng, 12, block=1024)

    def step(self, t, p, q, r, fx, fy, fz, pd, qd, rd, nsq_mean):
        """Called every physics step with the true rates, the true specific force at R and dw/dt.

        Returns an :class:`ImuSample` when one is due (and not in a dropout), else None.
        """
        if self.has_lever:
            # f_imu = f_R + dw/dt x l + w x (w x l)
            cx, cy, cz = lever_arm_force((pd, qd, rd), (p, q, r), self.lever)
            fx += cx; fy += cy; fz += cz
        if self.filtered:
            yg = self._yg
            ya = self._ya
            if yg is None:
                self._yg = yg = [p, q, r]
                self._ya = ya = [fx, fy, fz]
            kg = self.g_lp
            ka = self.a_lp
            yg[0] += kg * (p - yg[0]); yg[1] += kg * (q - yg[1]); yg[2] += kg * (r - yg[2])
            ya[0] += ka * (fx - ya[0]); ya[1] += ka * (fy - ya[1]); ya[2] += ka * (fz - ya[2])
            p, q, r = yg
            fx, fy, fz = ya
        if t < self.next_t - 1e-9:
            return None
        self.next_t += self.period
        if self.next_t <= t:
            self.next_t = t + self.period
        z0, z1, z2, z3, z4, z5, z6, z7, z8, z9, z10, z11 = self._pool.take()
        bg = self.gyro_bias
        ba = self.accel_bias
        gw = self.g_walk
        aw = self.a_walk
        if gw > 0.0:
            bg[0] += gw * z6; bg[1] += gw * z7; bg[2] += gw * z8
        if aw > 0.0:
            ba[0] += aw * z9; ba[1] += aw * z10; ba[2] += aw * z11
        if t < self.dropout_until:
            return None
        g00, g01, g02, g10, g11, g12, g20, g21, g22 = self.gyro_axes
        sg = self.g_noise
        gx = g00 * p + g01 * q + g02 * r + bg[0] + sg * z0
        gy = g10 * p + g11 * q + g12 * r + bg[1] + sg * z1
        gz = g20 * p + g21 * q + g22 * r + bg[2] + sg * z2
        a00, a01, a02, a10, a11, a12, a20, a21, a22 = self.accel_axes
        sa = self.a_noise
        if self.a_vib > 0.0:
            sv = self.a_vib * nsq_mean
            sa = math.sqrt(sa * sa + sv * sv)
        ax = a00 * fx + a01 * fy + a02 * fz + ba[0] + sa * z3
        ay = a10 * fx + a11 * fy + a12 * fz + ba[1] + sa * z4
        az = a20 * fx + a21 * fy + a22 * fz + ba[2] + sa * z5
        R = self.g_range
        gx = R if gx > R else -R if gx < -R else gx
        gy = R if gy > R else -R if gy < -R else gy
        gz = R if gz > R else -R if gz < -R else gz
        R = self.a_range
        ax = R if ax > R else -R if ax < -R else ax
        ay = R if ay > R else -R if ay < -R else ay
        az = R if az > R else -R if az < -R else az
        qg = self.g_q
        if qg > 0.0:
            floor = math.floor
            gx = floor(gx / qg + 0.5) * qg; gy = floor(gy / qg + 0.5) * qg; gz = floor(gz / qg + 0.5) * qg
        qa = self.a_q
        if qa > 0.0:
            floor = math.floor
            ax = floor(ax / qa + 0.5) * qa; ay = floor(ay / qa + 0.5) * qa; az = floor(az / qa + 0.5) * qa
        return ImuSample(t, np.array((gx, gy, gz)), np.array((ax, ay, az)))


# ---------------------------------------------------------------------------- vision
VISION_PROFILES = ("vicon", "webcam")


class VisionModel(_Periodic):
    """Optical tracking of the reference point position and heading, delayed (Table 8.1, §8.1.1).

    A sample is captured at t_capture (only inside the capture volume, only outside a dropout;
    the webcam loses detections and gets noisier above ``webcam_max_speed``) and appears in the
    simulator's measurements at t_delivery = t_capture + latency. The sample's stamp (``t_capture`` of the
    record, the message stamp) is the capture time, or with ``vision_stamp: arrival`` the delivery time.
    """

    def __init__(self, cfg: dict, profile: str, rng, t0: float):
        pre = profile + "_"
        super().__init__(cfg[pre + "rate_hz"], t0)
        self.profile = profile
        self.latency = float(cfg[pre + "latency_s"])
        self.stamp_arrival = cfg.get("vision_stamp", "capture") == "arrival"
        self.pos_noise = float(cfg[pre + "pos_noise_m"])
        self.yaw_noise = float(cfg[pre + "yaw_noise_rad"])
        vx, vy, vz = cfg[pre + "volume"]
        cx, cy = cfg["vision_volume_center"]
        self.volume = (cx - 0.5 * vx, cx + 0.5 * vx, cy - 0.5 * vy, cy + 0.5 * vy, -vz)
        if profile == "webcam":
            self.max_speed = float(cfg["webcam_max_speed"])
            self.blur_gain = float(cfg["webcam_blur_noise_gain"])
            self.blur_drop = float(cfg["webcam_blur_drop_per_mps"])
        else:
            self.max_speed = math.inf
            self.blur_gain = self.blur_drop = 0.0
        self.rng = rng
        self.pending: deque = deque()
        self.captured = 0
        self.lost = 0

    @property
    def stamp_delay(self) -> float:
        """The true delay of a fix behind its stamp (s): the latency when stamped at arrival, else 0."""
        return self.latency if self.stamp_arrival else 0.0

    def inside(self, x: float, y: float, z: float) -> bool:
        x0, x1, y0, y1, zt = self.volume
        return x0 <= x <= x1 and y0 <= y <= y1 and zt <= z <= 0.01

    def capture(self, t: float, x: float, y: float, z: float, yaw: float, speed: float) -> None:
        if t < self.dropout_until or not self.inside(x, y, z):
            self.lost += 1
            return
        scale = 1.0
        if speed > self.max_speed:
            over = speed - self.max_speed
            if self.rng.random() < self.blur_drop * over:
                self.lost += 1
                return
            scale = 1.0 + self.blur_gain * over
        n = self.rng.standard_normal(4)
        sp = self.pos_noise * scale
        r = np.array((x + sp * n[0], y + sp * n[1], z + sp * n[2]))
        psi = wrap_pi(yaw + self.yaw_noise * scale * float(n[3]))
        self.captured += 1
        t_del = t + self.latency
        self.pending.append(VisionSample(t_del if self.stamp_arrival else t, t_del, r, psi))


# ---------------------------------------------------------------------------- GPS
class GpsModel(_Periodic):
    """GPS fix: 5 Hz, metre-level correlated error (Gauss-Markov) + white noise, delayed (§8.2)."""

    def __init__(self, cfg: dict, rng, t0: float):
        super().__init__(cfg["gps_rate_hz"], t0)
        self.rng = rng
        self.latency = float(cfg["gps_latency_s"])
        self.origin = (float(cfg["gps_origin_lat"]), float(cfg["gps_origin_lon"]), float(cfg["gps_origin_alt"]))
        self.sig = (float(cfg["gps_h_sigma"]), float(cfg["gps_h_sigma"]), float(cfg["gps_v_sigma"]))
        self.white = (float(cfg["gps_white_h"]), float(cfg["gps_white_h"]), float(cfg["gps_white_v"]))
        self.vel_noise = float(cfg["gps_vel_noise"])
        self.a = math.exp(-self.period / float(cfg["gps_tau"]))
        self.jump = bool(cfg["gps_reacquire_jump"])
        self.h_acc = math.sqrt(2.0 * (self.sig[0] ** 2 + self.white[0] ** 2))
        self.v_acc = math.sqrt(self.sig[2] ** 2 + self.white[2] ** 2)
        self.err = [float(s * z) for s, z in zip(self.sig, rng.standard_normal(3))]
        self.pending: deque = deque()
        self._out = False

    def capture(self, t: float, x: float, y: float, z: float, vn: float, ve: float, vd: float) -> None:
        n = self.rng.standard_normal(9)
        if t < self.dropout_until:
            self._out = True
            return
        if self._out:
            self._out = False
            if self.jump:  # re-acquisition: a new error realisation
                self.err = [float(s * zz) for s, zz in zip(self.sig, n[6:9])]
        a = self.a
        b = math.sqrt(max(0.0, 1.0 - a * a))
        e = self.err
        for i in range(3):
            e[i] = a * e[i] + b * self.sig[i] * float(n[i])
        w = self.white
        pn = x + e[0] + w[0] * float(n[3])
        pe = y + e[1] + w[1] * float(n[4])
        pd = z + e[2] + w[2] * float(n[5])
        lat, lon, alt = ned_to_geodetic(pn, pe, pd, self.origin)
        sv = self.vel_noise
        nv = self.rng.standard_normal(3)
        v = np.array((vn + sv * nv[0], ve + sv * nv[1], vd + sv * nv[2]))
        self.pending.append(GpsSample(t, t + self.latency, lat, lon, alt, v, self.h_acc, self.v_acc))


# ---------------------------------------------------------------------------- baro / mag
class BaroModel(_Periodic):
    """Static pressure from the ISA altitude (origin altitude - z) + bias + random walk + noise."""

    def __init__(self, cfg: dict, init_rng, rng, t0: float):
        super().__init__(cfg["baro_rate_hz"], t0)
        self.alt0 = float(cfg["gps_origin_alt"])
        self.bias = float(init_rng.standard_normal() * cfg["baro_bias_std_pa"])
        self.noise = float(cfg["baro_noise_pa"])
        self.walk = float(cfg["baro_bias_walk_pa"]) * math.sqrt(self.period)
        self.quant = _quant_step(cfg["baro_quant_pa"])
        self._pool = NormalPool(rng, 2, block=256)

    def sample(self, t: float, z: float):
        z0, z1 = self._pool.take()
        self.bias += self.walk * z1
        if t < self.dropout_until:
            return None
        pa = pressure_from_altitude(self.alt0 - z) + self.bias + self.noise * z0
        if self.quant > 0.0:
            pa = math.floor(pa / self.quant + 0.5) * self.quant
        return BaroSample(t, pa)


class MagModel(_Periodic):
    """Body-frame Earth field: scale/soft-iron and misalignment, hard-iron bias, noise."""

    def __init__(self, cfg: dict, init_rng, rng, t0: float):
        super().__init__(cfg["mag_rate_hz"], t0)
        self.field_ned = tuple(float(x) for x in cfg["mag_field_ned"])
        self.bias = [float(x) for x in init_rng.standard_normal(3) * cfg["mag_bias_std_t"]]
        self.axes = _axes_matrix(init_rng, cfg["mag_scale_std"], cfg["imu_misalignment_std"])
        self.noise = float(cfg["mag_noise_t"])
        self._pool = NormalPool(rng, 3, block=256)

    def sample(self, t: float, m):
        """m: M_WB as 9 floats (row major)."""
        z0, z1, z2 = self._pool.take()
        if t < self.dropout_until:
            return None
        bn, be, bd = self.field_ned
        # M_BW b_ned
        hx = m[0] * bn + m[3] * be + m[6] * bd
        hy = m[1] * bn + m[4] * be + m[7] * bd
        hz = m[2] * bn + m[5] * be + m[8] * bd
        a = self.axes
        b = self.bias
        s = self.noise
        return MagSample(t, np.array((a[0] * hx + a[1] * hy + a[2] * hz + b[0] + s * z0,
                                      a[3] * hx + a[4] * hy + a[5] * hz + b[1] + s * z1,
                                      a[6] * hx + a[7] * hy + a[8] * hz + b[2] + s * z2)))
