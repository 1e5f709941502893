"""GPS fix / velocity pairing at the EKF node's boundary (either arrival order, lost partner)."""
from quad_estimation.gps_pairing import GpsPairer


def fix(t):
    return (t, 48.0, 11.0, 480.0, None)


def test_fix_first_waits_for_its_velocity_and_is_fused_jointly():
    p = GpsPairer(wait_s=0.02)
    assert p.offer_fix(fix(1.0), t_now=1.1) == []          # held: its velocity is not there yet
    assert p.poll(1.105) == []
    out = p.offer_vel(1.0, (0.1, 0.2, 0.3))
    assert out == [(fix(1.0), (0.1, 0.2, 0.3))]
    assert p.poll(2.0) == [] and (p.paired, p.alone) == (1, 0)


def test_velocity_first_is_picked_up_by_its_fix():
    p = GpsPairer()
    assert p.offer_vel(1.0, (1.0, 0.0, 0.0)) == []
    assert p.offer_fix(fix(1.0), t_now=1.1) == [(fix(1.0), (1.0, 0.0, 0.0))]


def test_fix_without_velocity_is_fused_alone_after_the_wait():
    p = GpsPairer(wait_s=0.02)
    p.offer_fix(fix(1.0), t_now=1.1)
    assert p.poll(1.119) == []
    assert p.poll(1.12) == [(fix(1.0), None)]
    assert p.poll(1.2) == [] and p.alone == 1


def test_velocity_of_another_epoch_is_not_paired():
    p = GpsPairer(wait_s=0.02)
    p.offer_vel(0.8, (1.0, 0.0, 0.0))                        # the previous epoch's velocity
    assert p.offer_fix(fix(1.0), t_now=1.1) == []
    assert p.poll(1.2) == [(fix(1.0), None)]


def test_a_second_fix_flushes_the_waiting_one():
    p = GpsPairer(wait_s=10.0)
    p.offer_fix(fix(1.0), t_now=1.1)
    assert p.offer_fix(fix(1.2), t_now=1.3) == [(fix(1.0), None)]
    assert p.offer_vel(1.2, (0.0, 1.0, 0.0)) == [(fix(1.2), (0.0, 1.0, 0.0))]


def test_fix_before_the_filter_has_a_time_is_not_held_forever():
    p = GpsPairer(wait_s=0.02)
    p.offer_fix(fix(1.0), t_now=float("nan"))
    assert p.poll(0.0) == [(fix(1.0), None)]
