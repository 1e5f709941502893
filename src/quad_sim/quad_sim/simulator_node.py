"""`simulator` node: the high-fidelity plant (quad_sim.simulator) on ROS 2 topics; its scheduling
(real time or lockstep with the stack, stale commands) is :mod:`quad_sim.lockstep`.

Subscribes rotor_cmd (quad_interfaces/RotorCommand, normalised rotor speeds; NaN / out of range: rejected,
    counted) and, in lockstep, inner_cmd and nav_state (the chain's progress, ``lockstep_sync_*``)
Publishes (ENU/FLU, REP-103)
    imu/data_raw         sensor_msgs/Imu            gyro + specific force, base_link, at imu_rate
    vision/pose          geometry_msgs/PoseStamped  stamped with the capture time, published at delivery (latency)
                         (with ``raw_log``: these raw sensor messages also go to an MCAP file, logged at the
                         simulation time of publication, in this process: a replay gets every sample)
    gps/fix, gps/vel     sensor_msgs/NavSatFix, geometry_msgs/TwistStamped (map ENU), stamped with the capture time
    baro/pressure, mag/field  sensor_msgs/FluidPressure, sensor_msgs/MagneticField (base_link, tesla)
    ground_truth/odom    nav_msgs/Odometry          truth (map -> base_link); /clock: sim time (both modes)
    nav_state, odom, imu/data                       with ``truth_estimate``: the truth as the estimate
Service sim/command (quad_interfaces/SimCommand): disturbances, dropouts, reset, loop_stats

Loop timing (quad_sim.loop_monitor): IMU sample -> RotorCommand of the same stamp, in /diagnostics and, for a
window, on ``loop_stats`` (values [1] = start a new window) as JSON in the response message.
"""
from __future__ import annotations

import json
import math

import numpy as np
from geometry_msgs.msg import PoseStamped, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.clock import Clock as RosClock, ClockType
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure, Imu, MagneticField, NavSatFix, NavSatStatus

from quad_common import frames as F
from quad_common import msg_conv as C
from quad_common.node_base import QOS_CONTROL, QuadNode, new_message, run_node
from quad_common.params import ParamSpec
from quad_common.rotations import quat_from_euler
from quad_common.timeutil import fill_stamp, stamp_to_sec
from quad_common.types import BaroSample, GpsSample, ImuSample, MagSample, VisionSample
from quad_interfaces.msg import InnerLoopCommand, NavigationState, RotorCommand
from quad_interfaces.srv import SimCommand

from .lockstep import LOCKSTEP_PARAMS, LockstepScheduler
from .loop_monitor import LoopMonitor
from .simulator import SIM_PARAMS, Simulator

NODE_PARAMS = LOCKSTEP_PARAMS + [
    ParamSpec("seed", 0, "random seed of the sensor noise and turbulence", 0, 2**31 - 1),
    ParamSpec("initial_position", [0.0, 0.0, 0.0], "start position, map ENU (m); z is clamped to the ground", -1e4, 1e4),
    ParamSpec("initial_yaw", 0.0, "start yaw, map ENU (rad)", -7.0, 7.0),
    ParamSpec("start_landed", True, "start resting on the ground"),
    ParamSpec("raw_log", "", "MCAP file the raw sensor messages are written to as they are published, in this "
              "process (quad_common.mcap_log): every sample, whatever a subscriber drops; '' = off"),
]

#: the raw sensor topics of the raw-sensor log (what quad_bringup.replay feeds the navigation core)
RAW_LOG_TYPES = {"/imu/data_raw": "sensor_msgs/msg/Imu", "/vision/pose": "geometry_msgs/msg/PoseStamped",
                 "/gps/fix": "sensor_msgs/msg/NavSatFix", "/gps/vel": "geometry_msgs/msg/TwistStamped",
                 "/baro/pressure": "sensor_msgs/msg/FluidPressure", "/mag/field": "sensor_msgs/msg/MagneticField"}


def _ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


class SimulatorNode(QuadNode):
    """The plant's node; it is also the scheduler's sink (clock, sample, truth, truth_estimate, warn:
    quad_sim.lockstep.SimSink), converting and publishing what the scheduler hands out."""
    publishes_clock = True       # composed with sim-time nodes, it sets their clocks (node_base.share_sim_clock)

    def __init__(self, **kw):
        specs = NODE_PARAMS + [s for s in SIM_PARAMS if s.name not in {n.name for n in NODE_PARAMS}]
        super().__init__("simulator", specs, **kw)
        self.sim = Simulator(self.vehicle, {s.name: self.cfg[s.name] for s in SIM_PARAMS if s.name in self.cfg},
                             seed=self.cfg["seed"])
        self._reset_from_params()
        q = QOS_CONTROL
        pub = self.create_publisher
        self.pub = dict(imu=pub(Imu, "imu/data_raw", q), vis=pub(PoseStamped, "vision/pose", q),
                        fix=pub(NavSatFix, "gps/fix", q), gvel=pub(TwistStamped, "gps/vel", q),
                        baro=pub(FluidPressure, "baro/pressure", q), mag=pub(MagneticField, "mag/field", q),
                        truth=pub(Odometry, "ground_truth/odom", q), clock=pub(Clock, "/clock", q))
        if self.cfg["truth_estimate"]:
            self.pub.update(nav=pub(NavigationState, "nav_state", q), odom=pub(Odometry, "odom", q),
                            att=pub(Imu, "imu/data", q))
        self._msgs = {k: new_message(t) for k, t in dict(imu=Imu, vis=PoseStamped, fix=NavSatFix, gvel=TwistStamped,
                      baro=FluidPressure, mag=MagneticField, truth=Odometry, clock=Clock, att=Imu,
                      nav=NavigationState).items()}
        fix = self._msgs["fix"]
        fix.status.status, fix.status.service = NavSatStatus.STATUS_FIX, NavSatStatus.SERVICE_GPS
        fix.position_covariance_type = NavSatFix.COVARIANCE_TYPE_DIAGONAL_KNOWN
        fix.header.frame_id, self._msgs["gvel"].header.frame_id, self._msgs["baro"].header.frame_id = \
            "gps", "map", "base_link"
        self.raw_log = None
        if self.cfg["raw_log"]:
            from quad_common.mcap_log import McapLog
            self.raw_log = McapLog(self.cfg["raw_log"], RAW_LOG_TYPES, library="quad_sim.simulator_node")
        self.loop = LoopMonitor()
        self.sched = LockstepScheduler(self.sim, self.cfg, sink=self)
        sub, sch = self.create_subscription, self.sched
        sub(RotorCommand, "rotor_cmd", self._on_cmd, q)
        if sch.waits_on_inner:
            sub(InnerLoopCommand, "inner_cmd", lambda m: sch.inner_stamp(stamp_to_sec(m.header.stamp)), q)
        if sch.waits_on_estimate:
            sub(NavigationState, "nav_state", lambda m: sch.estimate_stamp(stamp_to_sec(m.header.stamp)), q)
        self.create_service(SimCommand, "sim/command", self._on_sim_command)
        # the simulator is the time source: its own pacing runs on the wall clock, never on /clock
        self.create_timer(0.001, self.sched.tick, clock=RosClock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f"simulator up: clock_mode={self.cfg['clock_mode']}, dt={self.sim.dt}")

    def _on_cmd(self, msg: RotorCommand) -> None:
        n = list(msg.n)
        if len(n) != 4 or not all(math.isfinite(x) and -1e-9 <= x <= 1.0 + 1e-9 for x in n):
            self.reject("rotor_cmd", "out of range" if len(n) == 4 and all(map(math.isfinite, n)) else "non-finite")
            return
        self.loop.answer(_ns(msg.header.stamp))
        self.sched.command(n, msg.armed, stamp_to_sec(msg.header.stamp))

    def _on_sim_command(self, req, resp):
        c, v, sim = req.command, list(req.values), self.sim
        act = {"attach_mass": lambda: sim.attach_mass(mass_kg=v[0] if v else 0.18, rotor=int(v[1]) if len(v) > 1 else 1),
               "release_mass": sim.release_mass,
               # impulse (N s, map ENU) [, at body point (m, base_link FLU)]
               "poke": lambda: sim.poke(np.asarray(F.enu_to_ned(v[:3])),
                                        at_b=np.asarray(F.frd_to_flu(v[3:6])) if len(v) >= 6 else None),
               "wind": lambda: sim.set_wind(np.asarray(F.enu_to_ned(v[:3]))),
               "dropout": lambda: sim.set_dropout(req.target, v[0] if v else 1.0),
               "reset": lambda: self._reset_from_params(v)}
        if c == "loop_stats":
            resp.success, resp.message = True, json.dumps(self.loop.stats())
            if v and v[0] > 0.5:
                self.loop.reset()
            return resp
        try:
            if c not in act:
                raise ValueError(f"unknown command '{c}'")
            act[c]()
            resp.success, resp.message = True, f"{c} done at t={sim.t:.3f}"
        except (ValueError, IndexError, TypeError, AttributeError) as e:
            resp.success, resp.message = False, f"{c} refused: {e}"
            self.reject("sim/command", "invalid")
        return resp

    def _reset_from_params(self, v=None) -> None:
        r = F.enu_to_ned(v[:3] if v and len(v) >= 3 else self.cfg["initial_position"])
        yaw = F.yaw_enu_to_ned(v[3] if v and len(v) >= 4 else self.cfg["initial_yaw"])
        try:
            self.sim.reset(r=(r[0], r[1], min(r[2], 0.0)), yaw=yaw, landed=self.cfg["start_landed"] or r[2] >= 0.0)
        except ValueError:   # too close to the ground to start airborne: start landed there
            self.sim.reset(r=(r[0], r[1], 0.0), yaw=yaw, landed=True)

    def clock(self, t: float) -> None:
        m = self._msgs["clock"]
        fill_stamp(m.clock, t)
        self.publish_clock(self.pub["clock"], m)

    def sample(self, rec) -> None:
        m, pub, kind, log = self._msgs, self.pub, type(rec), self.raw_log
        t_ns = int(round(self.sim.t * 1e9)) if log is not None else 0
        if kind is ImuSample:
            C.imu_to_msg(m["imu"], rec.t, rec.gyro, rec.accel)
            pub["imu"].publish(m["imu"])
            self.loop.sent(_ns(m["imu"].header.stamp))
            if log is not None:
                log.write("/imu/data_raw", m["imu"], t_ns)
        elif kind is VisionSample:
            C.pose_to_msg(m["vis"], rec.t_capture, rec.r, quat_from_euler(0.0, 0.0, rec.yaw))
            pub["vis"].publish(m["vis"])
            if log is not None:
                log.write("/vision/pose", m["vis"], t_ns)
        elif kind is GpsSample:
            fix = m["fix"]
            fill_stamp(fix.header.stamp, rec.t_capture)
            fix.latitude, fix.longitude, fix.altitude = rec.lat_deg, rec.lon_deg, rec.alt_m
            fix.position_covariance = [(h := rec.h_acc_m ** 2), 0.0, 0.0, 0.0, h, 0.0, 0.0, 0.0, rec.v_acc_m ** 2]
            pub["fix"].publish(fix)
            gv = m["gvel"]
            fill_stamp(gv.header.stamp, rec.t_capture)
            C.set_vector_enu(gv.twist.linear, rec.v_ned)
            pub["gvel"].publish(gv)
            if log is not None:
                log.write("/gps/fix", fix, t_ns)
                log.write("/gps/vel", gv, t_ns)
        elif kind is BaroSample:
            b = m["baro"]
            fill_stamp(b.header.stamp, rec.t)
            b.fluid_pressure = float(rec.pressure_pa)
            pub["baro"].publish(b)
            if log is not None:
                log.write("/baro/pressure", b, t_ns)
        elif kind is MagSample:
            C.magnetic_to_msg(m["mag"], rec.t, rec.field_b)
            pub["mag"].publish(m["mag"])
            if log is not None:
                log.write("/mag/field", m["mag"], t_ns)

    def truth(self, t: float, s) -> None:
        C.odom_to_msg(self._msgs["truth"], t, s.r, s.v, s.q, s.omega)
        self.pub["truth"].publish(self._msgs["truth"])

    def truth_estimate(self, rec, st) -> None:
        m = self._msgs
        # the accelerometer as the specific force, no estimated acceleration (as an unaided estimator)
        C.nav_to_msg(m["nav"], rec.t, st.r, st.v, st.q, st.omega, rec.accel, pos_std=0.0, vel_std=0.0)
        self.pub["nav"].publish(m["nav"])
        C.odom_to_msg(m["truth"], rec.t, st.r, st.v, st.q, st.omega)
        self.pub["odom"].publish(m["truth"])
        C.imu_to_msg(m["att"], rec.t, rec.gyro, rec.accel, q_ned_frd=st.q, att_cov=np.eye(3) * 1e-6)
        self.pub["att"].publish(m["att"])

    def destroy_node(self):
        if self.raw_log is not None:
            self.raw_log.close()          # drains the writer thread and finishes the file
        return super().destroy_node()

    def warn(self, text: str) -> None:
        self.get_logger().warn(text)

    def diagnostics(self) -> dict:
        ls = self.loop.stats()
        log = {"raw_log_imu": self.raw_log.counts["/imu/data_raw"]} if self.raw_log is not None else {}
        return {**self.sched.status(), **log, "loop_answer_hz": ls["answer_hz"],
                **{f"loop_latency_{k}": ls[k] for k in ("p50_ms", "p99_ms", "max_ms")}}


def main(args=None):
    raise SystemExit(run_node(SimulatorNode, args))


if __name__ == "__main__":
    main()
