"""./quad fly's missions, as the reference model flies them, stay inside the chosen vision profile's
capture volume: a mission that leaves it flies seconds on dead reckoning (the 2 m webcam circle did, for
~3 s of its 3.1 s lap, and its RMSE scattered 17-140 cm)."""
import numpy as np
import pytest

from quad_bringup import missions
from quad_reference.reference_model4 import ReferenceModel4
from quad_sim.sensors import SENSOR_PARAMS

SENSOR_DEFAULTS = {s.name: s.default for s in SENSOR_PARAMS}
HOVER_NED = np.array([0.0, 0.0, -1.0])      # ./quad fly's take-off point: the volume's centre, 1 m up


def flown_reference(mission: str, size: float, speed, dt: float = 0.002):
    """Positions and speeds of the reference model (config/ omega 3) fed the mission as the
    reference_model node feeds it, plus 2 s of holding the end point."""
    model = ReferenceModel4({"omega": 3.0})
    model.reset(HOVER_NED)
    traj = missions.make_trajectory(mission, HOVER_NED, speed=speed, size=size)
    r, v, held = [], [], False
    for k in range(int((traj.duration + 2.0) / dt)):
        t = k * dt
        if t <= traj.duration:
            s = traj.sample(t)
            model.set_trajectory_sample(s.r, s.v, s.a, None, None)
        elif not held:
            model.set_goal(traj.sample(traj.duration).r)
            held = True
        ref = model.step(dt)
        r.append(np.array(ref.r, dtype=float))
        v.append(float(np.linalg.norm(ref.v)))
    return np.array(r), max(v)


@pytest.mark.parametrize("profile", ["vicon", "webcam"])
@pytest.mark.parametrize("mission", ["hover", "step", "3211", "circle", "figure8", "lissajous"])
def test_default_missions_stay_inside_the_capture_volume(profile, mission):
    vx, vy, vz = SENSOR_DEFAULTS[f"{profile}_volume"]
    size, speed = missions.mission_size_speed(profile)
    r, _ = flown_reference(mission, size, speed)
    margin = 0.09                                # tracking error
    assert np.abs(r[:, 0]).max() <= 0.5 * vx - margin, (mission, profile)
    assert np.abs(r[:, 1]).max() <= 0.5 * vy - margin, (mission, profile)
    assert (-r[:, 2]).max() <= vz - margin, (mission, profile)


@pytest.mark.parametrize("mission", ["circle", "figure8", "lissajous"])
def test_webcam_missions_stay_below_the_blur_speed(mission):
    size, speed = missions.mission_size_speed("webcam")
    _, vmax = flown_reference(mission, size, speed)
    assert vmax < SENSOR_DEFAULTS["webcam_max_speed"]


def test_an_explicit_speed_is_kept():
    size, _ = missions.mission_size_speed("webcam")
    assert missions.mission_size_speed("webcam", 1.7) == (size, 1.7)
    assert missions.mission_size_speed("vicon") == (2.0, None)
    assert missions.mission_size_speed("vicon", 3.0) == (2.0, 3.0)
