"""quad_bringup.container: the node class behind a `ros2 run` name, and clear errors."""
import json

import pytest

from quad_bringup.container import main, node_class


def test_executable_name_resolves_to_its_node_class():
    from quad_control.rate_controller_node import RateControllerNode
    from quad_estimation.ahrs_node import AhrsNode
    from quad_sim.simulator_node import SimulatorNode

    assert node_class("quad_control", "rate_controller") is RateControllerNode
    assert node_class("quad_estimation", "ahrs") is AhrsNode
    assert node_class("quad_sim", "simulator") is SimulatorNode


def test_unknown_executable_is_a_clear_error(tmp_path, capsys):
    with pytest.raises(LookupError, match="no executable 'nope'"):
        node_class("quad_control", "nope")
    spec = tmp_path / "spec.json"
    spec.write_text(json.dumps([{"package": "quad_control", "executable": "nope", "ros_args": []}]))
    assert main(["--spec", str(spec)]) == 2
    assert "no executable 'nope' in package 'quad_control'" in capsys.readouterr().err


def test_compose_groups(tmp_path):
    """--compose: plain names form one container, a comma-separated argument another; 'all' is every node
    no group names but the simulator; the simulator joins only when named; each group most urgent first."""
    from quad_bringup.stack import Stack, StackOptions

    def groups(*compose):
        return Stack(StackOptions(compose=compose), tmp_path).composed()

    outer = ["ahrs", "position_observer", "reference_model", "position_controller"]
    assert groups() == []
    assert groups("all") == [["rate_controller"] + outer]
    assert groups("simulator", "all") == [["rate_controller", "simulator"] + outer]   # rt_priority first
    assert groups("simulator,rate_controller", "all") == [["rate_controller", "simulator"], outer]
    assert groups("ahrs", "rate_controller") == [["rate_controller", "ahrs"]]
    assert Stack.container_name(0) == "container" and Stack.container_name(1) == "container_2"
    with pytest.raises(ValueError, match="no such node"):
        groups("simulator,nope")
    with pytest.raises(ValueError, match="more than one group"):
        groups("ahrs,rate_controller", "ahrs")
