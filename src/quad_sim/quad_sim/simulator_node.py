"""`simulator` node: the high-fidelity plant (quad_sim.simulator) on ROS 2 topics.

Subscribes
    rotor_cmd  quad_interfaces/RotorCommand   normalised rotor speeds (NaN / out of range: rejected, counted)
Publishes (ENU/FLU, REP-103)
    imu/data_raw         sensor_msgs/Imu            gyro + specific force, base_link, at imu_rate
    vision/pose          geometry_msgs/PoseStamped  stamped with the capture time, published at delivery (latency)
    gps/fix              sensor_msgs/NavSatFix      stamped with the capture time
    gps/vel              geometry_msgs/TwistStamped world velocity (map ENU)
    baro/pressure        sensor_msgs/FluidPressure
    mag/field            sensor_msgs/MagneticField  base_link, tesla
    ground_truth/odom    nav_msgs/Odometry          truth (map -> base_link)
    nav_state, odom, imu/data                       with ``truth_estimate``: the truth as the estimate
    /clock               rosgraph_msgs/Clock        sim time (both clock modes)
Service
    sim/command          quad_interfaces/SimCommand disturbances, dropouts, reset, loop_stats

Loop timing: every IMU sample's publication wall time is matched with the arrival of the
RotorCommand answering it (same stamp), so the plant itself measures the closed sensor -> controller
-> actuator loop (quad_sim.loop_monitor): answers per wall second and latency percentiles in
/diagnostics, and for a window on request: ``loop_stats`` (values [1] = start a new window) answers
with the window's figures as JSON in the response message.

Clock modes
    realtime  physics paced by the wall clock (``speed`` x real time).
    lockstep  after each IMU sample the sim waits until a RotorCommand stamped with that sample's
              time (or later) arrives, then advances one IMU period; a wait longer than
              ``lockstep_timeout`` (wall seconds) is counted and the sim goes on with the held
              command. Before the first command arrives the sim runs in real time, so nodes can
              discover each other. Once they publish, the position loop's ``inner_cmd`` and the
              estimate (``nav_state``) must also keep within a few ms of the sim (``lockstep_sync_*``),
              so every node of the chain runs at the sim's pace however loaded the machine is.
A command older than ``cmd_timeout`` (sim time) is stale: the sim holds the last command and counts it.
"""
from __future__ import annotations

import json
import math
import time

import numpy as np
from geometry_msgs.msg import PoseStamped, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure, Imu, MagneticField, NavSatFix, NavSatStatus

from quad_common import frames as F
from quad_common import msg_conv as C
from quad_common.node_base import QOS_CONTROL, QuadNode, new_message, run_node
from quad_common.params import ParamSpec
from quad_common.rotations import quat_from_euler
from quad_common.timeutil import fill_stamp, stamp_to_sec
from quad_interfaces.msg import NavigationState, RotorCommand
from quad_interfaces.srv import SimCommand

from .loop_monitor import LoopMonitor
from .simulator import SIM_SPECS, Simulator

NODE_SPECS = [
    ParamSpec("clock_mode", "realtime", "realtime: wall-clock paced; lockstep: advance after each command",
              choices=("realtime", "lockstep")),
    ParamSpec("speed", 1.0, "real-time factor target in realtime mode", 0.05, 20.0),
    ParamSpec("lockstep_timeout", 0.5, "wall seconds to wait for a command in lockstep before going on", 0.001, 10.0),
    ParamSpec("cmd_timeout", 0.05, "a command older than this (sim s) is stale: hold the last one", 0.001, 5.0),
    ParamSpec("truth_rate", 100.0, "ground-truth odometry rate (Hz)", 1.0, 1000.0),
    ParamSpec("seed", 0, "random seed of the sensor noise and turbulence", 0, 2**31 - 1),
    ParamSpec("initial_position", [0.0, 0.0, 0.0], "start position, map ENU (m); z is clamped to the ground", -1e4, 1e4),
    ParamSpec("initial_yaw", 0.0, "start yaw, map ENU (rad)", -7.0, 7.0),
    ParamSpec("start_landed", True, "start resting on the ground"),
    ParamSpec("clock_rate", 1000.0, "/clock publication rate (Hz of sim time); nodes time their work from message "
              "stamps, so lockstep runs can publish it less often", 10.0, 1000.0),
    ParamSpec("lockstep_window", 1, "lockstep: IMU samples the sim may run ahead of the last answered one "
              "(1 = strict lockstep, the default; 2 pipelines sim and controllers at the price of one sample "
              "of actuation delay and, measured, 3-4x the figure-eight error over DDS)", 1, 10),
    ParamSpec("lockstep_sync_inner", True, "lockstep also waits for the position loop: inner_cmd may lag at most "
              "lockstep_max_lag behind the IMU"),
    ParamSpec("lockstep_max_lag", 0.002, "largest lag of inner_cmd behind sim time in lockstep (s); 0.002 = one "
              "period of the 500 Hz position loop (measured: 0.004 s already adds 60 % to the figure-eight error)",
              0.001, 1.0),
    ParamSpec("lockstep_sync_odom", True, "lockstep also waits for the state estimate: nav_state may lag at most "
              "lockstep_odom_max_lag behind sim time. Without it the estimators (AHRS -> observer) starve on a "
              "loaded machine while the sim and the rate loop run ahead (before the position loop publishes), "
              "and vision then arrives in their future (measured: an observer 0.5 s behind diverged on the ground)"),
    ParamSpec("lockstep_odom_max_lag", 0.006, "largest lag of the estimate (nav_state) behind sim time in lockstep (s): the AHRS "
              "output period plus the observer's (500 Hz each) and one IMU sample", 0.001, 1.0),
    ParamSpec("truth_estimate", False, "also publish the truth as the estimate (nav_state, odom, imu/data): fly on true states"),
    ParamSpec("truth_estimate_rate", 500.0, "rate of the truth estimate (Hz)", 1.0, 1000.0),
    ParamSpec("sim_duration", 0.0, "stop the simulation after this sim time (s), 0 = run forever", 0.0, 1e6),
]


class SimulatorNode(QuadNode):
    publishes_clock = True       # composed with sim-time nodes, it sets their clocks (node_base.share_sim_clock)

    def __init__(self, **kw):
        specs = NODE_SPECS + [s for s in SIM_SPECS if s.name not in {n.name for n in NODE_SPECS}]
        super().__init__("simulator", specs, **kw)
        sim_params = {s.name: self.cfg[s.name] for s in SIM_SPECS if s.name in self.cfg}
        self.sim = Simulator(self.vehicle, sim_params, seed=self.cfg["seed"])
        self._reset_from_params()
        q = QOS_CONTROL
        self.pub_imu = self.create_publisher(Imu, "imu/data_raw", q)
        self.pub_vis = self.create_publisher(PoseStamped, "vision/pose", q)
        self.pub_fix = self.create_publisher(NavSatFix, "gps/fix", q)
        self.pub_gvel = self.create_publisher(TwistStamped, "gps/vel", q)
        self.pub_baro = self.create_publisher(FluidPressure, "baro/pressure", q)
        self.pub_mag = self.create_publisher(MagneticField, "mag/field", q)
        self.pub_truth = self.create_publisher(Odometry, "ground_truth/odom", q)
        self.pub_clock = self.create_publisher(Clock, "/clock", q)
        if self.cfg["truth_estimate"]:
            self.pub_nav = self.create_publisher(NavigationState, "nav_state", q)
            self.pub_odom = self.create_publisher(Odometry, "odom", q)
            self.pub_att = self.create_publisher(Imu, "imu/data", q)
            self._est_next = 0.0
        self.create_subscription(RotorCommand, "rotor_cmd", self._on_cmd, q)
        self.inner_stamp = -1.0
        self.got_inner = False
        if self.cfg["clock_mode"] == "lockstep" and self.cfg["lockstep_sync_inner"]:
            from quad_interfaces.msg import InnerLoopCommand
            self.create_subscription(InnerLoopCommand, "inner_cmd", self._on_inner, q)
        self.odom_stamp = -1.0
        self.got_odom = False
        if self.cfg["clock_mode"] == "lockstep" and self.cfg["lockstep_sync_odom"] and not self.cfg["truth_estimate"]:
            self.create_subscription(NavigationState, "nav_state", self._on_odom_sync, q)
        self._clock_next = 0.0
        self.create_service(SimCommand, "sim/command", self._on_sim_command)
        self.n_cmd = np.zeros(4)
        self.cmd_stamp = -1.0            # sim time the held command answers
        self.cmd_received_at = -1.0      # sim time it arrived
        self.got_command = False
        self.stale_events = 0
        self.stale = False
        self.lockstep_timeouts = 0
        self.last_imu_t = -1.0
        self.loop = LoopMonitor()
        self._truth_next = 0.0
        self._msgs = {k: new_message(t) for k, t in dict(imu=Imu, vis=PoseStamped, fix=NavSatFix, gvel=TwistStamped,
                                                          baro=FluidPressure, mag=MagneticField, truth=Odometry,
                                                          clock=Clock, att=Imu, nav=NavigationState).items()}
        self._wall0 = time.monotonic()
        self._sim0 = self.sim.t
        self._last_advance = time.monotonic()
        self._outage = None      # lockstep: (wall, sim t, waited on inner_cmd, waited on nav_state) when a node went silent
        imu_rate = self.cfg.get("imu_rate_hz", 1000.0)
        self._window_s = (self.cfg["lockstep_window"] - 1) / imu_rate
        # the simulator is the time source: its own pacing runs on the wall clock, never on /clock
        self.create_timer(0.001, self._tick, clock=RosClock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f"simulator up: clock_mode={self.cfg['clock_mode']}, dt={self.sim.dt}")

    # ------------------------------------------------------------------ inputs
    def _on_cmd(self, msg: RotorCommand) -> None:
        n = list(msg.n)
        if len(n) != 4 or not all(math.isfinite(x) for x in n):
            self.reject("rotor_cmd", "non-finite")
            return
        if any(x < -1e-9 or x > 1.0 + 1e-9 for x in n):
            self.reject("rotor_cmd", "out of range")
            return
        self.n_cmd[:] = n if msg.armed else (0.0, 0.0, 0.0, 0.0)
        st = msg.header.stamp
        self.loop.answer(st.sec * 1_000_000_000 + st.nanosec)
        self.cmd_stamp = stamp_to_sec(st)
        self.cmd_received_at = self.sim.t
        self.got_command = True
        self._maybe_advance()

    def _on_inner(self, msg) -> None:
        self.inner_stamp = stamp_to_sec(msg.header.stamp)
        self.got_inner = True
        self._maybe_advance()

    def _on_odom_sync(self, msg) -> None:
        self.odom_stamp = stamp_to_sec(msg.header.stamp)
        self.got_odom = True
        self._maybe_advance()

    def _lockstep_ready(self) -> bool:
        if self.cmd_stamp < self.last_imu_t - self._window_s - 1e-9:
            return False
        if self.got_inner and self.inner_stamp < self.sim.t - self.cfg["lockstep_max_lag"]:
            return False
        if self.got_odom and self.odom_stamp < self.sim.t - self.cfg["lockstep_odom_max_lag"]:
            return False
        o = self._outage
        if o is not None:
            wall0, sim0, inner, odom = o
            if (self.got_inner or not inner) and (self.got_odom or not odom):
                self._outage = None             # every node it waited on is back
            elif self.sim.t - sim0 >= (time.monotonic() - wall0) * self.cfg["speed"]:
                return False                    # paced to the wall clock (``_tick``)
        return True

    def _maybe_advance(self) -> None:
        if self.cfg["clock_mode"] != "lockstep" or not self.got_command:
            return
        n = 0
        while self._lockstep_ready() and n < self.cfg["lockstep_window"]:
            if self.cfg["sim_duration"] > 0.0 and self.sim.t >= self.cfg["sim_duration"]:
                return
            self._advance_to_next_imu()
            n += 1

    def _on_sim_command(self, req, resp):
        c, v = req.command, list(req.values)
        try:
            if c == "attach_mass":
                self.sim.attach_mass(mass_kg=v[0] if v else 0.18, rotor=int(v[1]) if len(v) > 1 else 1)
            elif c == "release_mass":
                self.sim.release_mass()
            elif c == "poke":      # impulse (N s, map ENU) [, at body point (m, base_link FLU)]
                at = np.asarray(F.frd_to_flu(v[3:6])) if len(v) >= 6 else None
                self.sim.poke(np.asarray(F.enu_to_ned(v[:3])), at_b=at)
            elif c == "wind":
                self.sim.set_wind(np.asarray(F.enu_to_ned(v[:3])))
            elif c == "dropout":
                self.sim.set_dropout(req.target, v[0] if v else 1.0)
            elif c == "reset":
                self._reset_from_params(v)
            elif c == "loop_stats":
                resp.success, resp.message = True, json.dumps(self.loop.stats())
                if v and v[0] > 0.5:
                    self.loop.reset()
                return resp
            else:
                raise ValueError(f"unknown command '{c}'")
            resp.success, resp.message = True, f"{c} done at t={self.sim.t:.3f}"
        except (ValueError, IndexError, TypeError, AttributeError) as e:
            resp.success, resp.message = False, f"{c} refused: {e}"
            self.reject("sim/command", "invalid")
        return resp

    def _reset_from_params(self, v=None) -> None:
        p = v[:3] if v and len(v) >= 3 else self.cfg["initial_position"]
        yaw = v[3] if v and len(v) >= 4 else self.cfg["initial_yaw"]
        r = F.enu_to_ned(p)
        landed = self.cfg["start_landed"] or r[2] >= 0.0
        try:
            self.sim.reset(r=(r[0], r[1], min(r[2], 0.0)), yaw=F.yaw_enu_to_ned(yaw), landed=landed)
        except ValueError:   # too close to the ground to start airborne: start landed there
            self.sim.reset(r=(r[0], r[1], 0.0), yaw=F.yaw_enu_to_ned(yaw), landed=True)

    # ------------------------------------------------------------------ stepping
    def _tick(self) -> None:
        if self.cfg["sim_duration"] > 0.0 and self.sim.t >= self.cfg["sim_duration"]:
            return
        if self.cfg["clock_mode"] == "lockstep" and self.got_command:
            if self._outage is not None:
                self._maybe_advance()       # a node of the chain is missing: the world runs in real time
            if time.monotonic() - self._last_advance > self.cfg["lockstep_timeout"]:
                self.lockstep_timeouts += 1
                if (self.got_inner or self.got_odom) and self._outage is None:
                    # a node it waited on went silent (killed, restarting): until it is back the sim runs at
                    # most in real time (x speed), as the vehicle does; racing ahead at the rate loop's pace
                    # would turn a restart's wall seconds into several times as many sim seconds of fallback
                    self._outage = (time.monotonic(), self.sim.t, self.got_inner, self.got_odom)
                self.got_inner = False      # stop waiting on the position loop until it is back
                self.got_odom = False       # and on the estimator (killed, or not started yet)
                if self.lockstep_timeouts == 1 or self.lockstep_timeouts % 100 == 0:
                    self.get_logger().warn(f"lockstep: no command within {self.cfg['lockstep_timeout']} s "
                                           f"({self.lockstep_timeouts} timeouts), going on with the held command")
                self._advance_to_next_imu()
            return
        target = self._sim0 + (time.monotonic() - self._wall0) * self.cfg["speed"]
        n = 0
        while self.sim.t < target and n < 200:
            imu_t = self.last_imu_t
            self._step_once()
            n += 1
            if self.last_imu_t != imu_t and self.sim.t < target:
                # catching up after a late tick: composed with the stack, the rate loop answers this IMU
                # sample before the next step (as it would between two ticks), instead of every catch-up
                # step flying the old command and all but the last sample going unanswered
                self.deliver_now()
        if n == 200:  # fell behind: do not try to catch up unboundedly
            self._wall0 = time.monotonic()
            self._sim0 = self.sim.t

    def _advance_to_next_imu(self) -> None:
        """Lockstep: advance physics until the next IMU sample has been published."""
        imu_t = self.last_imu_t
        guard = 0
        while self.last_imu_t == imu_t and guard < 100000:
            self._step_once()
            guard += 1
        self._last_advance = time.monotonic()
        self._wall0 = self._last_advance
        self._sim0 = self.sim.t

    def _step_once(self) -> None:
        sim = self.sim
        stale = self.got_command and (sim.t - max(self.cmd_received_at, self.cmd_stamp)) > self.cfg["cmd_timeout"]
        if stale and not self.stale:
            self.stale_events += 1
            self.get_logger().warn(f"rotor command stale at t={sim.t:.3f}: holding the last command")
        self.stale = stale
        sim.step(self.n_cmd)
        t = sim.t
        m = self._msgs
        if t >= self._clock_next - 1e-9:
            self._clock_next = t + 1.0 / self.cfg["clock_rate"]
            fill_stamp(m["clock"].clock, t)
            self.publish_clock(self.pub_clock, m["clock"])
        for rec in sim.measurements:
            kind = type(rec).__name__
            if kind == "ImuSample":
                C.imu_to_msg(m["imu"], rec.t, rec.gyro, rec.accel)
                if self.cfg["truth_estimate"] and rec.t >= self._est_next - 1e-9:
                    self._est_next = rec.t + 1.0 / self.cfg["truth_estimate_rate"]
                    st = sim.state
                    # the accelerometer as the specific force, no estimated acceleration (as an unaided estimator)
                    C.nav_to_msg(m["nav"], rec.t, st.r, st.v, st.q, st.omega, rec.accel, pos_std=0.0, vel_std=0.0)
                    self.pub_nav.publish(m["nav"])
                    C.odom_to_msg(m["truth"], rec.t, st.r, st.v, st.q, st.omega)
                    self.pub_odom.publish(m["truth"])
                    att = m["att"]
                    C.imu_to_msg(att, rec.t, rec.gyro, rec.accel, q_ned_frd=st.q, att_cov=np.eye(3) * 1e-6)
                    self.pub_att.publish(att)
                self.pub_imu.publish(m["imu"])
                st = m["imu"].header.stamp
                self.loop.sent(st.sec * 1_000_000_000 + st.nanosec)
                self.last_imu_t = rec.t
            elif kind == "VisionSample":
                C.pose_to_msg(m["vis"], rec.t_capture, rec.r, quat_from_euler(0.0, 0.0, rec.yaw))
                self.pub_vis.publish(m["vis"])
            elif kind == "GpsSample":
                fix = m["fix"]
                fill_stamp(fix.header.stamp, rec.t_capture)
                fix.header.frame_id = "gps"
                fix.status.status = NavSatStatus.STATUS_FIX
                fix.status.service = NavSatStatus.SERVICE_GPS
                fix.latitude, fix.longitude, fix.altitude = rec.lat_deg, rec.lon_deg, rec.alt_m
                h, vv = rec.h_acc_m ** 2, rec.v_acc_m ** 2
                fix.position_covariance = [h, 0.0, 0.0, 0.0, h, 0.0, 0.0, 0.0, vv]
                fix.position_covariance_type = NavSatFix.COVARIANCE_TYPE_DIAGONAL_KNOWN
                self.pub_fix.publish(fix)
                gv = m["gvel"]
                fill_stamp(gv.header.stamp, rec.t_capture)
                gv.header.frame_id = "map"
                C.set_vector_enu(gv.twist.linear, rec.v_ned)
                self.pub_gvel.publish(gv)
            elif kind == "BaroSample":
                b = m["baro"]
                fill_stamp(b.header.stamp, rec.t)
                b.header.frame_id = "base_link"
                b.fluid_pressure = float(rec.pressure_pa)
                self.pub_baro.publish(b)
            elif kind == "MagSample":
                C.magnetic_to_msg(m["mag"], rec.t, rec.field_b)
                self.pub_mag.publish(m["mag"])
        if t >= self._truth_next:
            self._truth_next = t + 1.0 / self.cfg["truth_rate"]
            s = sim.state
            C.odom_to_msg(m["truth"], t, s.r, s.v, s.q, s.omega)
            self.pub_truth.publish(m["truth"])

    def diagnostics(self) -> dict:
        ls = self.loop.stats()
        return {"sim_time": f"{self.sim.t:.3f}", "stale_events": self.stale_events, "stale": self.stale,
                "lockstep_timeouts": self.lockstep_timeouts, "clock_mode": self.cfg["clock_mode"],
                "loop_answer_hz": ls["answer_hz"], "loop_latency_p50_ms": ls["p50_ms"],
                "loop_latency_p99_ms": ls["p99_ms"], "loop_latency_max_ms": ls["max_ms"]}


def main(args=None):
    raise SystemExit(run_node(SimulatorNode, args))


if __name__ == "__main__":
    main()
