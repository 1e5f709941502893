"""./quad param list|get|set|describe|dump|load NODE: the ``ros2 param`` verbs over the standard parameter
services of a running node (rcl_interfaces ListParameters / GetParameters / SetParameters /
DescribeParameters). A node of this project declares its parameters with ranges
(quad_common.ros_params), so ``set`` outside the range is refused with the node's own message."""
from __future__ import annotations

import sys
import time

from .args import Parser, UsageError, check_file, run_main
from .msg_yaml import to_yaml
from .session import add_spin_time, check_spin_time, require_node, session

PROG = "./quad param"

_TYPE_NAMES = {1: "boolean", 2: "integer", 3: "double", 4: "string", 5: "byte array", 6: "boolean array",
               7: "integer array", 8: "double array", 9: "string array", 0: "not set"}
_GET_LABEL = {1: "Boolean", 2: "Integer", 3: "Double", 4: "String", 5: "Byte values", 6: "Boolean values",
              7: "Integer values", 8: "Double values", 9: "String values"}


def parser() -> Parser:
    p = Parser(prog=PROG, description=__doc__)
    sub = p.add_subparsers(dest="verb", required=True, metavar="VERB", parser_class=Parser)
    s = sub.add_parser("list", help="parameter names of a node (of every node without NODE)")
    s.add_argument("node", metavar="NODE", nargs="?")
    s.add_argument("--param-type", action="store_true", help="print each parameter's type")
    s.add_argument("--param-prefixes", nargs="+", default=[], metavar="PREFIX")
    s = sub.add_parser("get", help="a parameter's value")
    s.add_argument("node", metavar="NODE")
    s.add_argument("name", metavar="NAME")
    s.add_argument("--hide-type", action="store_true", help="print the value only")
    s = sub.add_parser("set", help="set a parameter (VALUE is YAML: 1.5, true, [1, 2], text)")
    s.add_argument("node", metavar="NODE")
    s.add_argument("name", metavar="NAME")
    s.add_argument("value", metavar="VALUE")
    s = sub.add_parser("describe", help="type, description and range of parameters")
    s.add_argument("node", metavar="NODE")
    s.add_argument("names", metavar="NAME", nargs="+")
    s = sub.add_parser("dump", help="all parameters of a node as a ROS 2 parameter file")
    s.add_argument("node", metavar="NODE")
    s = sub.add_parser("load", help="set the parameters of a ROS 2 parameter file")
    s.add_argument("node", metavar="NODE")
    s.add_argument("file", metavar="FILE")
    for s in sub.choices.values():
        add_spin_time(s)
        s.add_argument("--timeout", type=float, default=5.0, metavar="S", help="service answer timeout (default 5)")
    return p


def call(p, srv_type, name: str, req, timeout: float):
    """One service call from the session's node; UsageError if the service is absent, TimeoutError if silent."""
    cli = p.node.create_client(srv_type, name)
    try:
        if not p.spin_until(cli.service_is_ready, timeout):
            raise UsageError("NODE", name.rsplit("/", 1)[0], f"does not offer {name} (not a parameter server?)")
        fut = cli.call_async(req)
        if not p.spin_until(fut.done, timeout):
            raise TimeoutError(f"{name} did not answer within {timeout:g} s")
        return fut.result()
    finally:
        p.node.destroy_client(cli)


def list_names(p, node: str, prefixes=(), timeout: float = 5.0) -> list:
    from rcl_interfaces.srv import ListParameters

    r = call(p, ListParameters, f"{node}/list_parameters", ListParameters.Request(prefixes=list(prefixes)), timeout)
    return sorted(r.result.names)


def get_values(p, node: str, names, timeout: float = 5.0) -> list:
    from rcl_interfaces.srv import GetParameters

    return list(call(p, GetParameters, f"{node}/get_parameters", GetParameters.Request(names=list(names)),
                     timeout).values)


def describe(p, node: str, names, timeout: float = 5.0) -> list:
    from rcl_interfaces.srv import DescribeParameters

    return list(call(p, DescribeParameters, f"{node}/describe_parameters",
                     DescribeParameters.Request(names=list(names)), timeout).descriptors)


def set_values(p, node: str, params: dict, timeout: float = 5.0) -> list:
    """Set ``{name: ParameterValue}``; returns the SetParametersResult list (successful, reason)."""
    from rcl_interfaces.msg import Parameter as ParameterMsg
    from rcl_interfaces.srv import SetParameters

    req = SetParameters.Request(parameters=[ParameterMsg(name=k, value=v) for k, v in params.items()])
    return list(call(p, SetParameters, f"{node}/set_parameters", req, timeout).results)


def value_text(pv, hide_type: bool = False) -> str:
    from rclpy.parameter import parameter_value_to_python

    if pv.type == 0:
        return "Parameter not set."
    v = parameter_value_to_python(pv)
    if pv.type == 1:
        v = "True" if v else "False"
    elif pv.type >= 5:
        v = list(v)
    return str(v) if hide_type else f"{_GET_LABEL[pv.type]} value is: {v}"


def cmd_list(p, a) -> int:
    from .session import node_names, settle

    nodes = [require_node(p, a.node, a.spin_time)] if a.node else settle(p, a.spin_time, lambda: node_names(p))
    for n in nodes:
        try:
            names = list_names(p, n, a.param_prefixes, a.timeout)
        except (UsageError, TimeoutError) as e:
            if a.node:
                raise
            print(f"{n}: {e}", file=sys.stderr)
            continue
        if not a.node:
            print(f"{n}:")
        if a.param_type and names:
            vals = get_values(p, n, names, a.timeout)
            for k, v in zip(names, vals):
                print(f"  {k} (type: {_TYPE_NAMES.get(v.type, v.type)})")
        else:
            for k in names:
                print(f"  {k}")
    return 0


def cmd_get(p, a) -> int:
    n = require_node(p, a.node, a.spin_time)
    (v,) = get_values(p, n, [a.name], a.timeout) or [None]
    if v is None or v.type == 0:
        print("Parameter not set.")
        return 1
    print(value_text(v, a.hide_type))
    return 0


def cmd_set(p, a) -> int:
    from rclpy.parameter import get_parameter_value

    n = require_node(p, a.node, a.spin_time)
    (r,) = set_values(p, n, {a.name: get_parameter_value(a.value)}, a.timeout)
    if r.successful:
        print("Set parameter successful")
        return 0
    print(f"Setting parameter failed: {r.reason}")
    return 1


def cmd_describe(p, a) -> int:
    n = require_node(p, a.node, a.spin_time)
    for d in describe(p, n, a.names, a.timeout):
        print(f"Parameter name: {d.name}\n  Type: {_TYPE_NAMES.get(d.type, d.type)}")
        if d.description:
            print(f"  Description: {d.description}")
        if d.additional_constraints or d.floating_point_range or d.integer_range or d.read_only:
            print("  Constraints:")
            if d.read_only:
                print("    Read only: true")
            for r in list(d.floating_point_range) + list(d.integer_range):
                print(f"    Min value: {r.from_value}\n    Max value: {r.to_value}")
                if r.step:
                    print(f"    Step: {r.step}")
            if d.additional_constraints:
                print(f"    {d.additional_constraints}")
    return 0


def cmd_dump(p, a) -> int:
    from rclpy.parameter import parameter_value_to_python

    n = require_node(p, a.node, a.spin_time)
    names = list_names(p, n, (), a.timeout)
    vals = get_values(p, n, names, a.timeout) if names else []
    params = {}
    for k, v in zip(names, vals):
        x = parameter_value_to_python(v)
        params[k] = list(x) if v.type >= 5 else x
    sys.stdout.write(to_yaml({n: {"ros__parameters": params}}))
    return 0


def cmd_load(p, a) -> int:
    from quad_common.params import ParamError, load_yaml

    check_file("FILE", a.file, "parameter file")
    n = require_node(p, a.node, a.spin_time)
    name = n.rsplit("/", 1)[1]
    try:
        vals = load_yaml(a.file, name)
        if not vals:
            vals = load_yaml(a.file, n)
    except (ParamError, OSError, ValueError) as e:
        raise UsageError("FILE", a.file, f"not a ROS 2 parameter file ({e})") from None
    from rclpy.parameter import Parameter

    try:
        values = {k: Parameter(k, value=v).to_parameter_msg().value for k, v in vals.items()}
    except (TypeError, ValueError) as e:
        raise UsageError("FILE", a.file, f"holds a value ROS parameters cannot carry ({e})") from None
    results = set_values(p, n, values, a.timeout)
    ok = True
    for k, r in zip(vals, results):
        print(f"Set parameter {k} successful" if r.successful else f"Set parameter {k} failed: {r.reason}")
        ok &= r.successful
    return 0 if ok else 1


VERBS = {"list": cmd_list, "get": cmd_get, "set": cmd_set, "describe": cmd_describe, "dump": cmd_dump,
         "load": cmd_load}


def _main(argv) -> int:
    from .args import check_range, check_ros_name

    from .session import LOOKUP_SPIN_TIME

    a = parser().parse_args(argv)
    if a.spin_time is None and a.verb == "list" and a.node:
        a.spin_time = LOOKUP_SPIN_TIME
    check_spin_time(a)
    check_range("--timeout", a.timeout, 0.0, 3600.0, lo_open=True, unit="s")
    if getattr(a, "node", None):
        check_ros_name("NODE", a.node)
    if a.verb == "load":
        check_file("FILE", a.file, "parameter file")
    with session() as p:
        t0 = time.monotonic()
        try:
            return VERBS[a.verb](p, a)
        except TimeoutError as e:
            print(f"{PROG} {a.verb}: {e} (after {time.monotonic() - t0:.1f} s)", file=sys.stderr)
            return 1


def main(argv=None) -> int:
    return run_main(PROG, _main, sys.argv[1:] if argv is None else argv)


if __name__ == "__main__":
    sys.exit(main())
