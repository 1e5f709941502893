"""./quad topic / node / param / service (quad_bringup.cli) against running nodes: the test's own probe node
publishes a topic at a measured rate and offers a service; the project's reference_model node serves its
ranged parameters. Each tool runs as a separate process, as a user runs it (and through the ros2 stand-in)."""
from __future__ import annotations

import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PARAMS_FILE = ROOT / "config" / "hummingbird.yaml"


def cli(env, tool: str, *args, timeout: float = 60.0, ros2: bool = False):
    cmd = ([sys.executable, str(ROOT / "tools" / "ros2"), tool] if ros2
           else [sys.executable, "-m", f"quad_bringup.cli.{tool}"])
    return subprocess.run(cmd + [str(a) for a in args], env=env, capture_output=True, text=True, timeout=timeout)


@pytest.fixture
def talker(probe):
    """The probe publishes std_msgs/String on /cli_chatter at ~40 Hz from a thread and serves /cli_trigger."""
    from std_msgs.msg import String
    from std_srvs.srv import SetBool

    pub = probe.node.create_publisher(String, "cli_chatter", 10)
    stamps = []
    calls = []

    def on_set(req, resp):
        calls.append(req.data)
        resp.success = bool(req.data)
        resp.message = "armed" if req.data else "refused"
        return resp

    probe.node.create_service(SetBool, "cli_trigger", on_set)
    stop = threading.Event()

    def spin():
        while not stop.is_set():
            probe.executor.spin_once(timeout_sec=0.01)

    def publish():
        n = 0
        t_next = time.monotonic()
        while not stop.is_set():
            n += 1
            pub.publish(String(data=f"hello {n}"))
            stamps.append(time.monotonic())
            t_next += 1.0 / 40.0
            time.sleep(max(0.0, t_next - time.monotonic()))

    threads = [threading.Thread(target=spin, daemon=True), threading.Thread(target=publish, daemon=True)]
    for t in threads:
        t.start()
    yield {"stamps": stamps, "calls": calls}
    stop.set()
    for t in threads:
        t.join(timeout=2.0)


def test_topic_list_info_echo_hz_bw(ros_env, talker):
    # a fresh CLI process discovers the graph anew (ros2cli without its daemon does too): on a loaded machine
    # one pass can end before this process's talker is seen, so a list is asked for up to three times
    for _ in range(3):
        r = cli(ros_env, "topic", "list", "-t")
        assert r.returncode == 0, r.stderr
        if "/cli_chatter [std_msgs/msg/String]" in r.stdout.splitlines():
            break
    assert "/cli_chatter [std_msgs/msg/String]" in r.stdout.splitlines()

    r = cli(ros_env, "topic", "info", "/cli_chatter")
    assert r.returncode == 0, r.stderr
    assert "Type: std_msgs/msg/String" in r.stdout and "Publisher count: 1" in r.stdout

    r = cli(ros_env, "topic", "echo", "/cli_chatter", "--once")
    assert r.returncode == 0, r.stderr
    docs = [d for d in r.stdout.split("---\n") if d.strip()]
    assert len(docs) == 1 and re.fullmatch(r"data: hello \d+\n", docs[0]), r.stdout

    r = cli(ros_env, "topic", "echo", "cli_chatter", "std_msgs/msg/String", "-n", "3", "--field", "data", ros2=True)
    assert r.returncode == 0, r.stderr
    vals = [d.strip() for d in r.stdout.split("---\n") if d.strip()]
    assert len(vals) == 3 and all(v.startswith("hello ") for v in vals)
    n = [int(v.split()[1]) for v in vals]
    assert n == sorted(n) and len(set(n)) == 3

    t0 = time.monotonic()
    r = cli(ros_env, "topic", "hz", "/cli_chatter", "--duration", "4")
    t1 = time.monotonic()
    assert r.returncode == 0, r.stderr
    rates = [float(x) for x in re.findall(r"average rate: ([0-9.]+)", r.stdout)]
    assert rates, r.stdout
    # the publisher's own rate over the last seconds of the measurement (a loaded machine slows it down)
    st = [s for s in talker["stamps"] if t1 - 3.0 <= s <= t1 - 0.2]
    actual = (len(st) - 1) / (st[-1] - st[0])
    assert abs(rates[-1] - actual) <= 0.1 * actual, (rates, actual, t1 - t0)

    r = cli(ros_env, "topic", "bw", "/cli_chatter", "--duration", "2.5")
    assert r.returncode == 0, r.stderr
    assert re.search(r"[0-9.]+ (B|KB)/s from \d+ messages", r.stdout), r.stdout


def test_service_call(ros_env, talker):
    r = cli(ros_env, "service", "list", "-t")
    assert r.returncode == 0, r.stderr
    assert "/cli_trigger [std_srvs/srv/SetBool]" in r.stdout.splitlines()
    r = cli(ros_env, "service", "call", "/cli_trigger", "std_srvs/srv/SetBool", "{data: true}")
    assert r.returncode == 0, r.stderr
    assert "response:" in r.stdout and "success: true" in r.stdout and "message: armed" in r.stdout
    assert talker["calls"] == [True]
    r = cli(ros_env, "service", "call", "/cli_trigger", "std_srvs/srv/SetBool", "{datum: true}")
    assert r.returncode == 2 and "'datum' is not a field of SetBool_Request" in r.stderr


@pytest.fixture
def reference_node(group):
    group.start("reference_model", "quad_reference", "reference_model", params_file=str(PARAMS_FILE))
    return group


def test_node_and_param(ros_env, reference_node):
    r = cli(ros_env, "node", "list")
    assert r.returncode == 0, r.stderr
    assert "/reference_model" in r.stdout.splitlines()
    assert not any(line.startswith("/_quad_cli_") for line in r.stdout.splitlines())   # the tool hides itself
    r = cli(ros_env, "node", "info", "/reference_model")
    assert r.returncode == 0, r.stderr
    assert "/reference: quad_interfaces/msg/ReferenceState" in r.stdout
    assert "/reference_model/set_parameters: rcl_interfaces/srv/SetParameters" in r.stdout

    r = cli(ros_env, "param", "list", "/reference_model")
    assert r.returncode == 0, r.stderr
    assert "  tilt_max_deg" in r.stdout.splitlines()
    r = cli(ros_env, "param", "get", "/reference_model", "tilt_max_deg")
    assert r.returncode == 0 and r.stdout.strip() == "Double value is: 35.0", r.stdout + r.stderr
    r = cli(ros_env, "param", "set", "/reference_model", "tilt_max_deg", "30.0", ros2=True)
    assert r.returncode == 0 and r.stdout.strip() == "Set parameter successful", r.stdout + r.stderr
    r = cli(ros_env, "param", "get", "reference_model", "tilt_max_deg")
    assert r.stdout.strip() == "Double value is: 30.0"
    # a range violation: refused with the node's own message, and the value stays
    r = cli(ros_env, "param", "set", "/reference_model", "tilt_max_deg", "95.0")
    assert r.returncode == 1
    assert r.stdout.startswith("Setting parameter failed:") and "tilt_max_deg" in r.stdout and "80" in r.stdout
    r = cli(ros_env, "param", "get", "reference_model", "tilt_max_deg")
    assert r.stdout.strip() == "Double value is: 30.0"
    r = cli(ros_env, "param", "describe", "/reference_model", "tilt_max_deg")
    assert "Min value: 1.0" in r.stdout and "Max value: 80.0" in r.stdout
    r = cli(ros_env, "param", "dump", "/reference_model")
    import yaml

    d = yaml.safe_load(r.stdout)
    assert d["/reference_model"]["ros__parameters"]["tilt_max_deg"] == 30.0

    # a node that is not there: one line, exit 2
    r = cli(ros_env, "param", "get", "/no_such_node", "x", "--spin-time", "0.5")
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "NODE /no_such_node" in r.stderr
