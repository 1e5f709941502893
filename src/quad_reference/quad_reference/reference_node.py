"""`reference_model` node: the reference generator of the flight core (:class:`quad_reference.
reference_generator.ReferenceGenerator`: goal / trajectory handling + the 4th-order reference model,
thesis §6.3) on ROS 2 topics.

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
from quad_common.rotations import yaw_from_quat
from quad_common.timeutil import stamp_to_sec
from quad_interfaces.msg import NavigationState, ReferenceState

from .reference_generator import REFERENCE_GENERATOR_PARAMS, ReferenceGenerator
from .sampled_trajectory import SampledTrajectory


class ReferenceNode(QuadNode):
    def __init__(self, **kw):
        super().__init__("reference_model", REFERENCE_GENERATOR_PARAMS, **kw)
        self.core = ReferenceGenerator(self.vehicle, self.cfg)
        self.pub = self.create_publisher(ReferenceState, "reference", QOS_CONTROL)
        self.create_subscription(NavigationState, "nav_state", self._on_nav, QOS_LATEST)
        self.create_subscription(PoseStamped, "goal_pose", self._on_goal, QOS_LATCHED)
        self.create_subscription(MultiDOFJointTrajectory, "trajectory", self._on_traj, QOS_LATCHED)
        self.create_subscription(Vector3Stamped, "reference/hedge", self._on_hedge, QOS_CONTROL)
        self.msg = new_message(ReferenceState)

    def _refuse(self, what: str, err: str) -> None:
        self.reject(what, "refused")
        self.get_logger().error(f"{what} refused: {err}")

    def _on_nav(self, msg: NavigationState) -> None:
        res = C.nav_from_msg(msg)
        if res is None:
            self.reject("nav_state", "invalid")
            return
        nav = res[0]
        core = self.core
        engaged, refused = core.engaged, core.goals_rejected
        ref = core.step(nav)
        if core.engaged and not engaged:
            self.get_logger().info(f"engaged at r_ned={np.round(nav.r, 3).tolist()}")
        if core.goals_rejected != refused:
            self._refuse("trajectory", core.last_refusal)
        if ref is not None:
            C.ref_to_msg(self.msg, ref, saturated=core.saturated, hedging=core.hedging)
            self.pub.publish(self.msg)

    def _on_goal(self, msg: PoseStamped) -> None:
        p = C.pose_from_msg(msg)
        if p is None:
            self.core.goals_rejected += 1
            self._refuse("goal_pose", "non-finite position or invalid orientation")
            return
        _, r, q = p
        ok, why = self.core.set_goal(r, yaw_from_quat(q))
        if not ok:
            self._refuse("goal_pose", why)
        elif self.core.engaged:
            self.get_logger().info(f"goal accepted: r_ned={np.round(r, 3).tolist()}, yaw={yaw_from_quat(q):.3f}")

    def _on_traj(self, msg: MultiDOFJointTrajectory) -> None:
        try:
            traj = self._traj_from_msg(msg)
        except (ValueError, IndexError) as e:
            self.core.goals_rejected += 1
            self._refuse("trajectory", str(e))
            return
        t0 = stamp_to_sec(msg.header.stamp)
        if self.core.t_nav is None and not t0 > 0.0:
            t0 = self.now_s()
        ok, why = self.core.set_trajectory(traj, t0 if t0 > 0.0 else None)
        if not ok:
            self._refuse("trajectory", why)
            return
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
        self.core.hedge(v)

    def diagnostics(self) -> dict:
        st = self.core.status()
        return {"engaged": st["engaged"], "goals_rejected": st["goals_rejected"],
                "trajectory_active": st["trajectory_active"]}


def _xyz(v):
    return (v.x, v.y, v.z)


def main(args=None):
    raise SystemExit(run_node(ReferenceNode, args))


if __name__ == "__main__":
    main()
