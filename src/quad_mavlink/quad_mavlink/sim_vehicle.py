"""`sim_vehicle`: the project's simulator as a MAVLink vehicle (a ROS-free process, like PX4's SIH).

    sim_vehicle [--link udpin:127.0.0.1:14540] [--gcs udpout:127.0.0.1:14550 | none]
                [--vehicle hummingbird | PATH.yaml] [--sim KEY=VALUE ...] [--set KEY=VALUE ...]
                [--seed N] [--signing-key FILE] [--gcs-signing-key FILE] [--duration S]
                [--stats-file PATH] [--stats-samples] [--truth-log PATH] [--truth-rate HZ] [--allow-remote]
                [--max-lag-ms MS] [--lockstep] [--lockstep-max-lag S] [--lockstep-timeout S] [--nice N]

Two endpoints: ``--link`` for the companion computer / bridge (full-rate HIGHRES_IMU, setpoints)
and ``--gcs`` for a ground station (ATTITUDE, LOCAL_POSITION_NED, GPS, HEARTBEAT, SYS_STATUS at
``gcs_rate``; commands and setpoints are accepted from both). Both must be loopback addresses
unless ``--allow-remote``. ``--sim`` sets simulator parameters (``quad_sim.simulator.SIM_PARAMS``),
``--set`` the vehicle-autopilot parameters (:data:`quad_mavlink.vehicle_core.VEHICLE_PARAMS`);
values are YAML (``--sim gps_enabled=true --set autopilot=px4``).

Real time: the 1 ms physics step is paced by the monotonic wall clock; the vehicle's boot clock
(message stamps, TIMESYNC answers) is that paced clock. When the process falls more than
``--max-lag-ms`` (10 ms) behind, it re-bases (counted as ``overruns``) instead of bursting the
missed steps: a burst of IMU samples only queues up in the controllers, and a CPU-starved
vehicle had better pause than run its physics ahead of its controller. Incoming data wakes the
loop at once (select on both sockets) and the links are read after every physics step, so a
setpoint acts from the next step on, also while catching up.

``--lockstep`` (PX4 SITL style, like the simulator node's ``clock_mode: lockstep``): once setpoints
flow, the vehicle steps only while the newest IMU sample a setpoint answered (its time field) is at
most ``--lockstep-max-lag`` (1 ms: one IMU period at 1 kHz, the simulator node's ``lockstep_window`` 2) behind the physics, and never faster than real time. The
controller's round trip then costs vehicle time, not control quality, so results do not depend on
how busy the machine is. A wait longer than ``--lockstep-timeout`` (0.3 s wall) runs the vehicle in
real time until the next setpoint (no controller, link loss: the failsafe acts as in real time).

``--stats-file`` (JSON, written at exit): the round trip from each HIGHRES_IMU sent on the link to
the first setpoint that answers it (matched by its time field: SET_ACTUATOR_CONTROL_TARGET
time_usec, SET_ATTITUDE_TARGET time_boot_ms), link counters, failsafe events, final state.
SIGINT / SIGTERM stop it cleanly (rc 0).

ROS-style arguments are understood too, so the process group / stack can start it like a node:
after ``--ros-args``, ``--params-file F`` is the vehicle file (unless ``--vehicle`` is given) and
``-p name:=value`` sets an option (``link``, ``gcs``, ``seed``, ``duration``, ``stats_file``,
``truth_log``, ``truth_rate``, ``signing_key``, ``gcs_signing_key``), a simulator parameter
(``sim.<name>`` or a SIM_PARAMS name) or a vehicle-autopilot parameter (``set.<name>`` or a
VEHICLE_PARAMS name); ``-r`` remaps and ``use_sim_time`` are ignored (it is not a ROS node).
"""
from __future__ import annotations

import argparse
import json
import math
import select
import signal
import sys
import time
from collections import OrderedDict
from pathlib import Path

import yaml

from quad_common.params import ParamError, load_yaml
from quad_common.rotations import euler_from_quat
from quad_common.vehicle import VehicleParams
from quad_sim.simulator import SIM_PARAMS

from .link import MavEndpoint, load_signing_key, parse_url
from .vehicle_core import VEHICLE_PARAMS, VehicleCore


def _kv(items, what: str) -> dict:
    out = {}
    for it in items or ():
        k, sep, v = it.partition("=")
        if not sep or not k:
            raise SystemExit(f"sim_vehicle: bad {what} '{it}' (expected KEY=VALUE)")
        out[k.strip()] = yaml.safe_load(v)
    return out


def _config_file(name: str) -> Path | None:
    p = Path(name)
    if p.suffix in (".yaml", ".yml"):
        return p
    try:
        from quad_bringup.stack import config_dir
        f = config_dir() / f"{name}.yaml"
        return f if f.exists() else None
    except (ImportError, FileNotFoundError):
        return None


def load_vehicle(name: str) -> tuple:
    """(VehicleParams, simulator params from the file's ``simulator`` section)."""
    f = _config_file(name)
    if f is None:
        print(f"[sim_vehicle] no config for '{name}': using the VehicleParams defaults (Hummingbird)", flush=True)
        return VehicleParams(), {}
    flat = load_yaml(str(f), "simulator")
    sim_names = {s.name for s in SIM_PARAMS}
    return VehicleParams.from_dict(flat), {k: v for k, v in flat.items() if k in sim_names}


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="sim_vehicle", description=__doc__.split("\n\n")[0])
    ap.add_argument("--link", default="udpin:127.0.0.1:14540", help="companion / bridge endpoint URL")
    ap.add_argument("--gcs", default="udpout:127.0.0.1:14550", help="ground-station endpoint URL, or 'none'")
    ap.add_argument("--vehicle", default="hummingbird", help="config/<name>.yaml or a parameter file")
    ap.add_argument("--sim", action="append", metavar="KEY=VALUE", help="simulator parameter")
    ap.add_argument("--set", action="append", metavar="KEY=VALUE", help="vehicle-autopilot parameter")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--signing-key", default="", help="MAVLink 2 signing key file for the link endpoint")
    ap.add_argument("--gcs-signing-key", default="", help="signing key file for the GCS endpoint")
    ap.add_argument("--duration", type=float, default=0.0, help="stop after this many seconds (0 = run)")
    ap.add_argument("--stats-file", default="", help="write run statistics (JSON) here at exit")
    ap.add_argument("--stats-samples", action="store_true",
                    help="also write every round trip as [IMU time_usec, monotonic send time s, round trip ms] to the stats file "
                         "(CLOCK_MONOTONIC is system-wide: a bench can cut out its own measurement window)")
    ap.add_argument("--truth-log", default="", help="write the truth (JSON lines) here")
    ap.add_argument("--truth-rate", type=float, default=10.0)
    ap.add_argument("--max-lag-ms", type=float, default=10.0,
                    help="real time: when the physics falls more than this behind the wall clock it re-bases "
                         "(counted as an overrun) instead of bursting the missed steps")
    ap.add_argument("--lockstep", action="store_true",
                    help="step only while the newest setpoint answers an IMU sample at most --lockstep-max-lag "
                         "old (like the simulator node's lockstep; never faster than real time)")
    ap.add_argument("--lockstep-max-lag", type=float, default=0.001,
                    help="lockstep: largest vehicle-time lag (s) of the answered IMU sample behind the physics")
    ap.add_argument("--lockstep-timeout", type=float, default=0.3,
                    help="lockstep: wall seconds to wait for an answer before running in real time until the "
                         "next setpoint")
    ap.add_argument("--nice", type=int, default=0,
                    help="scheduling niceness (also of its autogroup, see quad_mavlink.priority; negative needs root): "
                         "a real-time vehicle that falls behind pauses its physics")
    ap.add_argument("--status-period", type=float, default=5.0, help="print a status line this often (s, 0 = off)")
    ap.add_argument("--allow-remote", action="store_true", help="allow non-loopback endpoint addresses")
    return ap


class SimVehicleProcess:
    def __init__(self, args):
        vp, sim_params = load_vehicle(args.vehicle)
        sim_params.update(_kv(args.sim, "--sim"))
        self.rt_ms: list = []
        self.rt_t0: list = []            # (time_usec, monotonic send time) of the IMU message of each rt_ms entry
        self._imu_sent: OrderedDict = OrderedDict()
        self.unmatched = 0
        self.core = VehicleCore(vp, sim_params, _kv(args.set, "--set"), seed=args.seed, on_setpoint=self._on_sp)
        c = self.core.cfg
        self.eps = {}
        for name, url, key in (("link", args.link, args.signing_key), ("gcs", args.gcs, args.gcs_signing_key)):
            if name == "gcs" and url.strip().lower() == "none":
                continue
            u = parse_url(url)
            if not (u.is_loopback or args.allow_remote):
                raise SystemExit(f"sim_vehicle: {name} endpoint {url} is not a loopback address "
                                 f"(pass --allow-remote to allow it)")
            self.eps[name] = MavEndpoint(url, c["system_id"], c["component_id"],
                                         signing_key=load_signing_key(key) if key else None, max_datagrams=256)
        self.args = args
        self.overruns = 0
        self.max_lag_steps = 0
        self._t_answered = -math.inf      # newest IMU sample time a setpoint answered (lockstep)
        self._ls_active = False           # lockstep waits only once setpoints flow
        self._t_block = None
        self._waited = False              # a lockstep wait since the last re-base (not an overrun)
        self.lockstep_waits = 0
        self.lockstep_timeouts = 0
        self.stop = False
        self._truth_f = open(args.truth_log, "w", encoding="utf-8") if args.truth_log else None

    # -- latency: IMU sent -> first setpoint naming that sample
    def _on_sp(self, kind: str, t_us: int) -> None:
        t = t_us * 1e-6
        if t > self._t_answered:
            self._t_answered = t
        self._ls_active = True
        t0 = self._imu_sent.pop(t_us, None)
        if t0 is None:
            self.unmatched += 1
            return
        if len(self.rt_ms) < 200000:
            self.rt_ms.append((time.monotonic() - t0) * 1e3)
            self.rt_t0.append((t_us, t0))

    def _send(self, out, src=None) -> None:
        eps = self.eps
        link = eps.get("link")
        batch = []                  # the link's messages of this step: one datagram (see MavEndpoint.send_batch)
        for dest, msg in out:
            if dest == "reply":
                targets = (src,) if src is not None else ()
            elif dest == "all":
                targets = tuple(eps.values())
            else:
                ep = eps.get(dest)
                targets = (ep,) if ep is not None else ()
            for ep in targets:
                if ep is link and src is None:
                    batch.append(msg)
                else:
                    ep.send(msg)
        if batch:
            now = time.monotonic()      # (before packing and sending: the round trip includes our own send)
            link.send_batch(batch)
            sent = self._imu_sent
            for msg in batch:
                if msg.get_msgId() == 105:       # HIGHRES_IMU
                    sent[msg.time_usec] = now
                    if len(sent) > 2000:
                        sent.popitem(last=False)

    def _lockstep_ready(self, now: float) -> bool:
        """Lockstep: the vehicle may step while its time is at most ``lockstep_max_lag`` past the newest
        IMU sample a setpoint answered; a wait longer than ``lockstep_timeout`` (wall) suspends lockstep
        until the next setpoint (so a vehicle without a controller, or after a link loss, runs in real
        time and its failsafe acts)."""
        if not self._ls_active or self.core.t - self._t_answered <= self.args.lockstep_max_lag + 1e-9:
            self._t_block = None
            return True
        if self._t_block is None:
            self._t_block = now
            self.lockstep_waits += 1
        elif now - self._t_block > self.args.lockstep_timeout:
            self.lockstep_timeouts += 1
            self._ls_active = False
            self._t_block = None
            if self.lockstep_timeouts == 1 or self.lockstep_timeouts % 100 == 0:
                print(f"[sim_vehicle] lockstep: no setpoint answered t={self._t_answered:.3f} s within "
                      f"{self.args.lockstep_timeout} s ({self.lockstep_timeouts} timeouts): real time until the next "
                      f"setpoint", flush=True)
            return True
        return False

    def run(self) -> int:
        core, args = self.core, self.args
        dt = core.dt
        wall0, k0 = time.monotonic(), core.k
        start = wall0
        max_lag = max(1, int(round(args.max_lag_ms * 1e-3 / dt)))
        next_status = wall0 + args.status_period if args.status_period > 0 else math.inf
        next_truth = 0.0
        fds = [ep.fileno() for ep in self.eps.values()]
        eps = list(self.eps.values())

        def clock_ns() -> int:
            return int(round((k0 * dt + (time.monotonic() - wall0)) * 1e9))

        def drain() -> None:
            for ep in eps:
                for m in ep.poll():
                    self._send(core.handle(m, clock_ns()), src=ep)

        print(f"[sim_vehicle] up: {core.profile.name}, link={args.link}, gcs={args.gcs}, dt={dt}, "
              f"{'lockstep' if args.lockstep else 'real time'}", flush=True)
        while not self.stop:
            now = time.monotonic()
            if args.duration > 0.0 and now - start >= args.duration:
                break
            drain()                     # what woke us first: a setpoint acts in the very next step
            target = k0 + int((now - wall0) / dt)
            n = 0
            blocked = False
            while core.k < target and n < max_lag:
                if args.lockstep and not self._lockstep_ready(now):
                    blocked = self._waited = True
                    break
                self._send(core.step())
                n += 1
                if self._truth_f is not None and core.t >= next_truth - 1e-9:
                    next_truth = core.t + 1.0 / args.truth_rate
                    self._truth_line()
                drain()             # setpoints act from the next step on, also while catching up
            if blocked and self.core.t - self._t_answered <= args.lockstep_max_lag + 1e-9:
                blocked = False         # the answer came with the datagrams just read: no waiting for more
            lag = target - core.k
            if lag > max_lag:
                # behind real time (CPU starved, or a lockstep wait): re-base rather than burst the missed
                # steps (a burst of IMU samples only queues up in the controllers; the vehicle's clock is its own)
                if not self._waited:
                    self.overruns += 1
                    self.max_lag_steps = max(self.max_lag_steps, lag)
                self._waited = blocked
                wall0, k0 = time.monotonic() - dt, core.k      # (the next step is due now)
            if now >= next_status:
                next_status = now + args.status_period
                print(f"[sim_vehicle] {json.dumps(core.report())}", flush=True)
            if blocked:
                wait = min(0.05, self._t_block + args.lockstep_timeout - time.monotonic() + 1e-4)
            else:
                wait = wall0 + (core.k - k0 + 1) * dt - time.monotonic()
            if wait > 0.0:
                try:
                    select.select(fds, [], [], wait)
                except (OSError, ValueError, InterruptedError):
                    pass
        self.finish()
        return 0

    def _truth_line(self) -> None:
        st = self.core.sim.state
        rec = {"t_ms": int(round(st.t * 1e3)), "r": [float(x) for x in st.r], "v": [float(x) for x in st.v],
               "q": [float(x) for x in st.q], "euler": [float(x) for x in euler_from_quat(st.q)],
               "armed": self.core.armed, "mode": self.core.mode, "state": self.core.state_name,
               "on_ground": bool(st.on_ground)}
        self._truth_f.write(json.dumps(rec) + "\n")
        self._truth_f.flush()

    def stats(self) -> dict:
        rt = sorted(self.rt_ms)

        def pct(p):
            return rt[min(len(rt) - 1, int(p / 100.0 * len(rt)))] if rt else None

        return {"roundtrip_n": len(rt), "roundtrip_p50_ms": pct(50), "roundtrip_p99_ms": pct(99),
                "roundtrip_max_ms": rt[-1] if rt else None, "setpoints_unmatched": self.unmatched,
                "overruns": self.overruns, "max_lag_steps": self.max_lag_steps, "lockstep": self.args.lockstep,
                "lockstep_waits": self.lockstep_waits, "lockstep_timeouts": self.lockstep_timeouts, "vehicle": self.core.report(), "events": self.core.events,
                "endpoints": {n: ep.counters() for n, ep in self.eps.items()},
                **({"roundtrip_samples": [[u, round(t, 6), round(r, 4)] for (u, t), r in zip(self.rt_t0, self.rt_ms)]}
                   if self.args.stats_samples else {})}

    def finish(self) -> None:
        if self._truth_f is not None:
            self._truth_f.close()
            self._truth_f = None
        if self.args.stats_file:
            Path(self.args.stats_file).write_text(json.dumps(self.stats(), indent=1))
        for ep in self.eps.values():
            ep.close()
        print(f"[sim_vehicle] stopped at t={self.core.t:.3f}: {json.dumps(self.core.report())}", flush=True)


_OPTION_KEYS = ("link", "gcs", "seed", "duration", "stats_file", "truth_log", "truth_rate", "signing_key",
                "gcs_signing_key", "status_period", "nice", "max_lag_ms", "lockstep_max_lag", "lockstep_timeout")
_FLAG_KEYS = ("lockstep", "stats_samples")


def ros_args_to_cli(ros: list) -> list:
    """Translate the ROS-style tail (``--params-file``, ``-p k:=v``) into sim_vehicle options."""
    out, i = [], 0
    sim_names = {s.name for s in SIM_PARAMS}
    veh_names = {s.name for s in VEHICLE_PARAMS}
    while i < len(ros):
        a = ros[i]
        if a == "--params-file" and i + 1 < len(ros):
            out += ["--vehicle", ros[i + 1]]
            i += 2
            continue
        if a in ("-p", "--param") and i + 1 < len(ros):
            k, _, v = ros[i + 1].partition(":=")
            if k in _OPTION_KEYS:
                out += ["--" + k.replace("_", "-"), v]
            elif k in _FLAG_KEYS:
                if v.strip().lower() in ("true", "1", "yes", "on"):
                    out.append("--" + k.replace("_", "-"))
            elif k.startswith("sim.") or k in sim_names:
                out += ["--sim", f"{k.removeprefix('sim.')}={v}"]
            elif k.startswith("set.") or k in veh_names:
                out += ["--set", f"{k.removeprefix('set.')}={v}"]
            elif k != "use_sim_time":
                print(f"[sim_vehicle] unknown parameter '{k}' ignored", flush=True)
            i += 2
            continue
        i += 2 if a in ("-r", "--remap") else 1
    return out


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if "--ros-args" in argv:
        k = argv.index("--ros-args")
        extra = ros_args_to_cli(argv[k + 1:])
        argv = argv[:k]
        if "--vehicle" in argv:           # an explicit --vehicle wins over --params-file
            j = extra.index("--vehicle") if "--vehicle" in extra else -1
            if j >= 0:
                del extra[j:j + 2]
        argv = extra + argv
    args = build_parser().parse_args(argv)
    state = {"stop": False, "proc": None}

    def _stop(*_):                       # installed before the (slow) set-up, so an early signal is clean too
        state["stop"] = True
        if state["proc"] is not None:
            state["proc"].stop = True

    signal.signal(signal.SIGINT, _stop)
    signal.signal(signal.SIGTERM, _stop)
    try:
        proc = SimVehicleProcess(args)
    except (ParamError, ValueError, OSError) as e:
        print(f"[sim_vehicle] [ERROR] {e}", file=sys.stderr, flush=True)
        return 2
    state["proc"] = proc
    proc.stop = state["stop"]
    if args.nice:
        from quad_common.priority import set_priority
        if not set_priority(0, args.nice):
            print(f"[sim_vehicle] [WARN] cannot set niceness {args.nice} (needs root / CAP_SYS_NICE)", flush=True)
    return proc.run()


if __name__ == "__main__":
    raise SystemExit(main())
