"""The divisions by the thrust in the flatness inversions (eq. 6.20 / 6.114, 6.26 / 6.116) with a vehicle
whose ``thrust_min`` is 0 (a plain parameter set, e.g. built from rotorpy's quad_params): a thrust
command that reaches 0 under strong turbulence must not divide by zero, and the command degrades
gracefully (finite, roll/pitch rates bounded, thrust back up)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from quad_common.rotations import G0
from quad_common.types import NavState, RefState
from quad_common.vehicle import VehicleParams
from quad_control.designs import POSITION_DESIGNS, make_position_controller
from quad_control.designs.b1 import AZ_MIN

ZERO_FLOOR = VehicleParams(thrust_min=0.0)


def _finite_cmd(cmd) -> bool:
    arrs = (cmd.rates, cmd.rates_dot, cmd.g_xy, cmd.g_xy_dot, cmd.g_xy_ddot, cmd.q, cmd.ang_accel)
    return all(np.all(np.isfinite(a)) for a in arrs) and all(
        math.isfinite(x) for x in (cmd.thrust, cmd.thrust_rate, cmd.yaw_rate))


def test_rd3_thrust_command_at_zero_with_zero_thrust_floor():
    """The reported defect: thrust_min = 0 and the dynamic-extension thrust at 0 -> jerk_to_rates_f divided
    by zero (ZeroDivisionError). Now: a finite command, p/q within the rate limit, thrust rising."""
    ctrl = make_position_controller("b2", ZERO_FLOOR)
    nav = NavState(r=np.array([0.0, 0.0, -1.0]), f_b=np.array([0.0, 0.0, 0.0]), t=0.0)
    ctrl.reset(nav.f_b, thrust=0.0)
    ref = RefState(r=np.array([2.0, -1.0, -1.0]), j=np.array([30.0, -20.0, 5.0]))
    cmd = ctrl.step(nav, ref, 0.002)
    assert _finite_cmd(cmd)
    assert abs(cmd.rates[0]) <= ctrl.rate_limit + 1e-12 and abs(cmd.rates[1]) <= ctrl.rate_limit + 1e-12
    assert cmd.thrust > 0.0 and cmd.thrust_rate > 0.0        # off the zero floor, rising


@pytest.mark.parametrize("design", POSITION_DESIGNS)
def test_every_design_survives_free_fall_with_zero_thrust_floor(design):
    """Free fall demanded (reference accelerating down at g) drives every design's thrust to the zero
    floor (b1e: to ``m AZ_MIN`` at most tilted to its limit, the least upward demand that keeps its Euler inversion (6.10) defined);
    the commands stay finite over many steps."""
    ctrl = make_position_controller(design, ZERO_FLOOR)
    nav = NavState(r=np.array([0.0, 0.0, -5.0]), v=np.array([3.0, -2.0, 0.0]), f_b=np.zeros(3), t=0.0)
    ctrl.reset(nav.f_b, 0.0)
    ref = RefState(r=np.array([0.0, 0.0, 20.0]), v=np.array([0.0, 0.0, 10.0]), a=np.array([0.0, 0.0, G0]),
                   j=np.array([50.0, 50.0, 0.0]))
    for k in range(200):
        nav.t = k * 0.002
        cmd = ctrl.step(nav, ref, 0.002)
        assert _finite_cmd(cmd), (design, k)
    if design == "b1e":       # m AZ_MIN vertical, the horizontal part at the tilt limit: m AZ_MIN / cos(tilt_max)
        gxy = ctrl.lim.gxy
        assert 0.0 < cmd.thrust <= ZERO_FLOOR.mass * AZ_MIN * G0 / math.sqrt(G0 * G0 - gxy * gxy) + 1e-12
    else:
        assert cmd.thrust == 0.0, design
