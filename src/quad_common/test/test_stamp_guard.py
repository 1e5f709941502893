"""timeutil.StampGuard (which input stamps a node accepts) and the header checks QuadNode puts in front
of every subscription callback (frame ids, stamps, counted through reject())."""
from types import SimpleNamespace

import pytest

from quad_common.timeutil import (STAMP_DUPLICATE, STAMP_FUTURE, STAMP_INVALID, STAMP_OUT_OF_ORDER,
                                  STAMP_TOO_OLD, StampGuard, stamp_checked)


class FakeClock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def feed(g, topic, t):
    why = g.check(topic, t)
    if why is None:
        g.accept(topic, t)
    return why


def test_far_future_glitch_rejected_and_stream_goes_on():
    clk = FakeClock()
    g = StampGuard(clock=clk)
    for k in range(100):
        clk.t += 0.001
        assert feed(g, "imu", 10.0 + 0.001 * k) is None
    assert feed(g, "imu", 10.0 + 1e4) == STAMP_FUTURE       # one glitch: not the node's time
    for k in range(100, 200):
        clk.t += 0.001
        assert feed(g, "imu", 10.0 + 0.001 * k) is None      # no stall afterwards
    assert g.jumps == 0


def test_duplicate_out_of_order_too_old_invalid():
    clk = FakeClock()
    g = StampGuard(clock=clk)
    assert feed(g, "imu", 5.0) is None
    assert feed(g, "vision", 4.96) is None                   # a delayed capture stamp is fine
    assert feed(g, "imu", 5.0) == STAMP_DUPLICATE
    assert feed(g, "imu", 4.99) == STAMP_OUT_OF_ORDER
    assert feed(g, "vision", 4.95) == STAMP_OUT_OF_ORDER
    assert feed(g, "gps", 3.5) == STAMP_TOO_OLD              # more than past_s behind the node's time
    assert feed(g, "gps", 4.5) is None
    assert g.check("imu", -1.0) == STAMP_INVALID
    assert g.check("imu", float("nan")) == STAMP_INVALID


def test_slow_or_resumed_stream_is_not_future():
    """The allowance grows with the wall time since the node's time last advanced (sim time runs at most
    rate_max x real time): a 5 Hz topic alone, or a stream resumed after a 3 s pause, passes."""
    clk = FakeClock()
    g = StampGuard(clock=clk)
    for k in range(20):
        assert feed(g, "gps", 1.0 + 0.2 * k) is None
        clk.t += 0.2
    clk.t += 3.0
    assert feed(g, "gps", 1.0 + 0.2 * 20 + 3.0) is None


def test_samples_dropped_during_a_slow_callback_are_not_future():
    """A callback busy for 0.3 s (start-up) lets the depth-10 queue drop 0.29 s of samples; the next one
    is that much newer, arriving right after the slow one was accepted (measured in a lockstep flight)."""
    clk = FakeClock()
    g = StampGuard(clock=clk)
    assert feed(g, "imu", 1.0) is None
    assert g.check("imu", 1.001) is None
    clk.t += 0.3                                   # the callback of the 1.001 sample takes 0.3 s
    g.accept("imu", 1.001)
    clk.t += 0.0001
    assert feed(g, "imu", 1.292) is None


def test_real_time_jump_reanchors_after_a_consistent_stream():
    """A simulator reset / vehicle reboot (time goes back) or a jump forward is adopted after `confirm`
    consecutive plausible samples; a scatter of bad stamps never is."""
    clk = FakeClock()
    g = StampGuard(clock=clk, confirm=5)
    for k in range(50):
        clk.t += 0.001
        feed(g, "imu", 100.0 + 0.001 * k)
    out = []
    for k in range(10):                                      # reset: time restarts near 0
        clk.t += 0.001
        out.append(feed(g, "imu", 0.001 * (k + 1)))
    assert out[:4] == [STAMP_OUT_OF_ORDER] * 4 and out[4:] == [None] * 6 and g.jumps == 1
    assert feed(g, "vision", 0.002) is None                  # other topics follow the new time
    # scattered glitches (not increasing) never re-anchor
    for t in (500.0, 300.0, 800.0, 200.0, 900.0, 100.0, 700.0):
        assert g.check("imu", t) == STAMP_FUTURE
    assert g.jumps == 1


def test_exempt_topics():
    assert stamp_checked("imu/data_raw") and stamp_checked("odom") and stamp_checked("/quad1/vision/pose")
    assert not stamp_checked("goal_pose") and not stamp_checked("/quad1/trajectory")


# ---------------------------------------------------------------- the QuadNode wrapper (in process)
@pytest.fixture(scope="module")
def node():
    import rclpy

    from quad_common.node_base import QuadNode
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx)
    n = QuadNode("header_check_test", vehicle=False, context=ctx)
    yield n
    n.destroy_node()
    rclpy.shutdown(context=ctx)


def test_quadnode_checks_frames_and_stamps_before_the_callback(node):
    from geometry_msgs.msg import AccelStamped
    from sensor_msgs.msg import Imu

    from quad_common import msg_conv as C

    seen = []

    def on_imu(msg):
        r = C.imu_from_msg(msg)
        if r is None:
            node.reject("imu/data_raw", "non-finite")
            return
        seen.append(r[0])

    # what create_subscription puts in front of the callback (called directly: no DDS needed)
    sub = SimpleNamespace(callback=node._checked_callback(Imu, "imu/data_raw", on_imu))
    acc = SimpleNamespace(callback=node._checked_callback(AccelStamped, "accel/world", lambda m: seen.append(m)))

    def imu(t, frame="base_link", ax=0.0):
        m = Imu()
        m.header.frame_id = frame
        m.header.stamp.sec, m.header.stamp.nanosec = int(t), int(round((t - int(t)) * 1e9))
        m.linear_acceleration.x, m.linear_acceleration.z = ax, 9.81
        m.orientation_covariance[0] = -1.0
        return m

    sub.callback(imu(10.0))
    sub.callback(imu(10.004))
    sub.callback(imu(10.008, frame="NED"))                  # wrong frame: counted, not seen
    sub.callback(imu(1e4))                                   # far future: counted, not seen
    sub.callback(imu(10.012, ax=1.7976931348623157e308))     # the reader's reason replaces "non-finite"
    sub.callback(imu(10.016))                                # the stream goes on
    sub.callback(imu(10.016))                                # duplicate
    sub.callback(imu(10.02, frame=""))                       # empty frame: accepted, counted as unset
    m = AccelStamped()
    m.header.frame_id = "odom"
    acc.callback(m)                                          # a vector-only reader: covered here
    assert seen == [10.0, 10.004, 10.016, 10.02]
    rj = node.rejected
    assert rj["imu/data_raw:wrong frame_id"] == 1
    assert rj["imu/data_raw:stamp in the future"] == 1
    assert rj["imu/data_raw:out of range"] == 1
    assert rj["imu/data_raw:stamp duplicate"] == 1
    assert rj["accel/world:wrong frame_id"] == 1
    assert "imu/data_raw:non-finite" not in rj
    assert node.frame_unset == {"imu/data_raw": 1}
    assert node.stamp_guard.latest == pytest.approx(10.02)
