"""Design b2 with the accelerometer off the centre of gravity (quad_common.imu_lever_arm): the plant's centre of
gravity 1 or 4 cm above the IMU, unknown to the flight stack. The rotation's terms in the specific force, fed back
at the jerk level and differentiated by the disturbance-rate feed-forward, close a loop around the attitude; the
online estimate of the offset removes them."""
from __future__ import annotations

import pytest

pytest.importorskip("quad_estimation.navigation")

from quad_bringup.sim_loop import fly  # noqa: E402

HOVER = dict(mission="hover", sensors="vicon", design="b2", l1=True, seed=4, laps=0.2, record_every=5)


NO_ESTIMATE = {"position_controller": {"position.imu_offset_estimation": False}}


def _fly(l_z, **kw):
    seen = {}

    def grab(loop):
        seen["design"] = loop.stack.outer.position.ctrl
    res = fly(**HOVER, plant_vehicle={"cg_offset": [0.0, 0.0, -l_z]}, on_start=grab, **kw)   # l = IMU - G
    return res, seen["design"]


def test_an_imu_4_cm_below_the_centre_of_gravity_is_learned_and_b2_holds_its_hover():
    # 4 cm: the accelerometer's and the observer's acceleration both need the correction (the feedback reads the
    # observer's); 2 cm diverged through the feed-forward alone (below)
    res, design = _fly(0.04)          # the default: estimation on
    m = res.metrics
    assert not m["crashed"] and m["failsafe_events"] == 0, m
    assert m["rmse_m"] < 0.02 and m["max_tilt_deg"] < 10.0, m
    lever = design.lever
    assert abs(lever.applied[2] - 0.04) < 0.004 and lever.std[2] < 0.003, (lever.applied, lever.std)
    # the horizontal components are barely observable in a hover: estimated near zero, and not applied (the
    # default applies the vertical component below G only)
    assert abs(lever.estimate[0]) < 0.01 and abs(lever.estimate[1]) < 0.01, lever.estimate
    assert lever.applied[:2] == (0.0, 0.0), lever.applied


@pytest.mark.slow
def test_without_the_estimate_a_hover_with_the_imu_1_cm_below_diverges():
    res, design = _fly(0.01, overrides=NO_ESTIMATE)
    m = res.metrics
    assert design.lever.applied == (0.0, 0.0, 0.0)
    assert m["crashed"] or m["failsafe_events"] > 0 or m["max_tilt_deg"] > 45.0, m


def test_without_an_offset_the_figure_eight_ends_with_the_estimate_small_and_nothing_applied():
    # the fit takes out the drag and the thrust, which follow the manoeuvre (without them it settled at 5-7 mm on
    # the truth-fed figure-eight); the 4 mm gate keeps what is left of its bias out of the flight
    seen = {}

    def grab(loop):
        seen["design"] = loop.stack.outer.position.ctrl
    res = fly(mission="figure8", sensors="vicon", design="b2", l1=True, seed=1, laps=1.0, on_start=grab)
    lever = seen["design"].lever
    assert not res.metrics["crashed"] and res.metrics["rmse_m"] < 0.02, res.metrics
    assert all(abs(x) < 0.004 for x in lever.estimate) and lever.std[2] < 0.003, (lever.estimate, lever.std)
    assert lever.applied == (0.0, 0.0, 0.0), lever.applied
