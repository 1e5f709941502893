"""`mavlink_bridge` node: a MAVLink vehicle on the project's topics (quad_mavlink.bridge_core).

Vehicle -> ROS (the simulator's topics and messages, so the stack does not change; ENU/FLU via
quad_common.msg_conv; stamps are vehicle time mapped to ROS time with TIMESYNC)
    imu/data_raw       sensor_msgs/Imu            HIGHRES_IMU (or SCALED_IMU / RAW_IMU: ``imu_source``)
    mag/field          sensor_msgs/MagneticField  HIGHRES_IMU magnetometer fields (when flagged updated)
    baro/pressure      sensor_msgs/FluidPressure  SCALED_PRESSURE (or HIGHRES_IMU: ``baro_source``)
    gps/fix, gps/vel   NavSatFix / TwistStamped   GPS_RAW_INT (capture time; vertical velocity 0)
    <odom_topic>       nav_msgs/Odometry          ODOMETRY, or LOCAL_POSITION_NED + ATTITUDE_QUATERNION
    <nav_state_topic>  quad_interfaces/NavigationState  the same estimate + the last IMU specific force
    <attitude_topic>   sensor_msgs/Imu            ATTITUDE_QUATERNION (orientation + rates) + last IMU accel
    vision/pose        geometry_msgs/PoseStamped  ATT_POS_MOCAP from the vehicle (``vision_from_vehicle``)
    battery            sensor_msgs/BatteryState   SYS_STATUS
    mavlink/link_state std_msgs/String (latched)  waiting | connected | lost
    /clock             rosgraph_msgs/Clock        vehicle time at each IMU sample (``time_source: vehicle`` only)
    <armed_topic>      std_msgs/Bool (latched)    from HEARTBEAT (default mavlink/armed)
    mavlink/mode       std_msgs/String (latched)  flight mode from HEARTBEAT
    mavlink/preflight  std_msgs/String (latched)  JSON, 1 Hz: link, autopilot + firmware, command-mode verdict,
                                                  streams and their measured rates, the vehicle's estimator,
                                                  battery, pre-arm checks (BridgeCore.preflight)
    mavlink/statustext std_msgs/String            the vehicle's STATUSTEXT ("SEVERITY: text")
ROS -> vehicle (``command_mode``)
    rotor_cmd          quad_interfaces/RotorCommand      motors: SET_ACTUATOR_CONTROL_TARGET
    inner_cmd          quad_interfaces/InnerLoopCommand  rates / attitude: SET_ATTITUDE_TARGET
    vision/pose        geometry_msgs/PoseStamped         ATT_POS_MOCAP / VISION_POSITION_ESTIMATE (``mocap_forward``)
Services (under ``service_namespace``, default ``mavlink/``: a bare ``arm`` would clash with the
rate_controller's own ``arm`` service)
    mavlink/arm        std_srvs/SetBool   COMMAND_LONG ARM_DISARM, answered from COMMAND_ACK
    mavlink/mode_offboard, mavlink/mode_land, mavlink/mode_hold   std_srvs/Trigger   DO_SET_MODE

Threads (:mod:`quad_mavlink.bridge_ros`, with the telemetry sink): a receive thread blocks on the link
and publishes telemetry at once; the executor runs the subscriptions (setpoints are sent from their
callbacks) and the service timer; a service thread spins a small ``<name>_commands`` node holding the
services, which wait for COMMAND_ACK without stalling the setpoint path. ``QUAD_EXECUTOR=events`` gives
the lowest latency and CPU (the EventsExecutor; see README).
"""
from __future__ import annotations

import functools
import json
import sys

import rclpy
from geometry_msgs.msg import PoseStamped
from rclpy.clock import Clock as RosClock, ClockType
from std_msgs.msg import String
from std_srvs.srv import SetBool, Trigger

from quad_common import msg_conv as C
from quad_common.node_base import QOS_CONTROL, QOS_LATEST, QuadNode, run_node
from quad_common.params import ParamError, ParamSpec
from quad_interfaces.msg import InnerLoopCommand, RotorCommand

from .bridge_core import BRIDGE_PARAMS, BridgeCore
from .bridge_ros import BridgeThreads, RosSink, stamp_ns
from .link import CONNECTED, LOST

NODE_PARAMS = [
    ParamSpec("odom_topic", "mavlink/odom", "topic of the vehicle's own state estimate (ground_truth/odom for "
              "sim_vehicle, whose LOCAL_POSITION_NED is the truth)"),
    ParamSpec("odom_truth_topic", "", "also publish the vehicle's odometry here (ground_truth/odom for sim_vehicle, "
              "whose estimate is the truth); empty = off"),
    ParamSpec("attitude_topic", "mavlink/attitude", "topic of the vehicle's attitude estimate (sensor_msgs/Imu)"),
    ParamSpec("nav_state_topic", "mavlink/nav_state", "topic of the vehicle's estimate as the stack's estimate message "
              "(quad_interfaces/NavigationState: odometry + the last IMU specific force; 'nav_state' flies the "
              "stack on the vehicle's own estimate)"),
    ParamSpec("armed_topic", "mavlink/armed", "latched std_msgs/Bool with the vehicle's armed state ('armed' when "
              "no rate_controller runs, i.e. rates / attitude mode: the position controller listens to it)"),
    ParamSpec("latency_trace_file", "", "write (vehicle time us, rx woke, IMU published, setpoint submitted) of every "
              "answered IMU sample (monotonic s) to this JSON file at exit (bench/mavlink.py); empty = off"),
    ParamSpec("nice", 0, "scheduling niceness of the bridge process and its autogroup (quad_mavlink.priority; negative "
              "needs root / CAP_SYS_NICE): it is in the 1 kHz path, like the stack's simulator and rate loop (-10)",
              -20, 19),
    ParamSpec("service_rate", 100.0, "rate of the heartbeat / link / resend / retry timer (Hz)", 10.0, 1000.0),
    ParamSpec("service_namespace", "mavlink", "namespace of the arm / mode services ('/' or '' = none: a bare "
              "'arm' clashes with the rate_controller's arm service, use it when no rate_controller runs)"),
]

SWITCH_INTERVAL_S = 2e-4


class MavlinkBridgeNode(QuadNode):
    def __init__(self, **kw):
        super().__init__("mavlink_bridge", NODE_PARAMS + BRIDGE_PARAMS, **kw)
        cfg = self.cfg
        if cfg["vision_from_vehicle"] and cfg["mocap_forward"] != "off":
            raise ParamError("vision_from_vehicle and mocap_forward both on would loop vision/pose back to the vehicle")
        sink = RosSink(self, cfg)             # creates the telemetry publishers (self.pub_*)
        try:
            self.core = BridgeCore({s.name: cfg[s.name] for s in BRIDGE_PARAMS}, thrust_max=self.vehicle.thrust_max,
                                   mass=self.vehicle.mass, sink=sink, now_ns=lambda: self.get_clock().now().nanoseconds)
        except (ValueError, OSError) as e:
            raise ParamError(f"cannot open the MAVLink link {cfg['url']!r}: {e}") from e
        if cfg["latency_trace_file"]:
            self.core.trace = []
        mode = cfg["command_mode"]
        # setpoints: only the newest matters (a queue of old ones would only add latency)
        if mode == "motors":
            self.create_subscription(RotorCommand, "rotor_cmd", self._on_rotor, QOS_LATEST)
        elif mode in ("rates", "attitude"):
            self.create_subscription(InnerLoopCommand, "inner_cmd", self._on_inner, QOS_LATEST)
        if cfg["mocap_forward"] != "off":
            self.create_subscription(PoseStamped, "vision/pose", self._on_vision, QOS_CONTROL)
        # services wait for COMMAND_ACK: on a node of their own (BridgeThreads spins it), without global
        # arguments (a `-r __node:=x` remap would otherwise rename it to x as well)
        sn = rclpy.create_node(f"{self.get_name()}_commands", context=self.context,
                               namespace=self.get_namespace(), use_global_arguments=False)
        pre = cfg["service_namespace"].strip("/")
        pre = pre + "/" if pre else ""
        sn.create_service(SetBool, pre + "arm", self._srv_arm)
        for m in ("offboard", "land", "hold"):
            sn.create_service(Trigger, f"{pre}mode_{m}", functools.partial(self._srv_mode, m))
        # steady clock: heartbeats and link-loss detection must run even when /clock stops (use_sim_time)
        self.create_timer(1.0 / cfg["service_rate"], self.core.service, clock=RosClock(clock_type=ClockType.STEADY_TIME))
        self.create_timer(1.0, self._pub_preflight, clock=RosClock(clock_type=ClockType.STEADY_TIME))
        self.threads = BridgeThreads(self, self.core, sn)
        if cfg["nice"]:
            from quad_common.priority import set_priority
            if not set_priority(0, cfg["nice"]):
                self.get_logger().warn(f"cannot set niceness {cfg['nice']} (needs root / CAP_SYS_NICE)")
        self.get_logger().info(f"mavlink_bridge up: url={cfg['url']}, command_mode={mode}, "
                               f"target={cfg['target_system']}:{cfg['target_component']}, "
                               f"signing={'on' if cfg['signing_key_file'] else 'off'}")

    def _pub_preflight(self) -> None:
        self.pub_preflight.publish(String(data=json.dumps(self.core.preflight())))

    # ------------------------------------------------------------------ setpoints
    def _on_rotor(self, msg: RotorCommand) -> None:
        self.core.submit_rotor(list(msg.n), stamp_ns(msg.header.stamp), bool(msg.armed))

    def _on_inner(self, msg: InnerLoopCommand) -> None:
        cmd = C.inner_from_msg(msg)
        if cmd is None:
            self.reject("inner_cmd", "invalid")
            return
        self.core.submit_inner(cmd, stamp_ns(msg.header.stamp))

    def _on_vision(self, msg: PoseStamped) -> None:
        r = C.pose_from_msg(msg)
        if r is None:
            self.reject("vision/pose", "invalid")
            return
        self.core.submit_vision(stamp_ns(msg.header.stamp), r[1], r[2])

    # ------------------------------------------------------------------ services
    def _wait(self, pc):
        c = self.core.cfg
        pc.event.wait(c["command_ack_timeout"] * (c["command_retries"] + 1) + 1.0)
        return pc

    def _srv_arm(self, req, resp):
        pc = self._wait(self.core.arm(bool(req.data)))
        resp.success = pc.accepted
        resp.message = f"{'arm' if req.data else 'disarm'}: {pc.message or 'no answer'}"
        return resp

    def _srv_mode(self, name, req, resp):
        pc = self._wait(self.core.set_mode(name))
        resp.success = pc.accepted
        resp.message = f"mode {name}: {pc.message or 'no answer'}"
        return resp

    # ------------------------------------------------------------------ reporting
    def diagnostics(self) -> dict:
        core = self.core
        d = core.report()
        link = core.link.state
        if link == LOST or (link == CONNECTED and not core.mode_ok and core.command_mode != "none"):
            d["_level"] = 2
        elif link != CONNECTED:
            d["_level"] = 1
        d["_message"] = f"link {link}; {core.mode_message}"
        return d

    def destroy_node(self):
        if getattr(self, "threads", None) is not None:
            self.threads.stop()
        if getattr(self, "core", None) is not None:
            self.core.close()
            if self.core.trace is not None:
                try:
                    with open(self.cfg["latency_trace_file"], "w", encoding="utf-8") as f:
                        json.dump(self.core.trace, f)
                except OSError as e:
                    self.get_logger().warn(f"cannot write the latency trace: {e}")
        return super().destroy_node()


def main(args=None):
    # Two Python threads share the GIL: with the default 5 ms switch interval a datagram waiting in
    # the receive thread could wait up to 5 ms for the executor thread (measured: p50 12 ms IMU
    # latency); 0.2 ms bounds that hand-over.
    sys.setswitchinterval(SWITCH_INTERVAL_S)
    raise SystemExit(run_node(MavlinkBridgeNode, args))


if __name__ == "__main__":
    main()
