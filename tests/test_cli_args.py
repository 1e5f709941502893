"""Every ./quad subcommand refuses bad arguments up front (quad_bringup.cli.args): exit status 2, ONE line on
stderr naming the argument and the value (and what is allowed), no traceback, and nothing started: no run
folder, no process left behind (each command runs with a marker in its environment; /proc is searched for it
afterwards)."""
from __future__ import annotations

import os
import subprocess
import sys
import uuid
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _far_waypoints(tmp: Path) -> str:
    f = tmp / "far.txt"
    f.write_text("# x y z (map ENU, m)\n0.5 0 0\n10 0 0\n")
    return str(f)


def _bad_waypoints(tmp: Path) -> str:
    f = tmp / "bad.txt"
    f.write_text("1 2\n")
    return str(f)


def _a_file(tmp: Path) -> str:
    f = tmp / "file.txt"
    f.write_text("x")
    return str(f)


def _a_bag(tmp: Path) -> str:
    from mcap.writer import Writer

    d = tmp / "run"
    d.mkdir(exist_ok=True)
    with open(d / "flight.mcap", "wb") as f:
        w = Writer(f)
        w.start(profile="ros2", library="test")
        w.finish()
    return str(d)


#: (module or "quad", arguments, what the one line must contain); "{far}" etc. are made per test
CASES = [
    ("fly", ["--speed", "-3"], ["--speed -3", "(0, 10]"]),
    ("fly", ["--speed", "100"], ["--speed 100", "(0, 10]"]),
    ("fly", ["--speed", "nan"], ["--speed nan", "finite"]),
    ("fly", ["--speed", "fast"], ["--speed", "fast"]),
    ("fly", ["--laps", "0"], ["--laps 0", "(0, 1000]"]),
    ("fly", ["--mission", "figure8", "--laps", "0.1"], ["--laps 0.1", "--laps >="]),
    ("fly", ["--mission", "waypoints", "--waypoints", "MISSING"], ["--waypoints MISSING", "no such"]),
    ("fly", ["--mission", "waypoints"], ["--waypoints", "--mission waypoints needs"]),
    ("fly", ["--mission", "waypoints", "--waypoints", "{badwp}"], ["--waypoints", "line 1"]),
    ("fly", ["--mission", "waypoints", "--waypoints", "{far}"], ["--waypoints", "capture volume", "east"]),
    ("fly", ["--waypoints", "{far}"], ["--waypoints", "only with --mission waypoints"]),
    ("fly", ["--altitude", "-1"], ["--altitude -1", "[0.2, 1.9]"]),
    ("fly", ["--altitude", "5"], ["--altitude 5", "[0.2, 1.9]"]),
    ("fly", ["--sensors", "webcam", "--altitude", "1.8"], ["--altitude 1.8", "[0.2, 1.4]"]),
    ("fly", ["--sensors", "webcam", "--speed", "3"], ["--speed 3", "(0, 2]", "webcam"]),
    ("fly", ["--mission", "circle", "--speed", "3"], ["--speed 3", "acceleration", "allowed up to"]),
    ("fly", ["--mission", "hover", "--speed", "2"], ["--speed 2", "no effect on --mission hover"]),
    ("fly", ["--mission", "step", "--laps", "3"], ["--laps 3", "no effect on --mission step"]),
    ("fly", ["--design", "zz"], ["--design", "zz"]),
    ("fly", ["--compose", "nosuchnode"], ["--compose nosuchnode", "no such node"]),
    ("fly", ["--timeout", "0"], ["--timeout 0", "(0, 86400]"]),
    ("fly", ["--seed", "-1"], ["--seed -1"]),
    ("fly", ["--out", "{file}"], ["--out", "not a directory"]),
    ("fly", ["--live-port", "9000"], ["--live-port", "only with --live"]),
    ("fly", ["--live", "--live-port", "70000"], ["--live-port 70000", "[1, 65535]"]),
    ("fly", ["--live", "--live-host", "no-such-host.invalid"], ["--live-host no-such-host.invalid"]),
    ("plot", ["/no/such/run"], ["RUN_DIR /no/such/run", "no such"]),
    ("plot", [], ["RUN_DIR"]),
    ("cli.bag", ["info", "/no/such/run"], ["RUN_DIR_OR_MCAP /no/such/run"]),
    ("cli.bag", ["play", "{file}"], ["RUN_DIR_OR_MCAP", "not an MCAP file"]),
    ("cli.bag", ["play", "{bag}", "--rate", "0"], ["--rate 0", "(0, 1000]"]),
    ("cli.bag", ["play", "{bag}", "--topics", "/nope"], ["--topics /nope", "not in the bag"]),
    ("cli.bag", ["record"], ["record"]),
    ("cli.topic", ["echo"], ["TOPIC"]),
    ("cli.topic", ["echo", "bad name!"], ["TOPIC bad name!", "not a valid ROS name"]),
    ("cli.topic", ["echo", "/x", "nope/msg/X"], ["TYPE nope/msg/X", "no such interface"]),
    ("cli.topic", ["echo", "/x", "--times", "0"], ["--times 0"]),
    ("cli.topic", ["hz", "/x", "--window", "1"], ["--window 1", "[2, "]),
    ("cli.topic", ["pub", "/x", "std_msgs/msg/String", "{datum: 1}"], ["VALUES", "'datum' is not a field"]),
    ("cli.topic", ["pub", "/x", "std_msgs/msg/String", "{data: [}"], ["VALUES", "not YAML"]),
    ("cli.node", ["info", "bad name!"], ["NODE bad name!"]),
    ("cli.node", ["list", "--spin-time", "-1"], ["--spin-time -1"]),
    ("cli.param", ["set", "/n"], ["NAME", "VALUE"]),
    ("cli.param", ["load", "/n", "/no/such.yaml"], ["FILE /no/such.yaml", "no such"]),
    ("cli.param", ["get", "/n", "x", "--timeout", "0"], ["--timeout 0"]),
    ("cli.service", ["call", "/s", "std_srvs/srv/Nope"], ["TYPE std_srvs/srv/Nope"]),
    ("cli.service", ["call", "/s", "std_srvs/srv/SetBool", "{data: [}"], ["VALUES", "not YAML"]),
    ("cli.service", ["call", "/s", "std_srvs/srv/SetBool", "--rate", "-1"], ["--rate -1"]),
    ("cli.live", ["--live-port", "70000"], ["--live-port 70000", "[1, 65535]"]),
    ("cli.live", ["--live-host", "no-such-host.invalid"], ["--live-host no-such-host.invalid"]),
    ("cli.live", ["--plot-hz", "0"], ["--plot-hz 0"]),
]
#: through the ./quad script itself (its own dispatch and the subcommands' through it)
QUAD_CASES = [
    (["fly", "--speed", "-3"], ["--speed -3"]),
    (["topic", "hz", "/x", "--window", "0"], ["--window 0"]),
    (["bench", "no_such_bench"], ["no benchmark"]),
    (["run", "quad_sim", "no_such_exe"], ["quad_sim no_such_exe"]),
    (["run", "no_such_pkg", "x"], ["no_such_pkg x"]),
    (["no_such_command"], ["unknown command 'no_such_command'"]),
]


def _run(cmd, tmp_path, env):
    marker = uuid.uuid4().hex
    env = dict(env, QUAD_CLI_TEST_MARKER=marker)
    work = tmp_path / "cwd"
    work.mkdir()
    r = subprocess.run(cmd, env=env, cwd=work, capture_output=True, text=True, timeout=120)
    left = []
    for pid in os.listdir("/proc"):
        if not pid.isdigit():
            continue
        try:
            if marker.encode() in Path(f"/proc/{pid}/environ").read_bytes():
                left.append(pid)
        except OSError:
            continue
    return r, left, work


def _fill(args, tmp_path):
    subs = {"{far}": lambda: _far_waypoints(tmp_path), "{badwp}": lambda: _bad_waypoints(tmp_path),
            "{file}": lambda: _a_file(tmp_path), "{bag}": lambda: _a_bag(tmp_path)}
    return [subs[a]() if a in subs else a for a in args]


def _check(r, left, work, expect, out_dir=None):
    err = r.stderr
    assert r.returncode == 2, (r.returncode, err, r.stdout)
    assert "Traceback" not in err and "Traceback" not in r.stdout, err
    lines = [x for x in err.splitlines() if x.strip()]
    assert len(lines) == 1, err
    for e in expect:
        assert e in lines[0], (e, lines[0])
    assert not left, f"processes left running: {left}"
    assert list(work.iterdir()) == [], f"created {list(work.iterdir())}"       # no runs/ folder
    if out_dir is not None:
        assert not out_dir.exists()


@pytest.mark.parametrize("module,args,expect", CASES, ids=[f"{m}:{' '.join(a)}" for m, a, _ in CASES])
def test_bad_arguments_refused(module, args, expect, tmp_path, ros_env):
    args = _fill(args, tmp_path)
    out_dir = None
    if module == "fly" and "--out" not in args:
        out_dir = tmp_path / "out"
        args = args + ["--out", str(out_dir)]
    r, left, work = _run([sys.executable, "-m", f"quad_bringup.{module}"] + args, tmp_path, ros_env)
    _check(r, left, work, expect, out_dir)


@pytest.mark.parametrize("args,expect", QUAD_CASES, ids=[" ".join(a) for a, _ in QUAD_CASES])
def test_quad_script_refuses(args, expect, tmp_path, ros_env):
    r, left, work = _run([str(ROOT / "quad")] + args, tmp_path, ros_env)
    _check(r, left, work, expect)


def test_good_arguments_pass_validation():
    """The defaults and the documented missions pass the checks (the table above is not refusing everything)."""
    from quad_bringup.fly import parse_args

    for argv in ([], ["--sensors", "webcam"], ["--sensors", "gps", "--altitude", "10"], ["--mission", "circle"],
                 ["--mission", "lissajous", "--sensors", "webcam"], ["--vehicle", "pelican"],
                 ["--mission", "circle", "--speed", "2.0", "--laps", "2"], ["--compose", "all"], ["--live"]):
        parse_args(argv)
