"""What one message costs through rclpy + Fast DDS on this machine: the floor under the running stack.

A publisher process sends serialized `nav_msgs/Odometry` (the stack's largest 500 Hz message) at
`--rate` Hz to a subscriber process (events executor, raw bytes: how the stack's nodes read), and each
side reports its own CPU time (all its threads, so the DDS receive and event threads count) per
message. Measured for the stack's two subscription profiles (`QOS_CONTROL` reliable depth 10 and
`QOS_LATEST` reliable depth 1), for best effort, and for publisher and subscriber in one process
(Fast DDS intra-process delivery, as in the `container`). `wake_us` is the CPU of one bare 500 Hz
sleep/wake of a Python loop (what any periodic activity costs before it does anything).

From these, `stack_floor_cores` is the messaging cost alone of the separate-process stack at its
measured traffic (`STACK_TRAFFIC`: deliveries and publications per second in VICON hover, b2).

Last line: one JSON object with pub_us_per_msg, sub_us_per_msg, pair_us, intra_us_per_msg, wake_us,
stack_floor_cores and the per-profile figures. Usage: ./quad bench dds_cost [--seconds 4] [--rate 500]
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

#: per second in the separate-process stack (VICON, b2, hover): deliveries (one per subscriber) and
#: publications that have a reader (config/stack.yaml, the nodes' subscriptions; status/diagnostics at
#: 1-50 Hz and `odom`, which no node of the stack reads, left out). imu/data_raw 1 kHz -> AHRS, rate loop;
#: rotor_cmd 1 kHz -> simulator; imu/data 500 -> observer; nav_state 500 -> reference, position loop,
#: rate loop; accel/world 500 -> AHRS; reference 500 and inner_cmd 500 -> one reader each;
#: vision/pose 100 -> observer, AHRS.
STACK_TRAFFIC = {"deliveries": 2000 + 1000 + 500 + 1500 + 500 + 500 + 500 + 200,
                 "publications": 1000 + 1000 + 500 + 500 + 500 + 500 + 500 + 100}


def _qos(kind: str):
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    rel = ReliabilityPolicy.BEST_EFFORT if kind == "best_effort" else ReliabilityPolicy.RELIABLE
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1 if kind == "latest" else 10, reliability=rel,
                      durability=DurabilityPolicy.VOLATILE)


def _payload() -> bytes:
    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message
    m = Odometry()
    m.header.frame_id, m.child_frame_id = "map", "base_link"
    return serialize_message(m)


def role_pub(kind: str, rate: float, seconds: float, topic: str) -> None:
    import rclpy
    from nav_msgs.msg import Odometry
    rclpy.init()
    node = rclpy.create_node(f"dds_cost_pub_{os.getpid()}")
    pub = node.create_publisher(Odometry, topic, _qos(kind))
    data = _payload()
    t_end = time.monotonic() + 20.0
    while pub.get_subscription_count() < 1 and time.monotonic() < t_end:
        time.sleep(0.02)
    time.sleep(0.5)
    per = 1.0 / rate
    c0, t0, k = time.process_time(), time.monotonic(), 0
    while time.monotonic() - t0 < seconds:
        pub.publish(data)
        k += 1
        d = t0 + k * per - time.monotonic()
        if d > 0:
            time.sleep(d)
    print(json.dumps({"sent": k, "cpu_us": (time.process_time() - c0) / k * 1e6}), flush=True)
    node.destroy_node()
    rclpy.shutdown()


def role_sub(kind: str, seconds: float, topic: str) -> None:
    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.experimental import EventsExecutor
    from rclpy.task import Future
    rclpy.init()
    node = rclpy.create_node(f"dds_cost_sub_{os.getpid()}")
    n = [0]

    def cb(_msg):
        n[0] += 1

    node.create_subscription(Odometry, topic, cb, _qos(kind), raw=True)
    ex = EventsExecutor()
    ex.add_node(node)
    never = Future()
    t_end = time.monotonic() + 25.0
    while n[0] == 0 and time.monotonic() < t_end:
        ex.spin_until_future_complete(never, 0.05)
    c0, n0, t0 = time.process_time(), n[0], time.monotonic()
    while time.monotonic() - t0 < seconds:
        ex.spin_until_future_complete(never, 0.05)
    k = n[0] - n0
    print(json.dumps({"received": k, "cpu_us": (time.process_time() - c0) / max(k, 1) * 1e6}), flush=True)
    node.destroy_node()
    rclpy.shutdown()


def wake_cost(rate: float, seconds: float) -> float:
    per = 1.0 / rate
    c0, t0, k = time.process_time(), time.monotonic(), 0
    while time.monotonic() - t0 < seconds:
        k += 1
        d = t0 + k * per - time.monotonic()
        if d > 0:
            time.sleep(d)
    return (time.process_time() - c0) / k * 1e6


def intra_cost(rate: float, seconds: float) -> float:
    """Timer-driven publisher and a subscriber in one process and executor: extra CPU per message over
    the same timer without publishing."""
    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.experimental import EventsExecutor
    from rclpy.task import Future
    data = _payload()
    out = {}
    for publish in (False, True):
        ctx = rclpy.Context()
        rclpy.init(context=ctx)
        a = rclpy.create_node("dds_cost_intra_a", context=ctx)
        b = rclpy.create_node("dds_cost_intra_b", context=ctx)
        pub = a.create_publisher(Odometry, "dds_cost_intra", _qos("control"))
        b.create_subscription(Odometry, "dds_cost_intra", lambda _m: None, _qos("control"), raw=True)
        ticks = [0]

        def tick():
            ticks[0] += 1
            if publish:
                pub.publish(data)

        a.create_timer(1.0 / rate, tick)
        ex = EventsExecutor(context=ctx)
        ex.add_node(a)
        ex.add_node(b)
        never = Future()
        t0 = time.monotonic()
        while time.monotonic() - t0 < 1.0:
            ex.spin_until_future_complete(never, 0.1)
        c0, k0, t0 = time.process_time(), ticks[0], time.monotonic()
        while time.monotonic() - t0 < seconds:
            ex.spin_until_future_complete(never, 0.1)
        out[publish] = (time.process_time() - c0) / max(ticks[0] - k0, 1) * 1e6
        ex.shutdown()
        a.destroy_node()
        b.destroy_node()
        rclpy.shutdown(context=ctx)
    return out[True] - out[False]


def pair(kind: str, rate: float, seconds: float) -> dict:
    topic = f"dds_cost_{kind}_{os.getpid()}"
    me = [sys.executable, os.path.abspath(__file__)]
    sub = subprocess.Popen(me + ["--role", "sub", "--kind", kind, "--seconds", str(seconds), "--topic", topic],
                           stdout=subprocess.PIPE, text=True)
    pub = subprocess.Popen(me + ["--role", "pub", "--kind", kind, "--seconds", str(seconds + 0.6), "--rate",
                                 str(rate), "--topic", topic], stdout=subprocess.PIPE, text=True)
    try:
        p = json.loads(pub.communicate(timeout=60)[0].strip().splitlines()[-1])
        s = json.loads(sub.communicate(timeout=60)[0].strip().splitlines()[-1])
    finally:
        for proc in (pub, sub):
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    return {"pub_us": round(p["cpu_us"], 1), "sub_us": round(s["cpu_us"], 1), "sent": p["sent"],
            "received": s["received"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=4.0)
    ap.add_argument("--rate", type=float, default=500.0)
    ap.add_argument("--role", choices=("pub", "sub"))
    ap.add_argument("--kind", default="control")
    ap.add_argument("--topic", default="dds_cost")
    a = ap.parse_args()
    if a.role == "pub":
        return role_pub(a.kind, a.rate, a.seconds, a.topic)
    if a.role == "sub":
        return role_sub(a.kind, a.seconds, a.topic)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    os.environ.setdefault("ROS_DOMAIN_ID", str(150 + os.getpid() % 50))
    res = {}
    for kind in ("control", "latest", "best_effort"):
        res[kind] = pair(kind, a.rate, a.seconds)
        print(f"  {kind:12s} publisher {res[kind]['pub_us']:6.1f} us/msg, subscriber {res[kind]['sub_us']:6.1f} "
              f"us/msg ({res[kind]['received']}/{res[kind]['sent']} received)", file=sys.stderr)
    wake = wake_cost(a.rate, 2.0)
    intra = intra_cost(a.rate, a.seconds)
    c = res["control"]
    # a publication's own cost is the publisher's CPU less its loop's sleep/wake
    pub_us = max(c["pub_us"] - wake, 0.0)
    floor = (STACK_TRAFFIC["deliveries"] * c["sub_us"] + STACK_TRAFFIC["publications"] * pub_us) * 1e-6
    print(f"  sleep/wake {wake:.1f} us, intra-process delivery {intra:.1f} us/msg; stack traffic "
          f"{STACK_TRAFFIC} -> {floor:.2f} cores for messaging alone", file=sys.stderr)
    print(json.dumps({"pub_us_per_msg": round(pub_us, 1), "sub_us_per_msg": c["sub_us"],
                      "pair_us": round(pub_us + c["sub_us"], 1), "intra_us_per_msg": round(intra, 1),
                      "wake_us": round(wake, 1), "stack_floor_cores": round(floor, 2),
                      "stack_traffic": STACK_TRAFFIC, "profiles": res, "rate_hz": a.rate,
                      "seconds": a.seconds}))


if __name__ == "__main__":
    main()
