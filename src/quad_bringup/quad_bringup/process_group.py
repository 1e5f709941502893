"""A process group for ROS 2 nodes, standing in for ROS 2 launch.

* every node is started exactly as ``ros2 run <pkg> <exe>`` would (ament-index lookup of
  ``lib/<pkg>/<exe>``), each in its own session, with its output captured to ``<log_dir>/<name>.log``;
* children get ``PR_SET_PDEATHSIG`` so they die with the bring-up process even on SIGKILL;
* :meth:`ProcessGroup.stop_all` sends SIGINT, waits, then SIGTERM and SIGKILL to the whole
  process group of each child: no orphans, also when a node crashed or the script was interrupted;
* :meth:`ProcessGroup.monitor` reports crashed nodes and restarts those marked ``restart=True``.
"""
from __future__ import annotations

import atexit
import ctypes
import functools
import json
import os
import signal
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path

from quad_common.priority import check_fifo_priority, realtime_enabled, set_priority, set_realtime

_PR_SET_PDEATHSIG = 1


def child_ros_env(base: dict | None = None, *, check_fields: bool = True, domain: str | None = None) -> dict:
    """The environment of a node process started by a test or a bench: ``base`` (default this process's)
    with DDS discovery on loopback only (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``), rclpy's field checks
    on publication (``ROS_PYTHON_CHECK_FIELDS=1``, unless ``check_fields`` is False), ``ROS_DOMAIN_ID``
    set to ``domain`` when given, and the wheels' bootstrap marker removed (the child sets itself up)."""
    env = dict(os.environ if base is None else base)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    if check_fields:
        env["ROS_PYTHON_CHECK_FIELDS"] = "1"
    if domain is not None:
        env["ROS_DOMAIN_ID"] = str(domain)
    env.pop("_ROS_WHEELS_BOOTSTRAP_COMPLETE", None)
    return env


def resolve_executable(package: str, executable: str) -> str:
    """``<prefix>/lib/<package>/<executable>`` with prefix from the ament index (as ``ros2 run``)."""
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix

    try:
        prefix = get_package_prefix(package)
    except PackageNotFoundError as e:
        raise FileNotFoundError(f"package '{package}' is not in the ament index") from e
    path = Path(prefix) / "lib" / package / executable
    if not path.is_file() or not os.access(path, os.X_OK):
        raise FileNotFoundError(f"no executable '{executable}' in {path.parent}")
    return str(path)


def list_executables(package: str) -> list[str]:
    from ament_index_python.packages import get_package_prefix

    d = Path(get_package_prefix(package)) / "lib" / package
    return sorted(p.name for p in d.iterdir() if p.is_file() and os.access(p, os.X_OK)) if d.is_dir() else []


def cpu_seconds(pid: int) -> float:
    """User + system CPU time (s) of process ``pid`` so far, all its threads (``/proc/<pid>/stat``);
    OSError when it is gone."""
    f = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(f[11]) + int(f[12])) / os.sysconf("SC_CLK_TCK")


def _child_setup(nice: int = 0, rt_priority: int = 0) -> None:
    """In the child before exec: die with the parent; set the niceness and, with ``rt_priority``, the
    SCHED_FIFO priority (both inherited by every thread the node starts)."""
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
    except OSError:
        pass
    if nice:
        # the child leads its own session (start_new_session) and so its own autogroup: set both the
        # thread niceness and the autogroup's, else the value orders nothing against other sessions
        if not set_priority(0, nice):
            os.write(2, f"[WARN] [process_group]: cannot set niceness {nice} (needs CAP_SYS_NICE)\n".encode())
    if rt_priority:
        if not set_realtime(0, rt_priority):
            os.write(2, f"[WARN] [process_group]: cannot set SCHED_FIFO {rt_priority} (needs CAP_SYS_NICE); "
                        f"running at niceness {nice}\n".encode())


@dataclass
class NodeProcess:
    name: str
    package: str
    executable: str
    args: list = field(default_factory=list)
    restart: bool = False
    popen: subprocess.Popen | None = None
    log_path: Path | None = None
    restarts: int = 0
    started_at: float = 0.0
    nice: int = 0
    rt_priority: int = 0

    @property
    def pid(self) -> int | None:
        return self.popen.pid if self.popen else None

    def running(self) -> bool:
        return self.popen is not None and self.popen.poll() is None

    def returncode(self):
        return None if self.popen is None else self.popen.poll()

    def log_text(self) -> str:
        try:
            return self.log_path.read_text(errors="replace") if self.log_path else ""
        except OSError:
            return ""


class ProcessGroup:
    """Start, watch and stop a set of node processes."""

    def __init__(self, log_dir: str | os.PathLike, env: dict | None = None):
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.env = dict(os.environ if env is None else env)
        self.env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        self.env.pop("_ROS_WHEELS_BOOTSTRAP_COMPLETE", None)
        self.nodes: dict[str, NodeProcess] = {}
        atexit.register(self.stop_all)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop_all()

    def start(self, name: str, package: str, executable: str, args=(), *, params_file: str | None = None,
              params: dict | None = None, restart: bool = False, ros_name: str | None = None,
              nice: int = 0, rt_priority: int = 0) -> NodeProcess:
        """Start ``package/executable`` as node ``ros_name`` (default ``name``) with parameters.

        ``nice``: scheduling niceness of the node and all its threads (negative = more CPU under
        contention: the 1 kHz loop before the ground tools, as a flight computer would run it; needs
        root or CAP_SYS_NICE, else the node runs at the default and a warning is logged).
        ``rt_priority``: SCHED_FIFO priority (1..99; 0 = none) for the node's process, as the sensor
        source and the inner loop run on a flight computer (``quad_common.priority.set_realtime``); applied
        only when the group's environment has ``QUAD_RT=1`` (opt-in)."""
        if name in self.nodes and self.nodes[name].running():
            raise RuntimeError(f"node '{name}' is already running")
        ros_args = ros_arguments(ros_name or name, params_file, params)
        rt = int(rt_priority) if realtime_enabled(self.env) else 0
        if rt:
            try:
                check_fifo_priority(rt)
            except ValueError as e:
                raise ValueError(f"node '{name}': rt_priority (0 = none): {e}") from None
        np_ = NodeProcess(name, package, executable, list(args) + ros_args, restart, nice=int(nice), rt_priority=rt)
        self.nodes[name] = np_
        self._spawn(np_)
        return np_

    def start_container(self, name: str, members: dict, *, params_file: str | None = None,
                        restart: bool = False, nice: int = 0, rt_priority: int = 0) -> NodeProcess:
        """Start ``members`` ({node name: (package, executable, params)}) composed in one process
        (``quad_bringup.container``), each node with the ROS arguments :meth:`start` would give it."""
        spec = [{"package": pkg, "executable": exe, "ros_args": ros_arguments(n, params_file, params)}
                for n, (pkg, exe, params) in members.items()]
        path = self.log_dir / f"{name}.spec.json"
        path.write_text(json.dumps(spec, indent=1))
        return self.start(name, "quad_bringup", "container", ["--spec", str(path)], restart=restart, nice=nice,
                          rt_priority=rt_priority)

    def _spawn(self, np_: NodeProcess) -> None:
        exe = resolve_executable(np_.package, np_.executable)
        np_.log_path = self.log_dir / f"{np_.name}.log"
        logf = open(np_.log_path, "ab", buffering=0)
        np_.popen = subprocess.Popen([exe] + np_.args, env=self.env, stdout=logf, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL, start_new_session=True,
                                     preexec_fn=functools.partial(_child_setup, np_.nice, np_.rt_priority))
        logf.close()
        np_.started_at = time.monotonic()

    def monitor(self) -> list[str]:
        """Return the names of nodes that died since the last call; restart those marked restart."""
        dead = []
        for np_ in self.nodes.values():
            if np_.popen is not None and np_.popen.poll() is not None and not getattr(np_, "_reported", False):
                dead.append(np_.name)
                if np_.restart:
                    np_.restarts += 1
                    self._spawn(np_)
                else:
                    np_._reported = True
        return dead

    def kill(self, name: str, sig=signal.SIGKILL) -> None:
        """Kill one node (fault injection); it is restarted by :meth:`monitor` if marked restart."""
        np_ = self.nodes[name]
        if np_.running():
            try:
                os.killpg(np_.popen.pid, sig)
            except ProcessLookupError:
                pass
            np_.popen.wait(5)

    def freeze(self, name: str, frozen: bool = True) -> None:
        """Stop (SIGSTOP) or continue (SIGCONT) one node's process group: fault injection for a node
        that hangs while alive (its output stops, its subscriptions queue up meanwhile)."""
        np_ = self.nodes[name]
        if np_.running():
            _signal(np_.popen, signal.SIGSTOP if frozen else signal.SIGCONT)

    def stop(self, name: str, timeout: float = 5.0) -> int | None:
        np_ = self.nodes[name]
        np_.restart = False
        return _stop(np_.popen, timeout)

    def stop_all(self, timeout: float = 5.0) -> dict:
        """SIGINT everything, wait up to timeout, then escalate. Returns {name: returncode}."""
        for np_ in self.nodes.values():
            np_.restart = False
            if np_.running():
                _signal(np_.popen, signal.SIGCONT)      # a frozen node could not act on the SIGINT
                _signal(np_.popen, signal.SIGINT)
        deadline = time.monotonic() + timeout
        rcs = {}
        for name, np_ in self.nodes.items():
            if np_.popen is None:
                continue
            rcs[name] = _stop(np_.popen, max(0.1, deadline - time.monotonic()), already_sigint=True)
        return rcs


def _signal(p: subprocess.Popen, sig) -> None:
    try:
        os.killpg(p.pid, sig)
    except (ProcessLookupError, PermissionError):
        pass


def _stop(p: subprocess.Popen | None, timeout: float, already_sigint: bool = False):
    if p is None:
        return None
    if p.poll() is not None:
        return p.returncode
    if not already_sigint:
        _signal(p, signal.SIGCONT)
        _signal(p, signal.SIGINT)
    for sig, wait in ((None, timeout), (signal.SIGTERM, 2.0), (signal.SIGKILL, 2.0)):
        if sig is not None:
            _signal(p, sig)
        try:
            return p.wait(wait)
        except subprocess.TimeoutExpired:
            continue
    return p.poll()


def ros_arguments(ros_name: str, params_file=None, params: dict | None = None) -> list[str]:
    """The ROS arguments that start a node as ``ros_name`` with a parameter file and ``-p`` overrides.

    The overrides are node-qualified (``-p ros_name:key:=value``). A plain ``-p key:=value`` goes into
    rcl's ``/**`` entry, and when the parameter file has a ``/**:`` section that entry comes first, so
    the file's ``ros_name:`` section was applied after it and silently won over the override (measured:
    ``supervisor.fallback_hover_time`` 8.0 given, 3.0 from the file taken)."""
    args = ["--ros-args", "-r", f"__node:={ros_name}"]
    if params_file:
        args += ["--params-file", str(params_file)]
    for k, v in (params or {}).items():
        args += ["-p", f"{ros_name}:{k}:={_param_str(v)}"]
    return args


def _param_str(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ",".join(_param_str(x) for x in v) + "]"
    return str(v)
