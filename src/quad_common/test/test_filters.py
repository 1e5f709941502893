"""quad_common.filters: the closed-form discretisation of the 2nd-order low pass against scipy's expm."""
import math

import numpy as np
import pytest
from scipy.linalg import expm

from quad_common.filters import SecondOrderLowPass


@pytest.mark.parametrize("zeta", [0.3, 0.7, 1.0, 1.0 + 1e-12, 1.8])
@pytest.mark.parametrize("dt", [1e-4, 1e-3, 2.13e-3, 0.05])
def test_second_order_discretisation_matches_expm(zeta, dt):
    w = 20.0
    f = SecondOrderLowPass(w, zeta)
    f._discretise(dt)
    a = np.array([[0.0, 1.0, 0.0], [-w * w, -2.0 * zeta * w, w * w], [0.0, 0.0, 0.0]])
    e = expm(a * dt)
    np.testing.assert_allclose(f._phi, e[:2, :2], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(f._gam, e[:2, 2], rtol=1e-9, atol=1e-12)


def test_second_order_step_response_with_jittering_dt():
    """Unit step with a randomly jittering dt: reaches 1 with the continuous-time overshoot of zeta 0.7."""
    rng = np.random.default_rng(3)
    f = SecondOrderLowPass(20.0, 0.7, dim=1)
    t, ys = 0.0, []
    while t < 1.0:
        dt = 1e-3 * (1.0 + 0.3 * rng.standard_normal()) if t > 0 else 1e-3
        dt = max(dt, 1e-5)
        t += dt
        ys.append(float(f.step(np.array([1.0]), dt)[0]))
    overshoot = max(ys) - 1.0
    assert abs(ys[-1] - 1.0) < 1e-6
    expected = math.exp(-math.pi * 0.7 / math.sqrt(1 - 0.49))       # 4.6 %
    assert abs(overshoot - expected) < 2e-3
