"""Parameter robustness of every node (issue "Parameters"), on the real executables:

* at start, an out-of-range or wrong-type value makes the process exit with code 2 and the message
  ``[ERROR] invalid parameter: ...`` naming the parameter (no traceback);
* at run time, ``set_parameters`` through the node's ``rcl_interfaces/srv/SetParameters`` service
  refuses the same values (``successful=False`` with a reason naming the parameter), refuses
  read-only and undeclared names and non-finite list elements, refuses gains that the start-up check
  refuses (time-scale separation), and accepts a valid change;
* an unknown key in the YAML parameter file is reported (warning naming the key) and the node runs.

CI runs a representative subset (every node: at least one range and one type violation at start,
run-time checks on every node); ``bench/robustness.py`` sweeps every declared parameter.
The node processes of one group start concurrently (the machine has 2 shared cores).
"""
from __future__ import annotations

import math
import time
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
PARAMS_FILE = ROOT / "config" / "hummingbird.yaml"

#: node key -> (package, executable, extra params for a quick, cheap live instance)
NODES = {
    "simulator": ("quad_sim", "simulator", {"sim_duration": 0.5}),
    "ahrs": ("quad_estimation", "ahrs", {}),
    "position_observer": ("quad_estimation", "position_observer", {}),
    "ekf": ("quad_estimation", "ekf", {}),
    "reference_model": ("quad_reference", "reference_model", {}),
    "position_controller": ("quad_control", "position_controller", {}),
    "rate_controller": ("quad_control", "rate_controller", {}),
}

#: (node, parameter, bad value, what is wrong). Each value is written into the node's section of a copy of
#: config/hummingbird.yaml (a node section wins over ``-p``, which ROS files under ``/**``).
START_VIOLATIONS = [
    ("simulator", "speed", 100.0, "range"),
    ("simulator", "seed", "abc", "type: string for an integer"),
    ("simulator", "vehicle.mass", -1.0, "range (shared vehicle block)"),
    ("simulator", "initial_position", [1.0, 2.0], "list length"),
    ("simulator", "clock_mode", "warp", "choice"),
    ("ahrs", "status_rate", 1e9, "range"),
    ("ahrs", "calibration_time", "fast", "type: string for a float"),
    ("ahrs", "ahrs.k_norm", -5.0, "range (core block)"),
    ("position_observer", "rate_hz", 0.0, "range"),
    ("position_observer", "bias_calibration_time", True, "type: bool for a float"),
    ("ekf", "rate_hz", 5000.0, "range"),
    ("ekf", "use_vision", 1, "type: integer for a bool"),
    ("ekf", "ekf.gps_pos_std", [3.0, 3.0, -5.0], "range of a list element"),
    ("reference_model", "omega", 50.0, "range"),
    ("reference_model", "odom_timeout", [1.0, 2.0], "type: list for a float"),
    ("position_controller", "rate_hz", 1.0, "range"),
    ("position_controller", "design", 7, "type: integer for a string"),
    ("position_controller", "gains.pos_omega_xy", 5.0, "time-scale separation (rate 30 < 3 x K2 = 45)"),
    ("rate_controller", "dt_max", 5.0, "range"),
    ("rate_controller", "l1_enabled", "maybe", "type: string for a bool"),
    ("rate_controller", "supervisor.descent_rate", 0.0, "range (supervisor block)"),
    ("rate_controller", "gains.rate_omega_xy", 20.0, "time-scale separation (20 < 3 x K2 = 27)"),
]


def _id(v):
    return f"{v[0]}-{v[1]}-{v[3].split(':')[0].split(' ')[0]}"


def _env():
    from quad_bringup.process_group import child_ros_env

    return child_ros_env(check_fields=False)


def yaml_with(node: str, values: dict, path: Path) -> Path:
    """A copy of config/hummingbird.yaml with ``values`` (dotted names) set in ``node``'s section."""
    doc = yaml.safe_load(PARAMS_FILE.read_text())
    sec = (doc.setdefault(node, {}) or {}).get("ros__parameters") or {}
    doc[node] = {"ros__parameters": sec}
    for name, v in values.items():
        d = sec
        *head, last = name.split(".")
        for h in head:
            d = d.setdefault(h, {})
        d[last] = v
    path.write_text(yaml.safe_dump(doc))
    return path


def _run_all_exiting(cases, log_dir, timeout=45.0, batch=12) -> dict:
    """Start each case (node, {param: value} for its YAML section, {param: value} as ``-p``) as its own
    process, in batches, in the configuration check (``QUAD_CHECK_CONFIG=1``: the node validates its
    parameters and leaves, rc 0 accepted, rc 2 refused); wait until every one has exited (or ``timeout``:
    still running, rc None)."""
    from quad_bringup.process_group import ProcessGroup

    out = {}
    log_dir = Path(log_dir)
    env = _env()
    env["QUAD_CHECK_CONFIG"] = "1"
    with ProcessGroup(log_dir, env=env) as g:
        items = list(cases.items())
        for i in range(0, len(items), batch):
            started = []
            for key, (node, in_yaml, cli) in items[i:i + batch]:
                pkg, exe, _ = NODES[node]
                yml = yaml_with(node, in_yaml, log_dir / f"{key}.yaml")
                g.start(key, pkg, exe, params_file=str(yml), params=cli, ros_name=node)
                started.append(key)
            end = time.monotonic() + timeout
            while time.monotonic() < end and any(g.nodes[k].running() for k in started):
                time.sleep(0.1)
            for k in started:
                np_ = g.nodes[k]
                rc = np_.returncode()
                if rc is None:
                    g.stop(k)
                out[k] = (rc, np_.log_text())
    return out


_START: dict = {}


def start_results(tmp_root) -> dict:
    if not _START:
        cases = {_id(v): (v[0], {v[1]: v[2]}, {}) for v in START_VIOLATIONS}
        cases["cli-range"] = ("ahrs", {}, {"status_rate": 1e9})      # the same through `-p name:=value`
        cases["cli-type"] = ("ekf", {}, {"rate_hz": "fast"})
        # the mistake people make in YAML: an integer literal for a float parameter
        cases["int-for-float"] = ("reference_model", {"rate_hz": 250}, {})
        _START.update(_run_all_exiting(cases, Path(tmp_root) / "start"))
    return _START


@pytest.mark.parametrize("violation", START_VIOLATIONS, ids=[_id(v) for v in START_VIOLATIONS])
def test_bad_parameter_at_start_exits_2_naming_it(violation, tmp_path_factory):
    node, name, value, what = violation
    rc, log = start_results(tmp_path_factory.getbasetemp())[_id(violation)]
    err = [ln for ln in log.splitlines() if "invalid parameter" in ln]
    assert rc == 2, f"{node} {name}: {value!r} in YAML ({what}): exit code {rc}, expected 2; log tail:\n{log[-1500:]}"
    assert err and name.split(".")[-1] in err[0], f"message does not name '{name}': {err or log[-800:]}"
    assert "Traceback" not in log, f"a traceback instead of a clear message:\n{log[-1500:]}"


@pytest.mark.parametrize("key,name", [("cli-range", "status_rate"), ("cli-type", "rate_hz")])
def test_bad_parameter_on_command_line_exits_2(key, name, tmp_path_factory):
    rc, log = start_results(tmp_path_factory.getbasetemp())[key]
    assert rc == 2 and "invalid parameter" in log and name in log and "Traceback" not in log, (rc, log[-1500:])


def test_integer_literal_for_float_parameter(tmp_path_factory):
    """``rate_hz: 250`` (an integer literal for a float parameter) is either accepted as 250.0 or
    refused cleanly (exit code 2, message naming it): never a traceback with exit code 1."""
    rc, log = start_results(tmp_path_factory.getbasetemp())["int-for-float"]
    assert "Traceback" not in log, f"exit code {rc} with a traceback:\n{log[-1500:]}"
    assert rc in (0, 2), (rc, log[-800:])
    assert rc == 2 or "configuration valid" in log, log[-800:]


# ================================================================================ live nodes
UNKNOWN_NODE_KEY = "robustness_unknown_key"
UNKNOWN_NESTED = ("gains", "pos_omega_xyz")        # a typo inside a block


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    """Every node running with a YAML file that holds unknown keys, plus a probe with service clients."""
    from quad_bringup.process_group import ProcessGroup
    from quad_bringup.testing import probe as make_probe

    tmp = tmp_path_factory.mktemp("live")
    doc = yaml.safe_load(PARAMS_FILE.read_text())
    for node in NODES:
        sec = doc.setdefault(node, {}).setdefault("ros__parameters", {}) or {}
        doc[node]["ros__parameters"] = sec
        sec[UNKNOWN_NODE_KEY] = 1.5
        sec.setdefault(UNKNOWN_NESTED[0], {})[UNKNOWN_NESTED[1]] = 3.0
    yml = tmp / "with_unknown_keys.yaml"
    yml.write_text(yaml.safe_dump(doc))
    with ProcessGroup(tmp / "logs", env=_env()) as g, make_probe("param_probe") as p:
        for node, (pkg, exe, extra) in NODES.items():
            g.start(node, pkg, exe, params_file=str(yml), params=extra)
        ok = p.spin_until(lambda: all(n in p.node_names() for n in NODES), 120.0)
        assert ok, {n: g.nodes[n].log_text()[-800:] for n in NODES if n not in p.node_names()}
        yield g, p


def _call(p, node: str, srv: str, req, timeout=20.0):
    from rcl_interfaces.srv import GetParameters, SetParameters
    kind = {"set_parameters": SetParameters, "get_parameters": GetParameters}[srv]
    cli = p.node.create_client(kind, f"/{node}/{srv}")
    try:
        assert p.spin_until(cli.service_is_ready, timeout), f"/{node}/{srv} not available"
        fut = cli.call_async(req)
        assert p.spin_until(fut.done, timeout), f"/{node}/{srv} did not answer"
        return fut.result()
    finally:
        p.node.destroy_client(cli)


def set_param(p, node: str, name: str, value):
    """set_parameters on the live node: returns the SetParametersResult."""
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter
    req = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
    return _call(p, node, "set_parameters", req).results[0]


def get_param(p, node: str, name: str):
    from rcl_interfaces.srv import GetParameters
    from rclpy.parameter import parameter_value_to_python
    res = _call(p, node, "get_parameters", GetParameters.Request(names=[name]))
    return parameter_value_to_python(res.values[0])


@pytest.mark.parametrize("node", list(NODES))
def test_unknown_yaml_key_is_warned(live, node):
    g, p = live
    p.spin_for(0.2)
    log = g.nodes[node].log_text()
    assert g.nodes[node].running(), log[-1500:]
    assert f"unknown parameter '{UNKNOWN_NODE_KEY}'" in log, log[-1500:]
    assert f"{UNKNOWN_NESTED[0]}.{UNKNOWN_NESTED[1]}" in log, "a typo inside a parameter block is not reported"


#: run-time checks: (node, parameter, bad value, what)
RUNTIME_BAD = [
    ("simulator", "speed", 100.0, "range"),
    ("simulator", "speed", "fast", "type"),
    ("simulator", "initial_position", [math.nan, 0.0, 0.0], "non-finite list element"),
    ("simulator", "clock_mode", "warp", "choice"),
    ("ahrs", "status_rate", 1e9, "range"),
    ("ahrs", "ahrs.k_norm", True, "type"),
    ("position_observer", "observer.gate", -1.0, "range"),
    ("ekf", "ekf.gps_pos_std", [3.0, 3.0, -5.0], "list element range"),
    ("ekf", "use_vision", 3, "type"),
    ("reference_model", "omega", 50.0, "range"),
    ("reference_model", "capture_max", [100.0, math.inf, 1.0], "non-finite list element"),
    ("position_controller", "rate_hz", "fast", "type"),
    ("position_controller", "design", "a", "read-only"),
    ("rate_controller", "dt_max", 5.0, "range"),
    ("rate_controller", "l1_enabled", 1.0, "type"),
    ("rate_controller", "design", "g1", "read-only"),
    ("rate_controller", "no_such_parameter", 1.0, "undeclared"),
]


@pytest.mark.parametrize("node,name,value,what", RUNTIME_BAD, ids=[f"{n}-{k}-{w.split(' ')[0]}" for n, k, _v, w
                                                                    in RUNTIME_BAD])
def test_runtime_bad_value_refused(live, node, name, value, what):
    g, p = live
    before = get_param(p, node, name) if what != "undeclared" else None
    r = set_param(p, node, name, value)
    assert not r.successful, f"{node}: set {name} = {value!r} ({what}) was accepted"
    assert r.reason, "no reason given"
    if what not in ("type", "undeclared", "read-only"):    # those reasons come from rclpy's own checks
        assert name.split(".")[-1] in r.reason, f"reason does not name the parameter: {r.reason!r}"
    if before is not None:
        assert get_param(p, node, name) == before
    assert g.nodes[node].running()


@pytest.mark.parametrize("node,name,value", [("rate_controller", "status_rate", 25.0), ("ahrs", "status_rate", 5.0),
                                             ("rate_controller", "l1_enabled", False)])
def test_runtime_valid_change_accepted(live, node, name, value):
    g, p = live
    r = set_param(p, node, name, value)
    assert r.successful, r.reason
    assert get_param(p, node, name) == value


@pytest.mark.parametrize("node,name,value", [("position_controller", "gains.pos_omega_xy", 5.0),
                                             ("rate_controller", "gains.rate_omega_xy", 20.0)])
def test_runtime_time_scale_separation_refused(live, node, name, value):
    """The gain sets refused at start (time-scale separation, gains.py) must not be accepted at run time
    either. (Accepting them is also silent: the core was built with the start-up gains, so the new value
    never takes effect.)"""
    g, p = live
    r = set_param(p, node, name, value)
    assert not r.successful, (f"{node}: {name} = {value} violates the time-scale separation (refused at start) "
                              f"but set_parameters accepted it")
