"""Horizontal accelerometer bias in the AHRS: parameters, observability gate and bound.

Thesis §8.1.1 (first modification of the observer): in the cascade AHRS -> position observer the x-y
accelerometer bias "cannot be observed due to the cascaded structure, i.e. the coupling with the
attitude estimation". At a constant heading that is exact: a body-fixed bias ``b`` in the specific
force and a tilt error ``dPsi`` give the same world-frame residual of the compensated accelerometer
update (:mod:`~quad_estimation.ahrs_eskf`, eqs. 4.15-4.19 with the observer's ``a_W``)::

    M_W~B (f_B - b_hat) - (a_W - g_W)  =  [s x] dPsi + M_W~B (b - b_hat)        (rows x, y)

``dPsi`` is a world-frame error (the gyro carries it unchanged through a turn), ``M_W~B b`` turns
with the heading. While the heading changes (and vision keeps ``a_W`` right) the two columns of
``H`` stop being collinear and the joint error state (attitude, gyro bias, ``b_x``, ``b_y``)
separates them: the AHRS then corrects the measured specific force by ``b_hat`` and its tilt no
longer absorbs the bias (tilt floor ``|b_xy| / g`` removed). The body-z bias stays the
observer's ``b_z`` (eq. 8.4/8.5).

The bias is a random walk (``accel_bias_walk``, cf. ``w_b`` of Table 8.2) and learns only while it
is observable (:class:`HeadingExcitation`): the compensation is active (vision-aided observer)
and the heading has changed by ``accel_bias_min_turn_deg`` within ``accel_bias_window_s``. Otherwise
its error state is frozen: no correction reaches it and its cross-covariances are dropped, so the
estimate stays at its last (or nominal) value and a hover or a flight without vision behaves as
without the state. ``|b_i| <= accel_bias_max`` always.
"""
from __future__ import annotations

import math

from quad_common.params import ParamSpec
from quad_common.rotations import wrap_pi

ACCEL_BIAS_PARAMS = [
    ParamSpec("estimate_accel_bias", False, "add the horizontal accelerometer bias b_x, b_y (body FRD) to the "
              "error state; it learns only while observable (heading turning, vision-aided compensation), "
              "module accel_bias"),
    ParamSpec("accel_bias_nominal", [0.0, 0.0], "b_x, b_y the filter starts from without a resume record "
              "(m/s^2, body FRD; measured = true specific force + b)", -5.0, 5.0),
    ParamSpec("accel_bias_init_std", 0.2, "initial std of b_x, b_y (m/s^2): a MEMS accelerometer's turn-on "
              "bias (0.05-0.2 per axis)", 1e-4, 5.0),
    ParamSpec("accel_bias_walk", 0.01, "b_x, b_y random-walk density (m/s^2/sqrt(s)); Table 8.2's w_b", 0.0, 1.0),
    ParamSpec("accel_bias_max", 0.5, "|b_x|, |b_y| bound (m/s^2): the estimate is clamped to it", 1e-3, 10.0),
    ParamSpec("accel_bias_min_turn_deg", 20.0, "the bias learns while the heading has changed by at least this "
              "within accel_bias_window_s (deg): at a constant heading it is not separable from a tilt error",
              1.0, 360.0),
    ParamSpec("accel_bias_window_s", 5.0, "window of the heading-change test (s)", 0.1, 600.0),
]


class HeadingExcitation:
    """Heading change within a sliding window: the observability test of the horizontal accelerometer bias.

    ``push(t, yaw)`` with the filter's heading (rad); :attr:`span` is the range (rad) of the unwrapped
    heading over the last ``window_s``; :meth:`excited` compares it with ``min_turn``. Samples are kept
    every ``window_s / 50`` s (bounded memory). Non-finite input is ignored.
    """

    def __init__(self, window_s: float, min_turn_rad: float):
        self.window = max(float(window_s), 1e-3)
        self.min_turn = float(min_turn_rad)
        self._step = self.window / 50.0
        self.reset()

    def reset(self) -> None:
        self._t = []
        self._y = []
        self._unwrapped = None
        self._last_yaw = None

    def push(self, t: float, yaw: float) -> None:
        if not (math.isfinite(t) and math.isfinite(yaw)):
            return
        if self._last_yaw is None:
            self._unwrapped = yaw
        else:
            self._unwrapped += wrap_pi(yaw - self._last_yaw)
        self._last_yaw = yaw
        if self._t and t < self._t[-1]:
            self.reset()                # time went back (reset upstream): start over
            self._unwrapped = yaw
            self._last_yaw = yaw
        if not self._t or t - self._t[-1] >= self._step:
            self._t.append(t)
            self._y.append(self._unwrapped)
        else:
            self._y[-1] = self._unwrapped
        t_old = t - self.window
        k = 0
        while k < len(self._t) - 1 and self._t[k] < t_old:
            k += 1
        if k:
            del self._t[:k]
            del self._y[:k]

    @property
    def span(self) -> float:
        return (max(self._y) - min(self._y)) if self._y else 0.0

    def excited(self) -> bool:
        return self.span >= self.min_turn


def clamp_bias(b, limit: float) -> tuple:
    """(b_x, b_y) clamped to ``+-limit`` per axis; a non-finite component becomes 0."""
    out = []
    for x in b:
        x = float(x)
        if not math.isfinite(x):
            x = 0.0
        out.append(limit if x > limit else -limit if x < -limit else x)
    return tuple(out)


__all__ = ["ACCEL_BIAS_PARAMS", "HeadingExcitation", "clamp_bias"]
