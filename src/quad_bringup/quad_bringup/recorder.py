"""Record topics into a ROS 2 bag in MCAP format (readable by `ros2 bag` with the mcap storage
plugin and by Foxglove): CDR payloads from rclpy's serializer, `ros2msg` schemas with the full
message definition (dependencies appended the way rosbag2 does)."""
from __future__ import annotations

import time
from pathlib import Path

from quad_common.mcap_log import get_message, message_definition  # noqa: F401 (re-exported)


def _topic_qos(spec: dict, qos):
    """The subscription QoS of one recorded topic: ``durability: transient_local`` in its entry (latched
    topics such as /tf_static, whose publishers sent before the recorder joined) gets a reliable,
    transient-local reader (``quad_common.node_base.QOS_TF_STATIC``), everything else ``qos``."""
    if spec.get("durability") == "transient_local":
        from quad_common.node_base import QOS_TF_STATIC
        return QOS_TF_STATIC
    return qos


class McapRecorder:
    """Record topics (raw CDR, no deserialisation) into an MCAP file; ``taps`` deserialise every
    k-th message of a topic for in-process consumers (metrics), so one subscription serves both.
    With ``record=False`` only the tapped topics are subscribed (every subscription of a 1 kHz topic
    costs this process and the publisher a delivery per message)."""

    def __init__(self, node, path: str | Path, topics: list, qos=10, taps: dict | None = None,
                 record: bool = True):
        from rclpy.serialization import deserialize_message

        self.path = Path(path)
        self.record = record
        if record:
            from mcap.writer import Writer

            self._f = open(self.path, "wb")
            self.writer = Writer(self._f)
            self.writer.start(profile="ros2", library="quad_bringup")
        self.counts: dict[str, int] = {}
        self._node = node
        self._subs: dict = {}
        self._deser = deserialize_message
        taps = {("/" + k.lstrip("/")): v for k, v in (taps or {}).items()}
        for spec in topics:
            topic, full_type, every = spec["topic"], spec["type"], int(spec.get("every", 1))
            cls = get_message(full_type)
            name = "/" + topic.lstrip("/")
            cid = None
            if record:
                sid = self.writer.register_schema(name=full_type, encoding="ros2msg",
                                                  data=message_definition(full_type).encode())
                cid = self.writer.register_channel(topic=name, message_encoding="cdr", schema_id=sid)
            self.counts[name] = 0
            tap = taps.get(name)
            if not record and tap is None:
                continue          # not recording: only the tapped topics cost a subscription
            self._subs[name] = node.create_subscription(cls, topic, self._cb(name, cid, every, cls, tap),
                                                        _topic_qos(spec, qos), raw=True)
        self._closed = False

    def unsubscribe(self, *topics: str) -> list:
        """Stop receiving ``topics`` (their counts and taps freeze; a recording loses them from here on):
        a benchmark drops the high-rate taps before its window so that it measures the stack, not this
        process's extra reader on each 1 kHz topic. Returns the topics that were subscribed."""
        dropped = []
        for t in topics:
            name = "/" + t.lstrip("/")
            sub = self._subs.pop(name, None)
            if sub is not None:
                self._node.destroy_subscription(sub)
                dropped.append(name)
        return dropped

    def _cb(self, name, cid, every, cls, tap):
        def cb(data: bytes):
            n = self.counts[name]
            self.counts[name] = n + 1
            if tap is not None and n % tap[1] == 0:
                tap[0](self._deser(data, cls))
            if cid is not None and n % every == 0:
                t = time.time_ns()
                self.writer.add_message(channel_id=cid, log_time=t, publish_time=t, data=data,
                                        sequence=n)
        return cb

    def close(self) -> None:
        if not self._closed and self.record:
            self.writer.finish()
            self._f.close()
        self._closed = True


def read_bag(path: str | Path, topics=None):
    """Yield (topic, ros message) from an MCAP bag written by :class:`McapRecorder`."""
    from mcap.reader import make_reader
    from rclpy.serialization import deserialize_message

    with open(path, "rb") as f:
        reader = make_reader(f)
        cache = {}
        for schema, channel, message in reader.iter_messages(topics=topics):
            cls = cache.get(schema.name)
            if cls is None:
                cls = cache[schema.name] = get_message(schema.name)
            yield channel.topic, deserialize_message(message.data, cls)
