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
    try:
        tids = os.listdir(f"/proc/{pid}/task")
    except OSError:
        return ok
    for tid in tids:
        try:
            os.setpriority(os.PRIO_PROCESS, int(tid), int(nice))
            ok = True
        except OSError:
            pass
    return ok
