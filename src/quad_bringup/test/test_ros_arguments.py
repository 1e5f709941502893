"""ProcessGroup's ROS arguments: a ``-p`` override must beat the vehicle file's value of the same parameter,
including when the file has a ``/**:`` section (config/hummingbird.yaml has one). Before the overrides were
node-qualified, the file silently won (the AHRS-restart test's 8 s fallback hover ran as 3 s; the GPS
profile's slower position gains were never applied)."""
import rclpy
from rclpy.context import Context
from rclpy.node import Node

from quad_bringup.process_group import ros_arguments
from quad_bringup.stack import config_dir


def _value(args, node, name, default):
    ctx = Context()
    rclpy.init(args=args, context=ctx)
    try:
        n = Node(node, context=ctx)
        try:
            return n.declare_parameter(name, default).value
        finally:
            n.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)


def test_override_beats_the_vehicle_file():
    f = config_dir() / "hummingbird.yaml"
    name = "supervisor.fallback_hover_time"
    assert _value(ros_arguments("rate_controller", f), "rate_controller", name, 1.0) == 3.0   # from the file
    args = ros_arguments("rate_controller", f, {name: 8.0})
    assert _value(args, "rate_controller", name, 1.0) == 8.0


def test_override_of_a_parameter_not_in_the_file():
    f = config_dir() / "hummingbird.yaml"
    assert _value(ros_arguments("simulator", f, {"speed": 0.3}), "simulator", "speed", 1.0) == 0.3
