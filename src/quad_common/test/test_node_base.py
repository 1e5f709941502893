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
