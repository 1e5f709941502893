"""./quad bag info|play RUN_DIR_OR_MCAP: the ``ros2 bag`` verbs for the MCAP bags ``./quad fly`` writes
(quad_bringup.recorder: profile ros2, CDR payloads, ros2msg schemas).

``info`` prints the topics with their types and message counts, the duration and the time span.
``play`` publishes the recorded messages in their recorded order and with their recorded spacing (the
receive times, scaled by ``--rate``) and drives ``/clock`` (rosgraph_msgs/Clock), so nodes started with
``use_sim_time`` run on the recorded time:

* a bag that holds ``/clock`` has it replayed as recorded;
* otherwise ``--clock-source stamps`` (default) publishes the newest header stamp seen so far before each
  message (the flight's simulated time: a sample is never delivered before the clock reached its stamp),
  and ``--clock-source log`` the receive time, as ``ros2 bag play --clock`` does.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

from .args import Parser, UsageError, check_range, run_main

PROG = "./quad bag"


def resolve_bag(arg: str, path: str) -> Path:
    """A run folder (its flight.mcap, else its only .mcap) or an .mcap file; UsageError otherwise."""
    p = Path(path)
    if p.is_dir():
        if (p / "flight.mcap").is_file():
            return p / "flight.mcap"
        found = sorted(p.glob("*.mcap"))
        if len(found) == 1:
            return found[0]
        raise UsageError(arg, path, "a run folder holds flight.mcap (or exactly one .mcap)" if not found
                         else f"holds several bags ({', '.join(f.name for f in found)}): name one")
    if not p.exists():
        raise UsageError(arg, path, "no such run folder or .mcap file")
    with open(p, "rb") as f:
        magic = f.read(8)
    if magic != b"\x89MCAP0\r\n":
        raise UsageError(arg, path, "not an MCAP file")
    return p


def _reader(f):
    from mcap.reader import make_reader

    return make_reader(f)


def bag_summary(path: Path) -> dict:
    """{'topics': {topic: (type, count)}, 'start_ns', 'end_ns', 'messages', 'size'} of an MCAP bag (from its
    summary section; a bag without one, e.g. from a crashed run, is scanned)."""
    topics, start, end, total = {}, None, None, 0
    with open(path, "rb") as f:
        r = _reader(f)
        s = None
        try:
            s = r.get_summary()
        except Exception:  # noqa: BLE001 - a truncated file has no usable summary: scan it instead
            s = None
        if s is not None and s.statistics is not None:
            st = s.statistics
            for cid, ch in s.channels.items():
                sch = s.schemas.get(ch.schema_id)
                topics[ch.topic] = (sch.name if sch else "?", st.channel_message_counts.get(cid, 0))
            start, end, total = st.message_start_time, st.message_end_time, st.message_count
        else:
            f.seek(0)
            counts = {}
            try:
                for sch, ch, m in _reader(f).iter_messages():
                    counts[ch.topic] = (sch.name if sch else "?", counts.get(ch.topic, ("", 0))[1] + 1)
                    start = m.log_time if start is None else min(start, m.log_time)
                    end = m.log_time if end is None else max(end, m.log_time)
                    total += 1
            except Exception:  # noqa: BLE001 - stop at the truncation, report what was readable
                pass
            topics = counts
    return {"topics": topics, "start_ns": start or 0, "end_ns": end or 0, "messages": total,
            "size": path.stat().st_size}


def _size(n: int) -> str:
    for unit, k in (("GiB", 2 ** 30), ("MiB", 2 ** 20), ("KiB", 2 ** 10)):
        if n >= k:
            return f"{n / k:.1f} {unit}"
    return f"{n} B"


def _stamp(ns: int) -> str:
    return time.strftime("%b %d %Y %H:%M:%S", time.gmtime(ns * 1e-9)) + f".{(ns // 1_000_000) % 1000:03d} " \
        f"({ns * 1e-9:.3f})"


def cmd_info(a) -> int:
    path = resolve_bag("RUN_DIR_OR_MCAP", a.bag)
    s = bag_summary(path)
    dur = max(0, s["end_ns"] - s["start_ns"]) * 1e-9
    print(f"Files:             {path}\nBag size:          {_size(s['size'])}\nStorage id:        mcap\n"
          f"Duration:          {dur:.3f}s\nStart:             {_stamp(s['start_ns'])}\n"
          f"End:               {_stamp(s['end_ns'])}\nMessages:          {s['messages']}")
    w = max((len(t) for t in s["topics"]), default=0)
    wt = max((len(ty) for ty, _ in s["topics"].values()), default=0)
    for i, (t, (ty, n)) in enumerate(sorted(s["topics"].items())):
        head = "Topic information: " if i == 0 else " " * 19
        print(f"{head}Topic: {t:<{w}} | Type: {ty:<{wt}} | Count: {n} | Serialization Format: cdr")
    return 0


def _header_stamp_ns(msg):
    h = getattr(msg, "header", None)
    st = getattr(h, "stamp", None)
    if st is None:
        return None
    return int(st.sec) * 1_000_000_000 + int(st.nanosec)


def cmd_play(a) -> int:
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.serialization import deserialize_message
    from rosgraph_msgs.msg import Clock

    from ..recorder import get_message
    from .session import absolute, session

    path = resolve_bag("RUN_DIR_OR_MCAP", a.bag)
    s = bag_summary(path)
    want = None
    if a.topics:
        want = [absolute(t) for t in a.topics]
        missing = [t for t in want if t not in s["topics"]]
        if missing:
            raise UsageError("--topics", " ".join(missing), f"not in the bag (topics: {', '.join(sorted(s['topics']))})")
    has_clock = "/clock" in s["topics"] and (want is None or "/clock" in want)
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=a.qos_depth, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)
    clock_qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE)
    with session() as p, open(path, "rb") as f:
        node = p.node
        pubs, classes = {}, {}
        clock_pub = node.create_publisher(Clock, "/clock", clock_qos)
        for t, (ty, _) in s["topics"].items():
            if (want is None or t in want) and t != "/clock":
                try:
                    classes[t] = get_message(ty)
                except (ImportError, AttributeError, ValueError):
                    print(f"{PROG} play: skipping {t}: type {ty} is not in this workspace", file=sys.stderr)
                    continue
                pubs[t] = node.create_publisher(classes[t], t, qos)
        if a.wait_for_subscribers:
            p.spin_until(lambda: all(pub.get_subscription_count() > 0 for pub in pubs.values()),
                         a.wait_for_subscribers)
        else:
            p.spin_for(0.3)    # let discovery match the publishers to the nodes that wait for them
        reader = _reader(f)
        t0_log = None
        t0_wall = time.monotonic()
        last_clock = -1
        n_pub = 0
        clock_msg = Clock()
        start_ns = s["start_ns"] + int(a.start_offset * 1e9)
        topics = (want or list(s["topics"]))
        for sch, ch, m in reader.iter_messages(topics=topics, starting_at=start_ns, log_time_order=True):
            if t0_log is None:
                t0_log = m.log_time
            due = t0_wall + (m.log_time - t0_log) * 1e-9 / a.rate
            while True:
                left = due - time.monotonic()
                if left <= 0.0:
                    break
                p.executor.spin_once(timeout_sec=min(left, 0.05))
            if ch.topic == "/clock":
                clock_pub.publish(deserialize_message(m.data, Clock))
                continue
            pub = pubs.get(ch.topic)
            if pub is None:
                continue
            if not has_clock:
                if a.clock_source == "log":
                    c = m.log_time
                else:
                    c = _header_stamp_ns(deserialize_message(m.data, classes[ch.topic])) or last_clock
                if c > last_clock:
                    last_clock = c
                    clock_msg.clock.sec, clock_msg.clock.nanosec = divmod(int(c), 1_000_000_000)
                    clock_pub.publish(clock_msg)
            pub.publish(m.data)              # the recorded CDR bytes, unchanged
            n_pub += 1
        p.spin_for(0.3)                      # let the last samples leave before the context goes away
        wall = time.monotonic() - t0_wall
        print(f"{PROG} play: {n_pub} messages from {path} in {wall:.2f} s (rate {a.rate:g})", file=sys.stderr)
    return 0


def parser() -> Parser:
    p = Parser(prog=PROG, description=__doc__)
    sub = p.add_subparsers(dest="verb", required=True, metavar="VERB", parser_class=Parser)
    s = sub.add_parser("info", help="topics, types, counts and duration of a bag")
    s.add_argument("bag", metavar="RUN_DIR_OR_MCAP")
    s = sub.add_parser("play", help="publish a bag with its recorded timing, driving /clock")
    s.add_argument("bag", metavar="RUN_DIR_OR_MCAP")
    s.add_argument("-r", "--rate", type=float, default=1.0, help="playback speed factor (default 1)")
    s.add_argument("--topics", nargs="+", metavar="TOPIC", help="play only these topics")
    s.add_argument("--start-offset", type=float, default=0.0, metavar="S", help="skip the first S seconds")
    s.add_argument("--clock-source", choices=("stamps", "log"), default="stamps",
                   help="/clock of a bag without one: newest header stamp (default) or receive time")
    s.add_argument("--qos-depth", type=int, default=100, help="publisher queue depth (default 100)")
    s.add_argument("--wait-for-subscribers", type=float, default=0.0, metavar="S",
                   help="wait up to S seconds until every played topic has a subscriber")
    return p


def _main(argv) -> int:
    a = parser().parse_args(argv)
    resolve_bag("RUN_DIR_OR_MCAP", a.bag)
    if a.verb == "play":
        check_range("--rate", a.rate, 0.0, 1000.0, lo_open=True)
        check_range("--start-offset", a.start_offset, 0.0, 10 ** 7, unit="s")
        check_range("--qos-depth", a.qos_depth, 1, 100000, integer=True)
        check_range("--wait-for-subscribers", a.wait_for_subscribers, 0.0, 3600.0, unit="s")
        return cmd_play(a)
    return cmd_info(a)


def main(argv=None) -> int:
    return run_main(PROG, _main, sys.argv[1:] if argv is None else argv)


if __name__ == "__main__":
    sys.exit(main())
