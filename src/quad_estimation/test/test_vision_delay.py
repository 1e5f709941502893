"""VisionDelayEstimator: finds the delay of a moving vehicle's vision track, keeps the configured value
while the vehicle hovers, and stays finite on garbage."""
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quad_estimation.vision_delay import VisionDelayEstimator


def _fly(est, d_true, t_end=12.0, hover=False, seed=0, sigma_r=5e-4, bias=(0.15, -0.1, 0.05)):
    """Figure-eight (or hover) world acceleration at 1 kHz, vision at 100 Hz stamped capture + d_true."""
    rng = np.random.default_rng(seed)
    w = 2 * math.pi / 6.0
    A = 0.0 if hover else 1.5

    def pos(t):
        return np.array([A * math.sin(w * t), A * math.sin(2 * w * t) / 2, -1.0])

    def acc(t):
        return np.array([-A * w * w * math.sin(w * t), -2 * A * w * w * math.sin(2 * w * t), 0.0])

    dt, k_vis = 0.001, 10
    pending = []
    for k in range(int(t_end / dt)):
        t = k * dt
        est.push_imu(t, acc(t) - np.array([0.0, 0.0, 9.81]) + np.asarray(bias) + rng.normal(0, 0.05, 3), (0.0, 0.0, 0.0))
        if k % k_vis == 0:
            pending.append((t + d_true, pos(t) + rng.normal(0, sigma_r, 3)))
        while pending and pending[0][0] <= t + 1e-12:
            ts, r = pending.pop(0)
            est.push_vision(ts, r)
    return est


@pytest.mark.parametrize("d_true", [0.02, 0.1, 0.2])
def test_finds_the_delay_with_a_wrong_configured_value(d_true):
    est = _fly(VisionDelayEstimator({"initial": 1.5 * d_true, "apply": True}), d_true)
    assert est.in_use
    assert abs(est.delay - d_true) < 0.003, est.status()


def test_hover_keeps_the_configured_delay():
    est = _fly(VisionDelayEstimator({"initial": 0.05, "apply": True}), 0.1, t_end=6.0, hover=True)
    assert not est.in_use
    assert est.delay == pytest.approx(0.05)


def test_disabled_keeps_configured():
    est = _fly(VisionDelayEstimator({"initial": 0.03, "enabled": False}), 0.1, t_end=3.0)
    assert est.delay == pytest.approx(0.03) and est.updates == 0


finite = st.floats(-1e6, 1e6, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(0, 100), finite, finite, finite, st.booleans()), min_size=1, max_size=80))
def test_any_finite_input_gives_a_finite_delay(samples):
    est = VisionDelayEstimator({"initial": 0.05, "span": 0.02})
    for t, x, y, z, vis in sorted(samples):
        if vis:
            est.push_vision(t, (x, y, z))
        else:
            est.push_imu(t, (x, y, z), (z, x, y))
    assert math.isfinite(est.delay) and 0.0 <= est.delay <= 0.4
    assert all(math.isfinite(v) for v in (est.estimate,))
