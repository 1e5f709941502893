"""quad_common.finite_check: every check gives math.isfinite's answer per element (rows_finite also where
finite values of an extreme size overflow its sum); seq_finite answers False, never raises, for what is not
a sequence of numbers."""
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quad_common.finite_check import finite, rows_finite, seq_finite


def test_finite_rows_pass_and_any_nan_or_inf_fails():
    assert rows_finite([(1.0, -2.0, 3.0), [0.5]])
    for bad in (math.nan, math.inf, -math.inf):
        assert not rows_finite([(1.0, 2.0), (3.0, bad)])


def test_finite_values_that_overflow_the_sum_are_finite():
    assert rows_finite([(1e308, 1e308), (1e308,)])            # the sum is inf, every value finite
    assert rows_finite([(1e308, 1e308, -1e308, -1e308)])       # inf - inf: NaN, every value finite
    assert not rows_finite([(1e308, 1e308), (math.nan,)])


def test_a_non_number_raises_type_error():
    with pytest.raises(TypeError):
        rows_finite([(1.0, "x")])


def test_seq_finite_answers_false_for_anything_that_is_not_a_finite_number_sequence():
    assert seq_finite([1.0, 2, -3.5]) and seq_finite((0.0,)) and seq_finite(np.array([1.0, 2.0]))
    assert seq_finite([np.float32(1.0), np.float64(-2.0)]) and seq_finite([])
    for bad in ([1.0, math.nan], (math.inf,), np.array([0.0, -np.inf]), [1.0, "2.0"], "12", b"12",
                1.0, None, np.float64(1.0), np.array(1.0), [1.0, None], [[1.0]], [1j]):
        assert not seq_finite(bad), bad


def test_finite_is_math_isfinite_per_argument():
    assert finite() and finite(1.0, -2, 0.0)
    assert not finite(1.0, math.nan) and not finite(-math.inf)
    with pytest.raises(TypeError):
        finite("x")


@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=12))
def test_the_checks_agree_with_math_isfinite_per_element(xs):
    want = all(math.isfinite(x) for x in xs)
    assert seq_finite(xs) is want and seq_finite(np.array(xs, dtype=float)) is want
    assert rows_finite([xs]) is want and finite(*xs) is want
