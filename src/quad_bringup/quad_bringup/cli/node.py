"""./quad node list|info: the ``ros2 node`` verbs on rclpy's graph API (get_node_names_and_namespaces and the
per-node publisher / subscriber / service / client queries), same output layout."""
from __future__ import annotations

import sys

from .args import Parser, run_main
from .session import add_spin_time, check_spin_time, hidden, node_names, require_node, session, settle, split_node

PROG = "./quad node"


def parser() -> Parser:
    p = Parser(prog=PROG, description=__doc__)
    sub = p.add_subparsers(dest="verb", required=True, metavar="VERB", parser_class=Parser)
    s = sub.add_parser("list", help="nodes in the graph")
    s.add_argument("-a", "--all", action="store_true", help="also hidden nodes (names starting with '_')")
    s.add_argument("-c", "--count-nodes", action="store_true")
    add_spin_time(s)
    s = sub.add_parser("info", help="publishers, subscribers, services and clients of a node")
    s.add_argument("node", metavar="NODE")
    s.add_argument("--include-hidden", action="store_true", help="also hidden topics and services")
    add_spin_time(s)
    return p


def cmd_list(p, a) -> int:
    names = settle(p, a.spin_time, lambda: node_names(p, a.all))
    if a.count_nodes:
        print(len(names))
    else:
        for n in names:
            print(n)
    return 0


def cmd_info(p, a) -> int:
    fqn = require_node(p, a.node, a.spin_time)
    name, ns = split_node(fqn)
    g = p.node
    p.spin_for(min(0.3, a.spin_time))
    sections = (("Subscribers", g.get_subscriber_names_and_types_by_node),
                ("Publishers", g.get_publisher_names_and_types_by_node),
                ("Service Servers", g.get_service_names_and_types_by_node),
                ("Service Clients", g.get_client_names_and_types_by_node))
    print(fqn)
    for title, fn in sections:
        print(f"  {title}:")
        for t, types in sorted(fn(name, ns)):
            if a.include_hidden or not hidden(t):
                print(f"    {t}: {', '.join(types)}")
    print("  Action Servers:\n  Action Clients:")
    return 0


def _main(argv) -> int:
    from .args import check_ros_name

    a = parser().parse_args(argv)
    check_spin_time(a)
    if getattr(a, "node", None):
        check_ros_name("NODE", a.node)
    with session() as p:
        return {"list": cmd_list, "info": cmd_info}[a.verb](p, a)


def main(argv=None) -> int:
    return run_main(PROG, _main, sys.argv[1:] if argv is None else argv)


if __name__ == "__main__":
    sys.exit(main())
