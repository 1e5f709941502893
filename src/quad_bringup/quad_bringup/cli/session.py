"""A short-lived rclpy session for the introspection tools (``./quad topic|node|param|service``): one hidden
node (its name starts with '_', so ``node list`` leaves it out, like ros2cli's daemon) in a private context
(quad_bringup.testing.probe), discovery waits, name normalisation, publisher-compatible QoS and message
types resolved through the graph. There is no ros2 daemon: each command discovers the graph itself for
``--spin-time`` seconds (ros2cli's option of the same name)."""
from __future__ import annotations

import os
import time
from contextlib import contextmanager

from .args import UsageError

#: seconds a list command looks at the graph
LIST_SPIN_TIME = 3.0
#: seconds a command naming one node/topic/service waits for it to appear (it returns as soon as it does)
LOOKUP_SPIN_TIME = 5.0


@contextmanager
def session(use_sim_time: bool = False):
    """Yield a :class:`quad_bringup.testing.Probe` whose node is hidden; torn down on exit (also on Ctrl-C)."""
    from rclpy.parameter import Parameter

    from ..testing import probe

    with probe(f"_quad_cli_{os.getpid()}") as p:
        if use_sim_time:
            p.node.set_parameters([Parameter("use_sim_time", value=True)])
        yield p


def absolute(name: str) -> str:
    """'rotor_cmd' -> '/rotor_cmd' (the tools run in the root namespace)."""
    return name if name.startswith("/") else "/" + name


def add_spin_time(parser) -> None:
    parser.add_argument("--spin-time", type=float, default=None, metavar="S",
                        help=f"seconds to discover the graph (there is no daemon): a list looks this long "
                             f"(default {LIST_SPIN_TIME}), a named node/topic/service is waited for at most "
                             f"this long (default {LOOKUP_SPIN_TIME})")


def hidden(name: str) -> bool:
    """A hidden graph name (a part starts with '_'), as ros2cli leaves it out."""
    return any(part.startswith("_") for part in name.split("/") if part)


def add_list_verb(sub, noun: str) -> None:
    """The ``list`` verb of ``./quad topic`` / ``service``: ``-t``, ``-c`` (``--count-<noun>s``),
    ``--include-hidden-<noun>s``."""
    s = sub.add_parser("list", help=f"{noun}s in the graph")
    s.add_argument("-t", "--show-types", action="store_true")
    s.add_argument("-c", f"--count-{noun}s", action="store_true")
    s.add_argument(f"--include-hidden-{noun}s", action="store_true")
    add_spin_time(s)


def add_type_find_verbs(sub, noun: str) -> None:
    """The ``type NOUN`` and ``find TYPE`` verbs of ``./quad topic`` / ``service``."""
    s = sub.add_parser("type", help=f"the type of a {noun}")
    s.add_argument(noun, metavar=noun.upper())
    add_spin_time(s)
    s = sub.add_parser("find", help=f"{noun}s of a type")
    s.add_argument("type", metavar="TYPE")
    add_spin_time(s)


def print_names(a, noun: str, names_and_types) -> int:
    """What ``list`` prints: the names (hidden ones only with ``--include-hidden-<noun>s``), sorted, with
    their types (``-t``), or only their count (``-c``)."""
    items = [(n, t) for n, t in names_and_types if getattr(a, f"include_hidden_{noun}s") or not hidden(n)]
    if getattr(a, f"count_{noun}s"):
        print(len(items))
        return 0
    for n, t in sorted(items):
        print(f"{n} [{', '.join(t)}]" if a.show_types else n)
    return 0


def print_of_type(a, kind: str, names_and_types, skip_hidden: bool) -> int:
    """What ``find TYPE`` prints: the names whose types include TYPE ('pkg/Type' means 'pkg/<kind>/Type')."""
    want = a.type if a.type.count("/") == 2 else a.type.replace("/", f"/{kind}/", 1)
    for n, t in sorted(names_and_types):
        if want in t and not (skip_hidden and hidden(n)):
            print(n)
    return 0


def check_spin_time(a) -> None:
    """Validate ``--spin-time`` and fill in its default (list verbs: LIST_SPIN_TIME, else LOOKUP_SPIN_TIME)."""
    from .args import check_range

    if a.spin_time is None:
        a.spin_time = LIST_SPIN_TIME if getattr(a, "verb", "") in ("list", "find") else LOOKUP_SPIN_TIME
    check_range("--spin-time", a.spin_time, 0.0, 600.0, unit="s")


def discover(p, pred, spin_time: float) -> bool:
    """Spin until ``pred()`` holds or ``spin_time`` seconds passed (at least one spin)."""
    return p.spin_until(pred, max(spin_time, 0.05))


def settle(p, spin_time: float, what, quiet: float = 1.0) -> object:
    """Look at the graph and return ``what()``. List commands cannot know when discovery is complete: they
    wait until other nodes were seen, every node seen has its endpoints discovered too (a node is announced
    before its publishers; each rclpy node publishes /rosout), and the graph (``what()``, nodes, topics)
    stayed the same for ``quiet`` seconds, at most ``spin_time`` seconds (with nothing else running, the
    whole ``spin_time``). A participant's endpoints arrive one by one, and on a loaded machine more than half
    a second apart (a list that ended 0.5 s after the talker's /rosout had missed its other topic)."""
    end = time.monotonic() + max(spin_time, 0.05)
    last, t_change = None, time.monotonic()
    while time.monotonic() < end:
        p.spin_for(0.05)
        cur = (what(), node_names(p, include_hidden=True), sorted(p.node.get_topic_names_and_types()))
        now = time.monotonic()
        if cur != last:
            last, t_change = cur, now
        elif now - t_change >= quiet and node_names(p, include_hidden=False) and _endpoints_known(p):
            break
    return what()


def _endpoints_known(p) -> bool:
    """True when every node in the graph has at least one publisher discovered."""
    try:
        for n, ns in p.node.get_node_names_and_namespaces():
            if not p.node.get_publisher_names_and_types_by_node(n, ns):
                return False
    except Exception:   # a node that left between the two calls: not settled yet
        return False
    return True


def node_names(p, include_hidden: bool = False) -> list:
    """Fully qualified node names in the graph, sorted."""
    out = []
    for n, ns in p.node.get_node_names_and_namespaces():
        if not include_hidden and (n.startswith("_") or any(s.startswith("_") for s in ns.split("/") if s)):
            continue
        out.append(ns.rstrip("/") + "/" + n)
    return sorted(set(out))


def split_node(fqn: str) -> tuple:
    fqn = absolute(fqn)
    ns, _, name = fqn.rpartition("/")
    return name, ns or "/"


def require_node(p, node: str, spin_time: float, arg: str = "NODE") -> str:
    """The fully qualified name of ``node``, waiting up to ``spin_time`` for it; UsageError if absent."""
    fqn = absolute(node)
    if not discover(p, lambda: fqn in node_names(p, True), spin_time):
        known = node_names(p)
        raise UsageError(arg, node, f"no such node in the graph (nodes: {', '.join(known) or 'none'})")
    return fqn


def topic_types(p, topic: str) -> list:
    return dict(p.node.get_topic_names_and_types()).get(absolute(topic), [])


def resolve_topic_type(p, topic: str, msg_type: str | None, spin_time: float, arg: str = "TOPIC"):
    """The message class of ``topic``: ``msg_type`` if given, else the type its endpoints advertise."""
    from .args import check_msg_type

    if msg_type:
        return check_msg_type("TYPE", msg_type), msg_type
    discover(p, lambda: topic_types(p, topic), spin_time)
    types = topic_types(p, topic)
    if not types:
        raise UsageError(arg, topic, "no such topic in the graph (give its TYPE to wait for it)")
    if len(types) > 1:
        raise UsageError(arg, topic, f"has several types ({', '.join(types)}): give one as TYPE")
    return check_msg_type("TYPE", types[0]), types[0]


def publisher_qos(p, topic: str, depth: int = 10, reliability: str | None = None, durability: str | None = None):
    """A QoS that every publisher of ``topic`` can serve (ros2cli's rule): reliable only if all publishers
    are reliable, transient-local only if all are; ``reliability``/``durability`` override."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    infos = p.node.get_publishers_info_by_topic(absolute(topic))
    rel = ReliabilityPolicy.RELIABLE
    dur = DurabilityPolicy.VOLATILE
    if infos:
        if all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos):
            dur = DurabilityPolicy.TRANSIENT_LOCAL
        if any(i.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT for i in infos):
            rel = ReliabilityPolicy.BEST_EFFORT
    if reliability:
        rel = {"reliable": ReliabilityPolicy.RELIABLE, "best_effort": ReliabilityPolicy.BEST_EFFORT}[reliability]
    if durability:
        dur = {"volatile": DurabilityPolicy.VOLATILE, "transient_local": DurabilityPolicy.TRANSIENT_LOCAL}[durability]
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=rel, durability=dur)


def add_qos_args(parser) -> None:
    parser.add_argument("--qos-reliability", choices=("reliable", "best_effort"), default=None,
                        help="override the reliability matched to the publishers")
    parser.add_argument("--qos-durability", choices=("volatile", "transient_local"), default=None,
                        help="override the durability matched to the publishers")
    parser.add_argument("--qos-depth", type=int, default=10, help="queue depth (default 10)")
