"""Helpers for topic-level tests: a private rclpy context with a probe node that
subscribes, publishes and waits on what comes over DDS."""
from __future__ import annotations

import time
from contextlib import contextmanager

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor

from quad_common.node_base import QOS_CONTROL


class Probe:
    def __init__(self, node, executor):
        self.node = node
        self.executor = executor
        self.received: dict[str, list] = {}

    def subscribe(self, topic: str, msg_type, qos=QOS_CONTROL, keep: int = 100000):
        buf = self.received.setdefault(topic, [])

        def cb(msg):
            buf.append(msg)
            if len(buf) > keep:
                del buf[: len(buf) - keep]
        self.node.create_subscription(msg_type, topic, cb, qos)
        return buf

    def publisher(self, topic: str, msg_type, qos=QOS_CONTROL):
        return self.node.create_publisher(msg_type, topic, qos)

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=min(0.05, max(0.0, end - time.monotonic())))

    def spin_until(self, pred, timeout: float, step: float = 0.05) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if pred():
                return True
            self.executor.spin_once(timeout_sec=step)
        return bool(pred())

    def node_names(self) -> list[str]:
        return [n for n, _ns in self.node.get_node_names_and_namespaces()]

    def wait_for_node(self, name: str, timeout: float = 15.0) -> bool:
        return self.spin_until(lambda: name in self.node_names(), timeout)

    def wait_for_subscriber(self, pub, timeout: float = 10.0) -> bool:
        return self.spin_until(lambda: pub.get_subscription_count() > 0, timeout)


@contextmanager
def probe(name: str = "test_probe"):
    """A probe node in its own rclpy Context; everything is torn down on exit."""
    ctx = Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node(name, context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    try:
        yield Probe(node, ex)
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=ctx)


def repo_root():
    """The repository root (QUAD_ROOT, set by ./quad, or found from the working directory)."""
    import os
    from pathlib import Path

    r = os.environ.get("QUAD_ROOT")
    return Path(r) if r else Path.cwd()


def readme_executables(root=None):
    """(package, executable) pairs listed in the README's executables table."""
    text = ((root or repo_root()) / "README.md").read_text()
    start, end = text.index("<!-- executables:start -->"), text.index("<!-- executables:end -->")
    rows = []
    for line in text[start:end].splitlines():
        cells = [c.strip(" `") for c in line.strip().strip("|").split("|")]
        if len(cells) >= 2 and cells[0].startswith("quad_") and cells[1] and not cells[1].startswith("-"):
            rows.append((cells[0], cells[1]))
    return rows
