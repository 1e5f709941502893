"""./quad topic list|info|type|find|echo|hz|bw|pub: the ``ros2 topic`` verbs on rclpy's graph API
(get_topic_names_and_types, count_publishers/subscribers, get_publishers_info_by_topic), same arguments
where they make sense. ``echo`` prints YAML documents separated by '---'; ``hz`` and ``bw`` print their
statistics once a second over a sliding window, until Ctrl-C or ``--duration``."""
from __future__ import annotations

import math
import sys
import time

from .args import Parser, UsageError, check_range, run_main
from .msg_yaml import get_field, parse_values, fill, to_data, to_yaml
from .session import (absolute, add_list_verb, add_qos_args, add_spin_time, add_type_find_verbs, check_spin_time,
                      print_names, print_of_type, publisher_qos, resolve_topic_type, session, settle)

PROG = "./quad topic"


def parser() -> Parser:
    p = Parser(prog=PROG, description=__doc__)
    sub = p.add_subparsers(dest="verb", required=True, metavar="VERB", parser_class=Parser)
    add_list_verb(sub, "topic")
    s = sub.add_parser("info", help="type and publisher/subscription counts of a topic")
    s.add_argument("topic", metavar="TOPIC")
    s.add_argument("-v", "--verbose", action="store_true", help="every endpoint with its node and QoS")
    add_spin_time(s)
    add_type_find_verbs(sub, "topic")
    s = sub.add_parser("echo", help="print messages as YAML")
    s.add_argument("topic", metavar="TOPIC")
    s.add_argument("type", metavar="TYPE", nargs="?", help="message type (default: the one in the graph)")
    s.add_argument("--once", action="store_true", help="print one message and exit")
    s.add_argument("-n", "--times", type=int, default=None, metavar="N", help="print N messages and exit")
    s.add_argument("--field", default=None, help="print only this field (a.b.c)")
    s.add_argument("--no-arr", action="store_true", help="print array lengths only")
    s.add_argument("--no-str", action="store_true", help="print string lengths only")
    s.add_argument("--truncate-length", "-l", type=int, default=128, help="cut arrays/strings longer than this")
    s.add_argument("--flow-style", action="store_true", help="one line per message")
    s.add_argument("--timeout", type=float, default=None, metavar="S", help="exit 1 if nothing arrived by then")
    s.add_argument("--use-sim-time", action="store_true")
    add_qos_args(s)
    add_spin_time(s)
    for verb, what, wdef in (("hz", "publishing rate", 10000), ("bw", "bandwidth", 100)):
        s = sub.add_parser(verb, help=f"{what} of a topic")
        s.add_argument("topic", metavar="TOPIC")
        s.add_argument("-w", "--window", type=int, default=wdef, metavar="N", help=f"messages in the window "
                       f"(default {wdef})")
        s.add_argument("--duration", type=float, default=None, metavar="S", help="stop after S seconds")
        s.add_argument("--use-sim-time", action="store_true", help="measure on the ROS clock (/clock)")
        add_qos_args(s)
        add_spin_time(s)
    s = sub.add_parser("pub", help="publish a message")
    s.add_argument("topic", metavar="TOPIC")
    s.add_argument("type", metavar="TYPE")
    s.add_argument("values", metavar="VALUES", nargs="?", default="", help="YAML mapping, e.g. \"{data: 1.0}\"")
    s.add_argument("-r", "--rate", type=float, default=1.0, help="Hz (default 1)")
    s.add_argument("-1", "--once", action="store_true")
    s.add_argument("-t", "--times", type=int, default=None, metavar="N")
    s.add_argument("-w", "--wait-matching-subscriptions", type=int, default=None, metavar="N",
                   help="wait for N subscriptions before publishing (default 1 with --once/--times)")
    add_qos_args(s)
    return p


def validate(a) -> None:
    check_spin_time(a) if hasattr(a, "spin_time") else None
    if hasattr(a, "qos_depth"):
        check_range("--qos-depth", a.qos_depth, 1, 100000, integer=True)
    if a.verb == "echo":
        if a.type:
            from .args import check_msg_type

            check_msg_type("TYPE", a.type)
        if a.times is not None:
            check_range("--times", a.times, 1, 10 ** 9, integer=True)
        check_range("--truncate-length", a.truncate_length, 0, 10 ** 9, integer=True)
        if a.timeout is not None:
            check_range("--timeout", a.timeout, 0.0, 10 ** 6, lo_open=True, unit="s")
    if a.verb in ("hz", "bw"):
        check_range("--window", a.window, 2, 10 ** 7, integer=True)
        if a.duration is not None:
            check_range("--duration", a.duration, 0.0, 10 ** 7, lo_open=True, unit="s")
    if a.verb == "pub":
        check_range("--rate", a.rate, 0.0, 10000.0, lo_open=True, unit="Hz")
        if a.times is not None:
            check_range("--times", a.times, 1, 10 ** 9, integer=True)
        from .args import check_msg_type

        try:
            fill(check_msg_type("TYPE", a.type)(), parse_values(a.values))
        except ValueError as e:
            raise UsageError("VALUES", repr(a.values), str(e)) from None
        if a.wait_matching_subscriptions is not None:
            check_range("--wait-matching-subscriptions", a.wait_matching_subscriptions, 0, 10000, integer=True)
    for attr in ("topic",):
        if hasattr(a, attr):
            from .args import check_ros_name

            check_ros_name("TOPIC", getattr(a, attr))


def cmd_list(p, a) -> int:
    return print_names(a, "topic", settle(p, a.spin_time, lambda: p.node.get_topic_names_and_types()))


def _require_topic(p, topic, spin_time):
    from .session import discover, topic_types

    if not discover(p, lambda: topic_types(p, topic), spin_time):
        raise UsageError("TOPIC", topic, "no such topic in the graph")
    return topic_types(p, topic)


def cmd_info(p, a) -> int:
    types = _require_topic(p, a.topic, a.spin_time)
    t = absolute(a.topic)
    p.spin_for(min(0.3, a.spin_time))
    print(f"Type: {', '.join(types)}")
    pubs = p.node.get_publishers_info_by_topic(t)
    subs = [s for s in p.node.get_subscriptions_info_by_topic(t) if not s.node_name.startswith("_quad_cli_")]
    for label, infos in (("Publisher", pubs), ("Subscription", subs)):
        print(f"{label} count: {len(infos)}")
        if a.verbose:
            print()
            for i in infos:
                q = i.qos_profile
                print(f"Node name: {i.node_name}\nNode namespace: {i.node_namespace}\nTopic type: {i.topic_type}\n"
                      f"Endpoint type: {i.endpoint_type.name}\n"
                      f"GID: {'.'.join(f'{b:02x}' for b in i.endpoint_gid)}\nQoS profile:\n"
                      f"  Reliability: {q.reliability.name}\n  History (Depth): {q.history.name} ({q.depth})\n"
                      f"  Durability: {q.durability.name}\n  Lifespan: {q.lifespan}\n  Deadline: {q.deadline}\n"
                      f"  Liveliness: {q.liveliness.name}\n  Liveliness lease duration: {q.liveliness_lease_duration}\n")
        if not a.verbose and label == "Publisher":
            continue
    return 0


def cmd_type(p, a) -> int:
    print("\n".join(_require_topic(p, a.topic, a.spin_time)))
    return 0


def cmd_find(p, a) -> int:
    topics = settle(p, a.spin_time, lambda: p.node.get_topic_names_and_types())
    return print_of_type(a, "msg", topics, skip_hidden=True)


def cmd_echo(p, a) -> int:
    cls, _ = resolve_topic_type(p, a.topic, a.type, a.spin_time)
    qos = publisher_qos(p, a.topic, a.qos_depth, a.qos_reliability, a.qos_durability)
    want = 1 if a.once else a.times
    got = [0]

    def cb(msg):
        if want is not None and got[0] >= want:
            return
        data = to_data(msg, no_arr=a.no_arr, no_str=a.no_str, truncate=a.truncate_length or None)
        if a.field:
            try:
                data = get_field(data, a.field)
            except KeyError as e:
                raise UsageError("--field", a.field, f"'{e.args[0]}' is not a field of {cls.__name__}") from None
        text = to_yaml(data, flow=a.flow_style)
        if text.endswith("...\n"):
            text = text[:-4]
        sys.stdout.write(text + "---\n")
        sys.stdout.flush()
        got[0] += 1

    p.node.create_subscription(cls, absolute(a.topic), cb, qos)
    t_end = None if a.timeout is None else time.monotonic() + a.timeout
    while want is None or got[0] < want:
        p.executor.spin_once(timeout_sec=0.05)
        if t_end is not None and time.monotonic() > t_end:
            if got[0] == 0:
                print(f"{PROG} echo: no message on {absolute(a.topic)} within {a.timeout:g} s", file=sys.stderr)
                return 1
            break
    return 0


class WindowStats:
    """Receive times (and sizes) of the last ``window`` messages: rate as 1 / mean interval (``ros2 topic hz``),
    bandwidth as bytes over the window's span (``ros2 topic bw``). With fewer than two samples, or a zero span,
    the statistics are None (no division by zero)."""

    def __init__(self, window: int):
        from collections import deque

        self.t = deque(maxlen=window)
        self.size = deque(maxlen=window)
        self.total = 0

    def add(self, t: float, size: int = 0) -> None:
        self.t.append(t)
        self.size.append(size)
        self.total += 1

    def rate(self):
        if len(self.t) < 2:
            return None
        ts = list(self.t)
        d = [b - a for a, b in zip(ts, ts[1:])]
        mean = sum(d) / len(d)
        if mean <= 0.0:
            return None
        std = math.sqrt(sum((x - mean) ** 2 for x in d) / len(d))
        return {"rate": 1.0 / mean, "min": min(d), "max": max(d), "std": std, "window": len(ts)}

    def bandwidth(self):
        if len(self.t) < 2:
            return None
        span = self.t[-1] - self.t[0]
        if span <= 0.0:
            return None
        sizes = list(self.size)
        return {"bps": sum(sizes[1:]) / span, "n": len(sizes), "mean": sum(sizes) / len(sizes),
                "min": min(sizes), "max": max(sizes)}


def _bytes(n: float) -> str:
    for unit, k in (("MB", 1e6), ("KB", 1e3)):
        if n >= k:
            return f"{n / k:.2f} {unit}"
    return f"{n:.0f} B"


def cmd_hz_bw(p, a) -> int:
    cls, _ = resolve_topic_type(p, a.topic, None, a.spin_time)
    qos = publisher_qos(p, a.topic, a.qos_depth, a.qos_reliability, a.qos_durability)
    st = WindowStats(a.window)
    clock = p.node.get_clock()

    def now() -> float:
        return clock.now().nanoseconds * 1e-9 if a.use_sim_time else time.monotonic()

    p.node.create_subscription(cls, absolute(a.topic), lambda data: st.add(now(), len(data)), qos, raw=True)
    if a.verb == "bw":
        print(f"Subscribed to [{absolute(a.topic)}]", flush=True)
    t0 = time.monotonic()
    t_next = t0 + 1.0
    while a.duration is None or time.monotonic() - t0 < a.duration:
        p.executor.spin_once(timeout_sec=0.02)
        if time.monotonic() >= t_next:
            t_next += 1.0
            _print_stats(a.verb, st)
    if a.duration is not None and a.duration < 1.0:
        _print_stats(a.verb, st)
    return 0


def _print_stats(verb: str, st: WindowStats) -> None:
    r = st.rate() if verb == "hz" else st.bandwidth()
    if r is None:
        print("no new messages" if st.total == 0 else "waiting for a second message", flush=True)
    elif verb == "hz":
        print(f"average rate: {r['rate']:.3f}\n\tmin: {r['min']:.3f}s max: {r['max']:.3f}s "
              f"std dev: {r['std']:.5f}s window: {r['window']}", flush=True)
    else:
        print(f"{_bytes(r['bps'])}/s from {r['n']} messages\n\tMessage size mean: {_bytes(r['mean'])} "
              f"min: {_bytes(r['min'])} max: {_bytes(r['max'])}", flush=True)


def cmd_pub(p, a) -> int:
    from .args import check_msg_type

    cls = check_msg_type("TYPE", a.type)
    try:
        msg = fill(cls(), parse_values(a.values))
    except ValueError as e:
        raise UsageError("VALUES", repr(a.values), str(e)) from None
    qos = publisher_qos(p, "/_none_", a.qos_depth, a.qos_reliability, a.qos_durability)
    pub = p.node.create_publisher(cls, absolute(a.topic), qos)
    times = 1 if a.once else a.times
    wait = a.wait_matching_subscriptions if a.wait_matching_subscriptions is not None else (1 if times else 0)
    if wait:
        p.spin_until(lambda: pub.get_subscription_count() >= wait, 10.0)
    print("publisher: beginning loop\n", flush=True)
    n = 0
    period = 1.0 / a.rate
    t_next = time.monotonic()
    while times is None or n < times:
        pub.publish(msg)
        n += 1
        print(f"publishing #{n}: {to_yaml(to_data(msg), flow=True).strip()}\n", flush=True)
        t_next += period
        if times is not None and n >= times:
            break
        while time.monotonic() < t_next:
            p.executor.spin_once(timeout_sec=max(0.0, min(0.05, t_next - time.monotonic())))
    p.spin_for(0.2)        # let the last sample leave before the context goes away
    return 0


VERBS = {"list": cmd_list, "info": cmd_info, "type": cmd_type, "find": cmd_find, "echo": cmd_echo,
         "hz": cmd_hz_bw, "bw": cmd_hz_bw, "pub": cmd_pub}


def _main(argv) -> int:
    a = parser().parse_args(argv)
    validate(a)
    with session(getattr(a, "use_sim_time", False)) as p:
        return VERBS[a.verb](p, a)


def main(argv=None) -> int:
    return run_main(PROG, _main, sys.argv[1:] if argv is None else argv)


if __name__ == "__main__":
    sys.exit(main())
