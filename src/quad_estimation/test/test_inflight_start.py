"""Starting and re-starting the estimators on a moving vehicle (issue: estimation that starts anywhere).

The observer alone (thesis §8.1.1) started at its first VICON fix with zero velocity on a 3.8 m/s
circle used to clip every correction, reset itself to rest after 1 s of clipping and repeat (26
resets in 30 s); the navigation core aligns in motion and re-aligns after an IMU gap.
"""
import math

import numpy as np

from quad_estimation import kinematic_truth as kt
from quad_estimation.position_observer import PositionObserver


def feed_observer(ob, tr, acc, vis, k0=0):
    vi = 0
    n = len(tr.t)
    err = np.zeros(n)
    for k in range(k0, n):
        t = tr.t[k]
        ob.step(t, acc[k], tr.q[k])
        while vi < len(vis) and vis[vi][1] <= t + 1e-9:
            tc, _, y, _ = vis[vi]
            if tc >= tr.t[k0]:
                ob.update_vision(tc, y)
            vi += 1
        err[k] = np.linalg.norm(ob.r - tr.r[k]) if ob.initialized else math.nan
    return err


def test_observer_started_in_flight_at_rest_locks_on_without_reset_cycles():
    """The reset loop of the issue: first fix, zero velocity, 3.8 m/s circle, VICON 40 ms."""
    rng = np.random.default_rng(3)
    tr = kt.circle(12.0, speed=3.8, radius=2.0)
    _, acc = kt.imu(tr, rng, accel_std=0.2)
    vis = kt.vision(tr, rng, delay_s=0.04, pos_std=0.001)
    ob = PositionObserver({"profile": "vicon"})          # no r0: the first fix sets r, v = 0
    err = feed_observer(ob, tr, acc, vis)
    assert getattr(ob, "resets", 0) == 0, f"{ob.resets} resets to rest (the reset loop)"
    assert ob.lockouts <= 1          # one lock-out, resolved by widening the covariance
    tail = err[tr.t > 6.0]
    assert np.all(np.isfinite(tail))
    assert float(np.max(tail)) < 0.02, f"still {np.max(tail):.3f} m off after 6 s"
    assert float(np.linalg.norm(ob.v - tr.v[-1])) < 0.05
