"""Observer gain design (thesis eq. 8.7, Table 8.2; docs/thesis.md D-1)."""
import math

import numpy as np
import pytest

from quad_estimation.observer_gains import (PROFILES, TABLE_8_2, coast_covariance, design_gains, error_covariance,
                                            profile_gains, profile_sampled_gains, sampled_design, sampled_psd)


@pytest.mark.parametrize("profile", ["vicon", "webcam"])
def test_table_8_2_reproduced(profile):
    p = PROFILES[profile]
    K, P = design_gains(p["w_a"], p["w_b"], p["v"])
    for k, kt in zip(K, TABLE_8_2[profile]):
        assert abs(k - kt) / kt <= 0.02
    assert profile_gains(profile) == K
    # P solves the CARE and is positive definite
    assert np.all(np.linalg.eigvalsh(P) > 0.0)


def test_two_state_closed_form():
    # without the bias state: k2 = w_a / v, k1 = sqrt(2 k2) (docs/thesis.md D-1)
    K, _ = design_gains(0.3, 0.01, 0.01, with_bias=False)
    assert K[1] == pytest.approx(30.0, rel=1e-9)
    assert K[0] == pytest.approx(math.sqrt(60.0), rel=1e-9)
    assert K[2] == 0.0


def test_observer_error_dynamics_stable_and_covariances():
    K, _ = design_gains(0.3, 0.01, 0.01)
    # characteristic polynomial s^3 + k1 s^2 + k2 s + k3: Hurwitz
    roots = np.roots([1.0, *K])
    assert np.all(roots.real < 0.0)
    P = error_covariance(K, 0.3, 0.01, 0.001, 0.01)
    assert np.all(np.linalg.eigvalsh(P) > 0.0)
    # coasting grows the position variance monotonically
    prev = P[0, 0]
    for T in (0.1, 0.5, 1.0, 5.0):
        c = coast_covariance(P, T, 0.3, 0.01)
        assert c[0, 0] > prev
        prev = c[0, 0]
    # pure accel noise over 1 s: at least w_a^2 T^3 / 3
    assert coast_covariance(np.zeros((3, 3)), 1.0, 0.3, 0.0)[0, 0] == pytest.approx(0.09 / 3.0, rel=1e-6)


@pytest.mark.parametrize("bad", [(0.0, 0.01, 0.01), (0.3, -1.0, 0.01), (0.3, 0.01, float("nan"))])
def test_invalid_design_values_raise(bad):
    with pytest.raises(ValueError):
        design_gains(*bad)


def test_sampled_design_is_8_7_on_the_sampled_psds():
    """sampled_design = design_gains on w_a = sigma_a sqrt(T_imu), v = sigma_v sqrt(T_vision)."""
    K, P = sampled_design(0.3, 1e-3, 0.01, 0.001, 0.01)
    Kd, Pd = design_gains(0.3 * math.sqrt(1e-3), 0.01, 0.001 * math.sqrt(0.01))
    assert K == pytest.approx(Kd, rel=1e-12)
    np.testing.assert_allclose(P, Pd, rtol=1e-12)
    # two-state closed form (docs/thesis.md D-1) on the sampled PSDs: k2 = w_a / v
    K2, _ = sampled_design(0.3, 1e-3, 0.01, 0.001, 0.01, with_bias=False)
    assert K2[1] == pytest.approx(0.3 * math.sqrt(1e-3) / (0.001 * math.sqrt(0.01)), rel=1e-9)
    with pytest.raises(ValueError):
        sampled_psd(0.3, 0.0, 0.001, 0.01)


def test_profile_sampled_gains():
    # VICON: 1 mm at 100 Hz, w_a = 0.3 m/s^2 per 1 kHz sample, w_b = 0.01 (thesis Tables 8.1/8.2)
    assert profile_sampled_gains("vicon") == pytest.approx((14.79, 109.35, 100.0), rel=2e-3)
    # webcam: 5 cm at 25 Hz -> about the set the estimation bench found by a sweep on a flight (k1 = k2 = 2)
    K = profile_sampled_gains("webcam")
    assert K == pytest.approx((2.13, 2.27, 1.0), rel=5e-3)
    assert PROFILES["vicon"]["default_gains"] == "sampled" and PROFILES["webcam"]["default_gains"] == "table"


def test_sampled_gains_beat_table_8_2_on_the_sampled_noise():
    """Under the sampled white noises the sampled design (Kalman, 8.7) has a smaller steady-state
    position and velocity error than Table 8.2's VICON gains (which assume a 1 cm camera)."""
    w_a, v = sampled_psd(0.3, 1e-3, 0.001, 0.01)
    P_s = error_covariance(profile_sampled_gains("vicon"), w_a, 0.01, 0.001, 0.01)
    P_t = error_covariance(TABLE_8_2["vicon"], w_a, 0.01, 0.001, 0.01)
    assert P_s[0, 0] < 0.8 * P_t[0, 0]
    assert P_s[1, 1] < 0.8 * P_t[1, 1]
