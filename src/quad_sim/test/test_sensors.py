"""Sensor models: noise statistics, rates, delays, capture volumes, dropouts, determinism."""
import math

import numpy as np
import pytest

from quad_common.geodesy import altitude_from_pressure, geodetic_to_ned, pressure_from_altitude
from quad_common.rotations import dcm_from_quat
from quad_common.vehicle import VehicleParams
from quad_sim.random_streams import make_rng
from quad_sim.sensors import (BaroSample, GpsModel, GpsSample, ImuSample, MagSample, VisionSample, SENSOR_PARAMS)
from quad_sim.simulator import SIM_PARAMS, Simulator
from quad_common.params import validate

G = 9.81
ALL_OFF = {"imu_enabled": False, "vision_profile": "none", "gps_enabled": False, "baro_enabled": False,
           "mag_enabled": False}
IDEAL_IMU = {"gyro_bias_walk": 0.0, "accel_bias_walk": 0.0, "gyro_quant": 0.0, "accel_quant": 0.0,
             "accel_vibration_std": 0.0}


def sim_with(vp=None, seed=0, **kw):
    p = dict(ALL_OFF)
    p.update(kw)
    return Simulator(vp or VehicleParams(), p, seed=seed)


def collect(sim, n_cmd, steps, kind):
    out = []
    for _ in range(steps):
        sim.step(n_cmd)
        out.extend(m for m in sim.measurements if isinstance(m, kind))
    return out


def hover(sim, r=(0.0, 0.0, -1.0), **kw):
    sim.reset(r=r, landed=False, **kw)
    return sim.hover_rotor_speeds()


# ---------------------------------------------------------------------------- IMU
def test_imu_noise_bias_statistics():
    sim = sim_with(imu_enabled=True, ground_enabled=False, **IDEAL_IMU)
    n = hover(sim)
    imu = collect(sim, n, 4000, ImuSample)
    assert len(imu) == 4000 and imu[0].t == pytest.approx(0.001) and imu[-1].t == pytest.approx(4.0)
    g = np.array([s.gyro for s in imu])
    a = np.array([s.accel for s in imu])
    cfg = validate(SENSOR_PARAMS, {}, allow_unknown=True)
    N = len(imu)
    assert np.allclose(g.std(axis=0), cfg["gyro_noise_std"], rtol=0.08)
    assert np.allclose(a.std(axis=0), cfg["accel_noise_std"], rtol=0.08)
    # the mean is the drawn constant bias (truth rates are zero), known to the test via sim.imu
    bg = np.array(sim.imu.gyro_bias)
    assert np.all(np.abs(g.mean(axis=0) - bg) < 5 * cfg["gyro_noise_std"] / math.sqrt(N))
    assert np.linalg.norm(bg) > 1e-4  # a bias was really drawn (400 deg/h class)
    Sa = np.array(sim.imu.accel_axes).reshape(3, 3)
    a_exp = Sa @ np.array([0.0, 0.0, -G]) + np.array(sim.imu.accel_bias)
    assert np.all(np.abs(a.mean(axis=0) - a_exp) < 5 * cfg["accel_noise_std"] / math.sqrt(N))
    assert abs(a.mean(axis=0)[2] + G) > 1e-3  # scale error / bias visible


def test_imu_vibration_noise_grows_with_rotor_speed():
    sim = sim_with(imu_enabled=True, ground_enabled=False, **dict(IDEAL_IMU, accel_vibration_std=0.8))
    n = hover(sim)
    a = np.array([s.accel for s in collect(sim, n, 3000, ImuSample)])
    nsq = float(np.mean(n ** 2))
    expected = math.sqrt(0.05 ** 2 + (0.8 * nsq) ** 2)
    assert np.allclose(a.std(axis=0), expected, rtol=0.1)
    assert 0.2 < expected < 0.4  # ~ Table 8.2's w_a = 0.3 in hover


def test_gyro_saturation_quantisation_and_rate():
    vp = VehicleParams(gyro_range_dps=400.0)
    ideal = dict(imu_enabled=True, ground_enabled=False, drag_enabled=False, imu_rate_hz=250.0, gyro_noise_std=0.0,
                 gyro_bias_std=0.0, gyro_bias_walk=0.0, gyro_scale_std=0.0, imu_misalignment_std=0.0)
    rng = math.radians(400.0)
    q = 2.0 * rng / 65536.0
    sim = sim_with(vp, **ideal)
    sim.reset(r=(0, 0, -10), landed=False, omega=(10.0, 0.0, 0.0), n=[0, 0, 0, 0])  # steady principal-axis spin
    imu = collect(sim, [0, 0, 0, 0], 100, ImuSample)
    assert len(imu) == 25 and np.allclose(np.diff([s.t for s in imu]), 0.004)
    for s in imu:
        assert s.gyro[0] == pytest.approx(math.floor(rng / q + 0.5) * q)  # clipped at +400 deg/s
    sim.reset(r=(0, 0, -10), landed=False, omega=(0.0, 0.0, -3.0), n=[0, 0, 0, 0])
    for s in collect(sim, [0, 0, 0, 0], 100, ImuSample):
        assert s.gyro[2] == pytest.approx(-3.0, abs=0.5 * q + 1e-12)  # unsaturated, quantised
        k = s.gyro / q
        assert np.allclose(k, np.round(k), atol=1e-6)  # on the quantisation grid
        assert s.gyro[2] != -3.0


def test_accelerometer_lever_arm_centripetal():
    sim = sim_with(imu_enabled=True, ground_enabled=False, drag_enabled=False, imu_position=[0.1, 0.0, 0.0],
                   accel_noise_std=0.0, accel_bias_std=0.0, accel_scale_std=0.0, imu_misalignment_std=0.0,
                   accel_quant=0.0, accel_vibration_std=0.0, accel_bias_walk=0.0)
    sim.reset(r=(0, 0, -100), landed=False, omega=(0.0, 0.0, 3.0), n=[0, 0, 0, 0])
    s = collect(sim, [0, 0, 0, 0], 5, ImuSample)[-1]
    assert s.accel[0] == pytest.approx(-9.0 * 0.1, rel=1e-6)  # -w^2 x in free fall
    assert abs(s.accel[1]) < 1e-9 and abs(s.accel[2]) < 1e-9


def test_gyro_bias_random_walk_increments():
    sim = sim_with(imu_enabled=True, ground_enabled=False, gyro_noise_std=0.0, gyro_quant=0.0,
                   gyro_bias_walk=0.01)
    n = hover(sim)
    g = np.array([s.gyro for s in collect(sim, n, 3000, ImuSample)])
    d = np.diff(g, axis=0)
    assert np.allclose(d.std(axis=0), 0.01 * math.sqrt(0.001), rtol=0.1)


# ---------------------------------------------------------------------------- vision
def test_vicon_rate_latency_noise_and_delay():
    sim = sim_with(vision_profile="vicon", ground_enabled=False, drag_enabled=False)
    sim.reset(r=(0.5, -1.0, -1.9), landed=False, n=[0, 0, 0, 0])  # free fall through the volume
    truth = {}
    vis = []
    for _ in range(500):
        sim.step([0, 0, 0, 0])
        truth[round(sim.t, 6)] = sim.state.r.copy()
        vis.extend(m for m in sim.measurements if isinstance(m, VisionSample))
    assert len(vis) == 46  # captures at 0.01..0.46 delivered by 0.5 (40 ms latency)
    assert np.allclose(np.diff([v.t_capture for v in vis]), 0.01)
    for v in vis:
        assert v.t_delivery - v.t_capture == pytest.approx(0.04)
        assert v.t_delivery <= sim.t
    err = np.array([v.r - truth[round(v.t_capture, 6)] for v in vis])
    assert np.all(np.abs(err) < 0.006) and 0.0006 < err.std() < 0.0014  # mm noise around the capture-time truth
    # and clearly not the delivery-time truth (the vehicle falls ~0.1-0.4 m in 40 ms later on)
    late = np.array([v.r - truth[round(v.t_delivery, 6)] for v in vis[20:]])
    assert np.all(np.abs(late[:, 2]) > 0.005)
    assert all(abs(v.yaw) < 0.01 for v in vis)


def test_vision_only_inside_capture_volume():
    sim = sim_with(vision_profile="vicon")
    sim.reset(r=(1.4, 3.4, 0.0), landed=True)  # inside 3 x 7 m
    assert len(collect(sim, [0] * 4, 200, VisionSample)) > 10
    sim.reset(r=(1.6, 0.0, 0.0), landed=True)  # outside in x
    assert collect(sim, [0] * 4, 200, VisionSample) == []
    sim = sim_with(vision_profile="webcam")
    sim.reset(r=(0.0, 1.1, 0.0), landed=True)  # webcam is only 1 x 2 m
    assert collect(sim, [0] * 4, 500, VisionSample) == []
    sim = sim_with(vision_profile="vicon", ground_enabled=False)
    sim.reset(r=(0.0, 0.0, -2.5), landed=False)  # above the 2 m ceiling
    assert collect(sim, sim.hover_rotor_speeds(), 200, VisionSample) == []


def test_webcam_rate_latency_noise():
    sim = sim_with(vision_profile="webcam")
    sim.reset(r=(0.1, 0.2, 0.0), landed=True, yaw=0.3)
    vis = collect(sim, [0] * 4, 20000, VisionSample)
    assert len(vis) == 20 * 25 - 3  # 25 Hz, the last 100 ms still in flight
    assert all(v.t_delivery - v.t_capture == pytest.approx(0.1) for v in vis)
    r = np.array([v.r for v in vis])
    assert np.allclose(r.std(axis=0), 0.05, rtol=0.15)
    assert np.allclose(r.mean(axis=0), sim.state.r, atol=0.015)
    yaw = np.array([v.yaw for v in vis])
    assert yaw.mean() == pytest.approx(0.3, abs=0.01) and yaw.std() == pytest.approx(0.03, rel=0.15)


def test_webcam_degrades_above_2_mps():
    big = [100.0, 100.0, 100.0]
    sim = sim_with(vision_profile="webcam", webcam_volume=big, ground_enabled=False, drag_enabled=False)
    sim.reset(r=(0, -40.0, -1.0), landed=False, v=(0.0, 3.0, 0.0))
    n = sim.hover_rotor_speeds()
    truth = {}
    vis = []
    for _ in range(10000):
        sim.step(n)
        truth[round(sim.t, 6)] = sim.state.r.copy()
        vis.extend(m for m in sim.measurements if isinstance(m, VisionSample))
    captures = 10000 // 40
    frac = len(vis) / captures
    assert 0.35 < frac < 0.65  # 50 % detection loss at 1 m/s above the limit
    err = np.array([v.r - truth[round(v.t_capture, 6)] for v in vis])
    assert err.std() == pytest.approx(0.1, rel=0.2)  # noise doubled
    slow = sim_with(vision_profile="webcam", webcam_volume=big, ground_enabled=False, drag_enabled=False)
    slow.reset(r=(0, -40.0, -1.0), landed=False, v=(0.0, 1.5, 0.0))
    assert len(collect(slow, n, 2000, VisionSample)) == 2000 // 40 - 3  # every capture delivered


def test_vision_none():
    sim = sim_with(vision_profile="none")
    assert sim.vision is None and collect(sim, [0] * 4, 100, VisionSample) == []


# ---------------------------------------------------------------------------- GPS
def test_gps_error_statistics_model_level():
    cfg = validate(SIM_PARAMS, {"gps_tau": 1.0})
    gps = GpsModel(cfg, make_rng(3, 3), 0.0)
    origin = (cfg["gps_origin_lat"], cfg["gps_origin_lon"], cfg["gps_origin_alt"])
    e = []
    for k in range(20000):
        gps.capture(0.2 * k, 10.0, -20.0, -30.0, 1.0, 2.0, 3.0)
        s = gps.pending.popleft()
        e.append(np.array(geodetic_to_ned(s.lat_deg, s.lon_deg, s.alt_m, origin)) - [10.0, -20.0, -30.0])
    e = np.array(e)
    sh = math.hypot(cfg["gps_h_sigma"], cfg["gps_white_h"])
    sv = math.hypot(cfg["gps_v_sigma"], cfg["gps_white_v"])
    assert np.allclose(e.std(axis=0), [sh, sh, sv], rtol=0.1)
    assert e.std(axis=0)[2] > 1.5 * e.std(axis=0)[0]  # altitude worse
    horiz = np.sqrt((e[:, :2] ** 2).sum(axis=1))
    assert 2.0 < np.percentile(horiz, 50) and np.percentile(horiz, 95) < 6.0  # "3-5 m"
    assert s.h_acc_m == pytest.approx(math.sqrt(2) * sh) and s.v_acc_m == pytest.approx(sv)
    # correlated error: consecutive fixes (0.2 s apart, tau 1 s) are strongly correlated
    c = np.corrcoef(e[:-1, 0], e[1:, 0])[0, 1]
    assert 0.7 < c < 0.85


def test_gps_rate_latency_and_velocity():
    sim = sim_with(gps_enabled=True, ground_enabled=False, drag_enabled=False)
    sim.reset(r=(0.0, 0.0, -50.0), landed=False, v=(3.0, -1.0, 0.0))
    n = sim.hover_rotor_speeds()
    fixes = collect(sim, n, 3000, GpsSample)
    assert len(fixes) == 14  # 5 Hz, captures 0.2..2.8 delivered by 3.0 with 0.1 s latency
    assert np.allclose(np.diff([f.t_capture for f in fixes]), 0.2)
    assert all(f.t_delivery - f.t_capture == pytest.approx(0.1) for f in fixes)
    v = np.array([f.v_ned for f in fixes])
    assert np.allclose(v.mean(axis=0), [3.0, -1.0, 0.0], atol=0.1)
    assert all(abs(f.lat_deg - 48.2656) < 1e-3 and abs(f.lon_deg - 11.6708) < 1e-3 for f in fixes)
    assert all(abs(f.alt_m - 530.0) < 25.0 for f in fixes)


def test_gps_dropout_and_reacquisition_jump():
    for jump in (True, False):
        sim = sim_with(gps_enabled=True, gps_reacquire_jump=jump, gps_tau=10000.0)
        sim.reset(landed=True)
        before = collect(sim, [0] * 4, 1000, GpsSample)
        e_before = np.array(sim.gps.err)
        sim.set_dropout("gps", 1.0)
        during = collect(sim, [0] * 4, 1000, GpsSample)
        after = collect(sim, [0] * 4, 1000, GpsSample)
        e_after = np.array(sim.gps.err)
        # only the fix captured just before the dropout arrives during it
        assert all(f.t_capture <= 1.0 + 1e-9 for f in during) and len(during) <= 1
        assert len(before) == 4 and len(after) >= 4
        if jump:
            assert np.linalg.norm(e_after - e_before) > 0.5  # new error realisation on re-acquisition
        else:
            assert np.linalg.norm(e_after - e_before) < 0.2  # slowly drifting error continues


# ---------------------------------------------------------------------------- baro / mag
def test_baro_pressure_altitude():
    sim = sim_with(baro_enabled=True, ground_enabled=False, baro_bias_walk_pa=0.0)
    n = hover(sim, r=(0, 0, -20.0))
    b = collect(sim, n, 2000, BaroSample)
    assert len(b) == 100 and np.allclose(np.diff([s.t for s in b]), 0.02)
    p = np.array([s.pressure_pa for s in b])
    p_true = pressure_from_altitude(480.0 + 20.0)
    assert p.mean() - p_true == pytest.approx(sim.baro.bias, abs=0.5)
    assert p.std() == pytest.approx(1.0, rel=0.2)
    h = altitude_from_pressure(p.mean() - sim.baro.bias) - 480.0
    assert h == pytest.approx(20.0, abs=0.05)


def test_magnetometer_field_and_heading():
    sim = sim_with(mag_enabled=True)
    sim.reset(landed=True, yaw=0.8)
    m = collect(sim, [0] * 4, 2000, MagSample)
    assert len(m) == 100
    B = np.array([s.field_b for s in m]).mean(axis=0)
    f_ned = np.array(SIM_PARAMS[[s.name for s in SIM_PARAMS].index("mag_field_ned")].default)
    assert np.linalg.norm(f_ned) == pytest.approx(48e-6)
    assert math.degrees(math.atan2(f_ned[2], math.hypot(f_ned[0], f_ned[1]))) == pytest.approx(64.0)
    M = dcm_from_quat(sim.state.q)
    b_true = M.T @ f_ned
    assert np.linalg.norm(B - b_true) < 0.05 * 48e-6  # scale, misalignment, hard iron: a few percent
    psi_mag = math.atan2(-B[1], B[0])  # level: heading from the horizontal body field
    assert psi_mag == pytest.approx(0.8 - math.radians(3.0), abs=0.06)  # magnetic heading = yaw - declination
    std = np.array([s.field_b for s in m]).std(axis=0)
    assert np.allclose(std, 2e-7, rtol=0.25)


# ---------------------------------------------------------------------------- dropouts / determinism
def test_dropouts_suppress_samples():
    sim = sim_with(imu_enabled=True, vision_profile="vicon", baro_enabled=True, mag_enabled=True)
    sim.reset(landed=True)
    sim.advance([0] * 4, 0.5)
    sim.set_dropout("vision", 0.3)
    sim.set_dropout("imu", 0.1)
    ms = sim.advance([0] * 4, 1.0)
    imu_t = [m.t for m in ms if isinstance(m, ImuSample)]
    assert min(imu_t) > 0.6 - 1e-9 and len(imu_t) == 900
    vis_t = [m.t_capture for m in ms if isinstance(m, VisionSample)]
    assert not any(0.5 + 1e-9 < t < 0.8 - 1e-9 for t in vis_t)
    assert any(t < 0.5 + 1e-9 for t in vis_t)  # captured before the dropout, delivered during it
    assert any(t > 0.8 for t in vis_t)          # resumes
    sim.set_dropout("all", 0.2)
    ms = sim.advance([0] * 4, 0.2)
    assert not any(isinstance(m, (ImuSample, BaroSample, MagSample)) for m in ms)
    with pytest.raises(ValueError):
        sim.set_dropout("lidar", 1.0)
    with pytest.raises(ValueError):
        sim.set_dropout("imu", float("nan"))


def _run(seed, **kw):
    p = {"gps_enabled": True, "turbulence_sigma": [1.0, 1.0, 0.5]}
    p.update(kw)
    sim = Simulator(VehicleParams(), p, seed=seed)
    sim.reset(r=(0, 0, -1.0), landed=False)
    n = sim.hover_rotor_speeds()
    out = []
    for k in range(1500):
        sim.step(n * (1.0 + 0.01 * math.sin(0.01 * k)))
        for m in sim.measurements:
            if isinstance(m, ImuSample):
                out.append(("imu", m.t, *m.gyro, *m.accel))
            elif isinstance(m, VisionSample):
                out.append(("vis", m.t_capture, *m.r, m.yaw))
            elif isinstance(m, GpsSample):
                out.append(("gps", m.t_capture, m.lat_deg, m.lon_deg, m.alt_m))
            elif isinstance(m, BaroSample):
                out.append(("baro", m.t, m.pressure_pa))
            else:
                out.append(("mag", m.t, *m.field_b))
    return out, np.concatenate([sim.state.r, sim.state.q])


def test_determinism_per_seed():
    a, sa = _run(7)
    b, sb = _run(7)
    c, sc = _run(8)
    assert a == b and np.array_equal(sa, sb)
    assert a != c and not np.array_equal(sa, sc)  # turbulence differs too
    # independent streams: switching GPS off leaves the IMU realisation unchanged
    d, _ = _run(7, gps_enabled=False)
    assert [x for x in a if x[0] == "imu"] == [x for x in d if x[0] == "imu"]
    # reset() restarts the same realisation
    sim = Simulator(VehicleParams(), {}, seed=5)
    s1 = [m.gyro.copy() for m in sim.advance([0] * 4, 0.05) if isinstance(m, ImuSample)]
    sim.reset()
    s2 = [m.gyro.copy() for m in sim.advance([0] * 4, 0.05) if isinstance(m, ImuSample)]
    assert all(np.array_equal(x, y) for x, y in zip(s1, s2)) and len(s1) == 50


def test_measurements_cleared_each_step():
    sim = Simulator(VehicleParams(), {"baro_enabled": False, "mag_enabled": False, "vision_profile": "none"})
    sim.step([0] * 4)
    first = sim.measurements
    assert len(first) == 1 and isinstance(first[0], ImuSample)
    sim.step([0] * 4)
    assert len(sim.measurements) == 1 and sim.measurements[0] is not first[0]
