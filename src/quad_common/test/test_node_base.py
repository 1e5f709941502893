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
