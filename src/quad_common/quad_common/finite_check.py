"""Finiteness checks of the cores' input guards, written once.

* :func:`finite` - every scalar argument is a finite number (``math.isfinite`` per argument; a non-number
  raises TypeError).
* :func:`seq_finite` - every element of one sequence (a list, tuple or numpy array) is a finite number;
  anything else (a non-number element, a string, a scalar, ``None``) answers False instead of raising: the
  guard of inputs that arrive from outside (commands, estimates, IMU samples).
* :func:`rows_finite` - every float of a few short sequences, with one sum: a NaN or an infinity makes
  the sum non-finite. Finite values of an extreme size can overflow the sum too, so only a non-finite sum
  is looked at element by element; the answer is always that of ``math.isfinite`` per element.

Pure Python, no rclpy.
"""
from __future__ import annotations

import math

import numpy as np

_isf = math.isfinite


def finite(*xs) -> bool:
    """Every scalar in ``xs`` is a finite number. Raises TypeError for a non-number."""
    for x in xs:
        if not _isf(x):
            return False
    return True


def seq_finite(a) -> bool:
    """Every element of the sequence ``a`` (list, tuple, numpy array) is a finite number; False for a
    non-number element or anything that is not a sequence of numbers (never raises)."""
    if type(a) is np.ndarray:
        a = a.tolist()
        if type(a) is not list:              # a 0-d array: a scalar, not a sequence
            return False
    elif isinstance(a, (str, bytes, bytearray)):
        return False
    try:
        if _isf(sum(a)):                     # as rows_finite, one sequence
            return True
        for x in a:
            if not _isf(x):
                return False
        return True
    except (TypeError, ValueError):
        return False


def rows_finite(rows) -> bool:
    """Every element of every sequence in ``rows`` is a finite number. Raises TypeError for a non-number
    (as ``math.isfinite`` does)."""
    if _isf(sum(map(sum, rows))):
        return True
    for a in rows:
        for x in a:
            if not _isf(x):
                return False
    return True
