"""Finiteness of many floats at once, for the per-sample paths of the cores.

:func:`rows_finite` tells whether every float of a few short sequences is finite with one sum: a NaN or
an infinity makes the sum non-finite. Finite values of an extreme size can overflow the sum too, so only
a non-finite sum is looked at element by element; the answer is always that of ``math.isfinite`` per
element. Pure Python, no rclpy.
"""
from __future__ import annotations

import math


def rows_finite(rows) -> bool:
    """Every element of every sequence in ``rows`` is a finite number. Raises TypeError for a non-number
    (as ``math.isfinite`` does)."""
    if math.isfinite(sum(map(sum, rows))):
        return True
    isf = math.isfinite
    for a in rows:
        for x in a:
            if not isf(x):
                return False
    return True
