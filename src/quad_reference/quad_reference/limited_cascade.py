"""Scalar building blocks of the limited cascaded reference controller (thesis Figs. 6.8, 6.11, 6.14).

The thesis's reference model is the closed loop of an *unlimited* integrator chain and a
cascaded "reference controller" whose desired states are limited (§6.3.1, thesis §6.3.1 / §6.3.2.1).
Two engineering additions (thesis §6.3.2.1 leaves ω open; we found the purely proportional cascade
overshoots its intermediate limits by 1-5 % and limit-cycles for large ω): both act only on
the *commands* of the controller, so the integrator chain stays unclipped and consistent.

* :func:`sqrt_gain` - the proportional gain ``k e`` of each cascade level, replaced above the
  threshold ``|e| > a_b / k^2`` by the braking law ``sign(e) sqrt(2 a_b (|e| - a_b / (2 k^2)))``
  (C1 at the switch, identical to ``k e`` for small signals, so the linear small-signal
  response is still k0/(s + ω)^4). ``a_b`` is the rate at which the next level can brake.
* :func:`settle_increment` - how much a state still moves after its derivative command is set
  to zero, for a first-order loop of gain ``k`` whose rate is limited to ``rate_max``:
  ``x/k`` in the linear range and ``x^2/(2 rate_max) + rate_max/(2 k^2)`` beyond (C1).
  :func:`settle_velocity` is the same for the acceleration loop driven through a jerk and a
  snap limit. The cascade limits the *predicted settled* state (``x + settle``) rather than
  the present one, which removes the overshoot of the intermediate limits (lead on the limit).
"""
from __future__ import annotations

import math


def sqrt_gain(e: float, k: float, a_b: float) -> float:
    """``k e`` for ``|e| <= a_b / k^2``, else the C1 square-root braking law (see module doc)."""
    ae = e if e >= 0.0 else -e
    if ae * k * k <= a_b:
        return k * e
    u = math.sqrt(2.0 * a_b * (ae - a_b / (2.0 * k * k)))
    return u if e >= 0.0 else -u


def settle_increment(x: float, k: float, rate_max: float) -> float:
    """Signed amount a first-order rate-limited loop (gain k, rate limit) still integrates from x.

    E.g. ``x = j`` (jerk), ``k = k3``, ``rate_max = s_max``: the acceleration still gained when the
    desired jerk drops to zero now.
    """
    ax = x if x >= 0.0 else -x
    if ax * k <= rate_max:
        d = ax / k
    else:
        d = ax * ax / (2.0 * rate_max) + rate_max / (2.0 * k * k)
    return d if x >= 0.0 else -d


def settle_velocity(a: float, k23: float, j_max: float, s_max: float) -> float:
    """Signed velocity still gained when the desired acceleration drops to zero from ``a``.

    Linear cascade: ``a / k23`` (exact for the loop s = k3 (k23 (0 - a) - j) when ``a`` already
    includes the settle increment of the jerk). Limited: jerk-and-snap-limited braking
    ``a^2 / (2 j_max) + a j_max / (2 s_max)``; the larger branch is used (C1 junction).
    """
    aa = a if a >= 0.0 else -a
    c1 = j_max / (2.0 * s_max)
    a_star = j_max * (1.0 / k23 - c1)
    if a_star <= 0.0:
        d = aa * aa / (2.0 * j_max) + aa * c1
    elif aa <= a_star:
        d = aa / k23
    else:
        d = aa * aa / (2.0 * j_max) + aa * c1 + (a_star / k23 - a_star * a_star / (2.0 * j_max) - a_star * c1)
    return d if a >= 0.0 else -d


def predict_settled(v: float, a: float, j: float, k3: float, k23: float, j_max: float, s_max: float):
    """Predicted settled acceleration and velocity ``(a_p, v_p)`` of one axis of the chain.

    ``a_p = a + settle_increment(j, k3, s_max)``; ``v_p = v + settle_velocity(a_p, ...)`` plus,
    when the jerk still pushes the acceleration away from zero (``a j > 0``), the velocity
    gained while the jerk itself is braked at ``s_max``: ``a j / s_max + j^3 / (3 s_max^2)``.
    """
    a_p = a + settle_increment(j, k3, s_max)
    v_p = v + settle_velocity(a_p, k23, j_max, s_max)
    if a * j > 0.0:
        aj = j if j >= 0.0 else -j
        v_p += a * aj / s_max + j * j * j / (3.0 * s_max * s_max)
    return a_p, v_p
