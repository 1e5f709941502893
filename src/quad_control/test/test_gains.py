"""Gain design by pole placement and time-scale separation checks (thesis §6.1.2, §3.1.2.1, eq. (3.12))."""
import numpy as np
import pytest

from quad_control.gains import cascade_ratios, design_b2, pole_placement


@pytest.mark.parametrize("omega", [0.5, 2.0, 3.0, 7.5])
def test_triple_pole_rd3(omega):
    k0, k1, k2 = pole_placement(omega, 3)
    assert (k0, k1, k2) == pytest.approx((omega ** 3, 3 * omega ** 2, 3 * omega))
    roots = np.roots([1.0, k2, k1, k0])
    np.testing.assert_allclose(roots.real, -omega, atol=1e-3 * omega)


def test_fourth_order_is_6_106():
    w = 2.0
    assert pole_placement(w, 4) == pytest.approx([w ** 4, 4 * w ** 3, 6 * w ** 2, 4 * w])
    r = cascade_ratios(pole_placement(w, 4))
    # 6.107: k0/k1 = w/4, k1/k2 = 2w/3, k2/k3 = 3w/2, k3 = 4w
    assert r == pytest.approx([w / 4, 2 * w / 3, 3 * w / 2, 4 * w])


def test_damped_pair():
    w, z = 3.0, 0.7
    k = pole_placement(w, 3, z)
    roots = np.roots([1.0, k[2], k[1], k[0]])
    assert np.allclose(np.abs(roots), w)
    cplx = roots[np.abs(roots.imag) > 1e-9]
    assert len(cplx) == 2
    assert -cplx[0].real / w == pytest.approx(z)


def test_cascade_equals_6_21():
    rng = np.random.default_rng(0)
    k = pole_placement(2.7, 3)
    c_rv, c_va, c_aj = cascade_ratios(k)
    for _ in range(20):
        er, ev, ea, vr, ar, jr = rng.normal(size=6)
        v, a = vr - ev, ar - ea
        v_d = vr + c_rv * er
        a_d = ar + c_va * (v_d - v)
        j_d = jr + c_aj * (a_d - a)
        assert j_d == pytest.approx(jr + k[2] * ea + k[1] * ev + k[0] * er)


def test_defaults_are_consistent():
    g = design_b2()
    assert g.K_omega[0] >= 3 * g.K2[0]
    assert g.K_f == g.K_omega                 # (6.24) by default
    assert g.yaw_kp == g.K_omega[2]
    assert all(k < 0 for k in g.l1_ksp)


@pytest.mark.parametrize("params, tau, words", [
    ({"pos_omega_xy": 5.0}, 0.03, "rate-loop bandwidth"),
    ({"rate_omega_xy": 45.0, "pos_omega_xy": 2.0}, 0.03, "motor bandwidth"),
    ({"pos_omega_z": 8.0}, 0.03, "vertical"),
    ({"l1_omega_c": 25.0}, 0.03, "L1 filter"),
    ({"rate_filter_omega_xy": 2.0}, 0.03, "reference filter"),
    ({"rate_omega_xy": 30.0, "pos_omega_xy": 1.0, "pos_omega_z": 1.0}, 0.08, "motor bandwidth"),
    ({}, 0.2, "motor bandwidth"),        # the yaw-rate bandwidth (8 rad/s, never automatic) above a 5 rad/s motor
])
def test_tss_violations_raise(params, tau, words):
    with pytest.raises(ValueError, match=words):
        design_b2(params, tau)


@pytest.mark.parametrize("tau", (0.05, 0.08, 0.1))
def test_default_design_follows_a_slow_motor_as_the_flight_design_does(tau):
    """Without a loop model (the cores' default gains) the automatic bandwidths are the flight design's
    time-scale candidates: a motor slower than the flight-tested 30 rad/s rate loop gets a rate loop at the
    motor's bandwidth and position poles a time-scale below it, the same rate and position gains as
    flight_gains (whose margins lower only the L1 filter here), not a refusal."""
    from quad_control.gains import flight_gains
    g = design_b2({}, tau)
    fg, _ = flight_gains({}, tau)
    assert g.K_omega == fg.K_omega and g.K2 == pytest.approx(fg.K2)
    assert g.K_omega[0] == pytest.approx(1.0 / tau) and g.K_omega[0] / g.K2[0] == pytest.approx(10.0 / 3.0)
    assert 1.5 * g.l1_omega_c <= min(g.K_omega[0], 1.0 / tau)


def test_out_of_range_parameter_raises():
    with pytest.raises(ValueError, match="pos_omega_xy"):
        design_b2({"pos_omega_xy": -1.0})


def test_auto_bandwidths_are_the_flight_tested_set_for_the_hummingbird():
    """0 = automatic (gains.auto_bandwidths): for the ~30 ms motor with pos_z_candidate = xy (what
    config/hummingbird.yaml sets) exactly the flight-tested set; the general default bounds the vertical
    bandwidth by the motor rule 1 / (3 rho tau) only."""
    auto = design_b2({"pos_z_candidate": "xy"}, 0.03)
    explicit = design_b2({"rate_omega_xy": 30.0, "pos_omega_xy": 3.0, "pos_omega_z": 3.0}, 0.03)
    assert auto == explicit
    assert auto.K_omega[:2] == (30.0, 30.0) and auto.K0 == pytest.approx((27.0, 27.0, 27.0))
    motor = design_b2({}, 0.03)
    assert motor.K0[:2] == pytest.approx((27.0, 27.0))
    assert motor.K0[2] ** (1.0 / 3.0) == pytest.approx(1.0 / (3.0 * (10.0 / 3.0) * 0.03))


def test_hummingbird_config_keeps_the_flight_tested_vertical_bandwidth():
    from quad_bringup.flight_stack import load_params
    _, params = load_params("vicon", "b2", True, "hummingbird", 1, None)
    for node in ("position_controller", "rate_controller"):
        assert params[node]["gains"]["pos_z_candidate"] == "xy"


def test_auto_bandwidths_follow_a_fast_motor():
    """5 ms motor (rotorpy's parameter set): rate loop 1/(rho tau) = 60 rad/s, K2 = 60 / rho = 18 (poles at 6),
    the time-scale separation of §3.1.2.1 holds at every level."""
    g = design_b2({}, 0.005)
    rho = 10.0 / 3.0
    assert g.K_omega[0] == pytest.approx(1.0 / (rho * 0.005))
    assert g.K2 == pytest.approx((18.0, 18.0, 1.0 / (rho * 0.005)))     # vertical: the motor rule
    assert design_b2({"pos_z_candidate": "xy"}, 0.005).K2 == pytest.approx((18.0, 18.0, 18.0))
    assert g.K_omega[0] / g.K2[0] == pytest.approx(rho)
    assert (1.0 / 0.005) / g.K_omega[0] == pytest.approx(rho)
    # an explicit rate bandwidth does not move the automatic position poles (they depend on the vehicle
    # only), so a node that sets only the rate loop is still checked against the position gains
    with pytest.raises(ValueError, match="rate-loop bandwidth"):
        design_b2({"rate_omega_xy": 50.0}, 0.005)
    assert design_b2({"rate_omega_xy": 32.0}, 0.03).K2[0] == pytest.approx(9.0)


# ---- margin-constrained design (quad_control.margins)
from quad_common.params import ParamError  # noqa: E402
from quad_control.margins import b2_margins, loop_elements  # noqa: E402

#: the thesis's acceleration feedback (§8.1.2.2): measured f_z through the 20 rad/s low-pass
THESIS_ACCEL_FILTER = {"accel_lpf_omega": 20.0, "fz_source": "measured"}


@pytest.mark.parametrize("tau", [0.03, 0.05, 0.005])
def test_automatic_design_keeps_the_margins_in_every_loop(tau):
    el = loop_elements(tau)
    g = design_b2({}, tau, el)
    for name, m in b2_margins(g, el).items():
        assert m.phase_margin_deg >= 44.5 and m.gain_margin_db >= 5.9, (name, m)


def test_fast_motor_vertical_bandwidth_limited_by_the_accelerometer_lowpass():
    """Issue case (5 ms motor): the time-scale rule gives vertical poles at 6 rad/s, which the 20 rad/s
    accelerometer low-pass leaves with no phase margin; the margin design lowers them, and with the
    complementary f_z through a 60 rad/s low-pass it keeps the full 6 rad/s."""
    xy = {"pos_z_candidate": "xy"}
    tss = design_b2(xy, 0.005)
    assert tss.K2[2] == pytest.approx(18.0)
    g = design_b2(xy, 0.005, loop_elements(0.005, dict(THESIS_ACCEL_FILTER, disturbance_rate_gain=0.0)))
    assert g.K2[2] < 0.5 * tss.K2[2]
    assert g.K_omega[0] == pytest.approx(60.0)
    g60 = design_b2(xy, 0.005, loop_elements(0.005, {"accel_lpf_omega": 60.0, "fz_source": "complementary"}))
    assert g60.K2[2] == pytest.approx(18.0)
    # the position block's defaults are that margin-keeping choice
    assert design_b2(xy, 0.005, loop_elements(0.005)) == g60


def test_fast_motor_vertical_bandwidth_from_the_motor_rule_lowered_to_the_margins():
    """pos_z_candidate = motor (default): the 5 ms motor's candidate 1 / (3 rho tau) = 20 rad/s is lowered by the
    margin design until the vertical loop keeps 45 deg; it ends above the horizontal 6 rad/s."""
    el = loop_elements(0.005)
    g = design_b2({}, 0.005, el)
    wz = g.K0[2] ** (1.0 / 3.0)
    assert 6.5 < wz < 20.0
    m = b2_margins(g, el)["vertical"]
    assert 44.5 <= m.phase_margin_deg < 50.0 and m.gain_margin_db >= 6.0


def test_explicit_gains_without_margin_are_refused_naming_the_loop():
    el = loop_elements(0.005, THESIS_ACCEL_FILTER)
    with pytest.raises(ParamError, match=r"vertical loop: phase margin -?\d+\.\d deg"):
        design_b2({"pos_omega_z": 6.0}, 0.005, el)
    with pytest.raises(ParamError, match="rate xy loop"):
        design_b2({"rate_omega_xy": 30.0, "l1_omega_c": 10.0, "pos_omega_xy": 3.0, "pos_omega_z": 1.0},
                  0.03, loop_elements(0.03))
    # reported, not refused, when margin_enforce is off
    design_b2({"pos_omega_z": 6.0, "margin_enforce": False}, 0.005, el)


def test_l1_filter_bandwidth_designed_for_the_slow_motor():
    """Thesis rate loop (30 rad/s, 30 ms motor): with C(s) at 10 rad/s the rate loop keeps about 40 deg,
    so the automatic L1 filter bandwidth is lowered below 10 rad/s."""
    g = design_b2({"rate_omega_xy": 30.0, "pos_omega_xy": 3.0, "pos_omega_z": 1.0}, 0.03, loop_elements(0.03))
    assert 2.0 < g.l1_omega_c < 10.0
