"""ROS side of the ``mavlink_bridge`` node (quad_mavlink.bridge_node): the telemetry sink that converts the
bridge core's records to messages and publishes them, the node's publishers, and the receive and service
threads. No MAVLink logic here (that is :mod:`quad_mavlink.bridge_core`)."""
from __future__ import annotations

import threading

import rclpy
from geometry_msgs.msg import PoseStamped, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.executors import SingleThreadedExecutor
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import BatteryState, FluidPressure, Imu, MagneticField, NavSatFix, NavSatStatus
from std_msgs.msg import Bool, String

from quad_common import msg_conv as C
from quad_common.cdr import wire
from quad_common.node_base import QOS_CONTROL, QOS_LATCHED, new_message
from quad_common.rotations import G0
from quad_common.timeutil import fill_stamp
from quad_interfaces.msg import NavigationState

from .bridge_core import BridgeSink

_NS = 1_000_000_000


def stamp_ns(stamp) -> int:
    return stamp.sec * _NS + stamp.nanosec


def _set_stamp_ns(stamp, t_ns: int) -> None:
    stamp.sec, stamp.nanosec = divmod(int(t_ns), _NS)


def make_publishers(n, cfg: dict) -> None:
    """The node's telemetry publishers (``n.pub_*``), topics from its parameters."""
    q = QOS_CONTROL
    n.pub_imu = n.create_publisher(Imu, "imu/data_raw", q)
    n.pub_mag = n.create_publisher(MagneticField, "mag/field", q)
    n.pub_baro = n.create_publisher(FluidPressure, "baro/pressure", q)
    n.pub_fix = n.create_publisher(NavSatFix, "gps/fix", q)
    n.pub_gvel = n.create_publisher(TwistStamped, "gps/vel", q)
    n.pub_nav = n.create_publisher(NavigationState, cfg["nav_state_topic"], q)
    n.pub_odom = n.create_publisher(Odometry, cfg["odom_topic"], q)
    n.pub_odom2 = n.create_publisher(Odometry, cfg["odom_truth_topic"], q) if cfg["odom_truth_topic"] else None
    n.pub_att = n.create_publisher(Imu, cfg["attitude_topic"], q)
    n.pub_vis = n.create_publisher(PoseStamped, "vision/pose", q) if cfg["vision_from_vehicle"] else None
    n.pub_bat = n.create_publisher(BatteryState, "battery", 10)
    n.pub_clock = n.create_publisher(Clock, "/clock", q) if cfg["time_source"] == "vehicle" else None
    n.pub_link = n.create_publisher(String, "mavlink/link_state", QOS_LATCHED)
    n.pub_armed = n.create_publisher(Bool, cfg["armed_topic"], QOS_LATCHED)
    n.pub_mode = n.create_publisher(String, "mavlink/mode", QOS_LATCHED)
    n.pub_preflight = n.create_publisher(String, "mavlink/preflight", QOS_LATCHED)
    n.pub_text = n.create_publisher(String, "mavlink/statustext", 20)
    n.pub_link.publish(String(data="waiting"))


class RosSink(BridgeSink):
    """The bridge core's telemetry as the simulator's topics (see the node's doc): converts each record to its
    message (ENU/FLU through ``quad_common.msg_conv``, vehicle-time stamps) and publishes it. Creates the
    node's publishers (``node.pub_*``) from the node's parameters ``cfg``."""

    def __init__(self, node, cfg: dict):
        self.n = node
        make_publishers(node, cfg)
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


class BridgeThreads:
    """The receive thread (blocks on the link, publishes telemetry at once) and the service thread (spins the
    small ``<name>_commands`` node whose services wait for COMMAND_ACK without stalling the setpoint path)."""

    def __init__(self, node, core, srv_node):
        self.node, self.core, self.srv_node = node, core, srv_node
        self.running = True
        self.srv_exec = SingleThreadedExecutor(context=node.context)
        self.srv_exec.add_node(srv_node)
        self.rx = threading.Thread(target=self._rx_loop, name="mavlink_rx", daemon=True)
        self.rx.start()
        self.srv = threading.Thread(target=self._srv_loop, name="mavlink_services", daemon=True)
        self.srv.start()

    def _rx_loop(self) -> None:
        core, ctx = self.core, self.node.context
        while self.running and rclpy.ok(context=ctx):
            try:
                core.receive(0.05)
            except Exception as e:  # noqa: BLE001 - the link must survive anything it reads
                if not rclpy.ok(context=ctx):
                    break
                self.node.reject("mavlink", f"receive error {type(e).__name__}")

    def _srv_loop(self) -> None:
        ctx = self.node.context
        while self.running and rclpy.ok(context=ctx):
            try:
                self.srv_exec.spin_once(timeout_sec=0.1)
            except Exception:  # noqa: BLE001 - shutdown races end the loop
                if not rclpy.ok(context=ctx):
                    break

    def stop(self) -> None:
        self.running = False
        for th in (self.rx, self.srv):
            th.join(timeout=1.0)
        self.srv_exec.shutdown(timeout_sec=0.5)
        self.srv_node.destroy_node()
