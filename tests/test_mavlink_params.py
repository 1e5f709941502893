"""An integer value for a float parameter of the bridge is accepted: ``-p thrust_full_scale:=14`` (what a user
types, an INTEGER for rclpy) starts the bridge with the double 14.0 and says so, instead of refusing it."""
from quad_mavlink.link import free_udp_port


def test_integer_for_float_parameter_on_the_command_line_is_accepted(group, probe):
    from rcl_interfaces.msg import ParameterType
    from rcl_interfaces.srv import GetParameters

    port = free_udp_port()
    group.start("mavlink_bridge", "quad_mavlink", "mavlink_bridge",
                params={"url": f"udpin:127.0.0.1:{port}", "thrust_full_scale": 14, "status_rate": 3})
    node = group.nodes["mavlink_bridge"]
    cli = probe.node.create_client(GetParameters, "/mavlink_bridge/get_parameters")
    assert probe.spin_until(lambda: cli.service_is_ready() or not node.running(), 60.0), node.log_text()[-2000:]
    assert node.running(), node.log_text()[-2000:]
    fut = cli.call_async(GetParameters.Request(names=["thrust_full_scale", "status_rate"]))
    assert probe.spin_until(fut.done, 20.0)
    full, rate = fut.result().values
    assert full.type == ParameterType.PARAMETER_DOUBLE and full.double_value == 14.0, full
    assert rate.type == ParameterType.PARAMETER_DOUBLE and rate.double_value == 3.0, rate
    log = node.log_text()
    assert "invalid parameter" not in log and "Traceback" not in log, log[-2000:]
