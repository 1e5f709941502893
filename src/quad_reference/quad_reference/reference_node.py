"""`reference_model` node: the 4th-order reference model (thesis §6.3) on ROS 2 topics.

Subscribes
    nav_state     quad_interfaces/NavigationState        estimate; the model engages from it without a jump
    goal_pose     geometry_msgs/PoseStamped              position + heading goal (map ENU)
    trajectory    trajectory_msgs/MultiDOFJointTrajectory  samples with position, velocity, acceleration, yaw;
                                                           header.stamp = start time (0 = on arrival)
    reference/hedge geometry_msgs/Vector3Stamped         PCH hedge signal (map ENU) from the position controller
Publishes
    reference     quad_interfaces/ReferenceState at rate_hz
Goals or trajectories outside the capture volume or the speed/acceleration limits are rejected with a
clear error (logged and counted); when commands stop, the model holds the last position.
"""
from __future__ import annotations

import math

import numpy as np
from geometry_msgs.msg import PoseStamped, Vector3Stamped
from trajectory_msgs.msg import MultiDOFJointTrajectory

from quad_common import frames as F
from quad_common import msg_conv as C
from quad_common.node_base import QOS_CONTROL, QOS_LATCHED, QOS_LATEST, QuadNode, new_message, run_node
from quad_common.params import ParamSpec
from quad_common.rotations import yaw_from_quat
from quad_common.timeutil import stamp_to_sec
from quad_interfaces.msg import NavigationState, ReferenceState

from .reference_model4 import REFERENCE_SPECS, ReferenceModel4
from .sampled_trajectory import SampledTrajectory

NODE_SPECS = [
    ParamSpec("odom_timeout", 0.5, "engage only on an odometry message younger than this (s)", 0.01, 10.0),
    ParamSpec("traj_speed_margin", 1.05, "reject trajectories faster than margin x the speed limit", 1.0, 2.0),
]


class ReferenceNode(QuadNode):
    def __init__(self, **kw):
        super().__init__("reference_model", REFERENCE_SPECS + NODE_SPECS, **kw)
        self.model = ReferenceModel4({s.name: self.cfg[s.name] for s in REFERENCE_SPECS}, self.vehicle)
        self.pub = self.create_publisher(ReferenceState, "reference", QOS_CONTROL)
        self.create_subscription(NavigationState, "nav_state", self._on_nav, QOS_LATEST)
        self.create_subscription(PoseStamped, "goal_pose", self._on_goal, QOS_LATCHED)
        self.create_subscription(MultiDOFJointTrajectory, "trajectory", self._on_traj, QOS_LATCHED)
        self.create_subscription(Vector3Stamped, "reference/hedge", self._on_hedge, QOS_CONTROL)
        self.engaged = False
        self.last_odom = None
        self.traj = None
        self.traj_t0 = 0.0
        self.pending_goal = None
        self.t_last = None
        self.msg = new_message(ReferenceState)
        self.goals_rejected = 0

    # ---------------------------------------------------------------- inputs
    def _on_nav(self, msg: NavigationState) -> None:
        res = C.nav_from_msg(msg)
        if res is None:
            self.reject("nav_state", "invalid")
            return
        nav = res[0]
        self.last_odom = nav
        if not self.engaged:
            self.model.reset(nav.r, v=nav.v, yaw=yaw_from_quat(nav.q), t=nav.t)
            self.engaged = True
            self.get_logger().info(f"engaged at r_ned={np.round(nav.r, 3).tolist()}")
            if self.pending_goal is not None:
                self._apply_goal(*self.pending_goal)
                self.pending_goal = None
        self._tick(nav.t)

    def _refuse(self, what: str, err: str) -> None:
        self.goals_rejected += 1
        self.reject(what, "refused")
        self.get_logger().error(f"{what} refused: {err}")

    def _on_goal(self, msg: PoseStamped) -> None:
        p = C.pose_from_msg(msg)
        if p is None:
            self._refuse("goal_pose", "non-finite position or invalid orientation")
            return
        _, r, q = p
        yaw = yaw_from_quat(q)
        if not self.engaged:
            try:
                self.model.validate_goal(r)
            except ValueError as e:
                self._refuse("goal_pose", str(e))
                return
            self.pending_goal = (r, yaw)
            return
        self._apply_goal(r, yaw)

    def _apply_goal(self, r, yaw) -> None:
        try:
            self.model.set_goal(r, yaw)
        except ValueError as e:
            self._refuse("goal_pose", str(e))
            return
        self.traj = None
        self.get_logger().info(f"goal accepted: r_ned={np.round(r, 3).tolist()}, yaw={yaw:.3f}")

    def _on_traj(self, msg: MultiDOFJointTrajectory) -> None:
        try:
            traj = self._traj_from_msg(msg)
            vmax = self.model.limits.get("speed_max") or self.vehicle.max_speed
            if traj.max_speed() > vmax * self.cfg["traj_speed_margin"]:
                raise ValueError(f"trajectory speed {traj.max_speed():.2f} m/s exceeds the limit {vmax:.2f} m/s")
            for r in traj.r:
                self.model.validate_goal(r)
        except (ValueError, IndexError) as e:
            self._refuse("trajectory", str(e))
            return
        t0 = stamp_to_sec(msg.header.stamp)
        now = self.last_odom.t if self.last_odom is not None else self.now_s()
        self.traj_t0 = t0 if t0 > 0.0 else now
        self.traj = traj
        self.get_logger().info(f"trajectory accepted: {len(traj.t)} points, {traj.duration:.1f} s, "
                               f"max speed {traj.max_speed():.2f} m/s")

    @staticmethod
    def _traj_from_msg(msg: MultiDOFJointTrajectory) -> SampledTrajectory:
        if not msg.points:
            raise ValueError("trajectory has no points")
        t, r, v, a, yaw = [], [], [], [], []
        for pt in msg.points:
            if not pt.transforms:
                raise ValueError("trajectory point without a transform")
            tr = pt.transforms[0]
            t.append(pt.time_from_start.sec + pt.time_from_start.nanosec * 1e-9)
            r.append(F.enu_to_ned((tr.translation.x, tr.translation.y, tr.translation.z)))
            q = C._quat_in(tr.rotation)
            yaw.append(yaw_from_quat(q) if q is not None else math.nan)
            v.append(F.enu_to_ned(_xyz(pt.velocities[0].linear)) if pt.velocities else (0.0, 0.0, 0.0))
            a.append(F.enu_to_ned(_xyz(pt.accelerations[0].linear)) if pt.accelerations else (0.0, 0.0, 0.0))
        return SampledTrajectory(t, r, v, a, yaw)

    def _on_hedge(self, msg: Vector3Stamped) -> None:
        v = C.vector3_stamped_ned(msg.vector)
        if v is None:
            self.reject("reference/hedge", "non-finite")
            return
        self.model.hedge(v)

    # ---------------------------------------------------------------- output
    def _tick(self, now: float) -> None:
        """One model step at the estimate's time stamp (at most rate_hz): the reference runs in step
        with the estimate, in sim time or real time alike."""
        if self.t_last is None:
            self.t_last = now
            return
        dt = now - self.t_last
        if dt < 1.0 / self.cfg["rate_hz"] - 1e-6:
            return
        if dt > 0.1:   # estimate gap: do not integrate across it in one go
            dt = 0.1
        self.t_last = now
        if self.traj is not None:
            smp = self.traj.sample(now - self.traj_t0)
            try:
                self.model.set_trajectory_sample(smp.r, smp.v, smp.a, smp.yaw, None)
            except ValueError as e:
                self._refuse("trajectory", str(e))
                self.traj = None
            if self.traj is not None and now - self.traj_t0 > self.traj.duration:
                self.model.set_goal(self.traj.r[-1], smp.yaw)     # hold the last position
                self.traj = None
        ref = self.model.step(dt)
        ref.t = now
        C.ref_to_msg(self.msg, ref, saturated=bool(getattr(self.model, "saturated", False)),
                     hedging=bool(getattr(self.model, "hedging", False)))
        self.pub.publish(self.msg)

    def diagnostics(self) -> dict:
        return {"engaged": self.engaged, "goals_rejected": self.goals_rejected,
                "trajectory_active": self.traj is not None}


def _xyz(v):
    return (v.x, v.y, v.z)


def main(args=None):
    raise SystemExit(run_node(ReferenceNode, args))


if __name__ == "__main__":
    main()
