"""The in-process sim loop (quad_bringup.sim_loop) and the separate-process ROS stack in lockstep fly the
same take-off and hover with the same seed, configuration and mission logic: their true trajectories agree.

The ROS stack's bring-up takes wall time while its simulator runs in real time until the first rotor
command, so it arms several sim seconds later than the sim loop would on its own (6-9 s against 2.2 s).
Taking off at different sim times means a different time at rest for the estimators' calibration and, above
all, different sensor samples in flight (same seed, other sample index): two noise realisations. The sim
loop therefore rests until the ROS stack's arming time (``fly(arm_at=...)``); both then take off at the same
sim time on the same sensor samples (their estimation errors in flight agree to a fraction of a mm).

What remains (the bound covers it):
* message delays: in the ROS stack the rate loop answers an IMU sample before the estimate and the position
  command made from that same sample reach it (one to two IMU samples later), and the take-off goal reaches
  the reference node a few ms after the driver sent it; in-process the command is made from this sample's
  estimate before the rate loop steps. The climb of the ROS stack lags by ~10 ms (up to 7 mm vertically at
  the climb rate), the horizontal paths differ by a few mm;
* the estimator nodes start when their processes are up (seconds after the simulator), the sim loop's at
  t = 0: a different calibration window at rest.
Measured (VICON, seed 3, 6.4 s of a 1 m take-off and hover): max 0.8-2.1 cm, RMS 0.5-1.2 cm over five
runs (load average 10-24 on 2 cores, the larger distances with the heavier load); the 5 cm bound leaves
2x for load-dependent ROS timing. A run whose lockstep timed out (a command later than
``lockstep_timeout`` wall seconds: the plant went on with the held command) is not the same flight; the
failure message says how many IMU samples the ROS rate loop answered."""
import math
from types import SimpleNamespace

import numpy as np
import pytest

from quad_common import frames as F

#: largest distance of the two true trajectories over take-off and hover (m); see the module doc
BOUND_M = 0.05


def test_sim_loop_and_ros_stack_fly_the_same_takeoff(tmp_path, ros_env):
    pytest.importorskip("quad_estimation.navigation")
    from quad_bringup import missions
    from quad_bringup.fly import Flight
    from quad_bringup.sim_loop import fly

    seed, alt, laps = 3, 1.0, 0.2
    opts = SimpleNamespace(mission="hover", sensors="vicon", design="b2", l1="on", disturbance="none", speed=None,
                           clock="lockstep", vehicle="hummingbird", altitude=alt, laps=laps, seed=seed, overrides={})
    fl = Flight(opts, tmp_path / "ros", env=ros_env, record=False).__enter__()
    try:
        hover = fl.takeoff(alt, timeout=10.0)
        traj = missions.make_trajectory("hover", F.enu_to_ned(hover), laps=laps)
        fl.fly_trajectory(traj, tail=0.5)
        ros = fl.log.arrays()["truth"]
        t_to_ros = next(t for t, p in fl.log.phases if p == "takeoff")
        loop = fl.loop_stats() or {}
    finally:
        fl.close()
    res = fly("hover", sensors="vicon", design="b2", l1=True, seed=seed, altitude=alt, laps=laps, record_every=1,
              arm_at=t_to_ros)
    assert not res.metrics["crashed"], res.metrics["cause"]
    t_to = next(t for t, p in res.phases if p == "takeoff")
    # ROS truth (map ENU, 100 Hz) -> NED, on the sim loop's time axis aligned at the take-off goal
    r_ros = np.array([F.enu_to_ned(row[1:4]) for row in ros])
    t_ros = ros[:, 0] - t_to_ros
    t_in = res.t - t_to
    t_end = min(t_ros[-1], res.mission_window[1] - t_to)
    sel = (t_in >= 0.0) & (t_in <= t_end)
    assert sel.sum() > 1000 and t_end > 5.0, (sel.sum(), t_end)
    r_ros_i = np.column_stack([np.interp(t_in[sel], t_ros, r_ros[:, i]) for i in range(3)])
    d = np.linalg.norm(r_ros_i - res.r[sel], axis=1)
    climb = abs(res.r[sel][-1, 2] - res.r[sel][0, 2])
    assert climb > 0.8 * alt                             # it did take off (the comparison is not at rest)
    assert d.max() < BOUND_M, (f"max distance {d.max():.4f} m (RMS {math.sqrt(np.mean(d ** 2)):.4f} m); ROS rate loop: "
                               f"{loop.get('answered')} of {loop.get('published')} IMU samples answered in lockstep")
    print(f"sim loop vs ROS stack: max {d.max() * 100:.2f} cm, RMS {math.sqrt(np.mean(d ** 2)) * 100:.2f} cm "
          f"over {t_end:.1f} s of take-off and hover")
