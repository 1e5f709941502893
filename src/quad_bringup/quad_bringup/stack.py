"""Bring up the simulated flight stack described in ``config/stack.yaml``.

Used by ``./quad fly`` and by the topic-level integration tests: every node is a separate
process started through the ament index (as ``ros2 run``), with ``config/<vehicle>.yaml`` plus the
stack's per-node parameters, and the bring-up waits until each node publishes its readiness topics.
"""
from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from .process_group import ProcessGroup


def config_dir() -> Path:
    """The repository's (or install's) config folder."""
    env = os.environ.get("QUAD_CONFIG_DIR")
    if env:
        return Path(env)
    root = os.environ.get("QUAD_ROOT")
    if root and (Path(root) / "config").is_dir():
        return Path(root) / "config"
    here = Path(__file__).resolve()
    for p in here.parents:
        if (p / "config" / "stack.yaml").exists():
            return p / "config"
    raise FileNotFoundError("config/stack.yaml not found (set QUAD_CONFIG_DIR)")


@dataclass
class StackOptions:
    sensors: str = "vicon"          # vicon | webcam | gps
    design: str = "b2"
    l1: bool = True
    clock: str = "lockstep"         # lockstep | realtime
    vehicle: str = "hummingbird"
    seed: int = 1
    overrides: dict = field(default_factory=dict)   # {node: {param: value}}
    exclude: tuple = ()              # node names not to start (tests replace them)
    compose: tuple = ()              # groups run in "container" processes (Stack.composed), e.g. ("all",)

    def substitutions(self) -> dict:
        return {
            "sensors": self.sensors,
            "vision": self.sensors if self.sensors in ("vicon", "webcam") else "none",
            "gps": self.sensors == "gps",
            "heading_source": "magnetometer" if self.sensors == "gps" else "vision",
            "design": self.design,
            "l1": self.l1,
            "clock": self.clock,
            # raw-IMU queue of the rate loop and the AHRS (quad_common.node_base.IMU_QUEUE_PARAMS): every
            # sample, except composed in real time, where one executor serves both and a backlog after a
            # stall never drained (bench/ros_loop.py: 4-10 ms behind the IMU with 10; with 1,
            # p99 1.3-2.0 ms). Separate processes keep up with 10 (1000 Hz; with 1 they answered 937 Hz)
            "imu_queue_depth": 1 if self.clock == "realtime" and self.compose else 10,
            "clock_rate": 100.0,     # nodes time their work from message stamps; /clock only paces timers
            "seed": self.seed,
        }


def _subst(v, subs: dict):
    if isinstance(v, str) and v.startswith("${") and v.endswith("}"):
        return subs[v[2:-1]]
    return v


def load_stack(opts: StackOptions) -> dict:
    """{node_name: {package, executable, params, ready_topics}} for the chosen profile."""
    doc = yaml.safe_load((config_dir() / "stack.yaml").read_text())
    subs = opts.substitutions()
    prof = (doc.get("profile_params") or {}).get(opts.sensors, {})
    nodes = {}
    for name, spec in doc["nodes"].items():
        if spec.get("profiles") and opts.sensors not in spec["profiles"]:
            continue
        if name in opts.exclude:
            continue
        params = {k: _subst(v, subs) for k, v in (spec.get("params") or {}).items()}
        params.update(prof.get(name, {}))
        params.update(opts.overrides.get(name, {}))
        # the simulator's time is the stack's time in both clock modes (realtime only paces it)
        params["use_sim_time"] = True
        nodes[name] = dict(package=spec["package"], executable=spec["executable"], params=params,
                           nice=int(spec.get("nice", 0)), rt_priority=int(spec.get("rt_priority", 0)),
                           resume=bool(spec.get("resume", False)),
                           ready_topics=list(spec.get("ready_topics", [])))
    return nodes


def record_list() -> list:
    doc = yaml.safe_load((config_dir() / "stack.yaml").read_text())
    return list(doc.get("record", []))


class Stack:
    """A running stack: its ProcessGroup plus the readiness bookkeeping."""

    def __init__(self, opts: StackOptions, log_dir, env: dict | None = None, restart: bool = False):
        self.opts = opts
        self.nodes = load_stack(opts)
        self.params_file = config_dir() / f"{opts.vehicle}.yaml"
        if not self.params_file.exists():
            raise FileNotFoundError(f"no vehicle config {self.params_file}")
        self.group = ProcessGroup(log_dir, env=env)
        self.restart = restart
        if restart:
            # in-air restart (quad_common.resume): a node restarted mid-flight resumes from its record
            for name, n in self.nodes.items():
                if n.get("resume"):
                    n["params"].setdefault("resume_file", str(Path(log_dir) / f"{name}.resume"))

    def composed(self) -> list[list[str]]:
        """The groups of nodes started together, one ``container`` process each (``--compose``;
        ``quad_bringup.container``). An argument with commas is a group of its own
        (``simulator,rate_controller``); the plain names together form one more; ``all`` stands for every
        node that no group names, except the simulator (the plant stays a process of its own, as a
        vehicle would, unless a group names it: ``simulator all`` is the whole stack in one process).
        Each group is sorted most urgent first (highest ``rt_priority``, then lowest ``nice``): where
        members share a DDS reader, the first one's callback runs first (``quad_common.intra_process``),
        so the rate loop answers an IMU sample before the AHRS and what it drives start on it."""
        groups = [[n for n in arg.split(",") if n] for arg in self.opts.compose if "," in arg]
        groups.append([arg for arg in self.opts.compose if "," not in arg])
        named = {n for g in groups for n in g}
        rest = [m for m in self.nodes if m != "simulator" and m not in named]
        groups = [[m for n in g for m in (rest if n == "all" else (n,))] for g in groups]
        flat = [n for g in groups for n in g]
        unknown = set(flat) - set(self.nodes)
        if unknown:
            raise ValueError(f"--compose: no such node(s) in this stack: {sorted(unknown)}")
        twice = {n for n in flat if flat.count(n) > 1}
        if twice:
            raise ValueError(f"--compose: node(s) in more than one group: {sorted(twice)}")
        return [sorted((n for n in self.nodes if n in set(g)),      # stable: ties keep the file's order
                       key=lambda n: (-self.nodes[n].get("rt_priority", 0), self.nodes[n].get("nice", 0)))
                for g in groups if g]

    @staticmethod
    def container_name(i: int) -> str:
        """The process name of the ``i``-th composed group: ``container``, ``container_2``, ..."""
        return "container" if i == 0 else f"container_{i + 1}"

    def start(self) -> None:
        groups = self.composed()
        composed = {n for g in groups for n in g}
        for name, n in self.nodes.items():
            if name not in composed:
                self.group.start(name, n["package"], n["executable"], params_file=str(self.params_file),
                                 params=n["params"], restart=self.restart, nice=n.get("nice", 0),
                                 rt_priority=n.get("rt_priority", 0))
        for i, g in enumerate(groups):
            # one process: its niceness and real-time priority are the most urgent of its members'
            self.group.start_container(self.container_name(i),
                                       {n: (self.nodes[n]["package"], self.nodes[n]["executable"],
                                            self.nodes[n]["params"]) for n in g},
                                       params_file=str(self.params_file), restart=self.restart,
                                       nice=min(self.nodes[n].get("nice", 0) for n in g),
                                       rt_priority=max(self.nodes[n].get("rt_priority", 0) for n in g))

    def wait_ready(self, probe, timeout: float = 60.0) -> None:
        """Wait until every node is in the graph and every readiness topic has a publisher."""
        deadline = time.monotonic() + timeout
        missing = []
        while time.monotonic() < deadline:
            dead = [n for n, p in self.group.nodes.items() if not p.running()]
            if dead:
                logs = "\n".join(f"--- {n}:\n{self.group.nodes[n].log_text()[-3000:]}" for n in dead)
                raise RuntimeError(f"nodes died during bring-up: {dead}\n{logs}")
            names = set(probe.node_names())
            topics = {t.lstrip("/") for t, _ in probe.node.get_topic_names_and_types()}
            missing = [n for n in self.nodes if n not in names]
            missing += [f"{n}:{t}" for n, spec in self.nodes.items() for t in spec["ready_topics"]
                        if t not in topics]
            if not missing:
                return
            probe.spin_for(0.2)
        raise TimeoutError(f"stack not ready after {timeout} s, missing: {missing}")

    def stop(self) -> dict:
        return self.group.stop_all()

    def __enter__(self):
        self.start()
        return self

    def __exit__(self, *exc):
        self.stop()
