"""TIMESYNC offset estimation against a simulated vehicle clock with random link delays."""
import random

import pytest

from quad_mavlink.timesync import SOURCE_ARRIVAL, SOURCE_NONE, SOURCE_TIMESYNC, TimeSync

OFFSET = 1_700_000_000_000_000_000 - 12_345_678_901   # local - vehicle (ns)


def _exchange(ts, t_local, rng, up_ms=(0.1, 2.0), down_ms=(0.1, 2.0)):
    tc1, ts1 = ts.request(t_local)
    assert tc1 == 0
    t_arrive = t_local + int(rng.uniform(*up_ms) * 1e6)
    vehicle_tc1 = t_arrive - OFFSET
    t_back = t_arrive + int(rng.uniform(*down_ms) * 1e6)
    return ts.on_answer(vehicle_tc1, ts1, t_back)


def test_converges_to_the_offset_within_the_delay_asymmetry():
    rng = random.Random(1)
    ts = TimeSync()
    t = 1_700_000_000_000_000_000
    for _ in range(40):
        assert _exchange(ts, t, rng)
        t += 100_000_000
    assert ts.source == SOURCE_TIMESYNC and ts.synced
    assert abs(ts.offset_ns - OFFSET) < 0.5e6          # 0.5 ms with up to 1.9 ms delay asymmetry
    v = 12_000_000_000
    assert abs(ts.to_vehicle_ns(ts.to_local_ns(v)) - v) <= 1


def test_long_round_trips_and_foreign_answers_are_ignored():
    rng = random.Random(2)
    ts = TimeSync(max_rtt_s=0.01)
    t = 10**18
    assert not _exchange(ts, t, rng, up_ms=(8, 9), down_ms=(8, 9))
    assert ts.rejected_rtt == 1 and ts.source == SOURCE_NONE
    assert not ts.on_answer(5, 123456, t)            # not our request
    assert ts.foreign == 1


def test_clock_jump_restarts_the_estimate():
    rng = random.Random(3)
    ts = TimeSync(n_reset=3)
    t = 10**18
    for _ in range(10):
        _exchange(ts, t, rng)
        t += 10**8
    before = ts.offset_ns
    global OFFSET
    saved = OFFSET
    try:
        OFFSET = saved + 5 * 10**9        # the vehicle rebooted: its clock restarted
        res = [_exchange(ts, t + i * 10**8, rng) for i in range(3)]
        assert res == [False, False, True] and ts.resets == 1
        assert abs(ts.offset_ns - OFFSET) < 2e6 and abs(ts.offset_ns - before) > 4e9
    finally:
        OFFSET = saved


def test_coarse_arrival_mapping_until_the_first_answer():
    ts = TimeSync()
    ts.coarse(vehicle_ns=5_000_000, now_ns=1_000_005_000_000)
    assert ts.source == SOURCE_ARRIVAL
    assert ts.to_local_ns(5_000_000) == 1_000_005_000_000
    ts.coarse(vehicle_ns=0, now_ns=0)          # only the first call counts
    assert ts.to_local_ns(5_000_000) == 1_000_005_000_000
    assert TimeSync.answer(77, 99) == (99, 77)
    with pytest.raises(ValueError):
        TimeSync(alpha=0.0)
