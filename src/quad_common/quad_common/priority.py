"""Scheduling priority of a whole process, such that it holds against other sessions (no ROS imports).

With autogroup scheduling (``/proc/sys/kernel/sched_autogroup_enabled`` = 1, the default of most
desktop/server kernels and of these machines) every session is one scheduling group: a process
started in its own session (``setsid``; ``quad_bringup.ProcessGroup`` starts every node so) competes
with the other sessions by its *autogroup's* nice value, and ``setpriority`` only orders the threads
inside its session. Measured here: two busy loops in two sessions, one at nice -10, share a core
50/50; with the autogroup nice at -10 they share it 90/10. :func:`set_priority` sets both.
"""
from __future__ import annotations

import os


def set_priority(pid: int, nice: int) -> bool:
    """Niceness ``nice`` for process ``pid`` (0 = this process): every thread it has now (threads started
    later inherit it from their creator) and, when it leads its own session, that session's autogroup
    (the autogroup is shared by the whole session: a process started from a terminal must not raise the
    terminal's). Negative values need root / CAP_SYS_NICE. Returns False when nothing could be set."""
    pid = int(pid) or os.getpid()
    ok = False
    try:
        leader = os.getsid(pid) == pid
    except OSError:
        leader = False
    if leader:
        try:
            with open(f"/proc/{pid}/autogroup", "w") as f:
                f.write(str(int(nice)))
            ok = True
        except OSError:
            pass
    threads = _each_thread(pid, lambda tid: os.setpriority(os.PRIO_PROCESS, tid, int(nice)))
    return ok or threads


def _each_thread(pid: int, apply) -> bool:
    """``apply(tid)`` for every thread of ``pid``; True when it succeeded for at least one."""
    try:
        tids = os.listdir(f"/proc/{pid}/task")
    except OSError:
        return False
    ok = False
    for tid in tids:
        try:
            apply(int(tid))
            ok = True
        except OSError:
            pass
    return ok


def realtime_enabled(env=None) -> bool:
    """True when ``QUAD_RT=1`` is set (in ``env``, default this process's environment). SCHED_FIFO is
    opt-in: it shortens the real-time inner loop's latency (config/stack.yaml has the figures), leaves
    lockstep (the mode of the tests and ``./quad fly``) within its run-to-run spread, and has not been
    through the test suite as the default."""
    return (os.environ if env is None else env).get("QUAD_RT", "0") == "1"


def set_realtime(pid: int, priority: int) -> bool:
    """SCHED_FIFO at ``priority`` (1..99) for every thread of process ``pid`` (0 = this process; threads
    started later inherit it). A flight computer runs its inner loop so: measured here (bench/ros_loop.py,
    hovering in real time), the rate controller at SCHED_FIFO took the IMU -> rotor latency
    p50 from 0.8 to 0.42-0.53 ms with the rest of the stack at normal priority. The kernel's RT throttling (``sched_rt_runtime_us``, 95 % by default) still leaves
    the other processes CPU if an RT one ran away. Needs root / CAP_SYS_NICE; returns False when nothing
    could be set (the caller then keeps the niceness)."""
    pid = int(pid) or os.getpid()
    param = os.sched_param(check_fifo_priority(priority))
    return _each_thread(pid, lambda tid: os.sched_setscheduler(tid, os.SCHED_FIFO, param))


def check_fifo_priority(priority) -> int:
    """``priority`` as a SCHED_FIFO priority (1..99), else ValueError."""
    priority = int(priority)
    if not 1 <= priority <= 99:
        raise ValueError(f"SCHED_FIFO priority must be in 1..99, got {priority}")
    return priority
