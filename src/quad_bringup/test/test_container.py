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
