"""Observer gain design (thesis eq. 8.7, Table 8.2; SPEC Appendix A.1)."""
import math

import numpy as np
import pytest

from quad_estimation.observer_gains import (PROFILES, TABLE_8_2, coast_covariance, design_gains, error_covariance,
                                            profile_gains)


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
    # without the bias state: k2 = w_a / v, k1 = sqrt(2 k2) (SPEC A.1)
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
