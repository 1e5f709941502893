"""The peer benchmark's initial state (bench/peer_rotorpy.py ``initial_state``): both controllers start in trim
on the trajectory -- rotorpy's own dynamics give the trajectory's acceleration at t = 0 in the wind of t = 0, and
the body rates are those of the trajectory's jerk."""
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rotorpy")
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
import peer_rotorpy as pr  # noqa: E402
from rotorpy.vehicles.multirotor import Multirotor  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402


def _vdot(qp, s):
    veh = Multirotor(qp, control_abstraction="cmd_motor_speeds", aero=True, enable_ground=False)
    return np.asarray(veh.statedot(s, {"cmd_motor_speeds": s["rotor_speeds"]}, pr.DT)["vdot"])


@pytest.mark.parametrize("traj", ["lissajous", "circle_0.3"])
def test_trimmed_start_gives_the_trajectory_acceleration_in_the_wind(traj):
    qp = pr.rotorpy_params()
    rp = pr.rotorpy_trajectory(traj)
    flat = rp.update(0.0)
    wind = np.array([2.0, -1.0, 0.3])
    s = pr.initial_state(flat, qp, wind, "trim")
    assert np.allclose(s["wind"], wind)
    assert np.linalg.norm(_vdot(qp, s) - flat["x_ddot"]) < 1e-3
    # the untrimmed start misses it by the drag at the start speed
    u = pr.initial_state(flat, qp, wind, "untrimmed")
    assert np.allclose(u["w"], 0.0)
    assert np.linalg.norm(_vdot(qp, u) - flat["x_ddot"]) > 0.3


def test_trimmed_start_has_the_body_rates_of_the_trajectory():
    """The attitude of the trim a short time later, turned back into the body frame, is the start's rates
    (no wind: the drag's own rate is small against the lissajous's 16 m/s^3 of jerk)."""
    qp = pr.rotorpy_params()
    rp = pr.rotorpy_trajectory("lissajous")
    h = 1e-4
    s0 = pr.initial_state(rp.update(0.0), qp, None, "trim")
    s1 = pr.initial_state(rp.update(h), qp, None, "trim")
    r0, r1 = Rotation.from_quat(s0["q"]), Rotation.from_quat(s1["q"])
    w_num = (r0.inv() * r1).as_rotvec() / h
    assert np.linalg.norm(s0["w"]) > 1.0
    assert np.linalg.norm(s0["w"] - w_num) < 0.15 * np.linalg.norm(w_num)


def test_start_mode_is_checked():
    qp = pr.rotorpy_params()
    with pytest.raises(ValueError):
        pr.initial_state(pr.rotorpy_trajectory("hover").update(0.0), qp, None, "level")
