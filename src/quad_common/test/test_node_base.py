"""quad_common.node_base.QuadNode: a constructor that fails destroys the half-built node."""
import pytest


def test_failed_constructor_destroys_the_half_built_node():
    import rclpy
    from std_msgs.msg import Empty

    from quad_common.node_base import QuadNode
    from quad_common.params import ParamError, ParamSpec

    built = []

    class Bad(QuadNode):
        def __init__(self, **kw):
            super().__init__("failed_init_test", [ParamSpec("rate", 10.0, "a rate (Hz)", 1.0, 100.0)],
                             vehicle=False, **kw)
            built.append(self)
            self.create_publisher(Empty, "failed_init_out", 1)
            raise ParamError("refused after the publisher was made")

    class Good(QuadNode):
        def __init__(self, **kw):
            super().__init__("good_init_test", vehicle=False, **kw)

    ctx = rclpy.context.Context()
    rclpy.init(context=ctx)
    try:
        with pytest.raises(ParamError, match="refused after"):
            Bad(context=ctx)
        (bad,) = built
        assert list(bad.publishers) == [] and list(bad.timers) == []      # destroyed, not left to the GC
        with pytest.raises(ParamError, match="out of range"):            # QuadNode's own declaration
            Bad(context=ctx, parameter_overrides=[rclpy.parameter.Parameter("rate", value=0.5)])
        assert len(built) == 1
        good = Good(context=ctx)                                         # a working node is untouched
        assert len(list(good.publishers)) >= 1 and len(list(good.timers)) >= 1
        good.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)


@pytest.mark.parametrize("spin_mode", ["future", "once"])
def test_spin_survives_failing_callbacks_dispatches_and_stops_on_shutdown(monkeypatch, spin_mode):
    """node_base.spin: a raising callback is counted and logged, the other callbacks keep running, and a
    shutdown of the context ends the loop promptly (both QUAD_SPIN modes of the events executor)."""
    import time

    import rclpy
    from std_msgs.msg import Float64

    from quad_common.node_base import QuadNode, spin

    monkeypatch.setenv("QUAD_SPIN", spin_mode)
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx)
    calls = {"bad": 0, "good": 0, "msgs": 0}
    ended = {}
    try:
        n = QuadNode("spin_test", vehicle=False, context=ctx)
        pub = n.create_publisher(Float64, "spin_test_topic", 10)

        def bad():
            calls["bad"] += 1
            raise ValueError("boom")

        def good():
            calls["good"] += 1
            pub.publish(Float64(data=1.0))
            if calls["msgs"] >= 20:
                ended["t"] = time.monotonic()
                rclpy.shutdown(context=ctx)

        def on_msg(m):
            calls["msgs"] += 1

        n.create_timer(0.01, bad)
        n.create_timer(0.005, good)
        n.create_subscription(Float64, "spin_test_topic", on_msg, 10)
        t0 = time.monotonic()
        spin(n)
        t1 = time.monotonic()
        assert calls["msgs"] >= 20 and calls["good"] >= 20
        assert calls["bad"] >= 2 and n.rejected["callback:exception"] == calls["bad"]
        assert t1 - ended["t"] < 0.5 and t1 - t0 < 20.0
        n.destroy_node()
    finally:
        if ctx.ok():
            rclpy.shutdown(context=ctx)


def test_state_subscriptions_skip_to_the_newest_sample_streams_keep_a_queue():
    """QOS_LATEST (state topics) hands a reader that fell behind only the newest message; QOS_CONTROL
    (sample streams: the rate loop answers every IMU sample) keeps the last 10 for it."""
    import time

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import Float64

    from quad_common.node_base import QOS_CONTROL, QOS_LATEST

    ctx = rclpy.context.Context()
    rclpy.init(context=ctx)
    try:
        node = rclpy.create_node("qos_latest_test", context=ctx)
        got = {"latest": [], "control": []}
        pub_l = node.create_publisher(Float64, "qos_latest_state", QOS_CONTROL)
        pub_c = node.create_publisher(Float64, "qos_latest_samples", QOS_CONTROL)
        node.create_subscription(Float64, "qos_latest_state", lambda m: got["latest"].append(m.data), QOS_LATEST)
        node.create_subscription(Float64, "qos_latest_samples", lambda m: got["control"].append(m.data), QOS_CONTROL)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        t_end = time.monotonic() + 10.0
        while (pub_l.get_subscription_count() < 1 or pub_c.get_subscription_count() < 1) and time.monotonic() < t_end:
            ex.spin_once(timeout_sec=0.05)
        for i in range(6):                       # the reader is busy: nothing is taken meanwhile
            pub_l.publish(Float64(data=float(i)))
            pub_c.publish(Float64(data=float(i)))
        time.sleep(0.3)
        t_end = time.monotonic() + 3.0
        while len(got["control"]) < 6 and time.monotonic() < t_end:
            ex.spin_once(timeout_sec=0.05)
        for _ in range(10):
            ex.spin_once(timeout_sec=0.02)
        assert got["control"] == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]
        assert got["latest"] == [5.0]
        ex.shutdown()
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
