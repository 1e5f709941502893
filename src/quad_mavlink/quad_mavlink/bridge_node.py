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

Threads: a receive thread blocks on the link and publishes telemetry at once (low latency); the
executor runs the subscriptions (setpoints are sent from their callbacks), the service timer and
and a service thread spins a small ``<name>_commands`` node holding the services, which wait for
COMMAND_ACK without stalling the setpoint path. Run with ``QUAD_EXECUTOR=events`` for the lowest
latency and CPU (the EventsExecutor; see README).
"""
from __future__ import annotations

import functools
import json
import sys
import threading

import rclpy
from geometry_msgs.msg import PoseStamped, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rosgraph_msgs.msg import Clock
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import BatteryState, FluidPressure, Imu, MagneticField, NavSatFix, NavSatStatus
from std_msgs.msg import Bool, String
from std_srvs.srv import SetBool, Trigger

from quad_common import msg_conv as C
from quad_common.cdr import wire
from quad_common.node_base import QOS_CONTROL, QOS_LATCHED, QOS_LATEST, QuadNode, new_message, run_node
from quad_common.params import ParamError, ParamSpec
from quad_common.rotations import G0
from quad_common.timeutil import fill_stamp
from quad_interfaces.msg import InnerLoopCommand, NavigationState, RotorCommand

from .bridge_core import BRIDGE_SPECS, BridgeCore, BridgeSink
from .link import CONNECTED, LOST

NODE_SPECS = [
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

_NS = 1_000_000_000
SWITCH_INTERVAL_S = 2e-4


def _stamp_ns(stamp) -> int:
    return stamp.sec * _NS + stamp.nanosec


def _set_stamp_ns(stamp, t_ns: int) -> None:
    stamp.sec, stamp.nanosec = divmod(int(t_ns), _NS)


class _RosSink(BridgeSink):
    def __init__(self, node: "MavlinkBridgeNode"):
        self.n = node
        self.m_imu, self.m_mag, self.m_baro = new_message(Imu), new_message(MagneticField), new_message(FluidPressure)
        self.m_fix, self.m_gvel = new_message(NavSatFix), new_message(TwistStamped)
        self.m_odom, self.m_att = new_message(Odometry), new_message(Imu)
        self.m_nav = new_message(NavigationState)
        self.f_b = (0.0, 0.0, -G0)            # the last IMU specific force (FRD), for nav_state
        self.m_vis, self.m_bat, self.m_clock = new_message(PoseStamped), BatteryState(), new_message(Clock)

    def imu(self, t_ns, gyro, accel):
        m = self.m_imu
        C.imu_to_msg(m, t_ns * 1e-9, gyro, accel)
        _set_stamp_ns(m.header.stamp, t_ns)
        self.f_b = accel
        self.n.pub_imu.publish(m)
        return t_ns

    def mag(self, t_ns, field_t):
        C.magnetic_to_msg(self.m_mag, t_ns * 1e-9, field_t)
        self.n.pub_mag.publish(self.m_mag)

    def baro(self, t_ns, pressure_pa):
        b = self.m_baro
        _set_stamp_ns(b.header.stamp, t_ns)
        b.header.frame_id = C.BODY_FRAME
        b.fluid_pressure = float(pressure_pa)
        self.n.pub_baro.publish(b)

    def gps(self, t_ns, fix_type, lat, lon, alt, h_acc, v_acc, v_ned):
        f = self.m_fix
        _set_stamp_ns(f.header.stamp, t_ns)
        f.header.frame_id = "gps"
        f.status.status = (NavSatStatus.STATUS_NO_FIX if fix_type < 2 else
                           NavSatStatus.STATUS_GBAS_FIX if fix_type >= 4 else NavSatStatus.STATUS_FIX)
        f.status.service = NavSatStatus.SERVICE_GPS
        f.latitude, f.longitude, f.altitude = float(lat), float(lon), float(alt)
        if h_acc and v_acc:
            h, v = h_acc * h_acc, v_acc * v_acc
            f.position_covariance = [h, 0.0, 0.0, 0.0, h, 0.0, 0.0, 0.0, v]
            f.position_covariance_type = NavSatFix.COVARIANCE_TYPE_DIAGONAL_KNOWN
        else:
            f.position_covariance = [0.0] * 9
            f.position_covariance_type = NavSatFix.COVARIANCE_TYPE_UNKNOWN
        self.n.pub_fix.publish(f)
        g = self.m_gvel
        _set_stamp_ns(g.header.stamp, t_ns)
        g.header.frame_id = C.WORLD_FRAME
        C.set_vector_enu(g.twist.linear, v_ned)
        self.n.pub_gvel.publish(g)

    def attitude(self, t_ns, q, omega, accel):
        m = self.m_att
        C.imu_to_msg(m, t_ns * 1e-9, omega, accel if accel is not None else (0.0, 0.0, 0.0), q_ned_frd=q)
        m.linear_acceleration_covariance[0] = -1.0 if accel is None else 0.0
        self.n.pub_att.publish(m)

    def odom(self, t_ns, r, v, q, omega):
        C.nav_to_msg(self.m_nav, t_ns * 1e-9, r, v, q, omega, self.f_b)
        _set_stamp_ns(self.m_nav.header.stamp, t_ns)
        self.n.pub_nav.publish(self.m_nav)
        C.odom_to_msg(self.m_odom, t_ns * 1e-9, r, v, q, omega)
        b = wire(self.m_odom)
        self.n.pub_odom.publish(b)
        if self.n.pub_odom2 is not None:
            self.n.pub_odom2.publish(b)

    def vision(self, t_ns, r, q):
        C.pose_to_msg(self.m_vis, t_ns * 1e-9, r, q)
        self.n.pub_vis.publish(self.m_vis)

    def battery(self, voltage, current, remaining):
        b = self.m_bat
        fill_stamp(b.header.stamp, self.n.now_s())
        b.voltage = float(voltage)
        b.current = -float(current)          # ROS: negative while discharging
        b.percentage = float(remaining)
        b.power_supply_status = BatteryState.POWER_SUPPLY_STATUS_DISCHARGING
        b.present = True
        self.n.pub_bat.publish(b)

    def clock(self, t_ns):
        _set_stamp_ns(self.m_clock.clock, t_ns)
        self.n.pub_clock.publish(self.m_clock)

    def vehicle_state(self, link, armed, mode, info):
        n = self.n
        n.pub_link.publish(String(data=link))
        n.pub_armed.publish(Bool(data=bool(armed)))
        n.pub_mode.publish(String(data=str(mode)))

    # (rclpy refuses two severities from one call site: one call per level)
    def statustext(self, severity, text):
        self.n.pub_text.publish(String(data=f"{severity}: {text}"))
        self.log("error" if severity <= 3 else "warn" if severity == 4 else "info", f"vehicle: {text}")

    def log(self, level, text):
        lg = self.n.get_logger()
        if level == "error":
            lg.error(text)
        elif level == "warn":
            lg.warn(text)
        else:
            lg.info(text)

    def reject(self, what, reason):
        self.n.reject(what, reason)


class MavlinkBridgeNode(QuadNode):
    def __init__(self, **kw):
        specs = NODE_SPECS + BRIDGE_SPECS
        super().__init__("mavlink_bridge", specs, **kw)
        cfg = self.cfg
        if cfg["vision_from_vehicle"] and cfg["mocap_forward"] != "off":
            raise ParamError("vision_from_vehicle and mocap_forward both on would loop vision/pose back to the vehicle")
        q = QOS_CONTROL
        self.pub_imu = self.create_publisher(Imu, "imu/data_raw", q)
        self.pub_mag = self.create_publisher(MagneticField, "mag/field", q)
        self.pub_baro = self.create_publisher(FluidPressure, "baro/pressure", q)
        self.pub_fix = self.create_publisher(NavSatFix, "gps/fix", q)
        self.pub_gvel = self.create_publisher(TwistStamped, "gps/vel", q)
        self.pub_nav = self.create_publisher(NavigationState, cfg["nav_state_topic"], q)
        self.pub_odom = self.create_publisher(Odometry, cfg["odom_topic"], q)
        self.pub_odom2 = (self.create_publisher(Odometry, cfg["odom_truth_topic"], q)
                          if cfg["odom_truth_topic"] else None)
        self.pub_att = self.create_publisher(Imu, cfg["attitude_topic"], q)
        self.pub_vis = self.create_publisher(PoseStamped, "vision/pose", q) if cfg["vision_from_vehicle"] else None
        self.pub_bat = self.create_publisher(BatteryState, "battery", 10)
        self.pub_clock = self.create_publisher(Clock, "/clock", q) if cfg["time_source"] == "vehicle" else None
        self.pub_link = self.create_publisher(String, "mavlink/link_state", QOS_LATCHED)
        self.pub_armed = self.create_publisher(Bool, cfg["armed_topic"], QOS_LATCHED)
        self.pub_mode = self.create_publisher(String, "mavlink/mode", QOS_LATCHED)
        self.pub_preflight = self.create_publisher(String, "mavlink/preflight", QOS_LATCHED)
        self.pub_text = self.create_publisher(String, "mavlink/statustext", 20)
        self.pub_link.publish(String(data="waiting"))
        try:
            self.core = BridgeCore({s.name: cfg[s.name] for s in BRIDGE_SPECS}, thrust_max=self.vehicle.thrust_max,
                                   mass=self.vehicle.mass, sink=_RosSink(self), now_ns=lambda: self.get_clock().now().nanoseconds)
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
            self.create_subscription(PoseStamped, "vision/pose", self._on_vision, q)
        # Services wait for COMMAND_ACK: they live on a small node of their own, spun by its own executor
        # thread, so the wait never stalls the setpoint path (and works with any executor kind).
        # (no global arguments: a `-r __node:=x` remap would otherwise rename this node to x as well)
        self._srv_node = rclpy.create_node(f"{self.get_name()}_commands", context=self.context,
                                           namespace=self.get_namespace(), use_global_arguments=False)
        sn = self._srv_node
        pre = cfg["service_namespace"].strip("/")
        pre = pre + "/" if pre else ""
        sn.create_service(SetBool, pre + "arm", self._srv_arm)
        for m in ("offboard", "land", "hold"):
            sn.create_service(Trigger, f"{pre}mode_{m}", functools.partial(self._srv_mode, m))
        self._srv_exec = SingleThreadedExecutor(context=self.context)
        self._srv_exec.add_node(sn)
        # steady clock: heartbeats and link-loss detection must run even when /clock stops (use_sim_time)
        self.create_timer(1.0 / cfg["service_rate"], self.core.service, clock=RosClock(clock_type=ClockType.STEADY_TIME))
        self.create_timer(1.0, self._pub_preflight, clock=RosClock(clock_type=ClockType.STEADY_TIME))
        self._running = True
        self._rx = threading.Thread(target=self._rx_loop, name="mavlink_rx", daemon=True)
        self._rx.start()
        self._srv_thread = threading.Thread(target=self._srv_loop, name="mavlink_services", daemon=True)
        self._srv_thread.start()
        if cfg["nice"]:
            from quad_common.priority import set_priority
            if not set_priority(0, cfg["nice"]):
                self.get_logger().warn(f"cannot set niceness {cfg['nice']} (needs root / CAP_SYS_NICE)")
        self.get_logger().info(f"mavlink_bridge up: url={cfg['url']}, command_mode={mode}, "
                               f"target={cfg['target_system']}:{cfg['target_component']}, "
                               f"signing={'on' if cfg['signing_key_file'] else 'off'}")

    def _pub_preflight(self) -> None:
        self.pub_preflight.publish(String(data=json.dumps(self.core.preflight())))

    # ------------------------------------------------------------------ receive thread
    def _rx_loop(self) -> None:
        core = self.core
        while self._running and rclpy.ok(context=self.context):
            try:
                core.receive(0.05)
            except Exception as e:  # noqa: BLE001 - the link must survive anything it reads
                if not rclpy.ok(context=self.context):
                    break
                self.reject("mavlink", f"receive error {type(e).__name__}")

    def _srv_loop(self) -> None:
        while self._running and rclpy.ok(context=self.context):
            try:
                self._srv_exec.spin_once(timeout_sec=0.1)
            except Exception:  # noqa: BLE001 - shutdown races end the loop
                if not rclpy.ok(context=self.context):
                    break

    # ------------------------------------------------------------------ setpoints
    def _on_rotor(self, msg: RotorCommand) -> None:
        self.core.submit_rotor(list(msg.n), _stamp_ns(msg.header.stamp), bool(msg.armed))

    def _on_inner(self, msg: InnerLoopCommand) -> None:
        cmd = C.inner_from_msg(msg)
        if cmd is None:
            self.reject("inner_cmd", "invalid")
            return
        self.core.submit_inner(cmd, _stamp_ns(msg.header.stamp))

    def _on_vision(self, msg: PoseStamped) -> None:
        r = C.pose_from_msg(msg)
        if r is None:
            self.reject("vision/pose", "invalid")
            return
        self.core.submit_vision(_stamp_ns(msg.header.stamp), r[1], r[2])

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
        self._running = False
        for th in (getattr(self, "_rx", None), getattr(self, "_srv_thread", None)):
            if th is not None:
                th.join(timeout=1.0)
        if getattr(self, "_srv_node", None) is not None:
            self._srv_exec.shutdown(timeout_sec=0.5)
            self._srv_node.destroy_node()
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
