"""The vision delay between the estimator nodes: the position observer publishes the delay it fuses its
fixes with (``vision/delay``), and the ``ahrs`` node fuses the same samples' heading at the stamp minus
it, as the navigation core does in one process."""
import math

import pytest


@pytest.fixture
def ros_context():
    import rclpy
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx)
    try:
        yield ctx
    finally:
        rclpy.shutdown(context=ctx)


def _pose(t):
    from geometry_msgs.msg import PoseStamped
    from quad_common.timeutil import fill_stamp
    m = PoseStamped()
    m.header.frame_id = "map"
    fill_stamp(m.header.stamp, t)
    m.pose.position.z = 1.0
    m.pose.orientation.w = 1.0
    return m


def test_the_observer_node_publishes_the_delay_its_fixes_are_fused_with(ros_context):
    from rclpy.parameter import Parameter
    from quad_estimation.position_observer_node import PositionObserverNode
    node = PositionObserverNode(context=ros_context,
                                parameter_overrides=[Parameter("vision_delay.initial", value=0.05)])
    try:
        t0 = node.now_s()
        node._on_vision(_pose(t0))
        assert node.delay_out.last == pytest.approx(0.05)
    finally:
        node.destroy_node()


def test_the_ahrs_node_fuses_the_heading_at_the_stamp_minus_the_published_delay(ros_context):
    from std_msgs.msg import Float64
    from quad_estimation.ahrs_node import AhrsNode
    node = AhrsNode(context=ros_context)
    try:
        seen = []
        node.est.push_vision = lambda t, r, yaw: seen.append(t)
        t0 = node.now_s()
        node._on_vision(_pose(t0))
        node._on_vision_delay(Float64(data=0.05))
        node._on_vision(_pose(t0 + 0.01))
        for bad in (math.nan, -0.1, 5.0):                    # refused, counted, the last good value kept
            node._on_vision_delay(Float64(data=bad))
        node._on_vision(_pose(t0 + 0.02))
        assert seen == pytest.approx([t0, t0 + 0.01 - 0.05, t0 + 0.02 - 0.05])
    finally:
        node.destroy_node()
