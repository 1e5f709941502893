"""Loop margins (quad_control.margins) against closed-form cases and the flown structure."""
import math

import numpy as np
import pytest

from quad_control.gains import design_b2, pole_placement
from quad_control.margins import (LoopElements, b2_margins, frequency_grid, margins_from_response, rate_loop,
                                  loop_elements, vertical_loop)

W = np.logspace(-2, 3.5, 6000)


@pytest.mark.parametrize("k, tau", [(10.0, 0.0), (10.0, 0.02), (30.0, 0.005)])
def test_integrator_with_delay_closed_form(k, tau):
    """L = k e^{-s tau} / s: crossover k, PM 90 deg - k tau, delay margin pi / (2 k) - tau,
    phase crossover pi / (2 tau), GM = 20 log10(pi / (2 k tau))."""
    s = 1j * W
    m = margins_from_response(W, k * np.exp(-s * tau) / s)
    assert m.crossover_rad_s == pytest.approx(k, rel=1e-3)
    assert m.phase_margin_deg == pytest.approx(90.0 - math.degrees(k * tau), abs=0.05)
    assert m.delay_margin_s == pytest.approx(math.pi / (2 * k) - tau, rel=2e-3)
    if tau > 0.0:
        assert m.gain_margin_db == pytest.approx(20 * math.log10(math.pi / (2 * k * tau)), abs=0.05)
    else:
        assert m.gain_margin_db is None


def test_first_order_lag_loop_closed_form():
    """L = k / (s (1 + T s)): w_c^2 sqrt(1 + T^2 w_c^2) = k, PM = 90 - atan(T w_c), no phase crossover."""
    k, T = 30.0, 0.03
    s = 1j * W
    m = margins_from_response(W, k / (s * (1 + T * s)))
    x = (-1 + math.sqrt(1 + 4 * T * T * k * k)) / (2 * T * T)
    wc = math.sqrt(x)
    assert m.crossover_rad_s == pytest.approx(wc, rel=1e-3)
    assert m.phase_margin_deg == pytest.approx(90.0 - math.degrees(math.atan(T * wc)), abs=0.05)
    assert m.gain_margin_db is None


def test_unstable_loop_has_negative_phase_margin():
    s = 1j * W
    m = margins_from_response(W, 200.0 / (s * (1 + 0.05 * s) * (1 + 0.05 * s)))
    assert m.phase_margin_deg < 0.0 and not m.ok()


def test_rate_loop_without_l1_is_the_lagged_integrator():
    """RD1 (6.24) without L1 and with negligible sampling: L ~ K e^{-s d} / (s (1 + tau s))."""
    el = LoopElements(tau_motor=0.03, sample_time=1e-5, compute_delay=0.0, position_sample_time=1e-5,
                      l1_enabled=False)
    w = np.logspace(-1, 2.5, 3000)
    L, R = rate_loop(w, el, 30.0, 30.0, -20.0, 10.0)
    s = 1j * w
    np.testing.assert_allclose(L, 30.0 / (s * (1 + 0.03 * s)), rtol=2e-3)
    # closed loop with K_f = K_omega is (6.24): omega / omega_d = K / (s + K) (1 + K/s) / (1 + L) ... -> 1 at DC
    assert abs(R[0]) == pytest.approx(1.0, abs=1e-3)


def test_l1_costs_phase_only_through_unmodelled_delay():
    """With the predictor's model matching the plant (no hold, no delay), L1 leaves the closed loop
    unchanged; with the hold and a computation delay it lowers the rate loop's phase margin."""
    base = LoopElements(tau_motor=0.03, compute_delay=0.001)
    w = frequency_grid(base)
    on = margins_from_response(w, rate_loop(w, base, 30.0, 30.0, -20.0, 10.0)[0])
    off = margins_from_response(w, rate_loop(w, base.with_(l1_enabled=False), 30.0, 30.0, -20.0, 10.0)[0])
    assert on.phase_margin_deg < off.phase_margin_deg - 5.0
    slow = margins_from_response(w, rate_loop(w, base, 30.0, 30.0, -20.0, 3.0)[0])
    assert on.phase_margin_deg < slow.phase_margin_deg < off.phase_margin_deg


def test_accelerometer_lowpass_sets_the_vertical_margin():
    """Issue case: the 20 rad/s accelerometer low-pass in the vertical acceleration loop of the fast-motor
    automatic gains (poles at 6, K2 = 18) leaves no margin; 60 rad/s or the complementary f_z restore it."""
    k = pole_placement(6.0, 3)
    el = LoopElements(tau_motor=0.005, accel_lpf_omega=20.0, fz_source="measured",   # the thesis's filter,
                      dist_rate_gain=0.0)                                             # no disturbance-rate term
    w = frequency_grid(el)
    pm = {}
    for name, e in {"lpf20": el, "lpf60": el.with_(accel_lpf_omega=60.0),
                    "comp60": el.with_(accel_lpf_omega=60.0, fz_source="complementary")}.items():
        pm[name] = margins_from_response(w, vertical_loop(w, e, *k)).pm
    assert pm["lpf20"] < 10.0
    assert pm["lpf60"] > 35.0
    assert pm["comp60"] > 45.0


def test_observer_is_transparent_with_an_ideal_accelerometer():
    """The replay observer (8.6) reproduces r, v for a perfect accelerometer whatever the vision delay:
    the vertical loop does not depend on the delay; with an accelerometer low-pass it does."""
    k = pole_placement(3.0, 3)
    el = LoopElements()
    w = frequency_grid(el)
    a = vertical_loop(w, el, *k)
    b = vertical_loop(w, el.with_(vision_delay=0.2), *k)
    np.testing.assert_allclose(a, b, rtol=1e-9)
    c = vertical_loop(w, el.with_(accel_sensor_lpf_hz=5.0), *k)
    d = vertical_loop(w, el.with_(accel_sensor_lpf_hz=5.0, vision_delay=0.2), *k)
    assert np.max(np.abs(c - d) / np.abs(c)) > 1e-2


def test_b2_margins_of_the_automatic_design():
    for tau in (0.03, 0.05, 0.005):
        el = loop_elements(tau)
        g = design_b2({}, tau, el)
        m = b2_margins(g, el.with_(compute_delay=0.001))
        assert set(m) == {"rate_xy", "rate_z", "horizontal", "vertical"}
        for v in m.values():
            assert v.phase_margin_deg >= 44.5 and v.gain_margin_db >= 5.9, (tau, v)
            assert v.delay_margin_s > 0.0


def test_loop_element_defaults_are_the_parameter_defaults():
    """LoopElements() describes the default flight core: the same filter as the position block's defaults
    (designs.base.COMMON_PARAMS) and the L1 block's step."""
    d, p = LoopElements(), loop_elements(0.03, profile=None)
    for f in ("accel_lpf_omega", "accel_lpf_zeta", "fz_source", "l1_enabled", "l1_actuator_model", "sample_time"):
        assert getattr(d, f) == getattr(p, f), f
