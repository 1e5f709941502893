"""First/second-order reference models (thesis 2.22-2.25, Figs. 6.7-6.10) and their limits."""
import math

import numpy as np
import pytest

from quad_reference.low_order import FirstOrderReference, NaiveSecondOrderReference, SecondOrderReference


def _run(model, x_c, t_end=3.0, t_step=1.0, dt=1e-3):
    xs, xds, xdds = [], [], []
    for k in range(int(round(t_end / dt))):
        if abs(k * dt - t_step) < 0.5 * dt:
            model.set_command(x_c)
        model.step(dt)
        xs.append(model.x)
        xds.append(model.xdot)
        xdds.append(model.xddot)
    return np.array(xs), np.array(xds), np.array(xdds)


def _double_integral(xdd, dt):
    """Position from integrating the held x'' twice (exact for piecewise-constant x'')."""
    x = xd = 0.0
    out = []
    for a in xdd:
        x += xd * dt + 0.5 * a * dt * dt
        xd += a * dt
        out.append(x)
    return np.array(out)


def test_first_order_derivative_and_state_limits():
    m = FirstOrderReference(T=0.2, xdot_max=5.0, x_min=-1.0, x_max=3.0)
    xs = []
    m.set_command(10.0)      # beyond the state limit: clipped on the command (Fig. 2.1)
    for _ in range(3000):
        m.step(1e-3)
        xs.append((m.x, m.xdot))
    xs = np.array(xs)
    assert np.max(np.abs(xs[:, 1])) <= 5.0
    assert xs[:, 1].max() == pytest.approx(5.0)      # the derivative limit is reached (3/0.2 = 15 > 5)
    assert xs[-1, 0] == pytest.approx(3.0, abs=1e-4)
    assert np.max(xs[:, 0]) <= 3.0 + 1e-12            # no overshoot of the state limit


def test_first_order_small_signal_is_lag():
    m = FirstOrderReference(T=0.5)
    m.set_command(0.1)
    for _ in range(500):
        m.step(1e-3)
    # exact discrete response of the held-derivative integration: x_k = 0.1 (1 - (1 - dt/T)^k)
    assert m.x == pytest.approx(0.1 * (1.0 - (1.0 - 1e-3 / 0.5) ** 500), rel=1e-9)


def test_second_order_small_signal_matches_transfer_function():
    w, z = 6.0, 0.7
    m = SecondOrderReference(w, z)
    xs, _, _ = _run(m, 1.0, t_end=2.0, t_step=0.0, dt=1e-4)
    t = np.arange(1, len(xs) + 1) * 1e-4
    wd = w * math.sqrt(1 - z * z)
    exact = 1 - np.exp(-z * w * t) * (np.cos(wd * t) + z / math.sqrt(1 - z * z) * np.sin(wd * t))
    assert np.max(np.abs(xs - exact)) < 2e-3


def test_naive_integrator_limits_are_inconsistent_fig_6_9():
    # Fig. 6.9 case [A: w0 = 10, zeta = 1, 10 m step at t = 1 s]: x' limit 5, x'' limit 100
    dt = 1e-3
    m = NaiveSecondOrderReference(10.0, 1.0, xdot_max=5.0, xddot_max=100.0)
    xs, xds, xdds = _run(m, 10.0, t_end=4.0, dt=dt)
    t = np.arange(1, len(xs) + 1) * dt
    sat = np.abs(xds) >= 5.0 - 1e-12
    t_sat = t[np.argmax(sat)]
    assert t_sat == pytest.approx(1.05, abs=0.01)       # the limit is reached at t ~ 1.05 s (thesis)
    assert np.any(np.abs(xdds[sat]) > 10.0)             # x'' != 0 while x' sits on its limit
    assert np.max(np.abs(xs - _double_integral(xdds, dt))) > 1.0   # integrating x'' twice != x
    assert np.max(np.abs(np.diff(xds) - xdds[1:] * dt)) > 0.05


def test_consistent_second_order_fig_6_10():
    dt = 1e-3
    m = SecondOrderReference(10.0, 1.0, xdot_max=5.0, xddot_max=100.0)
    xs, xds, xdds = _run(m, 10.0, t_end=4.0, dt=dt)
    assert np.max(np.abs(xds)) <= 5.0 + 1e-12
    assert np.max(np.abs(xdds)) <= 100.0
    assert np.max(np.abs(xds)) > 4.99                   # reaches the +-5 limit
    assert np.max(np.abs(xs - _double_integral(xdds, dt))) < 1e-9   # consistent
    # every x' change is the integral of x'' (no clipped integrator); the naive model breaks this
    assert np.max(np.abs(np.diff(xds) - xdds[1:] * dt)) < 1e-12
    assert xs[-1] == pytest.approx(10.0, abs=1e-3)


def test_second_order_wrap_takes_short_way():
    m = SecondOrderReference(3.0, 1.0, xdot_max=2.0, xddot_max=10.0, wrap=True, braking=True)
    m.reset(3.0)
    m.set_command(-3.0)        # 0.28 rad away through +-pi, not 6 rad back
    xs = []
    for _ in range(4000):
        m.step(1e-3)
        xs.append(m.x)
        assert -math.pi <= m.x < math.pi
    assert m.xdot == pytest.approx(0.0, abs=1e-3)
    assert abs(math.remainder(xs[-1] + 3.0, 2 * math.pi)) < 1e-4
    # it moved in the positive direction only (crossing +pi), never through 0
    assert min(abs(x) for x in xs) > 2.9


def test_second_order_pch_slows_reference():
    free = SecondOrderReference(4.0, 1.0)
    hedged = SecondOrderReference(4.0, 1.0)
    free.set_command(1.0)
    hedged.set_command(1.0)
    for _ in range(500):
        free.step(1e-3)
        hedged.hedge(2.0)      # plant short of the commanded x'' by 2
        hedged.step(1e-3)
    assert hedged.x < free.x - 0.05
    hedged.hedge(float("nan"))  # ignored
    assert hedged.v_h == 0.0


def test_invalid_inputs_raise():
    m = SecondOrderReference(1.0)
    with pytest.raises(ValueError):
        m.step(0.0)
    with pytest.raises(ValueError):
        m.set_command(float("inf"))
    with pytest.raises(ValueError):
        SecondOrderReference(-1.0)
