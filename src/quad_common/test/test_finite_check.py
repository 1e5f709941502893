"""rows_finite: the one-sum finiteness check gives math.isfinite's answer per element, also where finite
values of an extreme size overflow the sum."""
import math

import pytest

from quad_common.finite_check import rows_finite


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
