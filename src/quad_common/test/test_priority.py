"""quad_common.priority: niceness that holds across sessions, never leaking into the caller's session."""
import os
import subprocess
import sys
import time

import pytest

from quad_common.priority import set_priority


def _autogroup(pid):
    """The autogroup nice of ``pid`` as text, None where the kernel has no autogroup scheduling: the file
    is missing, or (seen on a CI machine) present but empty, e.g. with sched_autogroup_enabled = 0."""
    try:
        words = open(f"/proc/{pid}/autogroup").read().split()
    except OSError:
        return None
    return words[-1] if len(words) >= 3 and words[-2] == "nice" else None


@pytest.mark.skipif(_autogroup(os.getpid()) is None, reason="no autogroup scheduling on this kernel")
def test_session_leader_gets_its_autogroup_a_session_member_only_its_threads():
    nice = 5            # positive: allowed without privileges
    own = _autogroup(os.getpid())
    leader = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(5)"], start_new_session=True)
    member = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(5)"])
    try:
        time.sleep(0.2)
        assert set_priority(leader.pid, nice)
        assert _autogroup(leader.pid) == str(nice) and os.getpriority(os.PRIO_PROCESS, leader.pid) == nice
        assert set_priority(member.pid, nice)
        assert os.getpriority(os.PRIO_PROCESS, member.pid) == nice
        assert _autogroup(os.getpid()) == own            # our session's autogroup untouched
    finally:
        leader.kill()
        member.kill()
        leader.wait()
        member.wait()
