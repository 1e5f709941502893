"""Wind: Dryden-style turbulence statistics, 1-cosine gusts, mean wind through the drag."""
import math

import numpy as np
import pytest

from quad_common.params import validate
from quad_common.vehicle import VehicleParams
from quad_sim.random_streams import make_rng
from quad_sim.simulator import Simulator
from quad_sim.wind import WIND_PARAMS, WindModel

PLANT_ONLY = {"imu_enabled": False, "vision_profile": "none", "gps_enabled": False, "baro_enabled": False,
              "mag_enabled": False}


def wind_series(seed=1, n=40000, **kw):
    cfg = validate(WIND_PARAMS, dict(kw))
    wm = WindModel(cfg, make_rng(seed, 6))
    T = 1.0 / cfg["turbulence_rate_hz"]
    return np.array([list(wm.update(k * T)) for k in range(1, n + 1)]), T


def test_turbulence_std_and_correlation_time():
    sig = [1.0, 0.8, 0.5]
    L = [5.0, 5.0, 5.0]  # tau = L / V = 1 s
    w, T = wind_series(turbulence_sigma=sig, turbulence_length=L, turbulence_airspeed=5.0,
                       wind_mean=[2.0, -1.0, 0.0])
    assert np.allclose(w.mean(axis=0), [2.0, -1.0, 0.0], atol=0.15)
    assert np.allclose(w.std(axis=0), sig, rtol=0.12)
    # autocorrelations of the Dryden forms (xi = lag / tau): longitudinal exp(-xi),
    # lateral/vertical (1 - xi/2) exp(-xi) (zero crossing at 2 L)
    for ax in range(3):
        x = w[:, ax] - w[:, ax].mean()
        for xi in (0.5, 1.0, 2.0):
            lag = int(round(xi / T))
            rho = np.dot(x[:-lag], x[lag:]) / np.dot(x, x)
            theory = math.exp(-xi) if ax == 0 else (1.0 - 0.5 * xi) * math.exp(-xi)
            assert rho == pytest.approx(theory, abs=0.1), (ax, xi)


def test_turbulence_off_by_default_and_seeded():
    w, _ = wind_series(n=100)
    assert np.all(w == 0.0)
    a, _ = wind_series(seed=3, n=200, turbulence_sigma=[1, 1, 1])
    b, _ = wind_series(seed=3, n=200, turbulence_sigma=[1, 1, 1])
    c, _ = wind_series(seed=4, n=200, turbulence_sigma=[1, 1, 1])
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_one_minus_cosine_gust_in_sim():
    sim = Simulator(VehicleParams(), dict(PLANT_ONLY, ground_enabled=False))
    sim.reset(r=(0, 0, -10), landed=False)
    sim.set_wind(gust=(0.0, 4.0, 0.0), gust_duration_s=1.0)
    n = sim.hover_rotor_speeds()
    peak = None
    fy = []
    for k in range(1500):
        sim.step(n)
        if k == 499:
            peak = sim.wind_ned.copy()
        fy.append(sim.state.f_b[1])
    assert np.allclose(peak, [0.0, 4.0, 0.0], atol=1e-3)
    assert np.allclose(sim.wind_ned, 0.0)
    assert max(fy) > 0.5  # the gust pushes the vehicle east (+y) through the drag
    with pytest.raises(ValueError):
        sim.set_wind(mean=(1.0, float("nan"), 0.0))


def test_turbulence_moves_the_vehicle():
    sim = Simulator(VehicleParams(), dict(PLANT_ONLY, ground_enabled=False, turbulence_sigma=[1.5, 1.5, 0.5]), seed=2)
    sim.reset(r=(0, 0, -10), landed=False)
    n = sim.hover_rotor_speeds()
    sim.advance(n, 2.0)
    assert np.linalg.norm(sim.state.v[:2]) > 0.02


@pytest.mark.parametrize("rate_hz", [1000.0, 100.0])
def test_turbulence_intensity_independent_of_the_sample_rate(rate_hz):
    """The requested sigma at any update rate: the discrete filters' white noise is scaled with the
    sample time (exact discretisation), so 1 kHz gives the same stationary std as 100 Hz."""
    sig = [2.0, 1.5, 1.0]
    L = [0.5, 0.5, 0.5]   # tau = L / V = 0.1 s
    n = int(200.0 * rate_hz)          # 200 s = 2000 correlation times at either rate
    w, T = wind_series(seed=5, n=n, turbulence_sigma=sig, turbulence_length=L, turbulence_airspeed=5.0,
                       turbulence_rate_hz=rate_hz)
    assert T == pytest.approx(1.0 / rate_hz)
    assert np.allclose(w.std(axis=0), sig, rtol=0.05)


def test_turbulence_series_matches_the_simulator():
    """turbulence_series (replayed to other plants) is the simulator's wind model sampled at dt."""
    from quad_sim.wind import turbulence_series
    cfg = {"turbulence_sigma": [1.0, 1.0, 0.5], "wind_mean": [2.0, 0.0, 0.0], "turbulence_rate_hz": 1000.0}
    w = turbulence_series(cfg, 0.001, 500, seed=7)
    assert w.shape == (500, 3)
    wm = WindModel(validate(WIND_PARAMS, cfg), make_rng(7, 6))
    ref = np.array([list(wm.update(k * 0.001)) for k in range(500)])
    assert np.array_equal(w, ref)
