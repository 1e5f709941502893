"""./quad service list|type|find|call: the ``ros2 service`` verbs. ``call SERVICE TYPE [VALUES]`` fills the
request from a YAML mapping (``"{data: true}"``), prints the request and the response as ros2cli does
(``-r RATE`` repeats the call), and exits 1 if the service does not answer within ``--timeout``."""
from __future__ import annotations

import sys
import time

from .args import Parser, UsageError, check_range, run_main
from .msg_yaml import fill, parse_values, to_data, to_yaml
from .session import (absolute, add_list_verb, add_spin_time, add_type_find_verbs, check_spin_time, print_names,
                      print_of_type, session, settle)

PROG = "./quad service"


def parser() -> Parser:
    p = Parser(prog=PROG, description=__doc__)
    sub = p.add_subparsers(dest="verb", required=True, metavar="VERB", parser_class=Parser)
    add_list_verb(sub, "service")
    add_type_find_verbs(sub, "service")
    s = sub.add_parser("call", help="call a service")
    s.add_argument("service", metavar="SERVICE")
    s.add_argument("type", metavar="TYPE", help="service type, e.g. std_srvs/srv/SetBool")
    s.add_argument("values", metavar="VALUES", nargs="?", default="", help="request as a YAML mapping")
    s.add_argument("-r", "--rate", type=float, default=None, help="repeat the call at this rate (Hz)")
    s.add_argument("--timeout", type=float, default=10.0, metavar="S",
                   help="wait this long for the service and for each answer (default 10)")
    add_spin_time(s)
    return p


def _services(p):
    return p.node.get_service_names_and_types()


def cmd_list(p, a) -> int:
    svcs = [(s, t) for s, t in settle(p, a.spin_time, lambda: _services(p)) if "/_quad_cli_" not in s]
    return print_names(a, "service", svcs)


def cmd_type(p, a) -> int:
    name = absolute(a.service)
    p.spin_until(lambda: name in dict(_services(p)), a.spin_time)
    types = dict(_services(p)).get(name)
    if not types:
        raise UsageError("SERVICE", a.service, "no such service in the graph")
    print("\n".join(types))
    return 0


def cmd_find(p, a) -> int:
    return print_of_type(a, "srv", settle(p, a.spin_time, lambda: _services(p)), skip_hidden=False)


def srv_class(arg: str, name: str):
    import importlib

    parts = name.split("/")
    if len(parts) == 2:
        parts = [parts[0], "srv", parts[1]]
    if len(parts) != 3 or parts[1] != "srv" or not all(parts):
        raise UsageError(arg, name, "a service type 'package/srv/Type'")
    try:
        cls = getattr(importlib.import_module(f"{parts[0]}.srv"), parts[2])
    except (ImportError, AttributeError, ValueError):
        raise UsageError(arg, name, "no such service type in this workspace") from None
    if not hasattr(cls, "Request"):
        raise UsageError(arg, name, "not a service type")
    return cls


def cmd_call(p, a) -> int:
    cls = srv_class("TYPE", a.type)
    try:
        req = fill(cls.Request(), parse_values(a.values))
    except ValueError as e:
        raise UsageError("VALUES", repr(a.values), str(e)) from None
    cli = p.node.create_client(cls, absolute(a.service))
    if not p.spin_until(cli.service_is_ready, max(a.spin_time, a.timeout)):
        print(f"{PROG} call: service {absolute(a.service)} not available within {a.timeout:g} s", file=sys.stderr)
        return 1
    period = None if a.rate is None else 1.0 / a.rate
    while True:
        t0 = time.monotonic()
        print(f"requester: making request: {type(req).__module__.split('.')[0]}.srv.{cls.__name__}_Request("
              + ", ".join(f"{k}={v!r}" for k, v in to_data(req).items()) + ")\n", flush=True)
        fut = cli.call_async(req)
        if not p.spin_until(fut.done, a.timeout):
            print(f"{PROG} call: {absolute(a.service)} did not answer within {a.timeout:g} s", file=sys.stderr)
            return 1
        sys.stdout.write("response:\n" + to_yaml(to_data(fut.result())).removesuffix("...\n") + "\n")
        sys.stdout.flush()
        if period is None:
            return 0
        p.spin_for(max(0.0, period - (time.monotonic() - t0)))


def _main(argv) -> int:
    from .args import check_ros_name

    a = parser().parse_args(argv)
    check_spin_time(a)
    if a.verb in ("type", "call"):
        check_ros_name("SERVICE", a.service)
    if a.verb == "call":
        cls = srv_class("TYPE", a.type)
        try:
            fill(cls.Request(), parse_values(a.values))
        except ValueError as e:
            raise UsageError("VALUES", repr(a.values), str(e)) from None
        check_range("--timeout", a.timeout, 0.0, 3600.0, lo_open=True, unit="s")
        if a.rate is not None:
            check_range("--rate", a.rate, 0.0, 1000.0, lo_open=True, unit="Hz")
    with session() as p:
        return {"list": cmd_list, "type": cmd_type, "find": cmd_find, "call": cmd_call}[a.verb](p, a)


def main(argv=None) -> int:
    return run_main(PROG, _main, sys.argv[1:] if argv is None else argv)


if __name__ == "__main__":
    sys.exit(main())
