"""Intra-process delivery between nodes composed in one process (``quad_bringup.container``): the
shortcut rclcpp's intra-process communication gives C++ components and rclpy does not have.

Why: through rclpy and Fast DDS a delivery costs ~80 µs of CPU even between two nodes of one process
(``bench/dds_cost.py``: ``intra_us_per_msg``), so composing nodes alone saved little. Here a message
published by one member and read by another never enters DDS: the publisher hands the message it filled
(a ``quad_common.cdr`` writable) to the readers' callbacks in the same process as one read-only snapshot
(:meth:`~quad_common.cdr.Writable.snapshot`: the view the decoder would make of its bytes, shared by all
its readers), for 1-2 µs and a Python call. Its bytes are made only for a DDS reader or a raw reader.

Rules (no message is delivered twice, none is lost, a reader outside the process sees everything):

* A topic goes *direct* when the process has a publisher of it and no publisher outside the process is
  known (``count_publishers`` against the local count, checked at :meth:`IntraProcessBus.finalize` and
  every second after). Its local subscriptions then have **no DDS reader** at all, which is where the
  saving is; every publication is still published to DDS while a DDS reader is matched (the publisher's
  matched events count them; with none, the 2 µs of a DDS write for nobody are saved), so the
  simulator's lockstep, a recorder or ``ros2 topic echo`` outside get each message from when it matched.
* Otherwise (no local publisher, e.g. the simulator's IMU, or a second publisher outside appeared) the
  local subscriptions read DDS, through one DDS reader per topic and QoS that hands each message to all
  of them (:class:`_Reader`; the raw IMU is read once, not by the rate loop and the AHRS each). A topic
  that turned to DDS stays so (the switch is logged).
* Only stamped data topics (message types with a ``std_msgs/Header``) are carried. Latched topics
  (transient-local durability) always go through DDS: a late local reader must get the last message,
  which DDS keeps and this bus does not; so do rclpy's own topics (``/clock``, parameter events).
* Delivery happens after the publishing callback has returned, in the same executor turn, in
  publication order (a FIFO drained by the outermost callback, :meth:`IntraProcessBus.scoped`): no
  callback of a node is re-entered by its own publication travelling around a loop (unless it asks for
  it: :meth:`IntraProcessBus.flush`, the simulator's real-time catch-up). A reader has at most
  its QoS depth of messages pending (keep-last: a newer one replaces the oldest, as in a DDS history).
* One exception to the order: an *urgent* subscription (the rate loop's raw IMU) gets a sample that
  arrived while the queue is drained between two deliveries, not after all of them, so the 1 kHz loop
  does not wait for the outer chain's burst (``IntraProcessBus.add_subscription``).
* A drain that has run for :attr:`IntraProcessBus.MAX_DRAIN_S` is cut: the rest of the queue waits (in
  order) while ``node_base.spin`` runs the executor's pending callbacks until none is left, then goes
  on (:meth:`IntraProcessBus.resume`). A chain that never ends, the simulator composed with the stack
  in lockstep (each rotor command steps it to the next IMU sample), must not starve the process's
  services, timers and DDS readers.
* The delivered callback is the subscription's own (header checks, decoder): a message over the bus is
  checked exactly as one over DDS.

Active only where :func:`bus` was enabled (``node_base.run_nodes`` with several nodes); a stand-alone
node is untouched.
"""
from __future__ import annotations

import time
from collections import deque

from rclpy.qos import DurabilityPolicy

from .cdr import Writable, decoder_for, wire


class _Topic:
    __slots__ = ("name", "subs", "pubs", "direct")

    def __init__(self, name: str):
        self.name = name
        self.subs: list[LocalSubscription] = []
        self.pubs: list[LocalPublisher] = []
        self.direct = False


class LocalSubscription:
    """What ``create_subscription`` returns on the bus: the callback and, while the topic goes through
    DDS, the real rclpy subscription (``dds``)."""

    __slots__ = ("node", "msg_type", "name", "callback", "view_callback", "qos", "kw", "raw", "dds", "delivered",
                 "urgent", "depth", "pending")

    def __init__(self, node, msg_type, name, callback, qos, kw, urgent=False, view_callback=None):
        self.node, self.msg_type, self.name, self.callback, self.qos, self.kw = node, msg_type, name, callback, qos, kw
        self.view_callback = view_callback     # takes the decoded view (a raw reader with a fast decoder)
        self.urgent = urgent
        self.depth = max(1, int(getattr(qos, "depth", qos) or 1))   # KEEP_LAST depth of its QoS
        self.pending = 0                                           # its deliveries in the queue
        self.raw = bool(kw.get("raw", False))
        self.dds = None
        self.delivered = 0

    @property
    def topic_name(self) -> str:
        return self.name


class _Reader:
    """One DDS reader of a topic shared by the process's subscriptions with the same QoS and message
    form: each message is taken once from DDS and handed to every one of them, urgent subscriptions first,
    then in subscription order (``quad_bringup`` also orders the container's members most urgent first): the
    rate loop answers an IMU sample before the AHRS starts on it."""

    __slots__ = ("subs", "dds")

    def __init__(self):
        self.subs: list[LocalSubscription] = []
        self.dds = None


class LocalPublisher:
    """A publisher on the bus: delivers to the process's readers of a direct topic, and to DDS while a DDS
    reader is matched (``readers``, kept by the publisher's matched events: :meth:`on_matched`; None when
    the middleware has no such event: then always). Everything else is the rclpy publisher's."""

    __slots__ = ("_pub", "_topic", "_bus", "msg_type", "readers")

    def __init__(self, pub, topic: _Topic, bus: "IntraProcessBus", msg_type):
        self._pub, self._topic, self._bus, self.msg_type = pub, topic, bus, msg_type
        self.readers = None

    def publish(self, msg) -> None:
        """``msg``: a ``quad_common.cdr`` writable (its bytes are made only for DDS readers), the serialized
        bytes or a message."""
        t = self._topic
        if t.direct and t.subs:
            self._bus.post(t, msg, self.msg_type)
        if self.readers != 0:
            self._pub.publish(wire(msg))

    def track_readers(self) -> None:
        """From now on publish to DDS only while a reader is matched (the creator subscribed this
        publisher's matched events to :meth:`on_matched`)."""
        self.readers = self._pub.get_subscription_count()

    def on_matched(self, info) -> None:
        """rclpy's publisher matched event: the number of DDS readers now matched."""
        self.readers = info.current_count

    def has_local_readers(self) -> bool:
        """Readers in this process that the bus serves (not counted by DDS: they have no DDS reader)."""
        t = self._topic
        return t.direct and bool(t.subs)

    def __getattr__(self, name):
        return getattr(self._pub, name)


class IntraProcessBus:
    """The process's topics, shared DDS readers and delivery queue (see the module docstring)."""

    def __init__(self):
        self.enabled = False
        self.finalized = False
        self.topics: dict[str, _Topic] = {}
        self._readers: dict[tuple, _Reader] = {}
        self._urgent: list[_Reader] = []
        self._next_poll = 0.0
        self.preempted = 0
        self.dropped = 0
        self._queue: deque = deque()
        self._depth = 0
        self._draining = False
        self.delivered = 0
        self.cuts = 0                  # drains cut at MAX_DRAIN_S
        self._cut = 0.0                # when a drain was cut at MAX_DRAIN_S (0: none waits)
        self.wake = None               # a Future the spin loop waits on: set when a drain is cut
        self.ran = 0                   # callbacks run through scoped (the spin loop's idle test)
        self.on_error = None           # callable(node, exception) for a callback that raised
        self.log = None                # callable(str) for topic switches

    # ---- registration ------------------------------------------------------
    def _topic(self, name: str) -> _Topic:
        t = self.topics.get(name)
        if t is None:
            t = self.topics[name] = _Topic(name)
        return t

    @staticmethod
    def carries(qos) -> bool:
        """Whether a QoS profile's topic may go over the bus (not latched)."""
        return getattr(qos, "durability", None) != DurabilityPolicy.TRANSIENT_LOCAL

    def carried(self, msg_type, qos) -> bool:
        """Whether a publisher of this type and QoS goes on the bus (stamped data, not latched)."""
        return self.enabled and self.carries(qos) and "header" in msg_type.get_fields_and_field_types()

    def add_publisher(self, node, pub, msg_type, qos):
        if not self.carried(msg_type, qos):
            return pub
        t = self._topic(pub.topic_name)
        lp = LocalPublisher(pub, t, self, msg_type)
        t.pubs.append(lp)
        if self.finalized:
            self._decide(node, t)
        return lp

    def add_subscription(self, node, msg_type, topic: str, callback, qos, kw, urgent: bool = False,
                         view_callback=None) -> LocalSubscription:
        """``urgent``: the subscription of a loop that must not wait for the rest of the process (the rate
        loop's raw IMU): while deliveries are drained, a new message on its DDS reader is taken and handed
        to it between two deliveries instead of after all of them (:meth:`drain`). ``view_callback``: for a
        raw ``callback`` that decodes (``quad_common.cdr``), the same callback after the decoder: a local
        publication reaches it as one view shared by all such readers, neither encoded nor decoded."""
        name = node.resolve_topic_name(topic)
        sub = LocalSubscription(node, msg_type, name, self.scoped(callback, node), qos, kw, urgent,
                                self.scoped(view_callback, node) if view_callback is not None else None)
        t = self._topic(name)
        t.subs.append(sub)
        if self.finalized:
            self._decide(node, t)
        return sub

    def _open_dds(self, s: LocalSubscription) -> None:
        if s.dds is not None:
            return
        q = s.qos
        key = (s.name, s.raw, getattr(q, "depth", q), getattr(q, "history", None), getattr(q, "reliability", None))
        r = self._readers.get(key)
        if r is None:
            r = self._readers[key] = _Reader()
            r.dds = s.node.dds_subscription(s.msg_type, s.name, self._fan_out(r.subs), q, **dict(s.kw))
        r.subs.append(s)
        if s.urgent:
            r.subs.sort(key=lambda x: not x.urgent)        # urgent readers first (stable)
            if r not in self._urgent:
                self._urgent.append(r)
        s.dds = r.dds

    def _fan_out(self, subs):
        def fan_out(m):
            if subs and subs[0].urgent:
                self._next_poll = time.perf_counter() + self.QUIET_S
            for sub in subs:
                self._push(sub, sub.callback, m)
            self._kick()
        return fan_out

    #: after an urgent message, no poll for this long (s): the next 1 kHz sample is not due before
    QUIET_S = 4e-4
    #: then at most one poll per this long of draining (s): an empty take costs a few µs
    POLL_S = 1e-4

    def _poll_urgent(self) -> None:
        """Take what arrived on an urgent reader meanwhile: its urgent subscriptions run now, the others
        of that reader get it at the end of the queue (each reader's messages stay in order)."""
        now = time.perf_counter()
        self._next_poll = now + self.POLL_S
        for r in self._urgent:
            h = r.dds.handle
            with h:
                mi = h.take_message(r.dds.msg_type, r.dds.raw)
            if mi is None:
                continue
            m = mi[0]
            self._next_poll = now + self.QUIET_S
            self.preempted += 1
            for sub in r.subs:
                if sub.urgent:
                    self._call(sub, sub.callback, m)
                else:
                    self._push(sub, sub.callback, m)

    def remove_node(self, node) -> None:
        for t in self.topics.values():
            t.subs = [s for s in t.subs if s.node is not node]
        for r in self._readers.values():
            r.subs[:] = [s for s in r.subs if s.node is not node]
        self._urgent = [r for r in self._urgent if any(s.urgent for s in r.subs)]

    def finalize(self, node) -> None:
        """Decide every topic's path once all nodes of the process exist; ``node`` creates the 1 Hz check
        for publishers outside the process."""
        self.finalized = True
        for t in self.topics.values():
            self._decide(node, t)
        if self.log is not None:
            self.log(f"intra-process: direct {self.stats()['intra.direct_topics'] or '(none)'}")
        node.create_timer(1.0, lambda: self.check_graph(node))

    def _decide(self, node, t: _Topic) -> None:
        """Direct while the process publishes ``t``, no local reader has a DDS reader of it, and no
        publisher outside the process is known; else (for good) every local reader reads DDS."""
        n = len(t.pubs)
        direct = n > 0 and all(s.dds is None for s in t.subs) and node.count_publishers(t.name) <= n
        if t.direct and not direct:
            for lp in t.pubs:
                lp.readers = None       # the local readers' new DDS readers: write until their match is seen
            if self.log is not None:
                self.log(f"intra-process: {t.name} has a publisher outside this process, its local readers "
                         f"now read DDS")
        t.direct = direct
        if not direct:
            for s in t.subs:
                self._open_dds(s)

    def check_graph(self, node) -> None:
        for t in self.topics.values():
            if t.direct and t.subs:
                self._decide(node, t)

    # ---- delivery ----------------------------------------------------------
    def post(self, t: _Topic, msg, msg_type) -> None:
        """Queue a local publication (a writable, its bytes or a message) for the topic's readers: a reader
        with a view callback gets one view shared by all of them (a writable's :meth:`~Writable.snapshot`,
        else the bytes decoded once), a raw reader the bytes, any other a deserialized message."""
        data = msg if isinstance(msg, (bytes, bytearray, memoryview)) else None
        writable = isinstance(msg, Writable)
        obj = view = None
        for s in t.subs:
            if s.view_callback is not None:
                if view is None:
                    if writable:
                        view = msg.snapshot()
                    else:
                        if data is None:
                            from rclpy.serialization import serialize_message
                            data = serialize_message(msg)
                        view = decoder_for(msg_type)(data)
                self._push(s, s.view_callback, view)
            elif s.raw:
                if data is None:
                    if writable:
                        data = msg.encode()
                    else:
                        from rclpy.serialization import serialize_message
                        data = serialize_message(msg)
                self._push(s, s.callback, data)
            else:
                if obj is None:
                    from rclpy.serialization import deserialize_message, serialize_message
                    if data is None:
                        data = msg.encode() if writable else serialize_message(msg)
                    obj = deserialize_message(bytes(data), msg_type)
                self._push(s, s.callback, obj)
        self._kick()

    def scoped(self, callback, node):
        """``callback`` run so that what it publishes is delivered after it returned."""
        def run(*args):
            self.ran += 1
            self._depth += 1
            try:
                return callback(*args)
            finally:
                self._depth -= 1
                self._kick()
        return run

    def _kick(self) -> None:
        """Drain the queue unless a callback is running (it drains when it returns), a drain is, or a cut
        drain waits for the spin loop to resume it (:meth:`resume`): the executor's other callbacks must
        not resume it, or a timer that is always due (the simulator's 1 ms tick after a long drain) starves
        the services. After CUT_MAX_S any callback resumes it (an executor not run by node_base.spin)."""
        if self._depth == 0 and self._queue and not self._draining and (
                not self._cut or time.perf_counter() - self._cut > self.CUT_MAX_S):
            self._cut = 0.0
            self.drain()

    def flush(self) -> None:
        """Deliver the queue now, inside the running callback (``QuadNode.deliver_now``): the one exception
        to delivery after the publishing callback, for a publisher that asks for it."""
        if self._queue and not self._draining:
            self._cut = 0.0
            self.drain()

    def cut_pending(self) -> bool:
        """A cut drain waits for :meth:`resume`."""
        return bool(self._cut) and bool(self._queue)

    def resume(self) -> None:
        """The spin loop has run the executor's pending work: go on with a cut drain."""
        self._cut = 0.0
        self._kick()

    #: a drain longer than this (s) is cut: the rest of the queue waits (in order) until the spin loop
    #: has run the executor's pending callbacks (services, timers, DDS readers), or CUT_MAX_S at most
    MAX_DRAIN_S = 1e-2
    CUT_MAX_S = 5e-2

    def drain(self) -> None:
        q = self._queue
        self._draining = True
        urgent = self._urgent
        clock = time.perf_counter
        end = clock() + self.MAX_DRAIN_S
        try:
            while q:
                s, fn, m = q.popleft()
                s.pending -= 1
                self._call(s, fn, m)
                if q:
                    now = clock()
                    if urgent and now >= self._next_poll:
                        self._poll_urgent()
                    if now >= end:
                        self.cuts += 1
                        self._cut = now
                        w = self.wake
                        if w is not None and not w.done():
                            w.set_result(True)      # the spin loop returns from the executor
                        break
        finally:
            self._draining = False

    def _push(self, s: LocalSubscription, fn, m) -> None:
        """Queue ``m`` for ``s`` (to be handed to ``fn``: its callback or its view callback), keeping at most
        its QoS depth of it pending (the oldest goes, as a DDS reader's keep-last history drops it)."""
        q = self._queue
        if s.pending >= s.depth:
            for i, e in enumerate(q):
                if e[0] is s:
                    del q[i]
                    s.pending -= 1
                    self.dropped += 1
                    break
        q.append((s, fn, m))
        s.pending += 1

    def _call(self, s: LocalSubscription, fn, m) -> None:
        """Deliver ``m`` to ``s`` through ``fn``; a callback that raises is reported and costs no other
        reader its message."""
        s.delivered += 1
        self.delivered += 1
        try:
            fn(m)
        except Exception as e:  # noqa: BLE001
            if self.on_error is None:
                raise
            self.on_error(s.node, e)

    def stats(self) -> dict:
        direct = sorted(t.name for t in self.topics.values() if t.direct and t.subs)
        return {"intra.direct_topics": " ".join(direct), "intra.delivered": self.delivered,
                "intra.preempted": self.preempted, "intra.dropped": self.dropped, "intra.cuts": self.cuts}


_BUS = IntraProcessBus()


def bus() -> IntraProcessBus:
    """The process's bus (enabled by ``node_base.run_nodes`` for composed nodes)."""
    return _BUS
