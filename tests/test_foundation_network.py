"""DDS stays on loopback, and two test runs in different domains do not see each other."""
import os
import subprocess
import textwrap
from pathlib import Path

import sys

PYTHON = sys.executable

TALKER = textwrap.dedent('''
    import time, rclpy
    from std_msgs.msg import String
    rclpy.init()
    n = rclpy.create_node("iso_talker")
    p = n.create_publisher(String, "iso_chatter", 10)
    end = time.time() + 30
    try:
        while time.time() < end:
            p.publish(String(data="hello"))
            rclpy.spin_once(n, timeout_sec=0.05)
    except Exception:
        pass
''')

LISTENER = textwrap.dedent('''
    import time, rclpy
    from std_msgs.msg import String
    rclpy.init()
    n = rclpy.create_node("iso_listener")
    got = []
    n.create_subscription(String, "iso_chatter", got.append, 10)
    end = time.time() + 25
    while time.time() < end and len(got) < 4:
        rclpy.spin_once(n, timeout_sec=0.05)
    print("received", len(got), flush=True)
''')


def _interfaces():
    """Interfaces of this network namespace (/proc/net/dev is per namespace, /sys/class/net is not)."""
    lines = Path("/proc/net/dev").read_text().splitlines()[2:]
    return sorted(line.split(":")[0].strip() for line in lines)


def _igmp_groups():
    """{interface: [multicast groups]} from /proc/net/igmp (IPv4 memberships of this namespace)."""
    groups, cur = {}, None
    for line in Path("/proc/net/igmp").read_text().splitlines()[1:]:
        if not line.startswith(("\t", " ")):
            cur = line.split()[1].rstrip(":")
            groups[cur] = []
        else:
            hexaddr = line.split()[0]
            b = bytes.fromhex(hexaddr)[::-1]
            groups[cur].append(".".join(str(x) for x in b))
    return groups


def test_nodes_send_nothing_off_loopback(ros_env, probe):
    from std_msgs.msg import String

    buf = probe.subscribe("iso_chatter", String)
    proc = subprocess.Popen([PYTHON, "-c", TALKER], env=ros_env)
    try:
        assert probe.spin_until(lambda: len(buf) > 3, 20.0), "talker not received over loopback"
        if os.environ.get("QUAD_NETNS") == "1":
            # the whole test run (and every node it starts) lives in a namespace with only lo
            assert _interfaces() == ["lo"]
        # DDS discovery joined no multicast group on a non-loopback interface (LOCALHOST range)
        for iface, groups in _igmp_groups().items():
            if iface != "lo":
                assert "239.255.0.1" not in groups, (iface, groups)
        env = Path(f"/proc/{proc.pid}/environ").read_bytes().split(b"\0")
        assert b"ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST" in env
    finally:
        proc.terminate()
        proc.wait(10)


def test_domains_are_isolated(ros_env, probe):
    from std_msgs.msg import String

    buf = probe.subscribe("iso_chatter", String)
    other = dict(ros_env)
    other["ROS_DOMAIN_ID"] = str((int(ros_env["ROS_DOMAIN_ID"]) + 50) % 101 or 1)
    proc = subprocess.Popen([PYTHON, "-c", TALKER], env=other)
    listener = subprocess.Popen([PYTHON, "-c", LISTENER], env=other, stdout=subprocess.PIPE, text=True)
    try:
        # the talker does publish: a listener in its own domain receives it
        out, _ = listener.communicate(timeout=40)
        assert "received 4" in out, out
        probe.spin_for(2.0)
        assert buf == [], "a talker in another ROS_DOMAIN_ID was visible"
    finally:
        for p in (listener, proc):
            if p.poll() is None:
                p.terminate()
                p.wait(10)
