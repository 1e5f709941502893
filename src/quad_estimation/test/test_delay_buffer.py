"""Delay buffer edge cases and stamp classification (thesis §8.1.1 delay handling)."""
import math

import pytest

from quad_estimation import health as H
from quad_estimation.delay_buffer import DelayBuffer, stamp_rejection


def filled(n=10, cap=5, dt=0.001):
    b = DelayBuffer(cap)
    for k in range(n):
        assert b.push(k * dt, ("x", k))
    return b


def test_ring_keeps_the_newest_entries():
    b = filled(n=10, cap=5)
    assert len(b) == 5
    assert b.oldest_t == pytest.approx(0.005)
    assert b.newest_t == pytest.approx(0.009)
    assert [b.at(i)[1] for i in range(5)] == [5, 6, 7, 8, 9]


def test_lookup_older_than_the_buffer_is_minus_one():
    b = filled(n=10, cap=5)
    assert b.find(0.0049) == -1
    assert b.bracket(0.001) == (-1, 0.0)
    assert b.find(0.005) == 0
    assert stamp_rejection(0.004, now=0.009, oldest=b.oldest_t, last_accepted=None) == H.TOO_OLD


def test_find_and_bracket_interpolate_between_entries():
    b = filled(n=10, cap=8)
    i, w = b.bracket(0.0065)
    assert b.t_at(i) == pytest.approx(0.006)
    assert w == pytest.approx(0.5)
    # at/after the newest entry: the newest index with weight 0
    assert b.bracket(0.5) == (len(b) - 1, 0.0)
    # binary search agrees with a linear scan everywhere
    for k in range(2, 100):
        t = k * 1e-4
        lin = max((j for j in range(len(b)) if b.t_at(j) <= t), default=-1)
        assert b.find(t) == lin


def test_out_of_order_push_is_refused_and_duplicate_stamp_replaces():
    b = filled(n=4, cap=10)
    assert not b.push(0.001, "late")            # older than the newest: refused
    assert b.at(1) == ("x", 1)
    assert b.push(0.003, "again")                # same stamp as the newest: replaces it
    assert len(b) == 4 and b.at(3) == "again"
    assert not b.push(math.nan, "nan")


def test_set_overwrites_payload():
    b = filled(n=6, cap=4)
    b.set(0, "y")
    assert b.at(0) == "y" and b.t_at(0) == pytest.approx(0.002)


def test_stamp_rejection_reasons():
    kw = dict(now=1.0, oldest=0.7, future_tol=1e-3)
    assert stamp_rejection(math.nan, last_accepted=None, **kw) == H.NAN
    assert stamp_rejection(1.01, last_accepted=None, **kw) == H.FUTURE
    assert stamp_rejection(1.0005, last_accepted=None, **kw) is None      # within the tolerance
    assert stamp_rejection(0.9, last_accepted=0.9, **kw) == H.DUPLICATE
    assert stamp_rejection(0.85, last_accepted=0.9, **kw) == H.OUT_OF_ORDER
    assert stamp_rejection(0.6, last_accepted=None, **kw) == H.TOO_OLD
    assert stamp_rejection(0.95, last_accepted=0.9, **kw) is None
    assert stamp_rejection(0.8, now=1.0, oldest=math.nan, last_accepted=None) == H.TOO_OLD  # empty history


def test_health_counters_and_message_mapping():
    h = H.EstimatorHealth("x", ("vision",))
    assert h.reject("vision", H.GATED, (1.0, 2.0, 3.0), 50.0) is False
    h.reject("vision", H.TOO_OLD)
    h.reject("vision", H.DUPLICATE)
    h.accept("vision", 2.0, (0.1,), 1.0)
    assert h.count("vision") == 3 and h.count(reason=H.GATED) == 1
    m = h.msg_counts()
    assert m == {"accepted": 1, "rejected_nan": 0, "rejected_future": 0, "rejected_old": 1, "rejected_gate": 1,
                 "rejected_other": 1}
    assert h.age("vision", 2.5) == pytest.approx(0.5) and h.age("gps", 1.0) == math.inf
    with pytest.raises(ValueError):
        h.reject("vision", "because")
    with pytest.raises(ValueError):
        h.set_status("MAYBE")
