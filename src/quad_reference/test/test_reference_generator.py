"""ReferenceGenerator (what the reference_model node and the flight core's outer loop run): a smooth
trajectory reaches the 4th-order model with its full feed-forward (velocity, acceleration, Fig. 6.13, and
the jerk, snap and heading rate), so the reference follows it without lag and the designs' jerk (RD3, b2)
and snap (RD4, a) feed-forward are the trajectory's own; a sampled trajectory (the node's message) feeds
the differences of its accelerations as jerk and snap."""
import math

import numpy as np

from quad_common.types import NavState
from quad_common.vehicle import VehicleParams
from quad_reference.reference_generator import ReferenceGenerator
from quad_reference.sampled_trajectory import SampledTrajectory
from quad_reference.trajectories import figure_eight

VP = VehicleParams()
HOVER = np.array([0.0, 0.0, -1.5])


def _fig8():
    """The 3 m/s figure-eight of bench/tracking.py (4 x 2 m), one lap."""
    w = 3.0 / math.sqrt(8.0)
    return figure_eight(HOVER, 4.0, 2.0, 2.0 * math.pi / w, laps=1, t_ramp=2.0)


def _fly_reference(traj, t_end, dt=0.002):
    """Step the generator at 500 Hz on a vehicle at the trajectory's start; (max |r_ref - r_traj|, max
    |j_ref - j_traj|, max |s_ref - s_traj|) after the first second, against the analytic trajectory. Every
    step from then on must give a reference."""
    gen = ReferenceGenerator(VP, {})
    nav = NavState()
    nav.r[:] = HOVER
    ok, why = gen.set_trajectory(traj, 1.0)
    assert ok, why
    truth = _fig8()
    er = ej = es = 0.0
    n = n_used = 0
    for k in range(int(t_end / dt)):
        t = 1.0 + k * dt
        nav.t = t
        ref = gen.step(nav, t)
        if t < 2.0:
            continue
        n += 1
        if ref is None:
            continue
        n_used += 1
        smp = truth.sample(t - 1.0)
        er = max(er, float(np.linalg.norm(ref.r - smp.r)))
        ej = max(ej, float(np.linalg.norm(ref.j - smp.j)))
        es = max(es, float(np.linalg.norm(ref.s - smp.s)))
    assert n > 1000 and n_used == n, (n_used, n)
    return er, ej, es


def test_reference_follows_a_smooth_trajectory_without_lag():
    traj = _fig8()
    er, ej, es = _fly_reference(traj, traj.duration)
    peak_j = max(float(np.linalg.norm(traj.sample(t).j)) for t in np.arange(0.0, traj.duration, 0.01))
    assert peak_j > 2.0                   # the trajectory has a jerk worth feeding forward (m/s^3)
    # with v and a only the model lags (s^2 (s^2 + 4 w s) / (s + w)^4 of the trajectory): ~cm here
    assert er < 1e-3, er                  # 0.3 mm
    assert ej < 0.05 * peak_j, (ej, peak_j)
    assert es < 1.0, es


def test_sampled_trajectory_feeds_jerk_and_snap_from_its_accelerations():
    traj = _fig8()
    ts = np.arange(0.0, traj.duration + 1e-9, 0.02)          # 50 Hz, as missions.to_msg samples it
    smp = [traj.sample(float(t)) for t in ts]
    st = SampledTrajectory(ts, [s.r for s in smp], [s.v for s in smp], [s.a for s in smp],
                           [s.yaw for s in smp])
    at = st.sample(ts[100])
    assert np.allclose(at.j, (smp[101].a - smp[99].a) / 0.04)                     # central differences
    assert np.allclose(at.s, (smp[102].a - 2 * smp[100].a + smp[98].a) / 0.04 ** 2)
    assert np.linalg.norm(at.j) > 0.5
    er, ej, _ = _fly_reference(st, traj.duration)
    assert er < 1e-3, er                  # the 50 Hz samples' interpolation error only (0.2 mm)
