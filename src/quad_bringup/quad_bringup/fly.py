"""./quad fly: bring up the simulated vehicle and the flight stack as separate processes, arm, take off,
fly a mission, land, shut everything down and print a summary (tracking RMSE / max error, loop
rates, CPU). Writes the run's MCAP bag, summary.json, per-node logs and PNG plots to --out."""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

from .missions import MISSIONS

DESIGNS = ("b2", "b1g", "b1e", "a", "g1", "g2", "h")


def parse_args(argv=None):
    from .cli.args import Parser

    p = Parser(prog="./quad fly", description=__doc__)
    p.add_argument("--mission", default="figure8", choices=MISSIONS)
    p.add_argument("--waypoints", metavar="FILE", help="waypoint file for --mission waypoints (x y z per line, map ENU)")
    p.add_argument("--sensors", default="vicon", choices=("vicon", "webcam", "gps"),
                   help="webcam: the missions are sized to its 1 x 2 m capture volume (missions.mission_size_speed)")
    p.add_argument("--design", default="b2", choices=DESIGNS)
    p.add_argument("--l1", default="on", choices=("on", "off"))
    p.add_argument("--disturbance", default="none", choices=("none", "armmass", "wind", "poke"))
    p.add_argument("--speed", type=float, default=None, help="mission peak speed (m/s)")
    p.add_argument("--clock", default="lockstep", choices=("lockstep", "realtime"))
    p.add_argument("--out", default=None, help="output folder (default runs/<time>)")
    p.add_argument("--vehicle", default="hummingbird", choices=("hummingbird", "pelican"))
    p.add_argument("--altitude", type=float, default=1.0, help="take-off height (m)")
    p.add_argument("--laps", type=float, default=1.0)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--timeout", type=float, default=600.0, help="wall-clock limit of the whole run (s)")
    p.add_argument("--no-plots", action="store_true")
    p.add_argument("--compose", nargs="+", metavar="NODE", default=None,
                   help="run these nodes together in one process (quad_bringup.container); 'all' = every "
                        "node but the simulator (and but those of other groups); a comma-separated argument "
                        "(simulator,rate_controller) is a container of its own. Default: every node its own "
                        "process, as ros2 run starts it")
    p.add_argument("--live", action="store_true",
                   help="serve the stack's topics to Foxglove beside the flight (quad_bringup.cli.live)")
    p.add_argument("--live-host", default=None, metavar="HOST",
                   help="interface the live server listens on (default 127.0.0.1; any other exposes the "
                        "vehicle's data to whoever can reach it)")
    p.add_argument("--live-port", type=int, default=None, metavar="PORT", help="live server port (default 8765)")
    v = p.add_argument_group("vehicle (quad_bringup.vehicle_fly; docs/mavlink.md)")
    v.add_argument("--link", metavar="URL", default=None,
                   help="fly a MAVLink vehicle instead of the simulator: udpin:HOST:PORT | udpout:HOST:PORT | "
                        "tcp:HOST:PORT | serial:DEVICE[:BAUD]")
    v.add_argument("--autopilot", default="auto", choices=("auto", "px4", "ardupilot", "generic"),
                   help="auto: from the vehicle's HEARTBEAT")
    v.add_argument("--estimate", default="vehicle", choices=("vehicle", "own"),
                   help="fly on the vehicle's estimate, or on our AHRS + observer fed by its IMU and the mocap")
    v.add_argument("--on-abort", default="land", choices=("land", "hold"),
                   help="flight mode on Ctrl-C or a stack failure")
    v.add_argument("--preflight-timeout", type=float, default=30.0,
                   help="wait this long for every pre-flight item to pass before refusing take-off (s)")
    v.add_argument("--min-battery", type=float, default=0.3, help="pre-flight: least battery remaining (0..1)")
    v.add_argument("--vehicle-clock", action="store_true",
                   help="the stack runs on the vehicle's clock (/clock from the bridge, use_sim_time): for "
                        "sim_vehicle --lockstep in tests and benchmarks; a real vehicle flies on this machine's clock")
    a = p.parse_args(argv)
    validate_args(a)
    return a


def validate_args(a) -> None:
    """All argument checks of ./quad fly, up front (quad_bringup.cli.args.validate_fly): a user error
    exits 2 with one line naming the argument, its value and what is allowed; nothing is started."""
    from .cli.args import UsageError, fail, validate_fly

    try:
        validate_fly(a)
    except UsageError as e:
        fail("./quad fly", e)


class Flight:
    """One flight: stack + probe + recorder + mission logic. Reused by the integration tests."""

    def __init__(self, opts, out_dir: Path, env=None, record: bool = True, restart: bool = False):
        from .stack import Stack, StackOptions

        self.args = opts
        self.out = Path(out_dir)
        self.out.mkdir(parents=True, exist_ok=True)
        ov = {k: dict(v) for k, v in (getattr(opts, "overrides", {}) or {}).items()}
        if record:
            from .replay import RAW_LOG
            # the simulator logs the raw sensor messages it publishes, in its own process: every sample
            # (this process's recorder is a subscriber and drops some under load); quad_bringup.replay reads it
            ov.setdefault("simulator", {}).setdefault("raw_log", str(self.out / RAW_LOG))
        so = StackOptions(sensors=opts.sensors, design=opts.design, l1=opts.l1 == "on", clock=opts.clock,
                          vehicle=opts.vehicle, seed=opts.seed, overrides=ov,
                          compose=tuple(getattr(opts, "compose", None) or ()))
        self.stack = Stack(so, self.out / "logs", env=env, restart=restart)
        self.record = record
        self.phase_name = "bring-up"
        from .verdict import FlightVerdict
        self.verdict = FlightVerdict(mission=getattr(opts, "mission", ""))
        self.events = []
        self.t_wall0 = time.monotonic()

    # ------------------------------------------------------------------------------------------
    def __enter__(self):
        from std_srvs.srv import SetBool

        from quad_common.node_base import QOS_CONTROL
        from quad_interfaces.srv import SimCommand

        from .stack import record_list

        n = self._start_node(use_sim_time=True)
        self.cli_arm = n.create_client(SetBool, "arm")
        self.cli_sim = n.create_client(SimCommand, "sim/command")
        from .recorder import McapRecorder
        taps = {"ground_truth/odom": (self._on_truth, 1), "odom": (self._on_odom, 5),
                "reference": (self.log.on_ref, 5), "rotor_cmd": (self.log.on_rotor, 10),
                "rate_controller/status": (self._on_status, 1)}
        self.recorder = McapRecorder(n, self.out / "flight.mcap", record_list(), qos=QOS_CONTROL, taps=taps,
                                     record=self.record)
        self.stack.wait_ready(self.probe, timeout=90.0)
        self.cpu0 = self._cpu_times()
        self.wall_ready = time.monotonic()
        return self

    def _start_node(self, use_sim_time: bool):
        """Start the stack, then this process's node (goal / trajectory publishers, flight log); returns it."""
        import rclpy
        from geometry_msgs.msg import PoseStamped
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.parameter import Parameter
        from trajectory_msgs.msg import MultiDOFJointTrajectory

        from quad_common.node_base import QOS_LATCHED

        from .flight_log import FlightLog
        from .testing import Probe

        self.stack.start()
        self.ctx = Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node("quad_fly", context=self.ctx,
                                      parameter_overrides=[Parameter("use_sim_time", value=use_sim_time)])
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.probe = Probe(self.node, self.ex)
        self.log = FlightLog()
        self.counts = {"rotor_cmd": 0, "imu": 0}
        self.last_odom = None
        self.last_truth = None
        n = self.node
        self.pub_goal = n.create_publisher(PoseStamped, "goal_pose", QOS_LATCHED)
        self.pub_traj = n.create_publisher(MultiDOFJointTrajectory, "trajectory", QOS_LATCHED)
        return n

    def __exit__(self, *exc):
        self.close()

    def close(self) -> dict:
        rcs = {}
        if getattr(self, "_closed", False):
            return rcs
        self._closed = True
        try:
            self.cpu1 = self._cpu_times()
            self.wall_end = time.monotonic()
        except Exception:  # noqa: BLE001
            pass
        rcs = self.stack.stop()
        if getattr(self, "recorder", None):
            self.counts["rotor_cmd"] = self.recorder.counts.get("/rotor_cmd", 0)
            self.recorder.close()
        if getattr(self, "ex", None):
            self.ex.shutdown()
            self.node.destroy_node()
            import rclpy
            rclpy.shutdown(context=self.ctx)
        self.returncodes = rcs
        return rcs

    # ------------------------------------------------------------------------------------------
    def _on_truth(self, m):
        self.last_truth = m
        self.log.on_truth(m)

    def _on_odom(self, m):
        self.last_odom = m
        self.log.on_odom(m)

    def _on_status(self, m):
        self.log.on_status(m)
        if self.phase_name not in ("bring-up", "arm", "disarm"):     # the supervisor's verdict in flight
            self.verdict.on_status_msg(self.now(), m.state, m.message)

    def schedule(self, t: float, fn) -> None:
        """Run fn() once sim time reaches t (disturbances, dropouts)."""
        self.events.append((t, fn))
        self.events.sort(key=lambda e: e[0])

    def now(self) -> float:
        return self.node.get_clock().now().nanoseconds * 1e-9

    def progress(self, extra: str = "") -> None:
        if sys.stderr.isatty() or os.environ.get("QUAD_PROGRESS") == "1":
            wall = time.monotonic() - self.t_wall0
            sys.stderr.write(f"\r[fly] {self.phase_name:<10} sim {self.now():7.2f} s  wall {wall:6.1f} s {extra:<30}")
            sys.stderr.flush()

    def set_phase(self, name: str) -> None:
        self.phase_name = name
        self.log.phase(self.now(), name)
        if not sys.stderr.isatty():
            print(f"[fly] phase {name} at sim t={self.now():.2f} s", file=sys.stderr, flush=True)

    def spin_sim(self, seconds: float, until=None, wall_limit: float = 300.0) -> bool:
        """Spin for ``seconds`` of sim time (or until ``until()`` is true)."""
        t_end = self.now() + seconds
        w_end = time.monotonic() + wall_limit
        while self.now() < t_end and time.monotonic() < w_end:
            self.ex.spin_once(timeout_sec=0.02)
            while self.events and self.now() >= self.events[0][0]:
                self.events.pop(0)[1]()
            if until is not None and until():
                return True
            self.progress()
            dead = [k for k, p in self.stack.group.nodes.items() if not p.running() and not p.restart]
            if dead and not getattr(self, "allow_dead", False):
                raise RuntimeError(f"node(s) died in flight: {dead}")
            self.stack.group.monitor()
        return until() if until is not None else True

    def call(self, client, req, timeout: float = 10.0):
        if not client.wait_for_service(timeout_sec=timeout):
            raise TimeoutError(f"service {client.srv_name} not available")
        fut = client.call_async(req)
        end = time.monotonic() + timeout
        while not fut.done() and time.monotonic() < end:
            self.ex.spin_once(timeout_sec=0.02)
        if not fut.done():
            raise TimeoutError(f"service {client.srv_name} did not answer")
        return fut.result()

    def arm(self, on: bool = True, retry_s: float = 10.0, wall_limit: float = 90.0) -> None:
        """Arm (retrying while the supervisor refuses: inputs not flowing yet, or the pre-arm checks
        waiting for the estimate to settle) for ``retry_s`` sim seconds (at most ``wall_limit`` wall
        seconds: a loaded machine runs the lockstep slowly), or disarm."""
        from std_srvs.srv import SetBool

        t_end = self.now() + retry_s
        w_end = time.monotonic() + wall_limit
        while True:
            r = self.call(self.cli_arm, SetBool.Request(data=on))
            if r.success:
                return
            if self.now() > t_end or time.monotonic() > w_end:
                raise RuntimeError(f"{'arming' if on else 'disarming'} refused: {r.message}")
            self.spin_sim(0.2, wall_limit=2.0)

    def sim_command(self, command: str, values=(), target: str = ""):
        from quad_interfaces.srv import SimCommand

        return self.call(self.cli_sim, SimCommand.Request(command=command, target=target, values=list(values)))

    def loop_stats(self) -> dict | None:
        """The rate loop as the simulator measured it since its start (``quad_sim.loop_monitor``: IMU samples
        published and answered by a RotorCommand of the same stamp, wall-clock latency), or None."""
        try:
            r = self.sim_command("loop_stats", [0.0])
            return json.loads(r.message) if r.success else None
        except (TimeoutError, ValueError):
            return None

    def position_enu(self, truth: bool = True):
        m = self.last_truth if truth else self.last_odom
        if m is None:
            return None
        p = m.pose.pose.position
        return (p.x, p.y, p.z)

    def goal(self, x: float, y: float, z: float, yaw: float = math.pi / 2) -> None:
        from geometry_msgs.msg import PoseStamped

        m = PoseStamped()
        m.header.frame_id = "map"
        m.pose.position.x, m.pose.position.y, m.pose.position.z = x, y, z
        m.pose.orientation.z, m.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
        self.pub_goal.publish(m)

    def near(self, target, tol: float = 0.05, vtol: float = 0.1) -> bool:
        m = self.last_truth
        if m is None:
            return False
        p, v = m.pose.pose.position, m.twist.twist.linear
        return math.dist((p.x, p.y, p.z), target) < tol and math.sqrt(v.x ** 2 + v.y ** 2 + v.z ** 2) < vtol

    def _cpu_times(self) -> dict:
        from .process_group import cpu_seconds
        out = {}
        for name, p in self.stack.group.nodes.items():
            try:
                out[name] = cpu_seconds(p.pid)
            except (OSError, IndexError, TypeError):
                out[name] = None
        return out

    # ------------------------------------------------------------------------------------------
    def takeoff(self, altitude: float, timeout: float = 15.0) -> tuple:
        self.set_phase("arm")
        flowing = self.spin_sim(60.0, wall_limit=120.0, until=lambda: self.last_truth is not None and
                                self.last_odom is not None and self.recorder.counts.get("/rotor_cmd", 0) > 10)
        if not flowing:
            raise RuntimeError("no estimate / rotor commands before arming (see the node logs)")
        p0 = self.position_enu()
        self.arm(True)
        return self.climb_to(p0, altitude, timeout)

    def climb_to(self, p0, altitude: float, timeout: float) -> tuple:
        """Armed on the ground at ``p0`` (map ENU): take off to ``altitude`` above it and settle there."""
        self.set_phase("takeoff")
        self.hover = (p0[0], p0[1], p0[2] + altitude)
        self.goal(*self.hover)
        self.spin_sim(timeout, until=lambda: self.near(self.hover, 0.05, 0.1))
        self.spin_sim(1.0)
        return self.hover

    def fly_trajectory(self, traj, lead: float = 0.3, tail: float = 2.0) -> tuple:
        from . import missions

        t_start = self.now() + lead
        self.pub_traj.publish(missions.to_msg(traj, t_start_s=t_start))
        self.set_phase("mission")
        self.spin_sim(lead)
        t0 = self.now()
        self.spin_sim(traj.duration + tail)
        return t0, self.now()

    def land(self, timeout: float = 20.0) -> None:
        self.set_phase("land")
        x, y, _ = self.position_enu()
        self.goal(x, y, 0.0)

        def landed():
            m = self.last_truth
            if m is None:
                return False
            v = m.twist.twist.linear
            return m.pose.pose.position.z < 0.12 and abs(v.z) < 0.05
        self.spin_sim(timeout, until=landed)
        self.spin_sim(0.5)
        self.set_phase("disarm")
        self.arm(False)
        self.spin_sim(0.3)

    def summary(self, t0: float, t1: float) -> dict:
        m = self.log.metrics(t0, t1)
        wall = (self.wall_end if hasattr(self, "wall_end") else time.monotonic()) - self.wall_ready
        cpu = {k: (None if self.cpu0.get(k) is None or self.cpu1.get(k) is None
                   else round((self.cpu1[k] - self.cpu0[k]) / max(wall, 1e-9), 3))
               for k in self.cpu0} if hasattr(self, "cpu1") else {}
        sim_t = self.now()
        s = {"mission": self.args.mission, "sensors": self.args.sensors, "design": self.args.design,
             "l1": self.args.l1, "disturbance": self.args.disturbance, "clock": self.args.clock,
             "vehicle": self.args.vehicle, **m, "mission_window_s": [round(t0, 3), round(t1, 3)],
             "sim_time_s": round(sim_t, 3), "wall_time_s": round(wall, 2),
             "rtf": round(sim_t / wall, 3) if wall > 0 else None,
             # what this process's recorder received (it drops some under load): not the loop rate
             "rotor_cmd_recorded_hz": round(self.recorder.counts.get("/rotor_cmd", 0) / max(sim_t, 1e-9), 1),
             "rate_loop": getattr(self, "rate_loop", None),
             "cpu_cores": cpu, "cpu_cores_total": round(sum(v for v in cpu.values() if v), 3),
             "phases": [(round(t, 3), p) for t, p in self.log.phases]}
        return s


def _rate_loop_row(st: dict | None) -> str:
    if not st or not st.get("published"):
        return "n/a"
    return (f"{100.0 * st['answered'] / st['published']:.1f} % of {st['published']} IMU samples answered; "
            f"IMU -> rotor p50 {st['p50_ms']} / p99 {st['p99_ms']} ms (wall clock)")


def print_summary(s: dict) -> None:
    rows = [("mission", f"{s['mission']} ({s['sensors']}, design {s['design']}, L1 {s['l1']}, "
                        f"disturbance {s['disturbance']}, {s['clock']})"),
            ("tracking RMSE", f"{s['rmse_m'] * 100:.2f} cm" if s["rmse_m"] is not None else "n/a"),
            ("max error", f"{s['max_err_m'] * 100:.2f} cm" if s["max_err_m"] is not None else "n/a"),
            ("rate loop", _rate_loop_row(s.get("rate_loop"))),
            ("rotor commands", f"NaN: {s['rotor_nan']}, range [{s['rotor_min']}, {s['rotor_max']}]"),
            ("sim / wall time", f"{s['sim_time_s']:.1f} s / {s['wall_time_s']:.1f} s (RTF {s['rtf']})"),
            ("CPU (cores)", f"{s['cpu_cores_total']:.2f} total: " +
             ", ".join(f"{k} {v:.2f}" for k, v in s["cpu_cores"].items() if v is not None))]
    w = max(len(k) for k, _ in rows)
    print()
    for k, v in rows:
        print(f"  {k:<{w}}  {v}")


def main(argv=None, overrides=None) -> int:
    """``overrides``: {node: {param: value}} on top of config/stack.yaml (tests)."""
    args = parse_args(argv)
    args.overrides = overrides or {}
    if args.link:
        from .vehicle_fly import main as vehicle_main
        return vehicle_main(args)
    out = Path(args.out or f"runs/{time.strftime('%Y%m%d-%H%M%S')}")
    from . import missions

    deadline = time.monotonic() + args.timeout
    if args.live:                              # the live view beside the stack (stopped at exit)
        from .cli.live import spawn
        spawn(args.live_host, args.live_port)
    fl = Flight(args, out)
    try:
        s = _fly_mission(fl, args, out, deadline, missions)
    except (RuntimeError, TimeoutError) as e:
        fl.verdict.abort(fl.now() if getattr(fl, "node", None) else 0.0, str(e), fl.phase_name)
        fl.close()
        print(f"[fly] {e}", file=sys.stderr, flush=True)
        s = None
    if s is not None:
        fl.verdict.rmse_m = s.get("rmse_m")
        s["verdict"] = fl.verdict.as_dict()
        (out / "summary.json").write_text(json.dumps(s, indent=2))
        if not args.no_plots:
            s["plots"] = fl.log.plot(out)
        print_summary(s)
        print(f"\n  run folder: {out}  (flight.mcap, summary.json, logs/, *.png)")
    print(fl.verdict.line(), flush=True)
    return fl.verdict.exit_code


def _fly_mission(fl, args, out, deadline, missions) -> dict:
    with fl:
        hover = fl.takeoff(args.altitude)
        from quad_common import frames as F

        size, speed = missions.mission_size_speed(args.sensors, args.speed)
        if size != missions.DEFAULT_SIZE:
            print(f"[fly] {args.sensors}: mission size {size} m"
                  + (f", peak speed {speed} m/s" if speed != args.speed else "") + " (inside its capture volume)",
                  file=sys.stderr, flush=True)
        traj = missions.make_trajectory(args.mission, F.enu_to_ned(hover), speed=speed,
                                        waypoints_file=args.waypoints, laps=args.laps, size=size)
        if args.disturbance == "wind":
            fl.sim_command("wind", [3.0, 0.0, 0.0])
        t_mission = fl.now()
        t_on, t_off = t_mission + 0.3 + 0.3 * traj.duration, t_mission + 0.3 + 0.7 * traj.duration
        if args.disturbance == "armmass":      # thesis §7.3: 180 g under motor 1, cut off later
            fl.schedule(t_on, lambda: fl.sim_command("attach_mass", [0.18, 1]))
            fl.schedule(t_off, lambda: fl.sim_command("release_mass"))
        elif args.disturbance == "poke":       # thesis §8.1.2.2: lateral poke
            fl.schedule(t_on, lambda: fl.sim_command("poke", [0.3, 0.0, 0.0]))
        t0, t1 = fl.fly_trajectory(traj)
        fl.land()
        fl.rate_loop = fl.loop_stats()
        if time.monotonic() > deadline:
            print("[fly] wall-clock timeout", file=sys.stderr)
        fl.verdict.done = True
        fl.close()
        return fl.summary(t0, t1)


if __name__ == "__main__":
    sys.exit(main())
