"""quad_common.intra_process: composed nodes hand each other messages without DDS, exactly once, in
order, checked like DDS messages, and a reader outside the process still gets everything."""
import time

import pytest


@pytest.fixture
def ctx(monkeypatch):
    import rclpy

    from quad_common import intra_process

    bus = intra_process.IntraProcessBus()
    bus.enabled = True
    errors = []
    bus.on_error = lambda node, e: errors.append(e)
    monkeypatch.setattr(intra_process, "_BUS", bus)
    c = rclpy.context.Context()
    rclpy.init(context=c)
    nodes = []
    try:
        yield c, bus, nodes, errors
    finally:
        bus.enabled = False
        for n in nodes:
            bus.remove_node(n)
            n.destroy_node()
        rclpy.shutdown(context=c)


def _spin(c, nodes, until, timeout=5.0):
    import rclpy
    ex = rclpy.executors.SingleThreadedExecutor(context=c)
    for n in nodes:
        ex.add_node(n)
    t_end = time.monotonic() + timeout
    while not until() and time.monotonic() < t_end:
        ex.spin_once(timeout_sec=0.02)
    for n in nodes:
        ex.remove_node(n)
    return until()


def _vec(t, frame="map"):
    from geometry_msgs.msg import Vector3Stamped
    m = Vector3Stamped()
    m.header.frame_id = frame
    m.header.stamp.sec = int(t)
    m.header.stamp.nanosec = int(round((t - int(t)) * 1e9))
    m.vector.x = float(t)
    return m


def test_direct_delivery_once_in_order_checked_and_visible_outside(ctx):
    """A topic published and read in the process goes direct: the reader has no DDS reader, gets each
    message once and in order, header checks apply (a wrong frame is rejected), and a plain rclpy node
    (a tool outside the bus) receives every message over DDS."""
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.node import Node

    from quad_common.node_base import QOS_CONTROL, QOS_LATEST, QuadNode

    c, bus, nodes, errors = ctx
    pub_node = QuadNode("ip_pub", vehicle=False, context=c)
    sub_node = QuadNode("ip_sub", vehicle=False, context=c)
    outside = Node("ip_outside", context=c)          # not a QuadNode: a real DDS reader
    nodes += [pub_node, sub_node, outside]
    got, seen_outside = [], []
    pub = pub_node.create_publisher(Vector3Stamped, "ip_topic", QOS_CONTROL)
    sub = sub_node.create_subscription(Vector3Stamped, "ip_topic", lambda m: got.append(m.vector.x), QOS_LATEST)
    outside.create_subscription(Vector3Stamped, "ip_topic", lambda m: seen_outside.append(m.vector.x), 50)
    bus.finalize(sub_node)
    assert bus.topics["/ip_topic"].direct and sub.dds is None
    # the outside reader matched, and the publisher has seen its matched event (DDS writes only from then)
    assert _spin(c, nodes, lambda: pub.get_subscription_count() >= 1 and pub.readers >= 1)
    for k in range(1, 21):
        pub.publish(_vec(100.0 + 0.01 * k))
    pub.publish(_vec(100.5, frame="base_link"))        # the wrong frame for a map topic
    assert got == [pytest.approx(100.0 + 0.01 * k) for k in range(1, 21)]  # direct: delivered at publish
    assert sub.delivered == 21 and bus.delivered == 21
    assert any(k.startswith("ip_topic:") for k in sub_node.rejected), sub_node.rejected
    assert _spin(c, nodes, lambda: len(seen_outside) >= 21)
    assert len(got) == 20                               # nothing came twice (no DDS copy to the local reader)
    assert not errors


def test_publications_are_delivered_after_the_publishing_callback(ctx):
    """A loop A -> B -> A: what B publishes while A's callback runs reaches A after that callback has
    returned, never re-entering it; the queue keeps publication order."""
    from geometry_msgs.msg import Vector3Stamped

    from quad_common.node_base import QOS_CONTROL, QuadNode

    c, bus, nodes, errors = ctx
    a = QuadNode("ip_a", vehicle=False, context=c)
    b = QuadNode("ip_b", vehicle=False, context=c)
    nodes += [a, b]
    trace, inside = [], {"a": False}
    pa = a.create_publisher(Vector3Stamped, "ip_ping", QOS_CONTROL)
    pb = b.create_publisher(Vector3Stamped, "ip_pong", QOS_CONTROL)

    def on_ping(m):
        trace.append(("b", m.vector.x))
        pb.publish(_vec(m.vector.x + 0.001))

    def on_pong(m):
        assert not inside["a"], "re-entered"
        trace.append(("a", m.vector.x))

    def a_tick():
        inside["a"] = True
        pa.publish(_vec(200.0))
        pa.publish(_vec(200.01))
        trace.append(("a_done", 0.0))
        inside["a"] = False

    b.create_subscription(Vector3Stamped, "ip_ping", on_ping, QOS_CONTROL)
    a.create_subscription(Vector3Stamped, "ip_pong", on_pong, QOS_CONTROL)
    bus.finalize(a)
    bus.scoped(a_tick, a)()                      # as the executor runs a QuadNode timer
    assert [t[0] for t in trace] == ["a_done", "b", "b", "a", "a"], trace
    assert [round(t[1], 3) for t in trace[1:]] == [200.0, 200.01, 200.001, 200.011]
    assert not errors


def test_keep_last_depth_holds_on_the_queue(ctx):
    """A depth-1 reader that has not run yet holds only the newest of several queued messages."""
    from geometry_msgs.msg import Vector3Stamped

    from quad_common.node_base import QOS_CONTROL, QOS_LATEST, QuadNode

    c, bus, nodes, errors = ctx
    p = QuadNode("ip_p", vehicle=False, context=c)
    latest = QuadNode("ip_latest", vehicle=False, context=c)
    every = QuadNode("ip_every", vehicle=False, context=c)
    nodes += [p, latest, every]
    got_latest, got_every = [], []
    pub = p.create_publisher(Vector3Stamped, "ip_state", QOS_CONTROL)
    latest.create_subscription(Vector3Stamped, "ip_state", lambda m: got_latest.append(m.vector.x), QOS_LATEST)
    every.create_subscription(Vector3Stamped, "ip_state", lambda m: got_every.append(m.vector.x), QOS_CONTROL)
    bus.finalize(p)

    def burst():
        for k in range(5):
            pub.publish(_vec(300.0 + 0.01 * k))
    bus.scoped(burst, p)()
    assert got_latest == [pytest.approx(300.04)]
    assert got_every == [pytest.approx(300.0 + 0.01 * k) for k in range(5)]
    assert bus.dropped == 4


def test_a_publisher_outside_turns_the_topic_to_dds_without_duplicates(ctx):
    """Once a publisher outside the process appears, the local readers read DDS (one shared reader) and
    get the outside messages and the local ones, each once."""
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.node import Node

    from quad_common.node_base import QOS_CONTROL, QuadNode

    c, bus, nodes, errors = ctx
    p = QuadNode("ip_lp", vehicle=False, context=c)
    r1 = QuadNode("ip_r1", vehicle=False, context=c)
    r2 = QuadNode("ip_r2", vehicle=False, context=c)
    other = Node("ip_other_pub", context=c)
    nodes += [p, r1, r2, other]
    g1, g2 = [], []
    lp = p.create_publisher(Vector3Stamped, "ip_mixed", QOS_CONTROL)
    s1 = r1.create_subscription(Vector3Stamped, "ip_mixed", lambda m: g1.append(round(m.vector.x, 3)), QOS_CONTROL,
                              header_checks=False)
    s2 = r2.create_subscription(Vector3Stamped, "ip_mixed", lambda m: g2.append(round(m.vector.x, 3)), QOS_CONTROL,
                              header_checks=False)
    bus.finalize(p)
    assert bus.topics["/ip_mixed"].direct
    op = other.create_publisher(Vector3Stamped, "ip_mixed", 10)
    bus.check_graph(p)
    topic = bus.topics["/ip_mixed"]
    assert not topic.direct and s1.dds is not None and s1.dds is s2.dds     # one DDS reader for both
    assert lp.readers is None          # turned to DDS: writes whatever the count until the next matched event
    assert _spin(c, nodes, lambda: op.get_subscription_count() >= 1 and lp.get_subscription_count() >= 1)
    lp.publish(_vec(400.0))
    op.publish(_vec(400.5))
    assert _spin(c, nodes, lambda: len(g1) >= 2 and len(g2) >= 2)
    _spin(c, nodes, lambda: False, timeout=0.3)          # anything duplicated would arrive now
    assert sorted(g1) == [400.0, 400.5] and sorted(g2) == [400.0, 400.5]


def test_urgent_reader_overtakes_a_burst(ctx):
    """An urgent subscription gets a message that arrived on its DDS reader while a burst of deliveries
    is drained, between two deliveries; the other reader of that DDS reader gets it after the burst."""
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.node import Node

    from quad_common.node_base import QOS_CONTROL, QuadNode

    c, bus, nodes, errors = ctx
    src = Node("ip_src", context=c)                       # the simulator's IMU, outside the process
    fast = QuadNode("ip_fast", vehicle=False, context=c)
    slow = QuadNode("ip_slow", vehicle=False, context=c)
    nodes += [src, fast, slow]
    trace = []
    out = slow.create_publisher(Vector3Stamped, "ip_chain", QOS_CONTROL)
    sp = src.create_publisher(Vector3Stamped, "ip_imu", 10)

    def on_slow_imu(m):
        trace.append(("slow_imu", round(m.vector.x, 3)))
        if len([t for t in trace if t[0] == "slow_imu"]) == 1:
            for k in range(3):
                out.publish(_vec(600.0 + k))

    def on_chain(m):
        trace.append(("chain", round(m.vector.x, 3)))
        if m.vector.x == 600.0:
            sp.publish(_vec(500.001))                     # the next sample arrives mid-burst
            time.sleep(0.2)                               # ... and is in the reader's history

    fast.create_subscription(Vector3Stamped, "ip_imu", lambda m: trace.append(("fast", round(m.vector.x, 3))),
                             QOS_CONTROL, urgent=True, header_checks=False)
    slow.create_subscription(Vector3Stamped, "ip_imu", on_slow_imu, QOS_CONTROL, header_checks=False)
    slow.create_subscription(Vector3Stamped, "ip_chain", on_chain, QOS_CONTROL, header_checks=False)
    bus.finalize(fast)
    assert _spin(c, nodes, lambda: sp.get_subscription_count() >= 1)
    sp.publish(_vec(500.0))
    assert _spin(c, nodes, lambda: len(trace) >= 7)
    assert trace[:2] == [("fast", 500.0), ("slow_imu", 500.0)]          # urgent member first
    i_fast2 = trace.index(("fast", 500.001))
    assert trace.index(("chain", 600.0)) < i_fast2 < trace.index(("chain", 602.0)), trace
    assert trace[-1] == ("slow_imu", 500.001), trace
    assert bus.preempted == 1 and not errors


def test_composed_nodes_share_one_clock_subscription(ctx):
    """share_sim_clock: of three nodes on simulated time only the first keeps its /clock subscription,
    and all three clocks follow /clock."""
    import rclpy
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock

    from quad_common.node_base import QuadNode, share_sim_clock

    c, bus, nodes, errors = ctx
    sim_time = [rclpy.parameter.Parameter("use_sim_time", value=True)]
    members = [QuadNode(f"ip_clock_{k}", vehicle=False, context=c, parameter_overrides=sim_time) for k in range(3)]
    src = Node("ip_clock_src", context=c)
    nodes += members + [src]
    assert share_sim_clock(members) == 2
    assert members[0]._time_source._clock_sub is not None
    assert all(m._time_source._clock_sub is None for m in members[1:])
    pub = src.create_publisher(Clock, "/clock", 10)
    msg = Clock()
    msg.clock.sec = 4242

    def all_follow():
        pub.publish(msg)
        return all(m.get_clock().now().nanoseconds == 4242 * 10**9 for m in members)
    assert _spin(c, nodes, all_follow)


def test_a_composed_clock_source_sets_the_clocks_before_its_messages_arrive(ctx):
    """share_sim_clock with the clock's publisher in the process (the simulator composed with the stack):
    no member keeps a /clock subscription, and a message stamped at the time just published is accepted
    by its reader, whose clock already shows that time (over DDS /clock would lag behind it)."""
    import rclpy
    from geometry_msgs.msg import Vector3Stamped
    from rosgraph_msgs.msg import Clock

    from quad_common.node_base import QOS_CONTROL, QuadNode, share_sim_clock

    c, bus, nodes, errors = ctx
    sim_time = [rclpy.parameter.Parameter("use_sim_time", value=True)]
    src = QuadNode("ip_clock_source", vehicle=False, context=c)
    src.publishes_clock = True
    readers = [QuadNode(f"ip_clock_reader_{k}", vehicle=False, context=c, parameter_overrides=sim_time)
               for k in range(2)]
    nodes += [src] + readers
    seen = []
    pub_clock = src.create_publisher(Clock, "/clock", QOS_CONTROL)
    pub = src.create_publisher(Vector3Stamped, "ip_sim_data", QOS_CONTROL)
    readers[1].create_subscription(Vector3Stamped, "ip_sim_data",
                                   lambda m: seen.append((m.vector.x, readers[1].get_clock().now().nanoseconds)),
                                   QOS_CONTROL)
    bus.finalize(src)
    assert share_sim_clock([src] + readers) == 2
    assert all(r._time_source._clock_sub is None for r in readers)
    clock = Clock()
    for k in range(1, 6):
        t = 300.0 + 0.001 * k

        def step(t=t):                                # as the simulator's step: /clock, then its data
            clock.clock.sec, clock.clock.nanosec = int(t), int(round((t - int(t)) * 1e9))
            src.publish_clock(pub_clock, clock)
            assert all(r.get_clock().now().nanoseconds == round(t * 1e9) for r in readers)
            pub.publish(_vec(t))
        bus.scoped(step, src)()
    assert [round(x, 3) for x, _ in seen] == [round(300.0 + 0.001 * k, 3) for k in range(1, 6)]
    assert all(now == round(x * 1e9) for x, now in seen)
    assert not readers[1].rejected and not errors


def test_a_drain_that_never_ends_yields_to_the_executor(ctx, monkeypatch):
    """A ping-pong that never stops (as the simulator composed with the stack in lockstep: each rotor
    command steps it to the next IMU sample) is cut after MAX_DRAIN_S and resumed on the next executor
    turn, in order: the process's timers still run, and no message is lost or reordered."""
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.clock import Clock as RosClock
    from rclpy.clock import ClockType

    from quad_common import intra_process
    from quad_common.node_base import QOS_CONTROL, QuadNode

    c, bus, nodes, errors = ctx
    monkeypatch.setattr(intra_process.IntraProcessBus, "MAX_DRAIN_S", 2e-3)
    a = QuadNode("ip_loop_a", vehicle=False, context=c)
    b = QuadNode("ip_loop_b", vehicle=False, context=c)
    nodes += [a, b]
    got, ticks = [], []
    pa = a.create_publisher(Vector3Stamped, "ip_loop_ping", QOS_CONTROL)
    pb = b.create_publisher(Vector3Stamped, "ip_loop_pong", QOS_CONTROL)

    def on_ping(m):
        got.append(round(m.vector.x * 1000))
        pb.publish(_vec(m.vector.x + 0.001))

    def on_pong(m):
        got.append(round(m.vector.x * 1000))
        if len(got) < 200_000:                        # (a bus that never yields still ends, and fails below)
            pa.publish(_vec(m.vector.x + 0.001))

    b.create_subscription(Vector3Stamped, "ip_loop_ping", on_ping, QOS_CONTROL)
    a.create_subscription(Vector3Stamped, "ip_loop_pong", on_pong, QOS_CONTROL)
    a.create_timer(0.02, lambda: ticks.append(time.monotonic()), clock=RosClock(clock_type=ClockType.STEADY_TIME))
    bus.finalize(a)
    t0 = time.monotonic()
    bus.scoped(lambda: pa.publish(_vec(1.0)), a)()     # starts the endless exchange
    assert time.monotonic() - t0 < 0.2 and 0 < len(got) < 200_000, "the drain did not yield"
    assert _spin(c, nodes, lambda: len(ticks) >= 3, timeout=5.0), "the timer starved"
    assert bus.cuts >= 2
    assert got[:3] == [1000, 1001, 1002] and got == list(range(1000, 1000 + len(got)))
    assert not errors


def test_no_dds_write_while_no_dds_reader_is_matched(ctx, monkeypatch):
    """A direct topic nobody outside reads is not written to DDS (the publisher's matched events count the
    readers); once an outside reader has matched, every message is written to DDS as well."""
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.node import Node

    from quad_common.node_base import QOS_CONTROL, QuadNode

    c, bus, nodes, errors = ctx
    a = QuadNode("ip_quiet_pub", vehicle=False, context=c)
    b = QuadNode("ip_quiet_sub", vehicle=False, context=c)
    nodes += [a, b]
    got = []
    pub = a.create_publisher(Vector3Stamped, "ip_quiet", QOS_CONTROL)
    b.create_subscription(Vector3Stamped, "ip_quiet", lambda m: got.append(m.vector.x), QOS_CONTROL,
                          header_checks=False)
    bus.finalize(a)
    writes = []
    real = pub._pub.publish
    monkeypatch.setattr(pub._pub, "publish", lambda m: (writes.append(1), real(m)))
    assert pub.readers == 0
    for k in range(5):
        pub.publish(_vec(700.0 + k))
    assert len(got) == 5 and writes == []            # delivered in the process, nothing written to DDS
    outside = Node("ip_quiet_outside", context=c)
    nodes.append(outside)
    seen = []
    outside.create_subscription(Vector3Stamped, "ip_quiet", lambda m: seen.append(m.vector.x), 10)
    assert _spin(c, nodes, lambda: pub.readers == 1)
    pub.publish(_vec(710.0))
    assert writes == [1] and _spin(c, nodes, lambda: seen == [710.0])


def test_deliver_now_hands_over_inside_the_callback(ctx):
    """QuadNode.deliver_now (the simulator's real-time catch-up): what the callback published so far
    reaches its readers before the callback goes on; without it, only after the callback."""
    from geometry_msgs.msg import Vector3Stamped

    from quad_common.node_base import QOS_CONTROL, QuadNode

    c, bus, nodes, errors = ctx
    a = QuadNode("ip_now_pub", vehicle=False, context=c)
    b = QuadNode("ip_now_sub", vehicle=False, context=c)
    nodes += [a, b]
    got, seen_inside = [], []
    pub = a.create_publisher(Vector3Stamped, "ip_now", QOS_CONTROL)
    b.create_subscription(Vector3Stamped, "ip_now", lambda m: got.append(round(m.vector.x, 3)), QOS_CONTROL,
                          header_checks=False)
    bus.finalize(a)

    def catch_up():
        for k in range(3):
            pub.publish(_vec(800.0 + 0.001 * k))
            if k < 2:
                a.deliver_now()
            seen_inside.append(list(got))
    bus.scoped(catch_up, a)()
    assert seen_inside == [[800.0], [800.0, 800.001], [800.0, 800.001]]
    assert got == [800.0, 800.001, 800.002] and not errors


def test_a_writable_reaches_local_readers_as_one_snapshot_never_encoded(ctx, monkeypatch):
    """A publisher filling one writable again and again (the stack's hot publishers): each publication
    reaches every local reader as the content it had when published (one shared read-only view, the
    header checks applied), and is never encoded while no DDS reader is matched; a raw reader of the
    topic gets the bytes."""
    from geometry_msgs.msg import Vector3Stamped

    from quad_common import cdr
    from quad_common.node_base import QOS_CONTROL, QuadNode, new_message

    c, bus, nodes, errors = ctx
    a = QuadNode("ip_snap_pub", vehicle=False, context=c)
    b = QuadNode("ip_snap_sub", vehicle=False, context=c)
    b2 = QuadNode("ip_snap_sub2", vehicle=False, context=c)
    nodes += [a, b, b2]
    got1, got2, raw = [], [], []
    pub = a.create_publisher(Vector3Stamped, "ip_snap", QOS_CONTROL)
    b.create_subscription(Vector3Stamped, "ip_snap", got1.append, QOS_CONTROL)
    b2.create_subscription(Vector3Stamped, "ip_snap", got2.append, QOS_CONTROL)
    b.create_subscription(Vector3Stamped, "ip_snap", raw.append, QOS_CONTROL, raw=True)
    bus.finalize(a)
    w = new_message(Vector3Stamped)
    assert isinstance(w, cdr.Writable)
    encodes = []
    real_encode = type(w).encode
    monkeypatch.setattr(type(w), "encode", lambda self: (encodes.append(1), real_encode(self))[1])

    monkeypatch.setattr(bus, "MAX_DRAIN_S", 60.0)   # a slow first delivery (decoder generation) is not cut

    def burst():                                   # three publications of one writable in one callback
        for k in range(3):
            w.header.stamp.sec, w.header.stamp.nanosec, w.header.frame_id, w.vector.x = 900, k * 1000, "map", float(k)
            pub.publish(w)
        w.header.frame_id = "base_link"            # the wrong frame for a map topic: rejected
        w.header.stamp.nanosec = 3000
        pub.publish(w)
    bus.scoped(burst, a)()
    assert [m.vector.x for m in got1] == [0.0, 1.0, 2.0]
    assert [m.header.stamp.nanosec for m in got1] == [0, 1000, 2000]
    assert len(got2) == 3 and all(x is y for x, y in zip(got1, got2))    # one view per publication, shared
    assert b._n_rejected == 1 and b2._n_rejected == 1     # both checked readers refused the fourth (frame)
    assert len(raw) == 4 and len(encodes) == 4            # the raw reader's bytes: encoded for it only
    from rclpy.serialization import deserialize_message
    assert deserialize_message(raw[0], Vector3Stamped).vector.x == 0.0
    assert pub.readers == 0 and not errors
