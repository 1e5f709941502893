"""ImuStreamCounter: the raw IMU samples a node received and the ones it missed, from the stamps alone."""
import math

from quad_estimation.imu_stream import ImuStreamCounter


def test_counts_missing_samples_and_gaps():
    c = ImuStreamCounter()
    for k in range(1000):
        if k in (10, 11, 12, 500):
            continue
        c.push(k * 0.001)
    d = c.diagnostics()
    assert d == {"imu_received": 996, "imu_missing": 4, "imu_gaps": 2, "imu_out_of_order": 0}


def test_out_of_order_and_non_finite_change_nothing_else():
    c = ImuStreamCounter()
    for t in (0.0, 0.001, 0.001, 0.0005, math.nan, math.inf, 0.002):
        c.push(t)
    assert (c.received, c.missing, c.gaps, c.out_of_order) == (3, 0, 0, 4)


def test_a_given_period_counts_the_first_gap_too():
    c = ImuStreamCounter(0.001)
    for t in (0.0, 0.003, 0.004):          # the smallest step seen would call 0.003 s the period
        c.push(t)
    assert (c.missing, c.gaps) == (2, 1)
