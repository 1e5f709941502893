"""quad_bringup.recorder: raw-CDR MCAP recording, decimated taps, and dropping a subscription."""
import time

import pytest

rclpy = pytest.importorskip("rclpy")
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from std_msgs.msg import Float64, String  # noqa: E402

from quad_bringup.recorder import McapRecorder, read_bag  # noqa: E402


@pytest.fixture
def node():
    ctx = Context()
    rclpy.init(context=ctx)
    n = rclpy.create_node("recorder_test", context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(n)
    try:
        yield n, ex
    finally:
        ex.shutdown()
        n.destroy_node()
        rclpy.shutdown(context=ctx)


def _pump(ex, pub, msgs, until, timeout=5.0):
    for m in msgs:
        pub.publish(m)
        ex.spin_once(timeout_sec=0.0)
    end = time.monotonic() + timeout
    while not until() and time.monotonic() < end:
        ex.spin_once(timeout_sec=0.01)


def test_records_every_kth_message_taps_and_reads_back(node, tmp_path):
    n, ex = node
    topics = [{"topic": "rec/a", "type": "std_msgs/msg/Float64", "every": 2},
              {"topic": "rec/b", "type": "std_msgs/msg/String"}]
    tapped = []
    rec = McapRecorder(n, tmp_path / "x.mcap", topics, qos=50, taps={"rec/a": (tapped.append, 3)})
    pa, pb = n.create_publisher(Float64, "rec/a", 50), n.create_publisher(String, "rec/b", 50)
    end = time.monotonic() + 5.0
    while (pa.get_subscription_count() == 0 or pb.get_subscription_count() == 0) and time.monotonic() < end:
        ex.spin_once(timeout_sec=0.01)
    _pump(ex, pa, [Float64(data=float(i)) for i in range(10)], lambda: rec.counts["/rec/a"] >= 10)
    _pump(ex, pb, [String(data="hello")], lambda: rec.counts["/rec/b"] >= 1)
    rec.close()
    assert rec.counts == {"/rec/a": 10, "/rec/b": 1}
    assert [m.data for m in tapped] == [0.0, 3.0, 6.0, 9.0]
    got = list(read_bag(tmp_path / "x.mcap"))
    assert [m.data for t, m in got if t == "/rec/a"] == [0.0, 2.0, 4.0, 6.0, 8.0]
    assert [m.data for t, m in got if t == "/rec/b"] == ["hello"]


def test_unsubscribe_stops_delivery_and_frees_the_reader(node, tmp_path):
    n, ex = node
    topics = [{"topic": "rec/c", "type": "std_msgs/msg/Float64"}, {"topic": "rec/d", "type": "std_msgs/msg/Float64"}]
    rec = McapRecorder(n, tmp_path / "y.mcap", topics, qos=50, taps={"rec/c": (lambda m: None, 1)}, record=False)
    pc = n.create_publisher(Float64, "rec/c", 50)
    assert pc.get_subscription_count() == 1
    assert n.count_subscribers("rec/d") == 0          # not recording: an untapped topic has no reader
    _pump(ex, pc, [Float64(data=1.0)] * 3, lambda: rec.counts["/rec/c"] >= 3)
    assert rec.counts["/rec/c"] == 3
    assert rec.unsubscribe("rec/c", "rec/d", "/not/there") == ["/rec/c"]
    assert pc.get_subscription_count() == 0
    _pump(ex, pc, [Float64(data=2.0)] * 3, lambda: False, timeout=0.2)
    assert rec.counts["/rec/c"] == 3
    rec.close()
