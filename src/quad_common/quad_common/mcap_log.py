"""MCAP bags in the ROS 2 layout (CDR payloads, ``ros2msg`` schemas with the full message definition, the
dependencies appended the way rosbag2 does), readable by ``ros2 bag`` with the mcap storage plugin, by
Foxglove and by :func:`quad_bringup.recorder.read_bag`.

:class:`McapLog` writes the messages a node *publishes*, in the publishing process: a sensor stream logged
where it is produced loses no sample, whatever the transport drops on the way to a subscriber (the
simulator node's raw-sensor log, ``raw_log``). The message (a ROS message or a ``quad_common.cdr``
writable, whose CDR bytes are what its publisher sends) is serialised in the caller (it may be reused
right after); the MCAP writing runs on a writer thread, off the caller's executor.
"""
from __future__ import annotations

import importlib
import queue
import re
import threading
from pathlib import Path

from .cdr import wire


def get_message(full_type: str):
    """'pkg/msg/Type' -> the generated Python class (rosidl_runtime_py is not on PyPI)."""
    pkg, sub, name = full_type.split("/")
    return getattr(importlib.import_module(f"{pkg}.{sub}"), name)


_PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
               "uint32", "int64", "uint64", "string", "wstring"}


def _msg_file(full_type: str) -> Path:
    from ament_index_python.packages import get_package_share_directory

    pkg, _, name = full_type.partition("/msg/") if "/msg/" in full_type else full_type.partition("/")
    return Path(get_package_share_directory(pkg)) / "msg" / f"{name}.msg"


def message_definition(full_type: str) -> str:
    """Concatenated .msg text of a type and all its dependencies (rosbag2 'ros2msg' encoding)."""
    seen, parts, order = set(), {}, []

    def visit(t: str, ctx_pkg: str):
        if "/" not in t:
            t = f"{ctx_pkg}/{t}"
        pkg, name = t.replace("/msg/", "/").split("/")
        key = f"{pkg}/msg/{name}"
        if key in seen:
            return
        seen.add(key)
        text = _msg_file(key).read_text()
        parts[key] = text
        order.append(key)
        for line in text.splitlines():
            line = line.split("#", 1)[0].strip()
            tokens = line.split()
            if not tokens or (len(tokens) >= 2 and "=" in tokens[1]):
                continue
            ftype = re.sub(r"\[.*\]$", "", line.split()[0])
            ftype = re.sub(r"<=\d+$", "", ftype)
            if ftype in _PRIMITIVES:
                continue
            if ftype == "Header":
                ftype = "std_msgs/Header"
            visit(ftype, pkg)

    root = full_type if "/msg/" in full_type else full_type.replace("/", "/msg/", 1)
    visit(root.replace("/msg/", "/"), root.split("/")[0])
    out = parts[order[0]]
    for key in order[1:]:
        out += "\n" + "=" * 80 + "\nMSG: " + key.replace("/msg/", "/") + "\n" + parts[key]
    return out


class McapLog:
    """``write(topic, msg, t_ns)`` appends one message (log and publish time ``t_ns``, forced strictly
    increasing so that a reader sorting by log time keeps the write order); ``close()`` drains the queue and
    finishes the file. ``types``: {topic: 'pkg/msg/Type'} of every topic that will be written."""

    def __init__(self, path, types: dict, library: str = "quad"):
        from mcap.writer import Writer
        from rclpy.serialization import serialize_message

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._ser = serialize_message
        self._f = open(self.path, "wb")
        self._w = Writer(self._f)
        self._w.start(profile="ros2", library=library)
        self._ch = {}
        for topic, typ in types.items():
            sid = self._w.register_schema(name=typ, encoding="ros2msg", data=message_definition(typ).encode())
            self._ch["/" + topic.lstrip("/")] = self._w.register_channel(topic="/" + topic.lstrip("/"),
                                                                         message_encoding="cdr", schema_id=sid)
        self.counts = {t: 0 for t in self._ch}
        self._last_ns = -1
        self._q: queue.SimpleQueue = queue.SimpleQueue()
        self._closed = False
        self._thread = threading.Thread(target=self._run, name="mcap_log", daemon=True)
        self._thread.start()

    def write(self, topic: str, msg, t_ns: int) -> None:
        if self._closed:
            return
        ch = self._ch["/" + topic.lstrip("/")]
        ns = max(int(t_ns), self._last_ns + 1)
        self._last_ns = ns
        name = "/" + topic.lstrip("/")
        seq = self.counts[name]
        self.counts[name] = seq + 1
        data = wire(msg)                  # a quad_common.cdr writable: its CDR bytes, as the publisher sends them
        self._q.put((ch, ns, data if isinstance(data, (bytes, bytearray)) else self._ser(msg), seq))

    def _run(self) -> None:
        w = self._w
        while True:
            item = self._q.get()
            if item is None:
                break
            ch, ns, data, seq = item
            w.add_message(channel_id=ch, log_time=ns, publish_time=ns, data=data, sequence=seq)

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._q.put(None)
        self._thread.join(timeout=30.0)
        self._w.finish()
        self._f.close()
