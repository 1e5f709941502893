"""`rate_controller` node: RD1 NDI rate loop + L1 augmentation + allocation (thesis §6.1.2, §7, §5.1),
with the safety supervisor. Runs once per raw IMU sample (up to 1 kHz) and answers every sample
with a RotorCommand stamped with that sample's time (the simulator's lockstep relies on it).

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

Fallback (supervisor): a stale or invalid inner command or IMU makes the vehicle hover level on the
last good estimate, then descend at a controlled rate, land and disarm; motors never see NaN.
"""
from __future__ import annotations

import math
import time

import numpy as np
from sensor_msgs.msg import Imu
from std_msgs.msg import Bool
from std_srvs.srv import SetBool

from quad_common import msg_conv as C
from quad_common.node_base import (IMU_QUEUE_SPECS, QOS_CONTROL, QOS_LATCHED, QOS_LATEST, QuadNode, new_message,
                                   run_node, sample_qos)
from quad_common.params import ParamError, ParamSpec
from quad_common.resume import RESUME_SPECS, ResumeRecord
from quad_common.timeutil import copy_stamp, fill_stamp
from quad_common.types import InnerCommand, NavState
from quad_interfaces.msg import ControllerStatus, InnerLoopCommand, NavigationState, RotorCommand

from .allocation import ALLOCATION_SPECS
from .designs import ATTITUDE_LAWS, POSITION_DESIGNS, attitude_law_for
from .gains import GAINS_SPECS, design_b2
from .l1_rate import L1_SPECS
from .rate_rd1 import RATE_SPECS, RateController
from .supervisor import SUPERVISOR_SPECS, Supervisor

NODE_SPECS = [
    ParamSpec("design", "b2", "position design whose inner loop runs here (selects the attitude law)",
              choices=POSITION_DESIGNS, read_only=True),
    ParamSpec("attitude_law", "gravity_a", "ch. 5 attitude law for the gravity-vector mode", choices=ATTITUDE_LAWS,
              read_only=True),
    ParamSpec("l1_enabled", True, "L1 adaptive augmentation of the rate loop (switchable at run time)"),
    ParamSpec("status_rate", 50.0, "ControllerStatus rate (Hz)", 0.1, 1000.0),
    ParamSpec("dt_max", 0.02, "IMU gaps longer than this are clamped (s)", 0.001, 1.0),
] + IMU_QUEUE_SPECS + RESUME_SPECS

# the fallback in this node needs only the IMU and the inner command; the estimate is optional
SUPERVISOR_DEFAULTS = {"require_estimate": False}


class RateControllerNode(QuadNode):
    def __init__(self, **kw):
        blocks = {"gains": GAINS_SPECS, "rate": RATE_SPECS, "l1": L1_SPECS, "allocation": ALLOCATION_SPECS,
                  "supervisor": SUPERVISOR_SPECS}
        super().__init__("rate_controller", NODE_SPECS, blocks=blocks, **kw)
        b = self.blocks
        vp = self.vehicle
        try:
            self.gains = design_b2(b["gains"], vp.tau_motor)
            law = attitude_law_for(self.cfg["design"], self.cfg["attitude_law"])
            self.ctrl = RateController(vp, b["rate"], gains=self.gains, attitude_law=law,
                                       l1_params=b["l1"], allocation_params=b["allocation"])
            sup = dict(SUPERVISOR_DEFAULTS)
            sup.update({k: v for k, v in b["supervisor"].items() if self._overridden(f"supervisor.{k}")})
            self.sup = Supervisor(vp, {**b["supervisor"], **sup})
        except ValueError as e:
            raise ParamError(str(e)) from e
        self.ctrl.l1.set_enabled(self.cfg["l1_enabled"])
        self.attitude_law = law
        self.pub_rotor = self.create_publisher(RotorCommand, "rotor_cmd", QOS_CONTROL)
        self.pub_status = self.create_publisher(ControllerStatus, "rate_controller/status", QOS_CONTROL)
        self.pub_armed = self.create_publisher(Bool, "armed", QOS_LATCHED)
        # every sample is answered (lockstep relies on it; a depth-1 queue halved the effective rate)
        self.create_subscription(Imu, "imu/data_raw", self._on_imu, sample_qos(self.cfg["imu_queue_depth"]),
                                 urgent=True)
        self.create_subscription(InnerLoopCommand, "inner_cmd", self._on_cmd, QOS_LATEST)
        # the AHRS attitude only where an attitude law needs it (gravity / attitude modes): in the rates
        # mode of the default design the estimate (nav_state) carries the attitude the fallback levels with
        # and the corrected rates the gyro bias is learnt from (500 deliveries a second fewer)
        self.att_topic = law is not None
        if self.att_topic:
            self.create_subscription(Imu, "imu/data", self._on_att, QOS_LATEST)
        self.create_subscription(NavigationState, "nav_state", self._on_nav, QOS_LATEST)
        self.create_service(SetBool, "arm", self._on_arm)
        self.msg = new_message(RotorCommand)
        self.msg.header.frame_id = "base_link"
        self.status = new_message(ControllerStatus)
        self.status.node = "rate_controller"
        self.status.design = self.cfg["design"]
        self.cmd = InnerCommand()
        self.nav = NavState()
        self.have_att = False
        self.t_prev = None
        self.t_status = -math.inf
        self.steps = 0
        self._rate_t0 = time.monotonic()
        self._rate_n = 0
        self.loop_rate = 0.0
        self._last_state = None
        self._raw: dict = {}
        self.gyro_bias = np.zeros(3)
        self.last_n = np.zeros(4)
        self._publish_armed(False)
        rec = self.open_resume_record("resuming in the fallback hover if the previous rate loop was flying",
                                      lambda: {"state": int(self.sup.state), "thrust": float(self.ctrl.thrust)})
        self._resume_pending = rec if rec is not None and rec.get("state") in (1, 2, 3) else None

    def _overridden(self, name: str) -> bool:
        return name in (getattr(self, "_parameter_overrides", {}) or {})

    def check_param_change(self, block: str, name: str, value) -> None:
        if block == "supervisor":
            return
        if self.sup.flying:
            raise ValueError("rate-loop parameters can only be changed while disarmed")
        b = {k: dict(v) for k, v in self.blocks.items()}
        b[block][name] = value
        g = design_b2(b["gains"], self.vehicle.tau_motor)          # raises if TSS broken
        self.gains = g
        self.ctrl = RateController(self.vehicle, b["rate"], gains=g, attitude_law=self.attitude_law,
                                   l1_params=b["l1"], allocation_params=b["allocation"])
        self.ctrl.l1.set_enabled(self.cfg["l1_enabled"])

    def on_param_change(self, name, value) -> None:
        if name == "l1_enabled" and hasattr(self, "ctrl"):
            self.ctrl.l1.set_enabled(bool(value))
            self.get_logger().info(f"L1 augmentation {'on' if value else 'off'}")

    # ---------------------------------------------------------------- inputs
    def _on_cmd(self, msg: InnerLoopCommand) -> None:
        cmd = C.inner_from_msg(msg, InnerCommand())
        if cmd is None:
            self.reject("inner_cmd", "invalid")
            return
        if cmd.mode in (1, 2) and self.attitude_law is None:
            self.reject("inner_cmd", "mode needs an attitude law (set design)")
            return
        # ages are measured on the data's own time stamps (the IMU clock), so a slow /clock does not matter
        if self.sup.feed_command(cmd, cmd.t):
            self.cmd = cmd

    def _on_att(self, msg: Imu) -> None:
        r = C.imu_from_msg(msg)
        if r is None or r[3] is None:
            self.reject("imu/data", "invalid or no orientation")
            return
        self.nav.q[:] = r[3]
        self.have_att = True
        self._learn_bias(r[0], r[1])

    def _learn_bias(self, t: float, w_corrected) -> None:
        """The estimator publishes bias-corrected rates: raw - corrected at the same stamp is its gyro bias."""
        raw = self._raw.get(t)
        if raw is not None:
            rx, ry, rz = raw.tolist()
            wx, wy, wz = w_corrected.tolist() if isinstance(w_corrected, np.ndarray) else w_corrected
            bx, by, bz = rx - wx, ry - wy, rz - wz
            if abs(bx) < 0.2 and abs(by) < 0.2 and abs(bz) < 0.2:     # (False for NaN)
                gb = self.gyro_bias
                gb[0] += 0.05 * (bx - gb[0])
                gb[1] += 0.05 * (by - gb[1])
                gb[2] += 0.05 * (bz - gb[2])

    def _on_nav(self, msg: NavigationState) -> None:
        res = C.nav_from_msg(msg)
        if res is None:
            self.reject("nav_state", "invalid")
            return
        nav, _, pos_std = res
        self.nav.r[:] = nav.r
        self.nav.v[:] = nav.v
        if not self.have_att:
            self.nav.q[:] = nav.q
        if not self.att_topic:
            self._learn_bias(nav.t, nav.omega)
        self.nav.t = nav.t
        self.sup.feed_estimate(self.nav, nav.t, pos_std)

    def _on_arm(self, req, resp):
        t = self.t_prev if self.t_prev is not None else self.now_s()
        if req.data:
            ok = self.sup.arm(t)
            if ok:
                self.ctrl.reset(self.nav.omega, self.vehicle.thrust_min)
            resp.success, resp.message = ok, self.sup.reason
        else:
            self.sup.disarm(t)
            resp.success, resp.message = True, "disarmed"
        self.get_logger().info(f"arm({req.data}): {resp.message}")
        self._publish_armed(self.sup.following)
        return resp

    def _publish_armed(self, on: bool) -> None:
        self.pub_armed.publish(Bool(data=bool(on)))

    # ---------------------------------------------------------------- control step
    def _on_imu(self, msg: Imu) -> None:
        r = C.imu_from_msg(msg)
        if r is None:
            self.reject("imu/data_raw", "non-finite")
            self._publish(msg.header.stamp, None)
            return
        t, gyro, accel, _ = r
        self._raw[t] = gyro
        if len(self._raw) > 64:
            self._raw.pop(next(iter(self._raw)))
        gyro = gyro - self.gyro_bias
        self.sup.feed_imu(gyro, accel, t)
        dt = 0.001 if self.t_prev is None else min(max(t - self.t_prev, 1e-5), self.cfg["dt_max"])
        if self.t_prev is not None and t <= self.t_prev:
            self.reject("imu/data_raw", "stamp not increasing")
            self._publish(msg.header.stamp, None)
            return
        self.t_prev = t
        self.nav.omega[:] = gyro
        if self._resume_pending is not None:
            rec, self._resume_pending = self._resume_pending, None
            thrust = ResumeRecord.number(rec, "thrust")
            self.sup.resume_in_flight(t, thrust)
            self.ctrl.reset(gyro, thrust if thrust is not None else self.vehicle.hover_thrust)
        state = self.sup.update(t, dt)
        cmd = self.sup.select_command(t, dt)
        n = None
        if cmd is not None:
            if cmd is not self.ctrl.cmd and not self.ctrl.set_command(cmd):
                self.reject("inner_cmd", "refused by the rate loop")
            res = self.ctrl.step(gyro, dt, q=self.nav.q if self.have_att else None)
            n = res.n
        else:
            self.ctrl.reset(gyro, self.vehicle.thrust_min)
        out = self.sup.gate(n if n is not None else np.zeros(4))
        self._publish(msg.header.stamp, out, armed=state != 0)
        if state != self._last_state:
            if self._last_state is not None:
                self.get_logger().info(f"state -> {state}: {self.sup.reason} (t={t:.3f}, command age "
                                       f"{t - self.sup.t_cmd:.3f} s, imu age {t - self.sup.t_imu:.3f} s)")
            self._last_state = state
            self._publish_armed(self.sup.following)
            self.write_resume_record()          # a state change is recorded at once (rare)
        self._rate_n += 1
        if t - self.t_status >= 1.0 / self.cfg["status_rate"]:
            self.t_status = t
            self._publish_status(t, state)

    def _publish(self, stamp, n, armed: bool = False) -> None:
        m = self.msg
        copy_stamp(m.header.stamp, stamp)      # the answered sample's stamp (``stamp`` may be a view)
        if n is None:
            # a rejected sample: hold the last command while flying (never cut the motors), else stop
            armed = self.sup.flying
            n = self.last_n if armed else np.zeros(4)
        else:
            self.last_n[:] = n
        m.n = n.tolist() if isinstance(n, np.ndarray) else [float(x) for x in n]
        m.armed = bool(armed)
        m.thrust = float(self.ctrl.thrust)
        C.set_vector_flu(m.moment, self.ctrl.moments)
        self.pub_rotor.publish(m)

    def _publish_status(self, t: float, state: int) -> None:
        now = time.monotonic()
        if now - self._rate_t0 > 1.0:
            self.loop_rate = self._rate_n / (now - self._rate_t0)
            self._rate_t0, self._rate_n = now, 0
        st = self.ctrl.status()
        s = self.status
        fill_stamp(s.header.stamp, t)
        s.state = int(state)
        s.sat_roll_pitch, s.sat_thrust, s.sat_yaw = bool(st["sat_roll_pitch"]), bool(st["sat_thrust"]), bool(st["sat_yaw"])
        s.sat_rates = bool(st["sat_rates"])
        C.set_vector_flu(s.pseudo_control, st["omega_dot_b"])
        C.set_vector_flu(s.angular_accel_cmd, st["omega_dot_d"])
        s.thrust = float(st["thrust"])
        s.l1_enabled = bool(st["l1_enabled"])
        C.set_vector_flu(s.l1_estimate, st["l1_estimate"])
        C.set_vector_flu(s.l1_adaptive, st["l1_adaptive"])
        C.set_vector_flu(s.l1_predictor_error, st["l1_predictor_error"])
        s.rejected_inputs = int(self.rejected_total + st["rejected"])
        s.stale_events = int(self.sup.stale_events)
        s.loop_rate_hz = float(self.loop_rate)
        s.message = self.sup.reason
        self.pub_status.publish(s)

    def diagnostics(self) -> dict:
        return {"state": self._last_state, "reason": self.sup.reason, "loop_rate_hz": round(self.loop_rate, 1),
                "l1_enabled": self.ctrl.l1.enabled, "stale_events": self.sup.stale_events,
                "inputs_unreliable": self.sup.unreliable}


def main(args=None):
    raise SystemExit(run_node(RateControllerNode, args))


if __name__ == "__main__":
    main()
