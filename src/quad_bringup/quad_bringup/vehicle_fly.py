"""``./quad fly --link URL``: fly a MAVLink vehicle (PX4, ArduPilot, or the generic / AscTec-style
vehicle) with the stack, with no manual step.

1. Layout (``config/stack.yaml`` ``vehicle_layouts``): the autopilot (``--autopilot``, or ``auto`` from
   the vehicle's HEARTBEAT) and ``--estimate`` pick the nodes: the ``mavlink_bridge`` and the parts of
   the stack that layout needs, composed in one process by default (``--compose`` overrides it), on the
   machine's clock (no simulator, no ``use_sim_time``).
2. Pre-flight checklist (printed as a table, and as one JSON line ``preflight: {...}``, also in
   ``<out>/preflight.json``): link, autopilot and firmware, command-mode verdict (GUID_OPTIONS, thrust
   scale), required streams and their measured rates, the vehicle's estimator, our estimate healthy (fresh,
   finite, at rest), battery, the vehicle's pre-arm checks. Take-off is refused (exit 3) naming every item
   still failing after ``--preflight-timeout``. A layout that needs more CPU than this process may use
   (its ``cpu_cores`` against the cores of its affinity mask) gives a warning before take-off.
3. The mission sequencer of the simulator flights (:class:`quad_bringup.fly.Flight`: take-off, the
   mission from ``quad_bringup.missions``, the same summary and MCAP bag), with the vehicle's own
   parts: flight mode for setpoints (OFFBOARD / GUIDED) and arming through the bridge's services, positions
   from the estimate the stack flies on (no truth), landing in the autopilot's LAND mode, which is what
   disarms ArduPilot (it refuses a disarm request while thrust is commanded on the ground) and PX4.
4. Safe ending: Ctrl-C (SIGINT) or any stack failure switches the vehicle to LAND (``--on-abort hold``:
   HOLD / LOITER) through the bridge before the stack stops; with LAND the sequencer waits for the
   disarm (a second Ctrl-C stops waiting). Link loss: the bridge stops sending setpoints and the vehicle's
   own failsafe acts (PX4 offboard loss COM_OF_LOSS_T / COM_OBL_RC_ACT, ArduPilot GUID_TIMEOUT then
   FS_GCS_ENABLE); the sequencer aborts the mission.
5. The verdict line (quad_bringup.verdict) and the exit code: 0 flown, 1 aborted, 3 take-off refused.
"""
from __future__ import annotations

import json
import math
import os
import signal
import sys
import time
from pathlib import Path

import yaml

from .fly import Flight, print_summary
from .verdict import FlightVerdict

#: the bridge's services and topics of every vehicle layout (config/stack.yaml vehicle_layouts)
SRV_ARM, SRV_MODE = "mavlink/arm", "mavlink/mode_{}"
#: our estimate must arrive at least this often to pass the checklist (Hz)
EST_MIN_HZ = 20.0
#: and be at rest on the ground: |v| below (m/s)
EST_MAX_SPEED = 0.3
#: flight modes in which the vehicle flies our setpoints (quad_mavlink.autopilot setpoint_modes)
SETPOINT_MODES = ("OFFBOARD", "GUIDED", "GUIDED_NOGPS")


class VehicleAbort(RuntimeError):
    """The vehicle left the mission: its mode changed, it disarmed, or the link was lost."""


# ------------------------------------------------------------------------------------------ layout
def layouts() -> dict:
    from .stack import config_dir
    return yaml.safe_load((config_dir() / "stack.yaml").read_text()).get("vehicle_layouts", {}) or {}


def choose_layout(autopilot: str, estimate: str) -> str:
    """The layout of ``config/stack.yaml`` for an autopilot (px4 | ardupilot | generic) and estimate."""
    for name, lay in layouts().items():
        if autopilot in lay.get("autopilots", ()) and lay.get("estimate") == estimate:
            return name
    raise ValueError(f"no vehicle layout for autopilot {autopilot!r} with estimate {estimate!r} in "
                     f"config/stack.yaml vehicle_layouts")


def layout_nodes(name: str, opts, url: str, vehicle_clock: bool = False) -> dict:
    """{node: spec} of a layout, in the form ``quad_bringup.stack.load_stack`` returns (the stack's own
    node entries with the layout's parameters on top)."""
    from .stack import config_dir, _subst

    doc = yaml.safe_load((config_dir() / "stack.yaml").read_text())
    lay = doc["vehicle_layouts"][name]
    subs = opts.substitutions()
    nodes = {}
    for node, extra in (lay.get("nodes") or {}).items():
        extra = extra or {}
        base = doc["nodes"].get(node, {})
        params = {k: _subst(v, subs) for k, v in (base.get("params") or {}).items()}
        params.update(extra.get("params") or {})
        params.update(opts.overrides.get(node, {}))
        # the machine's clock (there is no simulator), or the vehicle's (sim_vehicle --lockstep: /clock from the bridge)
        params["use_sim_time"] = bool(vehicle_clock)
        if node == "mavlink_bridge":
            params["url"] = url
            if vehicle_clock:
                params["time_source"] = "vehicle"
                # a lockstep vehicle's 1 Hz HEARTBEAT is 1 Hz of its time, which a loaded machine stretches
                params.setdefault("link_timeout", 10.0)
        nodes[node] = dict(package=extra.get("package", base.get("package")),
                           executable=extra.get("executable", base.get("executable")), params=params,
                           nice=int(extra.get("nice", base.get("nice", 0))),
                           rt_priority=int(extra.get("rt_priority", base.get("rt_priority", 0))), resume=False,
                           ready_topics=list(extra.get("ready_topics", base.get("ready_topics", []))))
    return nodes


def usable_cores() -> int:
    """Cores this process may run on (its affinity mask: ``taskset`` counts, not the machine's total)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def detect_autopilot(url: str, timeout: float = 10.0) -> str | None:
    """px4 | ardupilot | generic from the first autopilot HEARTBEAT on ``url`` (None: none within timeout).
    Sends our own heartbeat so that a vehicle listening on udpin learns where to send."""
    from quad_mavlink import mav
    from quad_mavlink.link import MavEndpoint

    names = {mav.MAV_AUTOPILOT_PX4: "px4", mav.MAV_AUTOPILOT_ARDUPILOTMEGA: "ardupilot",
             mav.MAV_AUTOPILOT_GENERIC: "generic"}
    ep = MavEndpoint(url, 1, 191)
    try:
        end = time.monotonic() + timeout
        nxt = 0.0
        while time.monotonic() < end:
            if time.monotonic() >= nxt:
                nxt = time.monotonic() + 0.5
                ep.send(ep.mav.heartbeat_encode(mav.MAV_TYPE_ONBOARD_CONTROLLER, mav.MAV_AUTOPILOT_INVALID, 0, 0,
                                                mav.MAV_STATE_ACTIVE))
            ep.wait(0.1)
            for m in ep.poll():
                if m.get_type() == "HEARTBEAT" and m.autopilot != mav.MAV_AUTOPILOT_INVALID:
                    return names.get(int(m.autopilot), "generic")
        return None
    finally:
        ep.close()


# ------------------------------------------------------------------------------------------ checklist
def checklist(pre: dict | None, est: dict, min_battery: float) -> list:
    """[{item, ok, detail}] from the bridge's ``mavlink/preflight`` and our estimate's health. ``ok`` None:
    not reported by the vehicle (shown, not blocking)."""
    rows = []
    if pre is None:
        return [{"item": "link", "ok": False, "detail": "no mavlink/preflight from the bridge yet"}]
    it = pre["items"]
    for key, label in (("link", "link"), ("autopilot", "autopilot + firmware"), ("command_mode", "mode verdict"),
                       ("streams", "streams + rates"), ("vehicle_estimator", "vehicle estimator")):
        rows.append({"item": label, "ok": it[key]["ok"], "detail": it[key]["detail"]})
    rows.append({"item": "our estimate", "ok": est["ok"], "detail": est["detail"]})
    b = it["battery"]
    if b["remaining"] is not None:
        ok = b["remaining"] >= min_battery
        det = f"{b['detail']} (at least {min_battery * 100:.0f} %)"
    elif b["voltage"] is not None:
        ok, det = True, f"{b['detail']} (remaining not reported: voltage only)"
    else:
        ok, det = False, b["detail"]
    rows.append({"item": "battery", "ok": ok, "detail": det})
    rows.append({"item": "arming checks", "ok": it["arming_checks"]["ok"], "detail": it["arming_checks"]["detail"]})
    return rows


def failing(rows: list) -> list:
    return [f"{r['item']}: {r['detail']}" for r in rows if r["ok"] is False]


def print_checklist(rows: list, streams: list) -> None:
    w = max(len(r["item"]) for r in rows)
    print("\n  pre-flight checklist")
    for r in rows:
        mark = {True: "ok  ", False: "FAIL", None: "n/a "}[r["ok"]]
        print(f"  [{mark}] {r['item']:<{w}}  {r['detail']}")
    for s in streams:
        if not s["ok"]:
            print(f"         {s['message']}: {s['measured_hz']} of {s['wanted_hz']:g} Hz. Fix: {s.get('fix', '')}")
    print(flush=True)


# ------------------------------------------------------------------------------------------ the flight
class VehicleFlight(Flight):
    """:class:`quad_bringup.fly.Flight` on a MAVLink vehicle: the layout's nodes, the machine's clock,
    positions from the flown estimate, mode / arm / land through the bridge."""

    def __init__(self, opts, out_dir: Path, layout: str, env=None):
        from .stack import Stack, StackOptions

        self.args = opts
        self.out = Path(out_dir)
        self.out.mkdir(parents=True, exist_ok=True)
        compose = tuple(getattr(opts, "compose", None) or ("all",))
        so = StackOptions(sensors="vicon", design=opts.design, l1=opts.l1 == "on", clock="realtime",
                          vehicle=opts.vehicle, seed=opts.seed, overrides=getattr(opts, "overrides", {}) or {},
                          compose=compose)
        self.stack = Stack(so, self.out / "logs", env=env)
        self.vehicle_clock = bool(getattr(opts, "vehicle_clock", False))
        opts.clock = "vehicle clock" if self.vehicle_clock else "realtime"
        self.stack.nodes = layout_nodes(layout, so, opts.link, self.vehicle_clock)
        self.layout = layout
        self.layout_spec = layouts()[layout]
        self.record = True
        self.phase_name = "bring-up"
        self.verdict = FlightVerdict(mission=opts.mission)
        self.events = []
        self.t_wall0 = time.monotonic()
        self.preflight_msg = None
        self.mode = ""
        self.armed_state = False
        self.link_state = "waiting"
        self.texts: list = []
        self._abort: str | None = None
        self._watch = False           # in flight: a mode change / disarm / link loss aborts
        self._odom_times: list = []
        self.sigints = 0              # Ctrl-C count (the handler only counts: rclpy's C code must not see it)
        self._sigints_seen = 0        # Ctrl-Cs already raised as KeyboardInterrupt

    def __enter__(self):
        from nav_msgs.msg import Odometry
        from std_msgs.msg import Bool, String
        from std_srvs.srv import SetBool, Trigger

        from quad_common.node_base import QOS_CONTROL, QOS_LATCHED

        from .recorder import McapRecorder
        from .stack import record_list

        n = self._start_node(use_sim_time=self.vehicle_clock)
        self.cli_arm = n.create_client(SetBool, SRV_ARM)
        self.cli_rc_arm = n.create_client(SetBool, "arm")        # motors layouts: the rate_controller's
        self.cli_mode = {m: n.create_client(Trigger, SRV_MODE.format(m)) for m in ("offboard", "land", "hold")}
        armed_topic = self.stack.nodes["mavlink_bridge"]["params"].get("armed_topic", "mavlink/armed")
        n.create_subscription(String, "mavlink/preflight", self._on_preflight, QOS_LATCHED)
        n.create_subscription(String, "mavlink/mode", self._on_mode, QOS_LATCHED)
        n.create_subscription(String, "mavlink/link_state", self._on_link, QOS_LATCHED)
        n.create_subscription(Bool, armed_topic, self._on_armed, QOS_LATCHED)
        n.create_subscription(String, "mavlink/statustext", self._on_text, 20)
        n.create_subscription(Odometry, "odom", self._on_odom_v, QOS_CONTROL)
        rec = record_list() + [{"topic": t, "type": "std_msgs/msg/String"} for t in
                               ("mavlink/preflight", "mavlink/mode", "mavlink/statustext", "mavlink/link_state")]
        taps = {"reference": (self.log.on_ref, 5), "rotor_cmd": (self.log.on_rotor, 10),
                "rate_controller/status": (self._on_status, 1)}
        self.recorder = McapRecorder(n, self.out / "flight.mcap", rec, qos=QOS_CONTROL, taps=taps, record=True)
        self.stack.wait_ready(self.probe, timeout=90.0)
        self.cpu0 = self._cpu_times()
        self.wall_ready = time.monotonic()
        self.t_ros0 = self.now()
        return self

    def rel(self) -> float:
        """Seconds since the stack was up (verdict times)."""
        return self.now() - getattr(self, "t_ros0", self.now())

    def set_phase(self, name: str) -> None:
        self.phase_name = name
        self.log.phase(self.now(), name)
        print(f"[fly] phase {name} at t={self.rel():.2f} s", file=sys.stderr, flush=True)

    def summary(self, t0: float, t1: float) -> dict:
        s = super().summary(t0, t1)
        flown = self.now() - self.t_ros0
        s["sim_time_s"] = round(flown, 3)         # here: seconds of the stack's clock since it was up
        s["rtf"] = round(flown / s["wall_time_s"], 3) if s["wall_time_s"] else None
        s["mission_window_s"] = [round(t0 - self.t_ros0, 3), round(t1 - self.t_ros0, 3)]
        s["phases"] = [(round(t - self.t_ros0, 3), p) for t, p in self.log.phases]
        return s

    # ---- vehicle state ------------------------------------------------------------------
    def _on_preflight(self, m):
        try:
            self.preflight_msg = json.loads(m.data)
        except ValueError:
            pass

    def _on_mode(self, m):
        prev, self.mode = self.mode, m.data
        if self._watch and m.data not in SETPOINT_MODES:
            self._set_abort(f"the vehicle left {prev} for {m.data} (its failsafe, or a pilot / ground station)")

    def _on_link(self, m):
        self.link_state = m.data
        if self._watch and m.data == "lost":
            self._set_abort("MAVLink link lost: the vehicle's own failsafe acts")

    def _on_armed(self, m):
        prev, self.armed_state = self.armed_state, bool(m.data)
        if self._watch and prev and not m.data:
            self._set_abort("the vehicle disarmed in flight")

    def _on_text(self, m):
        self.texts.append((self.now(), m.data))
        if "failsafe" in m.data.lower() and self._watch:
            self.verdict.on_state(self.rel(), "FALLBACK_HOVER", f"vehicle: {m.data}")

    def _set_abort(self, why: str) -> None:
        if self._abort is None:
            self._abort = why

    def _on_odom_v(self, m):
        # the estimate the stack flies on is the position source (no truth on a vehicle)
        self.last_odom = self.last_truth = m
        self.log.on_odom(m)
        self.log.on_truth(m)
        t = self.now()            # the stack's clock (the vehicle's with --vehicle-clock)
        self._odom_times.append(t)
        if len(self._odom_times) > 400:
            del self._odom_times[:200]

    def spin_sim(self, seconds: float, until=None, wall_limit: float = 300.0) -> bool:
        """Flight.spin_sim (the machine's clock here) that stops on a vehicle abort."""
        self._raise_on_sigint()           # a Ctrl-C that arrived between two spins is not lost
        res = super().spin_sim(seconds, until=lambda: self._abort is not None or self.sigints > self._sigints_seen or
                               (until() if until else False), wall_limit=wall_limit)
        self._raise_on_sigint()
        if self._abort is not None and self._watch:
            raise VehicleAbort(self._abort)
        return res

    def _raise_on_sigint(self) -> None:
        if self.sigints > self._sigints_seen:
            self._sigints_seen = self.sigints
            raise KeyboardInterrupt

    # ---- checklist -----------------------------------------------------------------------
    def estimate_health(self) -> dict:
        now = self.now()
        recent = [t for t in self._odom_times if t > now - 1.0]
        m = self.last_odom
        if m is None:
            return {"ok": False, "detail": "no estimate on odom"}
        p, v = m.pose.pose.position, m.twist.twist.linear
        vals = (p.x, p.y, p.z, v.x, v.y, v.z)
        if not all(math.isfinite(x) for x in vals):
            return {"ok": False, "detail": "estimate not finite"}
        speed = math.sqrt(v.x ** 2 + v.y ** 2 + v.z ** 2)
        ok = len(recent) >= EST_MIN_HZ and speed < EST_MAX_SPEED
        src = "the vehicle's" if self.layout_spec.get("estimate") == "vehicle" else "ours (AHRS + observer)"
        return {"ok": ok, "detail": f"{src}: {len(recent)} Hz (at least {EST_MIN_HZ:g}), |v| {speed:.2f} m/s "
                                    f"(below {EST_MAX_SPEED:g}: at rest)"}

    def run_checklist(self, timeout: float, min_battery: float) -> tuple:
        """Wait up to ``timeout`` for every item to pass; returns (passed, rows, streams)."""
        end = time.monotonic() + timeout
        rows, streams = [], []
        stable = 0
        while True:
            self.spin_sim(0.5, wall_limit=1.0)
            rows = checklist(self.preflight_msg, self.estimate_health(), min_battery)
            streams = (self.preflight_msg or {}).get("streams", [])
            stable = stable + 1 if not failing(rows) else 0
            if stable >= 2 or time.monotonic() > end:       # (two passes in a row: rates settled)
                break
        return not failing(rows), rows, streams

    def cpu_warning(self) -> str | None:
        need = float(self.layout_spec.get("cpu_cores", 0.0))
        have = usable_cores()
        if need > have:
            return (f"layout {self.layout} needs about {need:g} cores (measured, config/stack.yaml) and this process "
                    f"may use {have}: expect late setpoints and supervisor fallbacks")
        return None

    # ---- vehicle commands ----------------------------------------------------------------
    def set_mode(self, name: str, tries: int = 5) -> str:
        from std_srvs.srv import Trigger
        msg = ""
        for _ in range(tries):
            r = self.call(self.cli_mode[name], Trigger.Request(), timeout=10.0)
            msg = r.message
            if r.success:
                return msg
            self.spin_sim(0.5, wall_limit=1.0)
        raise RuntimeError(f"mode {name} refused: {msg}")

    def arm_vehicle(self, retry_s: float = 10.0) -> None:
        from std_srvs.srv import SetBool
        end = time.monotonic() + retry_s
        while True:
            r = self.call(self.cli_arm, SetBool.Request(data=True), timeout=10.0)
            if r.success:
                break
            if time.monotonic() > end:
                raise RuntimeError(f"arming refused: {r.message} {self.texts[-1][1] if self.texts else ''}")
            self.spin_sim(0.3, wall_limit=1.0)
        if "rate_controller" in self.stack.nodes:         # motors layouts: our supervisor arms too
            cli, self.cli_arm = self.cli_arm, self.cli_rc_arm
            try:
                Flight.arm(self, True)
            finally:
                self.cli_arm = cli

    def takeoff(self, altitude: float, timeout: float = 15.0) -> tuple:
        self.set_phase("arm")
        p0 = self.position_enu()
        self.set_mode("offboard")
        self.spin_sim(0.3, wall_limit=2.0)
        self.arm_vehicle()
        self.spin_sim(0.5, until=lambda: self.armed_state, wall_limit=3.0)
        self._watch = True
        return self.climb_to(p0, altitude, timeout)

    def land(self, timeout: float = 30.0) -> None:
        """Back to the hover point, then the autopilot's LAND mode, which descends, detects the touch-down
        and disarms (the only way ArduPilot disarms with thrust commanded)."""
        self.set_phase("land")
        self.goal(*self.hover)
        self.spin_sim(5.0, until=lambda: self.near(self.hover, 0.1, 0.2))
        self._watch = False
        self.set_mode("land")
        self.spin_sim(timeout, until=lambda: not self.armed_state)
        self.set_phase("disarm")
        if self.armed_state:
            raise RuntimeError(f"still armed {timeout:g} s after LAND")

    def safe_end(self, mode: str) -> str:
        """Ctrl-C / stack failure: switch to LAND (or HOLD) while the bridge still runs; with LAND wait for
        the disarm (Ctrl-C again stops waiting)."""
        self._watch = False
        self._abort = None
        if not self.armed_state:
            return "vehicle not armed"
        try:
            msg = self.set_mode(mode, tries=3)
        except (RuntimeError, TimeoutError) as e:
            return f"could not switch to {mode.upper()} ({e}): the vehicle's failsafe acts when setpoints stop"
        if mode != "land":
            return f"vehicle in HOLD ({msg})"
        print(f"[fly] LAND: waiting for the vehicle to land and disarm (Ctrl-C again: stop waiting)", file=sys.stderr,
              flush=True)
        try:
            self.spin_sim(60.0, until=lambda: not self.armed_state)
        except KeyboardInterrupt:
            return "LAND commanded; stopped waiting for the disarm"
        return "landed and disarmed in LAND" if not self.armed_state else "LAND commanded; still armed"


def main(args) -> int:
    from . import missions
    from quad_common import frames as F

    out = Path(args.out or f"runs/{time.strftime('%Y%m%d-%H%M%S')}")
    out.mkdir(parents=True, exist_ok=True)
    ap = args.autopilot
    if ap == "auto":
        ap = detect_autopilot(args.link)
        if ap is None:
            v = FlightVerdict(mission=args.mission)
            v.refuse([f"link: no autopilot HEARTBEAT on {args.link} within 10 s"])
            print(v.line(), flush=True)
            return v.exit_code
        print(f"[fly] autopilot: {ap} (HEARTBEAT)", file=sys.stderr, flush=True)
    layout = choose_layout(ap, args.estimate)
    print(f"[fly] vehicle layout {layout}: {', '.join(layouts()[layout]['nodes'])}", file=sys.stderr, flush=True)
    fl = VehicleFlight(args, out, layout)
    verdict = fl.verdict
    s = None
    prev_int = signal.getsignal(signal.SIGINT)

    def _on_sigint(*_):
        # counted here, raised as KeyboardInterrupt by the sequencer's spin (a KeyboardInterrupt inside rclpy's
        # C++ callbacks would come out as an unrelated error)
        fl.sigints += 1
    signal.signal(signal.SIGINT, _on_sigint)
    try:
        with fl:
            ok, rows, streams = fl.run_checklist(args.preflight_timeout, args.min_battery)
            print_checklist(rows, streams)
            pre = {"ok": ok, "layout": layout, "items": rows, "streams": streams,
                   "autopilot": (fl.preflight_msg or {}).get("autopilot"),
                   "firmware": (fl.preflight_msg or {}).get("firmware"),
                   "thrust_full_scale_n": (fl.preflight_msg or {}).get("full_scale_n")}
            (out / "preflight.json").write_text(json.dumps(pre, indent=1))
            print("preflight: " + json.dumps(pre), flush=True)
            if not ok:
                verdict.refuse(failing(rows))
            else:
                warn = fl.cpu_warning()
                if warn:
                    print(f"[fly] WARNING: {warn}", file=sys.stderr, flush=True)
                try:
                    hover = fl.takeoff(args.altitude)
                    size, speed = missions.mission_size_speed(args.sensors, args.speed)
                    traj = missions.make_trajectory(args.mission, F.enu_to_ned(hover), speed=speed,
                                                    waypoints_file=args.waypoints, laps=args.laps, size=size)
                    t0, t1 = fl.fly_trajectory(traj)
                    fl.land()
                    verdict.done = True
                    fl.close()
                    s = fl.summary(t0, t1)
                except KeyboardInterrupt:
                    verdict.abort(fl.rel(), "Ctrl-C", fl.phase_name)
                    print(f"[fly] Ctrl-C: {fl.safe_end(args.on_abort)}", file=sys.stderr, flush=True)
                except (RuntimeError, TimeoutError) as e:       # VehicleAbort, a dead node, a refused command
                    verdict.abort(fl.rel(), str(e), fl.phase_name)
                    print(f"[fly] {e}: {fl.safe_end(args.on_abort)}", file=sys.stderr, flush=True)
    except KeyboardInterrupt:
        verdict.abort(0.0, "Ctrl-C during the bring-up", fl.phase_name)
    except (RuntimeError, TimeoutError) as e:
        verdict.abort(0.0, f"bring-up failed: {str(e).splitlines()[0]}", fl.phase_name)
        print(f"[fly] {e}", file=sys.stderr, flush=True)
    finally:
        fl.close()
        signal.signal(signal.SIGINT, prev_int)
    if s is not None:
        verdict.rmse_m = s.get("rmse_m")
        s.update({"layout": layout, "autopilot": ap, "estimate": args.estimate, "link": args.link,
                  "tracking_on": "the flown estimate (no truth on a vehicle)", "verdict": verdict.as_dict()})
        (out / "summary.json").write_text(json.dumps(s, indent=2))
        if not args.no_plots:
            s["plots"] = fl.log.plot(out)
        print_summary(s)
        print(f"\n  run folder: {out}  (flight.mcap, summary.json, preflight.json, logs/, *.png)")
    print(verdict.line(), flush=True)
    return verdict.exit_code
