"""`rate_controller` node: the inner loop of the flight core (:class:`quad_control.inner_loop.InnerLoop`:
supervisor + RD1 rate loop + L1 + allocation + gyro bias, thesis §6.1.2, §7, §5.1) on topics. Runs once
per raw IMU sample (up to 1 kHz) and answers every sample with a RotorCommand stamped with that sample's
time (the simulator's lockstep relies on it).

Subscribes
    imu/data_raw   sensor_msgs/Imu                  gyro (and specific force) -> one control step each
    inner_cmd      quad_interfaces/InnerLoopCommand from the position controller (mode says what to do)
    imu/data       sensor_msgs/Imu                  AHRS attitude (only designs with an attitude law: b1g, b1e)
    nav_state      quad_interfaces/NavigationState  estimate: freshness, fallback attitude and vertical speed,
                                                    position std (arming), corrected rates (gyro bias) when
                                                    imu/data is not read
Publishes
    rotor_cmd                quad_interfaces/RotorCommand   never NaN, always in [0, 1]
    rate_controller/status   quad_interfaces/ControllerStatus (status_rate)
    armed                    std_msgs/Bool (latched) true while the outer loop's commands are flown (not in fallback)
Service
    arm            std_srvs/SetBool   explicit arming (refused while an input is stale) / disarming
"""
from __future__ import annotations

import math
import time

from sensor_msgs.msg import Imu
from std_msgs.msg import Bool
from std_srvs.srv import SetBool

from quad_common import msg_conv as C
from quad_common.node_base import (IMU_QUEUE_PARAMS, QOS_CONTROL, QOS_LATCHED, QOS_LATEST, QuadNode, new_message,
                                   run_node, sample_qos)
from quad_common.params import ParamSpec
from quad_common.resume import RESUME_PARAMS, ResumeRecord
from quad_common.timeutil import copy_stamp, fill_stamp
from quad_common.types import ImuSample, InnerCommand
from quad_interfaces.msg import ControllerStatus, InnerLoopCommand, NavigationState, RotorCommand

from .inner_loop import FLYING_STATES, INNER_LOOP_BLOCKS, INNER_LOOP_PARAMS, InnerLoop

NODE_PARAMS = INNER_LOOP_PARAMS + [
    ParamSpec("status_rate", 50.0, "ControllerStatus rate (Hz)", 0.1, 1000.0),
] + IMU_QUEUE_PARAMS + RESUME_PARAMS


class RateControllerNode(QuadNode):
    def __init__(self, **kw):
        super().__init__("rate_controller", NODE_PARAMS, blocks=INNER_LOOP_BLOCKS, **kw)
        params = {**self.cfg, **{k: v for k, v in self.blocks.items() if k != "supervisor"}}
        # the supervisor block: the given values only, on top of the inner loop's own defaults
        params["supervisor"] = {k: v for k, v in self.blocks["supervisor"].items()
                                if self._overridden(f"supervisor.{k}")}
        self.core = InnerLoop(self.vehicle, params)          # raises ParamError for a refused set
        self.pub_rotor = self.create_publisher(RotorCommand, "rotor_cmd", QOS_CONTROL)
        self.pub_status = self.create_publisher(ControllerStatus, "rate_controller/status", QOS_CONTROL)
        self.pub_armed = self.create_publisher(Bool, "armed", QOS_LATCHED)
        # every sample is answered (lockstep relies on it; a depth-1 queue halved the effective rate)
        self.create_subscription(Imu, "imu/data_raw", self._on_imu, sample_qos(self.cfg["imu_queue_depth"]),
                                 urgent=True)
        self.create_subscription(InnerLoopCommand, "inner_cmd", self._on_cmd, QOS_LATEST)
        # the AHRS attitude only where an attitude law needs it (in the rates mode of the default design the
        # estimate carries the fallback's attitude and the corrected rates: 500 deliveries a second fewer)
        if self.core.uses_attitude:
            self.create_subscription(Imu, "imu/data", self._on_att, QOS_LATEST)
        self.create_subscription(NavigationState, "nav_state", self._on_nav, QOS_LATEST)
        self.create_service(SetBool, "arm", self._on_arm)
        self.msg = new_message(RotorCommand)
        self.msg.header.frame_id = "base_link"
        self.status = new_message(ControllerStatus)
        self.status.node = "rate_controller"
        self.status.design = self.cfg["design"]
        self.cmd = InnerCommand()
        self.t_status = -math.inf
        self._rate_t0 = time.monotonic()
        self._rate_n = 0
        self.loop_rate = 0.0
        self._publish_armed(False)
        rec = self.open_resume_record("resuming in the fallback hover if the previous rate loop was flying",
                                      lambda: {"state": int(self.core.state), "thrust": float(self.core.ctrl.thrust)})
        if rec is not None and rec.get("state") in FLYING_STATES:
            self.core.resume_in_flight(None, ResumeRecord.number(rec, "thrust"))   # at the first IMU sample

    def _overridden(self, name: str) -> bool:
        return name in (getattr(self, "_parameter_overrides", {}) or {})

    def check_param_change(self, block: str, name: str, value) -> None:
        self.core.set_param(block, name, value)       # raises (flying, refused set): the change is refused

    def on_param_change(self, name, value) -> None:
        if name == "l1_enabled" and hasattr(self, "core"):
            self.core.set_l1_enabled(bool(value))
            self.get_logger().info(f"L1 augmentation {'on' if value else 'off'}")

    # ---------------------------------------------------------------- inputs
    def _on_cmd(self, msg: InnerLoopCommand) -> None:
        cmd = C.inner_from_msg(msg, self.cmd)
        if cmd is None:
            self.reject("inner_cmd", "invalid")
        elif not self.core.feed_command(cmd, cmd.t):
            # ages are measured on the data's own time stamps (the IMU clock), so a slow /clock does not matter
            if self.core.last_refusal != "non-finite":
                self.reject("inner_cmd", self.core.last_refusal)

    def _on_att(self, msg: Imu) -> None:
        r = C.imu_from_msg(msg)
        if r is None or r[3] is None:
            self.reject("imu/data", "invalid or no orientation")
            return
        self.core.feed_attitude(r[0], r[3], r[1])

    def _on_nav(self, msg: NavigationState) -> None:
        res = C.nav_from_msg(msg)
        if res is None:
            self.reject("nav_state", "invalid")
            return
        nav, _, pos_std = res
        self.core.feed_estimate(nav, nav.t, pos_std)

    def _on_arm(self, req, resp):
        if req.data:
            resp.success, resp.message = self.core.arm(self.core.t_prev if self.core.t_prev is not None
                                                       else self.now_s())
        else:
            self.core.disarm(self.core.t_prev if self.core.t_prev is not None else self.now_s())
            resp.success, resp.message = True, "disarmed"
        self.get_logger().info(f"arm({req.data}): {resp.message}")
        self._publish_armed(self.core.following)
        return resp

    def _publish_armed(self, on: bool) -> None:
        self.pub_armed.publish(Bool(data=bool(on)))

    # ---------------------------------------------------------------- control step
    def _on_imu(self, msg: Imu) -> None:
        r = C.imu_from_msg(msg)
        core = self.core
        out = core.step(ImuSample(r[0], r[1], r[2]) if r is not None else _BAD_IMU)
        for what, why in out.rejected:
            self.reject("imu/data_raw" if what == "imu" else what, why)
        m = self.msg
        copy_stamp(m.header.stamp, msg.header.stamp)      # the answered sample's stamp
        n = out.n
        m.n = n.tolist()
        m.armed = bool(out.armed)
        m.thrust = float(out.thrust)
        C.set_vector_flu(m.moment, out.moments)
        self.pub_rotor.publish(m)
        if out.state_changed:
            sup = core.sup
            self.get_logger().info(f"state -> {out.state}: {out.reason} (t={out.t:.3f}, command age "
                                   f"{out.t - sup.t_cmd:.3f} s, imu age {out.t - sup.t_imu:.3f} s)")
            self._publish_armed(out.following)
            self.write_resume_record()          # a state change is recorded at once (rare)
        self._rate_n += 1
        if out.t - self.t_status >= 1.0 / self.cfg["status_rate"]:
            self.t_status = out.t
            self._publish_status(out.t)

    def _publish_status(self, t: float) -> None:
        now = time.monotonic()
        if now - self._rate_t0 > 1.0:
            self.loop_rate = self._rate_n / (now - self._rate_t0)
            self._rate_t0, self._rate_n = now, 0
        st = self.core.status()
        s = self.status
        fill_stamp(s.header.stamp, t)
        s.state = int(st["state"])
        s.sat_roll_pitch, s.sat_thrust, s.sat_yaw = bool(st["sat_roll_pitch"]), bool(st["sat_thrust"]), bool(st["sat_yaw"])
        s.sat_rates = bool(st["sat_rates"])
        C.set_vector_flu(s.pseudo_control, st["omega_dot_b"])
        C.set_vector_flu(s.angular_accel_cmd, st["omega_dot_d"])
        s.thrust = float(st["thrust"])
        s.l1_enabled = bool(st["l1_enabled"])
        C.set_vector_flu(s.l1_estimate, st["l1_estimate"])
        C.set_vector_flu(s.l1_adaptive, st["l1_adaptive"])
        C.set_vector_flu(s.l1_predictor_error, st["l1_predictor_error"])
        s.rejected_inputs = int(self.rejected_total + st["rate_loop_rejected"])
        s.stale_events = int(st["stale_events"])
        s.loop_rate_hz = float(self.loop_rate)
        s.message = st["reason"]
        self.pub_status.publish(s)

    def diagnostics(self) -> dict:
        st = self.core.status()
        return {"state": st["state"], "reason": st["reason"], "loop_rate_hz": round(self.loop_rate, 1),
                "l1_enabled": st["l1_enabled"], "stale_events": st["stale_events"],
                "inputs_unreliable": st["inputs_unreliable"]}


_BAD_IMU = ImuSample(math.nan, (math.nan,) * 3, (math.nan,) * 3)   # a sample msg_conv refused


def main(args=None):
    raise SystemExit(run_node(RateControllerNode, args))


if __name__ == "__main__":
    main()
