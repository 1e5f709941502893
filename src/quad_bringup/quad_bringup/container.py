"""A component container without ROS 2 launch: several of the stack's nodes in one process and one
executor, the role ``rclcpp_components``' ``component_container`` plays in C++.

Why: every cross-process delivery costs this stack ~100 µs of CPU (rclpy + Fast DDS, 2 cores shared
by 7 processes), and the 1 kHz loop needs several per millisecond. A message between two members of the
container does not enter DDS at all (``quad_common.intra_process``: the publisher hands its CDR bytes to
the readers' callbacks; ``QUAD_INTRA_PROCESS=0`` turns that off); what comes from or goes to other
processes uses the container's one DDS participant.

Each member is given as ``package/executable``, exactly the name ``ros2 run`` takes: the container
looks up that executable's console-script entry point and instantiates the one ``QuadNode`` class
its module defines, with the member's own ROS arguments (node-name remap, parameter file, ``-p``),
so a composed node is configured exactly as the stand-alone process would be.

Usage: ``ros2 run quad_bringup container [--spec FILE.json]`` where FILE.json is a list of
``{"package": ..., "executable": ..., "ros_args": ["--ros-args", "-r", "__node:=name", ...]}``
(``quad_bringup.process_group.ProcessGroup.start_container`` writes it).
"""
from __future__ import annotations

import argparse
import importlib
import inspect
import json
import sys
from importlib.metadata import entry_points


def _container_class():
    from quad_common.intra_process import bus
    from quad_common.node_base import QuadNode

    class ContainerNode(QuadNode):
        """The container's own node: /diagnostics carry the intra-process bus's direct topics and count."""

        def diagnostics(self) -> dict:
            return bus().stats()
    return ContainerNode


def node_class(package: str, executable: str):
    """The QuadNode subclass behind ``ros2 run package executable``."""
    from quad_common.node_base import QuadNode

    eps = [ep for ep in entry_points(group="console_scripts", name=executable)
           if ep.dist is None or ep.dist.name.replace("-", "_") == package]
    if not eps:
        raise LookupError(f"no executable '{executable}' in package '{package}'")
    module = importlib.import_module(eps[0].module)
    classes = [c for _, c in inspect.getmembers(module, inspect.isclass)
               if issubclass(c, QuadNode) and c is not QuadNode and c.__module__ == module.__name__]
    if len(classes) != 1:
        raise LookupError(f"{package}/{executable}: expected one QuadNode class in {module.__name__}, "
                          f"found {[c.__name__ for c in classes]}")
    return classes[0]


def main(argv=None) -> int:
    from quad_common.node_base import run_nodes

    argv = sys.argv[1:] if argv is None else argv
    ap = argparse.ArgumentParser(description="several stack nodes in one process")
    ap.add_argument("--spec", default=None, help="JSON list of {package, executable, ros_args}; without it the "
                    "container runs only its own node")
    a, rest = ap.parse_known_args(argv)
    members = json.loads(open(a.spec).read()) if a.spec else []
    # the container's own node (as component_container's manager node): named by the process's ROS
    # arguments (``-r __node:=...``), while every member is built from its own arguments only
    container_cls = _container_class()
    factories = [lambda: container_cls("container", vehicle=False)]
    for m in members:
        try:
            cls = node_class(m["package"], m["executable"])
        except (LookupError, KeyError) as e:
            print(f"[ERROR] container: {e}", file=sys.stderr, flush=True)
            return 2
        args = list(m.get("ros_args", []))
        factories.append(lambda cls=cls, args=args: cls(cli_args=args, use_global_arguments=False))
    return run_nodes(factories, rest)


if __name__ == "__main__":
    raise SystemExit(main())
