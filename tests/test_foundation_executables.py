"""Every executable the README lists resolves through the ament index (lib/<pkg>/<exe>),
starts through `./quad run`, brings up its node, and exits cleanly on SIGINT."""
import os
import signal
import subprocess
import time

import pytest

from quad_bringup.testing import readme_executables, repo_root

ROOT = repo_root()

EXES = readme_executables()


def test_readme_lists_executables():
    assert len(EXES) >= 1


@pytest.mark.parametrize("pkg,exe", EXES)
def test_executable_installed_under_ament_prefix(pkg, exe):
    from quad_bringup.process_group import list_executables, resolve_executable

    path = resolve_executable(pkg, exe)
    assert path.endswith(f"/lib/{pkg}/{exe}") and os.access(path, os.X_OK)
    assert exe in list_executables(pkg)


@pytest.mark.parametrize("pkg,exe", EXES)
def test_executable_starts_and_stops_cleanly(pkg, exe, ros_env, probe, tmp_path):
    node = f"t_{exe}"
    log = open(tmp_path / "out.log", "wb")
    proc = subprocess.Popen([str(ROOT / "quad"), "run", pkg, exe, "--ros-args", "-r", f"__node:={node}"],
                            env=ros_env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        assert probe.wait_for_node(node, 30.0), (tmp_path / "out.log").read_text()
        os.killpg(proc.pid, signal.SIGINT)
        rc = proc.wait(15)
        assert rc == 0, (rc, (tmp_path / "out.log").read_text())
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(5)


def _proc_state(pid: int) -> str:
    with open(f"/proc/{pid}/stat") as f:
        return f.read().rsplit(")", 1)[1].split()[0]


def test_process_group_freezes_continues_and_stops_a_frozen_node(group, probe):
    """Fault injection for a node that hangs while alive: ProcessGroup.freeze stops its process group
    (SIGSTOP), freeze(False) continues it; stop_all still stops a frozen node cleanly (exit 0 on SIGINT)."""
    np_ = group.start("reference_model", "quad_reference", "reference_model", ros_name="t_frozen_ref")
    assert probe.wait_for_node("t_frozen_ref", 30.0), np_.log_text()
    group.freeze("reference_model")
    deadline = time.monotonic() + 5.0
    while _proc_state(np_.pid) != "T" and time.monotonic() < deadline:
        time.sleep(0.05)
    assert _proc_state(np_.pid) == "T"
    group.freeze("reference_model", False)
    deadline = time.monotonic() + 5.0
    while _proc_state(np_.pid) == "T" and time.monotonic() < deadline:
        time.sleep(0.05)
    assert _proc_state(np_.pid) in ("S", "R")
    group.freeze("reference_model")
    rcs = group.stop_all(timeout=10.0)
    assert rcs["reference_model"] == 0, (rcs, np_.log_text())


def _policy_of_threads(pid: int) -> set:
    return {os.sched_getscheduler(int(t)) for t in os.listdir(f"/proc/{pid}/task")}


def test_process_group_runs_a_node_at_its_realtime_priority(probe, tmp_path, ros_env):
    """rt_priority with QUAD_RT=1: the node's process and every thread it starts (DDS, executor) run
    SCHED_FIFO at that priority; without QUAD_RT=1 they stay at SCHED_OTHER; a bad value is refused."""
    from quad_bringup.process_group import ProcessGroup

    if os.geteuid() != 0:
        pytest.skip("SCHED_FIFO needs root / CAP_SYS_NICE")
    group = ProcessGroup(tmp_path / "logs_rt", env=dict(ros_env, QUAD_RT="1"))
    off = ProcessGroup(tmp_path / "logs_off", env={k: v for k, v in ros_env.items() if k != "QUAD_RT"})
    try:
        np_ = group.start("reference_model", "quad_reference", "reference_model", ros_name="t_rt_ref",
                          rt_priority=33)
        assert probe.wait_for_node("t_rt_ref", 30.0), np_.log_text()
        assert _policy_of_threads(np_.pid) == {os.SCHED_FIFO}
        assert len(os.listdir(f"/proc/{np_.pid}/task")) > 3             # the DDS threads too
        assert os.sched_getparam(np_.pid).sched_priority == 33
        with pytest.raises(ValueError, match="1..99"):
            group.start("bad", "quad_reference", "reference_model", rt_priority=120)
        np2 = off.start("reference_model", "quad_reference", "reference_model", ros_name="t_rt_off", rt_priority=33)
        assert probe.wait_for_node("t_rt_off", 30.0), np2.log_text()
        assert _policy_of_threads(np2.pid) == {os.SCHED_OTHER}
        assert off.stop_all(timeout=10.0)["reference_model"] == 0
        assert group.stop_all(timeout=10.0)["reference_model"] == 0
    finally:
        off.stop_all(timeout=5.0)
        group.stop_all(timeout=5.0)
