"""Navigation (the estimator cores composed as the nodes are) on a flight recorded in the simulator:
started in flight, and re-locking after an IMU gap (issue: estimation that starts anywhere)."""
import math

import numpy as np
import pytest

from quad_common.rotations import quat_angle_between
from quad_common.types import ImuSample, RefState, VisionSample
from quad_common.vehicle import VehicleParams
from quad_estimation.navigation import Navigation

VP = VehicleParams()


def record(speed=4.0, radius=2.0, duration=8.0, seed=0, profile="vicon"):
    """Closed-loop circle (RD3 + RD1 on the true state) in quad_sim; per step: t, r, v, q, measurements."""
    from quad_control.position_rd3 import PositionControllerRD3
    from quad_control.rate_rd1 import RateController
    from quad_reference.trajectories import circle
    from quad_sim.simulator import Simulator

    big = [40.0, 40.0, 6.0]
    sim = Simulator(VP, {"vision_profile": profile, "vicon_volume": big, "webcam_volume": big,
                         "webcam_max_speed": 20.0}, seed=seed)
    traj = circle((0.0, 0.0, -1.5), radius, speed, laps=50, t_ramp=1.0)
    sim.reset(r=traj.sample(0.0).r, landed=False)
    pc, rc = PositionControllerRD3(VP), RateController(VP)
    pc.reset()
    ref, gyro, out = RefState(), np.zeros(3), []
    for _ in range(int(round(duration / sim.dt))):
        ms = list(sim.measurements)
        for m in ms:
            if isinstance(m, ImuSample):
                gyro = m.gyro
        traj.sample(sim.t, ref)
        rc.set_command(pc.step(sim.nav_state(), ref, sim.dt))
        sim.step(rc.step(gyro, sim.dt).n)
        st = sim.state
        out.append((st.t, st.r.copy(), st.v.copy(), st.q.copy(), ms))
    return out


def replay(rec, t_start, profile="vicon", gap=None):
    nav = Navigation(VP, {"ahrs": {"ahrs": {"estimate_gyro_bias": True}}}, profile)
    t_fix, rows = None, []
    for t, r, v, q, ms in rec:
        if t < t_start:
            continue
        for m in ms:
            if isinstance(m, ImuSample) and gap is not None and gap[0] <= m.t < gap[1]:
                continue
            if isinstance(m, VisionSample) and t_fix is None:
                t_fix = m.t_delivery
            nav.push(m)
        e = nav.estimate()
        att = math.degrees(quat_angle_between(e.nav.q, q)) if nav.attitude.started else math.nan
        rows.append((t, e.valid, float(np.linalg.norm(e.nav.r - r)), float(np.linalg.norm(e.nav.v - v)), att))
    return nav, t_fix, np.array(rows)


@pytest.fixture(scope="module")
def circle_flight():
    return record()


def test_started_in_flight_locks_within_two_seconds_of_the_first_fix(circle_flight):
    nav, t_fix, rows = replay(circle_flight, 4.0)
    st = nav.status()
    assert st["position"]["realigns"] == 0 and st["position"]["lockouts"] == 0
    late = rows[rows[:, 0] >= t_fix + 2.0]
    assert np.all(late[:, 1] == 1.0), "no estimate 2 s after the first fix"
    assert late[:, 2].max() < 0.05 and late[:, 4].max() < 1.0, (late[:, 2].max(), late[:, 4].max())
    assert late[:, 3].max() < 0.2
    # honest about the start: no estimate before the alignment window is complete
    assert not rows[0, 1]


def test_imu_gap_in_flight_relocks_within_one_second(circle_flight):
    gap = (6.0, 6.5)
    nav, _, rows = replay(circle_flight, 2.0, gap=gap)
    st = nav.status()
    assert st["attitude"]["realigns"] == 1 and st["position"]["realigns"] >= 1
    after = rows[rows[:, 0] >= gap[1] + 1.0]
    assert np.all(after[:, 1] == 1.0)
    assert after[:, 2].max() < 0.05 and after[:, 4].max() < 1.0, (after[:, 2].max(), after[:, 4].max())
