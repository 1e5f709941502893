"""Missions for ./quad fly and the integration tests: trajectories from quad_reference, sampled
into trajectory_msgs/MultiDOFJointTrajectory (map ENU) for the reference_model node. Importing it needs no
ROS (the message types are imported by :func:`to_msg`), so the in-process sim loop and campaign workers use it."""
from __future__ import annotations

import math

import numpy as np

from quad_common import frames as F
from quad_common.rotations import quat_from_euler

MISSIONS = ("hover", "step", "3211", "circle", "figure8", "lissajous", "waypoints")

#: mission ``size`` (m) and default peak speed (m/s, None: the mission's own) per sensor profile. The
#: default 2 m missions fit the VICON volume (3 m north x 7 m east) but not the webcam's, 1 m north x 2 m
#: east around the take-off point (Table 8.1, ``quad_sim.sensors`` ``webcam_volume``): the 2 m circle at
#: 2 m/s left it for ~3 s of its 3.1 s lap, the observer dead-reckoned that long, and the tracking RMSE
#: scattered between 17 and 140 cm in every process layout. The reference model's output (what is flown)
#: overshoots the commanded curve (the 2 m circle at 2 m/s: north -1.28..+1.40 m, 2.9 m/s), so the size is
#: set for it: at 0.5 m and 0.7 m/s the circle's, figure-eight's and lissajous' references stay within
#: +-0.40 m north and +-0.67 m east (peak 1.1 m/s, below the webcam's 2 m/s blur).
PROFILE_MISSION = {"webcam": (0.5, 0.7)}
#: the missions' size (m) where the profile does not ask for another: fits the VICON volume
DEFAULT_SIZE = 2.0


def mission_size_speed(sensors: str, speed: float | None = None) -> tuple:
    """(size, speed) for ``make_trajectory`` with the ``sensors`` profile (``PROFILE_MISSION``); an
    explicit ``speed`` is kept."""
    size, v = PROFILE_MISSION.get(sensors, (DEFAULT_SIZE, None))
    return size, speed if speed is not None else v


def _peak_speed(traj, dt: float = 0.01) -> float:
    return max(float(np.linalg.norm(traj.sample(i * dt).v)) for i in range(int(traj.duration / dt) + 1))


def _scaled_to_speed(factory, speed: float, period0: float = 10.0):
    """Build factory(period) and rescale the period so the peak speed equals ``speed``."""
    traj = factory(period0)
    return factory(period0 * _peak_speed(traj) / speed)


def make_trajectory(mission: str, start_ned, speed: float | None = None, waypoints_file: str | None = None,
                    laps: float = 1.0, size: float = DEFAULT_SIZE):
    """A quad_reference Trajectory that starts at the hover point ``start_ned`` (no jump)."""
    from quad_reference import trajectories as T

    c = np.asarray(start_ned, dtype=float)
    # every mission lies along the VICON volume's long (east) side, 3 m north x 7 m east (Table 8.1):
    # from the centre, north stays within +-size/2 and east within +-size, so at the default size 2 m vision
    # never drops out there (the webcam's smaller volume needs a smaller size: mission_size_speed)
    if mission == "hover":
        return T.StepCommand(c, c, 0.0, duration=10.0 * laps)
    if mission == "step":
        return T.StepCommand(c, c + np.array([0.0, size, 0.0]), 1.0, duration=8.0)
    if mission == "3211":
        return T.Command3211(c, direction=(0.0, 1.0, 0.0), amplitude=0.5 * size, t_unit=1.5, t0=1.0)
    if mission == "circle":
        v = speed or 2.0
        return T.circle(c - np.array([0.0, size / 2.0, 0.0]), radius=size / 2.0, speed=v, laps=laps,
                        start_angle=0.5 * math.pi)
    if mission == "figure8":
        v = speed or 3.0
        return _scaled_to_speed(lambda P: T.figure_eight(c, size_x=size, size_y=2.0 * size, period=P, laps=laps,
                                                         long_axis="y"), v)
    if mission == "lissajous":
        v = speed or 2.0
        return _scaled_to_speed(lambda P: T.lissajous(c, amplitude=(0.5 * size, size, 0.0), multiplier=(1.0, 2.0, 1.0),
                                                      phase=(0.0, 0.0, 0.0), period=P, laps=laps), v)
    if mission == "waypoints":
        if not waypoints_file:
            raise ValueError("--mission waypoints needs a FILE of 'x y z' lines (map ENU, m, relative to take-off)")
        from quad_reference.min_snap import MinSnapTrajectory

        pts = [np.asarray(F.enu_to_ned([float(x) for x in line.split()[:3]])) + c
               for line in open(waypoints_file) if line.strip() and not line.lstrip().startswith("#")]
        return MinSnapTrajectory(np.array([c] + pts), avg_speed=speed or 1.0)
    raise ValueError(f"unknown mission '{mission}' (one of {', '.join(MISSIONS)})")


def to_msg(traj, t_start_s: float = 0.0, rate_hz: float = 50.0, yaw_ned: float = 0.0):
    """Sample a Trajectory into a trajectory_msgs/MultiDOFJointTrajectory (positions, velocities, accelerations)."""
    from geometry_msgs.msg import Transform, Twist
    from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

    msg = MultiDOFJointTrajectory()
    msg.header.frame_id = "map"
    if t_start_s > 0.0:
        msg.header.stamp.sec = int(t_start_s)
        msg.header.stamp.nanosec = int(round((t_start_s - int(t_start_s)) * 1e9)) % 1_000_000_000
    msg.joint_names = ["base_link"]
    n = max(2, int(math.ceil(traj.duration * rate_hz)) + 1)
    for i in range(n):
        t = min(traj.duration, i / rate_hz)
        s = traj.sample(t)
        pt = MultiDOFJointTrajectoryPoint()
        tr = Transform()
        tr.translation.x, tr.translation.y, tr.translation.z = F.ned_to_enu(s.r)
        yaw = s.yaw if getattr(s, "yaw", None) is not None else yaw_ned
        q = F.quat_ned_frd_to_enu_flu(quat_from_euler(0.0, 0.0, yaw))
        tr.rotation.x, tr.rotation.y, tr.rotation.z, tr.rotation.w = F.xyzw(q)
        pt.transforms = [tr]
        tw = Twist()
        tw.linear.x, tw.linear.y, tw.linear.z = F.ned_to_enu(s.v)
        ac = Twist()
        ac.linear.x, ac.linear.y, ac.linear.z = F.ned_to_enu(s.a)
        pt.velocities, pt.accelerations = [tw], [ac]
        pt.time_from_start.sec = int(t)
        pt.time_from_start.nanosec = int(round((t - int(t)) * 1e9)) % 1_000_000_000
        msg.points.append(pt)
        if t >= traj.duration:
            break
    return msg
