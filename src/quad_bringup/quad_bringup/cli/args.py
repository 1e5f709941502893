"""Argument validation for every ``./quad`` subcommand: a user error ends in exit status 2 and ONE line
on stderr naming the argument, the value and what is allowed, never in a traceback.

:class:`Parser` is an ``argparse.ArgumentParser`` whose errors are that one line (argparse's own
usage block is left to ``--help``); :class:`UsageError` carries (argument, value, allowed) from the
checks below; :func:`run_main` turns it into the line and the exit status. The checks are pure
(no rclpy): ranges, files, ports, hosts, and for ``./quad fly`` the combinations a flight cannot
survive (a speed above the vehicle's limit, a mission or take-off height outside the sensor's capture
volume, thesis Table 8.1).
"""
from __future__ import annotations

import argparse
import ipaddress
import math
import os
import socket
import sys
from pathlib import Path

EXIT_USAGE = 2


class UsageError(Exception):
    """A user error in the arguments of a ``./quad`` subcommand."""

    def __init__(self, arg: str, value, allowed: str):
        self.arg, self.value, self.allowed = arg, value, allowed
        super().__init__(f"{arg} {value}: {allowed}" if value is not None and value != "" else f"{arg}: {allowed}")


class Parser(argparse.ArgumentParser):
    """argparse with a one-line error: ``<prog>: error: <message>`` (exit 2)."""

    def error(self, message):  # noqa: D401 - argparse API
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def fail(prog: str, err: UsageError):
    """Print the one-line message of ``err`` for ``prog`` and exit 2."""
    sys.stderr.write(f"{prog}: error: {err}\n")
    sys.stderr.flush()
    raise SystemExit(EXIT_USAGE)


def run_main(prog: str, fn, *args, **kw) -> int:
    """Call ``fn``; a :class:`UsageError` it raises becomes the one-line message and exit 2,
    Ctrl-C exits 130 without a traceback."""
    try:
        return fn(*args, **kw)
    except UsageError as e:
        fail(prog, e)
    except KeyboardInterrupt:
        sys.stderr.write(f"{prog}: interrupted\n")
        return 130
    return 0


# ---------------------------------------------------------------------------------------------- checks
def _fmt(x: float) -> str:
    return str(int(x)) if float(x).is_integer() and abs(x) < 1e15 else f"{x:g}"


def check_range(arg: str, value, lo: float | None = None, hi: float | None = None, *, lo_open: bool = False,
                hi_open: bool = False, unit: str = "", integer: bool = False):
    """``value`` must be a finite number in the interval (``lo_open``/``hi_open``: bounds excluded)."""
    u = f" {unit}" if unit else ""
    lb = "(" if lo_open else "["
    rb = ")" if hi_open else "]"
    allowed = f"allowed {lb}{_fmt(lo) if lo is not None else '-inf'}, {_fmt(hi) if hi is not None else 'inf'}{rb}{u}"
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise UsageError(arg, value, f"must be a finite number, {allowed}")
    if integer and not float(value).is_integer():
        raise UsageError(arg, value, f"must be an integer, {allowed}")
    if lo is not None and (value < lo or (lo_open and value == lo)):
        raise UsageError(arg, value, allowed)
    if hi is not None and (value > hi or (hi_open and value == hi)):
        raise UsageError(arg, value, allowed)
    return value


def check_file(arg: str, path, what: str = "file") -> Path:
    """``path`` must name an existing, readable regular file."""
    p = Path(path)
    if not p.exists():
        raise UsageError(arg, path, f"no such {what}")
    if not p.is_file():
        raise UsageError(arg, path, f"not a {what} (a directory or a device)")
    if not os.access(p, os.R_OK):
        raise UsageError(arg, path, f"{what} not readable")
    return p


def check_out_dir(arg: str, path) -> Path:
    """``path`` is an output folder: a directory or nothing yet, inside a writable existing parent chain."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise UsageError(arg, path, "exists and is not a directory")
    q = p
    while not q.exists():
        q = q.parent
    if not q.is_dir() or not os.access(q, os.W_OK | os.X_OK):
        raise UsageError(arg, path, f"cannot create it ({q} is not a writable directory)")
    return p


def check_port(arg: str, port) -> int:
    return int(check_range(arg, port, 1, 65535, integer=True))


def check_host(arg: str, host: str) -> str:
    """An IP address or a name that resolves (the live server binds to it)."""
    try:
        ipaddress.ip_address(host)
        return host
    except ValueError:
        pass
    try:
        socket.getaddrinfo(host, None)
    except (socket.gaierror, UnicodeError):
        raise UsageError(arg, host, "not an IP address or a resolvable host name") from None
    return host


def check_choice(arg: str, value, choices) -> str:
    if value not in choices:
        raise UsageError(arg, value, f"one of {', '.join(map(str, choices))}")
    return value


def check_ros_name(arg: str, name: str) -> str:
    """A ROS topic/node/service name: letters, digits, '_', '/', '~' (rcl's validation, simplified)."""
    import re

    if not name or not re.fullmatch(r"[~/]?[A-Za-z_][A-Za-z0-9_/]*", name) or "//" in name or name.endswith("/") \
            and name != "/":
        raise UsageError(arg, name, "not a valid ROS name (letters, digits, '_' and '/' separators)")
    return name


def check_msg_type(arg: str, name: str):
    """'pkg/msg/Type' (or 'pkg/Type', 'pkg/srv/Type') -> the generated class."""
    import importlib

    parts = name.split("/")
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    if len(parts) != 3 or not all(parts):
        raise UsageError(arg, name, "a type 'package/msg/Type' (or package/srv/Type)")
    try:
        return getattr(importlib.import_module(f"{parts[0]}.{parts[1]}"), parts[2])
    except (ImportError, AttributeError, ValueError):
        raise UsageError(arg, name, "no such interface type in this workspace") from None


# -------------------------------------------------------------------------------- ./quad fly combinations
def _vehicle_params(vehicle: str, node: str) -> dict:
    from quad_common.params import load_yaml

    from ..stack import config_dir

    return load_yaml(str(config_dir() / f"{vehicle}.yaml"), node)


def speed_limit(vehicle: str) -> float:
    """The speed the reference model lets the vehicle fly (m/s): its ``speed_max``, else the vehicle's
    ``max_speed`` (quad_reference.reference_model4)."""
    p = _vehicle_params(vehicle, "reference_model")
    v = float(p.get("speed_max", 0.0) or 0.0)
    return v if v > 0.0 else float(p.get("vehicle.max_speed", 10.0))


def lateral_accel_limit(vehicle: str) -> tuple:
    """(a_max m/s^2 per horizontal axis, what sets it): the reference model passes at most its linear limit
    ``a_max_xy`` and, in level flight, g tan(tilt_max) of its f2 tilt block (quad_reference.reference_model4,
    thesis Fig. 6.14, its hover linearisation)."""
    from quad_common.params import validate
    from quad_reference.reference_model4 import REFERENCE_PARAMS as RM_PARAMS

    p = _vehicle_params(vehicle, "reference_model")
    names = {s.name for s in RM_PARAMS}
    cfg = validate(RM_PARAMS, {k: v for k, v in p.items() if k in names})
    tilt = float(cfg["tilt_max_deg"])
    a_tilt = 9.81 * math.tan(math.radians(tilt))
    a_lin = float(cfg["a_max_xy"])
    if a_lin <= a_tilt:
        return a_lin, f"the reference model's a_max_xy = {a_lin:g} m/s^2"
    return a_tilt, f"the reference model's tilt limit, g tan({tilt:g} deg) = {a_tilt:.2f} m/s^2"


def webcam_speed_limit(vehicle: str) -> float:
    """Speed above which the webcam's images blur and detections drop (quad_sim.sensors, thesis §8.1)."""
    from quad_common.params import validate
    from quad_sim.sensors import SENSOR_PARAMS

    p = _vehicle_params(vehicle, "simulator")
    cfg = validate(SENSOR_PARAMS, {k: v for k, v in p.items() if k in {s.name for s in SENSOR_PARAMS}})
    return float(cfg["webcam_max_speed"])


def capture_volume(vehicle: str, sensors: str):
    """(north_min, north_max, east_min, east_max, height) of the optical tracker's capture volume (m, around
    ``vision_volume_center``, height from the ground; quad_sim.sensors, thesis Table 8.1), and the take-off
    point (north, east) of the simulator; None for GPS (outdoor, no volume)."""
    if sensors not in ("vicon", "webcam"):
        return None
    from quad_common.params import validate
    from quad_sim.sensors import SENSOR_PARAMS

    p = _vehicle_params(vehicle, "simulator")
    cfg = validate(SENSOR_PARAMS, {k: v for k, v in p.items() if k in {s.name for s in SENSOR_PARAMS}})
    vx, vy, vz = cfg[f"{sensors}_volume"]
    cx, cy = cfg["vision_volume_center"]
    e0, n0 = (p.get("initial_position") or [0.0, 0.0, 0.0])[:2]      # map ENU -> north = y, east = x
    return (cx - 0.5 * vx, cx + 0.5 * vx, cy - 0.5 * vy, cy + 0.5 * vy, vz), (float(n0), float(e0))


def _build(a, speed, size, laps, start_ned):
    from .. import missions

    return missions.make_trajectory(a.mission, start_ned, speed=speed, waypoints_file=a.waypoints, laps=laps,
                                    size=size)


def _min_laps(a, speed, size, start_ned) -> float:
    """The smallest number of laps the mission can be built with (bisection, to 1 %)."""
    lo, hi = a.laps, max(1.0, a.laps)
    for _ in range(20):
        try:
            _build(a, speed, size, hi, start_ned)
            break
        except ValueError:
            lo, hi = hi, hi * 2.0
    else:
        return math.inf
    while hi - lo > 0.01 * hi:
        mid = 0.5 * (lo + hi)
        try:
            _build(a, speed, size, mid, start_ned)
            hi = mid
        except ValueError:
            lo = mid
    return math.ceil(hi * 100.0) / 100.0


def _read_waypoints(arg: str, path) -> list:
    p = check_file(arg, path, "waypoint file")
    pts = []
    try:
        text = p.read_text()
    except (OSError, UnicodeDecodeError) as e:
        raise UsageError(arg, path, f"cannot read it ({e.__class__.__name__})") from None
    for i, line in enumerate(text.splitlines(), 1):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        try:
            xyz = [float(x) for x in s.split()[:3]]
        except ValueError:
            xyz = []
        if len(xyz) != 3 or not all(math.isfinite(x) for x in xyz):
            raise UsageError(arg, path, f"line {i} is not 'x y z' (three finite numbers, map ENU, m)")
        pts.append(xyz)
    if not pts:
        raise UsageError(arg, path, "holds no waypoint (one 'x y z' line per waypoint, map ENU, m)")
    return pts


def validate_fly(a) -> None:
    """Every check of ``./quad fly``'s arguments, before anything is started: raises :class:`UsageError`."""
    import numpy as np

    from .. import missions
    from ..stack import Stack, StackOptions, load_stack

    if a.waypoints is not None and a.mission != "waypoints":
        raise UsageError("--waypoints", a.waypoints, f"only with --mission waypoints (got --mission {a.mission})")
    if a.mission == "waypoints":
        if a.waypoints is None:
            raise UsageError("--waypoints", None, "--mission waypoints needs --waypoints FILE ('x y z' per line)")
        _read_waypoints("--waypoints", a.waypoints)
    check_range("--laps", a.laps, 0.0, 1000.0, lo_open=True)
    # arguments a mission ignores are refused, not dropped silently (quad_bringup.missions.make_trajectory)
    if a.speed is not None and a.mission in ("hover", "step", "3211"):
        raise UsageError("--speed", a.speed, f"has no effect on --mission {a.mission} (only circle, figure8, "
                         "lissajous, waypoints)")
    if a.laps != 1.0 and a.mission in ("step", "3211", "waypoints"):
        raise UsageError("--laps", a.laps, f"has no effect on --mission {a.mission} (only hover, circle, figure8, "
                         "lissajous)")
    check_range("--timeout", a.timeout, 0.0, 86400.0, lo_open=True, unit="s")
    check_range("--seed", a.seed, 0, 2 ** 31 - 1, integer=True)
    vmax = speed_limit(a.vehicle)
    vwhy = f"{a.vehicle} speed limit"
    if a.sensors == "webcam":
        vcam = webcam_speed_limit(a.vehicle)
        if vcam < vmax:
            vmax, vwhy = vcam, "above it the webcam images blur and detections drop"
    if a.speed is not None:
        check_range("--speed", a.speed, 0.0, vmax, lo_open=True, unit=f"m/s ({vwhy})")
    vol = capture_volume(a.vehicle, a.sensors)
    if vol is None:
        check_range("--altitude", a.altitude, 0.2, 100.0, unit="m")
    else:
        (n_lo, n_hi, e_lo, e_hi, h), _ = vol
        check_range("--altitude", a.altitude, 0.2, h - 0.1, unit=f"m (the {a.sensors} capture volume is {h:g} m high)")
    if a.out is not None:
        check_out_dir("--out", a.out)
    if getattr(a, "compose", None):
        so = StackOptions(sensors=a.sensors, design=a.design, l1=a.l1 == "on", clock=a.clock, vehicle=a.vehicle,
                          seed=a.seed, compose=tuple(a.compose))
        nodes = load_stack(so)
        try:
            Stack.composed(argparse.Namespace(opts=so, nodes=nodes))
        except ValueError as e:
            raise UsageError("--compose", " ".join(a.compose),
                             f"{str(e).split(': ', 1)[-1]}; nodes: {', '.join(nodes)}, all") from None
    if (getattr(a, "live_host", None) is not None or getattr(a, "live_port", None) is not None) \
            and not getattr(a, "live", False):
        raise UsageError("--live-host/--live-port", None, "only with --live")
    if getattr(a, "live", False):
        from .live import DEFAULT_PORT, port_free

        host = a.live_host or "127.0.0.1"
        port = DEFAULT_PORT if a.live_port is None else a.live_port
        check_host("--live-host", host)
        if port != 0:
            check_port("--live-port", port)
        if not port_free(host, port):
            raise UsageError("--live-port", port, f"already in use on {host} (another live server?)")

    # the mission itself: buildable, and inside the capture volume
    size, speed = missions.mission_size_speed(a.sensors, a.speed)
    if vol is not None:
        _, (n0, e0) = vol
    else:
        n0 = e0 = 0.0
    start = np.array([n0, e0, -a.altitude])
    try:
        traj = _build(a, speed, size, a.laps, start)
    except ValueError as e:
        if a.mission in ("circle", "figure8", "lissajous"):
            need = _min_laps(a, speed, size, start)
            vs = f"{speed:g} m/s" if speed is not None else "its default speed"
            raise UsageError("--laps", a.laps, f"the {a.mission} at {vs} needs "
                             f"--laps >= {need:g} (shorter than its speed ramps)") from None
        raise UsageError("--mission", a.mission, f"cannot be built with these arguments ({e})") from None
    dt = 0.02
    pts = np.array([traj.sample(i * dt).r for i in range(int(traj.duration / dt) + 2)])
    if traj.duration > 0.0:
        pts = np.vstack([pts, traj.sample(traj.duration).r])
    vpk = float(max(np.linalg.norm(traj.sample(i * dt).v) for i in range(int(traj.duration / dt) + 1)))
    if vol is not None:
        (n_lo, n_hi, e_lo, e_hi, h), _ = vol
        nmin, emin, dmin = pts.min(axis=0)
        nmax, emax, dmax = pts.max(axis=0)
        what = "--waypoints" if a.mission == "waypoints" else "--mission"
        val = a.waypoints if a.mission == "waypoints" else a.mission
        if nmin < n_lo or nmax > n_hi or emin < e_lo or emax > e_hi:
            raise UsageError(what, val, f"leaves the {a.sensors} capture volume: the path spans north "
                             f"[{nmin:.2f}, {nmax:.2f}] m, east [{emin:.2f}, {emax:.2f}] m; allowed north "
                             f"[{n_lo:g}, {n_hi:g}] m, east [{e_lo:g}, {e_hi:g}] m (thesis Table 8.1)")
        if -dmin > h or dmax > -0.1:
            raise UsageError(what, val, f"leaves the {a.sensors} capture volume: the path spans height "
                             f"[{-dmax:.2f}, {-dmin:.2f}] m; allowed [0.1, {h:g}] m (thesis Table 8.1)")
    sv = a.speed if a.speed is not None else "(default)"
    if vpk > vmax * 1.001:
        raise UsageError("--speed", sv, f"the {a.mission} reaches {vpk:.2f} m/s; allowed up to {vmax:g} m/s ({vwhy})")
    apk = float(max(np.abs(traj.sample(i * dt).a[:2]).max() for i in range(int(traj.duration / dt) + 1)))
    alim, why = lateral_accel_limit(a.vehicle)
    if apk > alim * 1.001 and vpk > 0.0:
        # on a fixed path the acceleration grows with the speed squared (guarded: apk > alim > 0)
        v_ok = vpk * math.sqrt(alim / apk)
        raise UsageError("--speed", sv, f"the {a.mission} needs {apk:.2f} m/s^2 horizontal acceleration, more than "
                         f"{why}; allowed up to about {v_ok:.2f} m/s")
