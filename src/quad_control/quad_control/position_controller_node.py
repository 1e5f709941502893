"""`position_controller` node: the selected position design (default b2: NDI RD3, thesis §6.1.2) on topics.

Subscribes
    nav_state   quad_interfaces/NavigationState    estimate (position, velocity, attitude, rates, and the
                                                   acceleration or specific force for the acceleration feedback)
    reference   quad_interfaces/ReferenceState     r, v, a, jerk, snap, heading from the reference model
    armed       std_msgs/Bool                      the rate controller's arming state (resets the integrators)
Publishes
    inner_cmd                   quad_interfaces/InnerLoopCommand  at up to rate_hz, one per fresh estimate
    position_controller/status  quad_interfaces/ControllerStatus
    reference/hedge             geometry_msgs/Vector3Stamped      PCH signal when the command saturates

Service client
    arm         std_srvs/SetBool                   disarm request after a landing without reference

Safety: when the estimate goes stale or a NaN appears, no inner command is published, so the rate
controller's supervisor takes over (level hover, then controlled descent). When the reference stops,
the controller hovers at the last reference position, lands after ``land_after`` and asks the rate
loop to disarm (``quad_control.setpoint_watchdog``).
"""
from __future__ import annotations

import math

from std_msgs.msg import Bool
from std_srvs.srv import SetBool

from quad_common import msg_conv as C
from quad_common.node_base import QOS_CONTROL, QOS_LATCHED, QOS_LATEST, QuadNode, new_message, run_node
from quad_common.params import ParamError, ParamSpec
from quad_common.rotations import G0, dcm_from_quat
from quad_common.timeutil import fill_stamp
from quad_common.types import NavState, RefState
from quad_interfaces.msg import ControllerStatus, InnerLoopCommand, NavigationState, ReferenceState

from .designs import POSITION_DESIGNS, make_position_controller
from .gains import GAINS_SPECS, design_b2
from .heading import HEADING_SPECS
from .setpoint_watchdog import LANDED, NORMAL, STATE_NAMES, WATCHDOG_SPECS, SetpointWatchdog

NODE_SPECS = [
    ParamSpec("design", "b2", "position control design (thesis §6): b2 RD3+RD1 (default), b1g/b1e RD2+RD2 with "
              "gravity vector / Euler angles, a RD4, g1/g2 backstepping, h command-filtered backstepping",
              choices=POSITION_DESIGNS, read_only=True),
    ParamSpec("rate_hz", 500.0, "maximum control rate (Hz); one step per fresh estimate", 10.0, 2000.0),
    ParamSpec("estimate_timeout", 0.1, "estimate older than this (sim s) is stale: stop commanding", 0.001, 10.0),
    ParamSpec("status_rate", 20.0, "ControllerStatus rate (Hz)", 0.1, 1000.0),
    ParamSpec("specific_force_source", "observer", "specific force for the acceleration feedback: 'observer' = "
              "M_BW (a_W - g_W) from the estimate's acceleration (filtered, bias-corrected) while the estimator is "
              "aided, else the accelerometer; 'accelerometer' = always the estimate's specific force",
              choices=("observer", "accelerometer")),
    ParamSpec("sync_reference", True, "step on the estimate together with the reference computed for that same "
              "estimate stamp (the reference model steps on every estimate): the step waits for it, at most until "
              "the next estimate arrives; off: step on each estimate with the latest reference"),
] + WATCHDOG_SPECS


def position_specs(design: str) -> list:
    """Parameter specs of a position design (declared as ``position.*``)."""
    import importlib

    mod, name = {"b2": ("position_rd3", "POSITION_SPECS"), "b1g": ("position_b1", "POSITION_B1_SPECS"),
                 "b1e": ("position_b1", "POSITION_B1_SPECS"), "a": ("position_rd4", "POSITION_RD4_SPECS"),
                 "g1": ("backstepping_g1", "BACKSTEPPING_G1_SPECS"), "g2": ("backstepping_g2", "BACKSTEPPING_SPECS"),
                 "h": ("cfb_h", "CFB_H_SPECS")}[design]
    m = importlib.import_module(f"quad_control.{mod}")
    return list(getattr(m, name, None) or getattr(m, "BACKSTEPPING_SPECS"))


class PositionControllerNode(QuadNode):
    def __init__(self, **kw):
        super().__init__("position_controller", NODE_SPECS,
                         blocks=lambda cfg: {"gains": GAINS_SPECS, "position": position_specs(cfg["design"]),
                                             "heading": HEADING_SPECS}, **kw)
        vp = self.vehicle
        try:
            self.gains = design_b2(self.blocks["gains"], vp.tau_motor)
            self.ctrl = make_position_controller(self.cfg["design"], vp, self.blocks["position"], gains=self.gains,
                                                 heading_params=self.blocks["heading"])
        except ValueError as e:
            raise ParamError(str(e)) from e
        self.pub_cmd = self.create_publisher(InnerLoopCommand, "inner_cmd", QOS_CONTROL)
        self.pub_status = self.create_publisher(ControllerStatus, "position_controller/status", QOS_CONTROL)
        self.create_subscription(NavigationState, "nav_state", self._on_nav, QOS_LATEST)
        self.create_subscription(ReferenceState, "reference", self._on_ref, QOS_LATEST)
        self.create_subscription(Bool, "armed", self._on_armed, QOS_LATCHED)
        self._use_accel = self.cfg["specific_force_source"] == "observer"
        self.watchdog = SetpointWatchdog({sp.name: self.cfg[sp.name] for sp in WATCHDOG_SPECS}, self.vehicle)
        self.arm_client = self.create_client(SetBool, "arm")
        self._disarm_sent = False
        self.nav = NavState()
        self.ref = RefState()
        self.have_ref = False
        self.have_f = False
        self.t_ref = -math.inf
        self.t_last = None
        self.armed = False
        self.msg = new_message(InnerLoopCommand)
        self.status = new_message(ControllerStatus)
        self.status.node = "position_controller"
        self.status.design = self.cfg["design"]
        self.t_status = -math.inf
        self.stale_events = 0
        self._stale = False
        self._pending: NavState | None = None     # estimate waiting for its reference (sync_reference)

    def check_param_change(self, block: str, name: str, value) -> None:
        if block == "gains":
            g = design_b2({**self.blocks["gains"], name: value}, self.vehicle.tau_motor)   # raises if TSS broken
            if self.armed:
                raise ValueError("gains can only be changed while disarmed")
            self.gains = g
            self.ctrl = make_position_controller(self.cfg["design"], self.vehicle, self.blocks["position"],
                                                 gains=g, heading_params=self.blocks["heading"])
        elif self.armed:
            raise ValueError("controller parameters can only be changed while disarmed")

    def _on_armed(self, msg: Bool) -> None:
        if msg.data and not self.armed:
            self.ctrl.reset(self.nav.f_b if self.have_f else None, None)
            self.t_last = None
            if self.watchdog.state == LANDED:
                self.watchdog.reset()
            self._disarm_sent = False
        self.armed = bool(msg.data)

    def _on_ref(self, msg: ReferenceState) -> None:
        if C.ref_from_msg(msg, self.ref) is None:
            self.reject("reference", "non-finite")
            return
        self.have_ref = True
        self.t_ref = self.now_s()
        p = self._pending
        if p is not None and self.ref.t >= p.t - 1e-6:
            self._pending = None
            self._step(p)

    def _on_nav(self, msg: NavigationState) -> None:
        res = C.nav_from_msg(msg, NavState())
        if res is None:
            self.reject("nav_state", "invalid")
            return
        nav, a_w, _ = res
        now = self.now_s()
        if now - nav.t > self.cfg["estimate_timeout"] or nav.t > now + 0.05:
            self.reject("nav_state", "stale or future stamp")
            return
        if self._use_accel and a_w is not None:
            # thesis 4.22 inverted: f_B = M_BW (a_W - g_W), with the estimator's filtered acceleration
            # (unaided: the estimate's specific force, the accelerometer, as nav_from_msg set it)
            a_w[2] -= G0
            nav.f_b[:] = dcm_from_quat(nav.q).T @ a_w
        self.have_f = True
        self.nav = nav
        if not self.have_ref:
            return
        if self.cfg["sync_reference"] and self.ref.t < nav.t - 1e-6 and self.watchdog.state == NORMAL \
                and now - self.t_ref <= self.watchdog.p["reference_timeout"]:
            # the reference for this stamp is on its way (the reference model steps on the same
            # estimate): wait for it; an estimate still waiting when the next one arrives steps now
            p, self._pending = self._pending, nav
            if p is not None:
                self._step(p)
            return
        self._pending = None
        self._step(nav)

    def _step(self, nav: NavState) -> None:
        now = self.now_s()
        t = nav.t     # step on the estimate's own time stamp
        if self.t_last is not None and t - self.t_last < 1.0 / self.cfg["rate_hz"] - 1e-6:
            return
        dt = 1.0 / self.cfg["rate_hz"] if self.t_last is None else min(max(t - self.t_last, 1e-4), 0.05)
        self.t_last = t
        if not self.armed:
            self.ctrl.reset(nav.f_b if self.have_f else None, None)
        w = self.watchdog
        before = w.state
        ref = w.select(now, self.ref, self.t_ref, nav.r, nav.v, dt, thrust=self.msg.thrust) if self.armed else self.ref
        if w.state != before:
            self.get_logger().warn(f"setpoints: {w.reason}")
            if w.state == LANDED and not self._disarm_sent:
                self._disarm_sent = True
                if self.arm_client.service_is_ready():
                    self.arm_client.call_async(SetBool.Request(data=False))
                else:
                    self.get_logger().error("landed without reference, but no 'arm' service to disarm")
        cmd = self.ctrl.step(nav, ref, dt)
        cmd.t = nav.t
        C.inner_to_msg(self.msg, cmd)
        self.pub_cmd.publish(self.msg)
        if now - self.t_status >= 1.0 / self.cfg["status_rate"]:
            self.t_status = now
            self._publish_status(now, cmd)

    def _publish_status(self, t: float, cmd) -> None:
        st = self.ctrl.status() if hasattr(self.ctrl, "status") else {}
        s = self.status
        fill_stamp(s.header.stamp, t)
        s.state = ControllerStatus.STATE_ARMED if self.armed else ControllerStatus.STATE_DISARMED
        s.sat_rates = bool(st.get("sat_rates", False))
        s.sat_thrust = bool(st.get("sat_thrust", False))
        pc = st.get("pseudo_control")
        if pc is not None and len(pc) == 3:
            C.set_vector_enu(s.pseudo_control, pc)
        s.thrust = float(cmd.thrust)
        s.rejected_inputs = int(self.rejected_total + int(st.get("rejected", 0)))
        s.stale_events = self.stale_events
        self.pub_status.publish(s)

    def diagnostics(self) -> dict:
        return {"design": self.cfg["design"], "armed": self.armed, "have_reference": self.have_ref,
                "setpoints": STATE_NAMES[self.watchdog.state], "setpoint_stale_events": self.watchdog.events}


def main(args=None):
    raise SystemExit(run_node(PositionControllerNode, args))


if __name__ == "__main__":
    main()
