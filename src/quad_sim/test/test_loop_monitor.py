"""quad_sim.loop_monitor: the plant's closed-loop latency window (published -> answered)."""
import pytest

from quad_sim.loop_monitor import LoopMonitor


def test_latency_percentiles_counts_and_unmatched_answers():
    m = LoopMonitor(pending=8)
    for k in range(100):                      # sample k answered after (k + 1) * 0.1 ms
        m.sent(k, wall=1.0 + k)
        assert m.answer(k, wall=1.0 + k + (k + 1) * 1e-4) == pytest.approx((k + 1) * 1e-4)
    m.sent(500, wall=0.0)                     # published, never answered: dropped
    assert m.answer(999, wall=1.0) is None    # never published
    s = m.stats()
    assert (s["published"], s["answered"], s["unmatched"]) == (101, 100, 1)
    assert s["p50_ms"] == pytest.approx(5.0, abs=0.011) and 9.89 <= s["p99_ms"] <= 10.0
    assert s["max_ms"] == pytest.approx(10.0)
    m.reset()
    assert m.stats()["published"] == 0 and m.percentile(50.0) is None


def test_pending_samples_are_bounded():
    m = LoopMonitor(pending=4)
    for k in range(10):
        m.sent(k, wall=float(k))
    assert m.answer(0, wall=20.0) is None     # evicted: the oldest of more than 4 pending
    assert m.answer(9, wall=9.5) == pytest.approx(0.5)
    assert m.percentile(100.0) == pytest.approx(0.5)
