"""`position_controller` node: the position loop of the flight core (:class:`quad_control.position_loop.
PositionLoop`: the selected design, default b2 RD3 NDI thesis §6.1.2, + heading + freshness + setpoint
watchdog) on topics.

Subscribes
    nav_state   quad_interfaces/NavigationState    estimate (position, velocity, attitude, rates, and the
                                                   acceleration or specific force for the acceleration feedback)
    reference   quad_interfaces/ReferenceState     r, v, a, jerk, snap, heading from the reference model
    armed       std_msgs/Bool                      the rate controller's arming state (resets the integrators)
Publishes
    inner_cmd                   quad_interfaces/InnerLoopCommand  at up to rate_hz, one per fresh estimate
    position_controller/status  quad_interfaces/ControllerStatus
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
from quad_common.params import ParamSpec
from quad_common.timeutil import fill_stamp
from quad_common.types import NavState, RefState
from quad_interfaces.msg import ControllerStatus, InnerLoopCommand, NavigationState, ReferenceState

from .position_loop import POSITION_LOOP_PARAMS, PositionLoop, position_loop_blocks
from .setpoint_watchdog import LANDED, STATE_NAMES

NODE_PARAMS = POSITION_LOOP_PARAMS + [ParamSpec("status_rate", 20.0, "ControllerStatus rate (Hz)", 0.1, 1000.0)]


class PositionControllerNode(QuadNode):
    def __init__(self, **kw):
        super().__init__("position_controller", NODE_PARAMS, blocks=lambda cfg: position_loop_blocks(cfg["design"]),
                         **kw)
        self.core = PositionLoop(self.vehicle, {**self.cfg, **self.blocks})    # ParamError for a refused set
        self.pub_cmd = self.create_publisher(InnerLoopCommand, "inner_cmd", QOS_CONTROL)
        self.pub_status = self.create_publisher(ControllerStatus, "position_controller/status", QOS_CONTROL)
        self.create_subscription(NavigationState, "nav_state", self._on_nav, QOS_LATEST)
        self.create_subscription(ReferenceState, "reference", self._on_ref, QOS_LATEST)
        self.create_subscription(Bool, "armed", self._on_armed, QOS_LATCHED)
        self.arm_client = self.create_client(SetBool, "arm")
        self.ref = RefState()
        self.msg = new_message(InnerLoopCommand)
        self.status = new_message(ControllerStatus)
        self.status.node = "position_controller"
        self.status.design = self.cfg["design"]
        self.t_status = -math.inf
        self._disarm_sent = False

    def check_param_change(self, block: str, name: str, value) -> None:
        self.core.set_param(block, name, value)     # raises (armed, refused set): the change is refused

    def _on_armed(self, msg: Bool) -> None:
        if msg.data and not self.core.armed:
            self._disarm_sent = False
        self.core.set_armed(bool(msg.data))

    def _on_ref(self, msg: ReferenceState) -> None:
        if C.ref_from_msg(msg, self.ref) is None:
            self.reject("reference", "non-finite")
            return
        self._publish(self.core.feed_reference(self.ref, self.now_s()))

    def _on_nav(self, msg: NavigationState) -> None:
        res = C.nav_from_msg(msg, NavState())
        if res is None:
            self.reject("nav_state", "invalid")
            return
        nav, a_w, _ = res
        core = self.core
        before = core.rejected
        cmd = core.step(nav, self.now_s(), a_w)
        if core.rejected != before:
            self.reject("nav_state", core.last_refusal)
        self._publish(cmd)

    def _publish(self, cmd) -> None:
        if cmd is None:
            return
        core = self.core
        if core.watchdog_changed:
            self.get_logger().warn(f"setpoints: {core.watchdog.reason}")
            if core.watchdog.state == LANDED and core.disarm_request and not self._disarm_sent:
                self._disarm_sent = True
                if self.arm_client.service_is_ready():
                    self.arm_client.call_async(SetBool.Request(data=False))
                else:
                    self.get_logger().error("landed without reference, but no 'arm' service to disarm")
        C.inner_to_msg(self.msg, cmd)
        self.pub_cmd.publish(self.msg)
        now = self.now_s()
        if now - self.t_status >= 1.0 / self.cfg["status_rate"]:
            self.t_status = now
            self._publish_status(now, cmd)

    def _publish_status(self, t: float, cmd) -> None:
        st = self.core.status()
        s = self.status
        fill_stamp(s.header.stamp, t)
        s.state = ControllerStatus.STATE_ARMED if self.core.armed else ControllerStatus.STATE_DISARMED
        s.sat_rates = bool(st.get("sat_rates", False))
        s.sat_thrust = bool(st.get("sat_thrust", False))
        pc = st.get("pseudo_control")
        if pc is not None and len(pc) == 3:
            C.set_vector_enu(s.pseudo_control, pc)
        s.thrust = float(cmd.thrust)
        s.rejected_inputs = int(self.rejected_total + int(st.get("rejected", 0)))
        s.stale_events = 0
        self.pub_status.publish(s)

    def diagnostics(self) -> dict:
        c = self.core
        d = {"design": c.design, "armed": c.armed, "have_reference": c.have_ref,
             "setpoints": STATE_NAMES[c.watchdog.state], "setpoint_stale_events": c.watchdog.events}
        dist = getattr(c.ctrl, "dist", None)        # b2's disturbance-rate feed-forward (quad_control.disturbance_rate)
        if dist is not None:
            d["disturbance_feedforward"] = ("off" if not dist.enabled else
                                            "paused (ground contact)" if dist.contact else "on")
            d["disturbance_contacts"] = dist.contacts
        return d


def main(args=None):
    raise SystemExit(run_node(PositionControllerNode, args))


if __name__ == "__main__":
    main()
