"""Replay one run of a campaign: the same draw flown again, with plots and an MCAP bag.

    ./quad campaign --replay RUN_DIR INDEX [--out DIR]

The draw comes from ``RUN_DIR/spec.yaml`` (runs and seed resolved) and the index alone
(:func:`quad_bringup.campaign.draws.make_draw`), the flight from the same adapter the campaign uses
(:func:`quad_bringup.campaign.runner.fly_draw`), so the replayed record equals the stored one but for
its timing columns. Written to ``DIR`` (default ``RUN_DIR/replay/INDEX``): ``record.json`` (replayed
and stored record, ``matches``), ``flight.mcap`` (the topics ``./quad fly`` records that the flight's
time series carry: ground truth, estimate, reference, rotor commands; map ENU / base_link FLU, converted
by ``quad_common.frames``) and the plots of ``quad_bringup.flight_log.FlightLog`` (``./quad plot DIR``
re-draws them from the bag).
"""
from __future__ import annotations

import json
import math
import time
from pathlib import Path

from .draws import make_draw
from .runner import (RecordStore, applicable, deterministic, fly_draw, load_run_spec, record_from,
                     result_sim_seconds)

__all__ = ["replay", "write_bag", "flight_log"]


def flight_log(res):
    """A :class:`quad_bringup.flight_log.FlightLog` of a sim-loop FlightResult (map ENU, base_link FLU)."""
    from quad_common import frames as F

    from ..flight_log import FlightLog

    log = FlightLog()
    for i in range(len(res.t)):
        t = float(res.t[i])
        x, y, z = F.ned_to_enu_xyz(res.r[i])
        vx, vy, vz = F.ned_to_enu_xyz(res.v[i])
        qw, qx, qy, qz = F.quat_ned_frd_to_enu_flu_wxyz(res.q[i])
        log.truth.append((t, x, y, z, vx, vy, vz, qw, qx, qy, qz))
        if all(math.isfinite(float(a)) for a in res.r_est[i]):
            log.odom.append((t, *F.ned_to_enu_xyz(res.r_est[i])))
        if all(math.isfinite(float(a)) for a in res.r_ref[i]):
            log.ref.append((t, *F.ned_to_enu_xyz(res.r_ref[i])))
        log.rotor.append((t, *[float(a) for a in res.n[i]]))
    log.phases = [(float(t), str(n)) for t, n in res.phases]
    return log


def write_bag(log, path: Path) -> Path:
    """Write the flight log's series as ROS 2 messages (CDR) into an MCAP file, as ``./quad fly`` records
    them (same topics and types), readable by ``FlightLog.from_bag`` and by ROS 2 / Foxglove tools."""
    from mcap.writer import Writer
    from rclpy.serialization import serialize_message

    from ..recorder import get_message, message_definition

    Odometry = get_message("nav_msgs/msg/Odometry")
    Ref = get_message("quad_interfaces/msg/ReferenceState")
    Rotor = get_message("quad_interfaces/msg/RotorCommand")

    def stamp(msg, t):
        sec = int(math.floor(t))
        msg.header.stamp.sec, msg.header.stamp.nanosec = sec, int(round((t - sec) * 1e9)) % 1000000000
        msg.header.frame_id = "map"

    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile="ros2", library="quad_bringup.campaign")
        ch = {}
        for topic, typ in (("/ground_truth/odom", "nav_msgs/msg/Odometry"), ("/odom", "nav_msgs/msg/Odometry"),
                           ("/reference", "quad_interfaces/msg/ReferenceState"),
                           ("/rotor_cmd", "quad_interfaces/msg/RotorCommand")):
            sid = w.register_schema(name=typ, encoding="ros2msg", data=message_definition(typ).encode())
            ch[topic] = w.register_channel(topic=topic, message_encoding="cdr", schema_id=sid)
        seq = 0

        def put(topic, t, msg):
            nonlocal seq
            ns = int(round(t * 1e9))
            w.add_message(channel_id=ch[topic], log_time=ns, publish_time=ns, data=serialize_message(msg),
                          sequence=seq)
            seq += 1
        for t, x, y, z, vx, vy, vz, qw, qx, qy, qz in log.truth:
            m = Odometry()
            stamp(m, t)
            m.child_frame_id = "base_link"
            p = m.pose.pose
            p.position.x, p.position.y, p.position.z = x, y, z
            p.orientation.w, p.orientation.x, p.orientation.y, p.orientation.z = qw, qx, qy, qz
            m.twist.twist.linear.x, m.twist.twist.linear.y, m.twist.twist.linear.z = vx, vy, vz
            put("/ground_truth/odom", t, m)
        for t, x, y, z in log.odom:
            m = Odometry()
            stamp(m, t)
            m.child_frame_id = "base_link"
            m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z = x, y, z
            m.pose.pose.orientation.w = 1.0
            put("/odom", t, m)
        for t, x, y, z in log.ref:
            m = Ref()
            stamp(m, t)
            m.position.x, m.position.y, m.position.z = x, y, z
            put("/reference", t, m)
        for row in log.rotor:
            m = Rotor()
            stamp(m, row[0])
            m.n = [float(a) for a in row[1:5]]
            put("/rotor_cmd", row[0], m)
        w.finish()
    return path


def replay(run_dir: str | Path, index: int, out: str | Path | None = None, plots: bool = True,
           bag: bool = True) -> dict:
    """Fly run ``index`` of the campaign in ``run_dir`` again; compare with its stored record."""
    run_dir = Path(run_dir)
    full = load_run_spec(run_dir)
    spec, dropped = applicable(full)
    meta = run_dir / "campaign.json"
    if meta.exists():           # what the campaign left out, even if this sim loop could apply it now
        was = set(json.loads(meta.read_text()).get("not_applied") or [])
        if was - set(dropped):
            dropped = sorted(set(dropped) | was)
            spec.dispersions = {k: v for k, v in full.dispersions.items() if k not in dropped}
    if not 0 <= int(index) < spec.runs:
        raise ValueError(f"run index {index} outside the campaign's 0..{spec.runs - 1}")
    draw = make_draw(spec, int(index), spec.seed)
    out = Path(out) if out else run_dir / "replay" / str(int(index))
    out.mkdir(parents=True, exist_ok=True)
    w0, c0 = time.perf_counter(), time.process_time()
    res = fly_draw(draw)
    rec = record_from(draw, dict(res.metrics), result_sim_seconds(res), time.perf_counter() - w0,
                      time.process_time() - c0)
    stored = next((r for r in RecordStore(run_dir).read() if r["index"] == int(index)), None)
    matches = None if stored is None else _same(deterministic(rec), deterministic(stored))
    files = []
    log = flight_log(res)
    if bag:
        files.append(str(write_bag(log, out / "flight.mcap")))
    if plots:
        files += log.plot(out)
    doc = {"index": int(index), "matches": matches, "record": rec, "stored": stored, "not_applied": dropped,
           "files": files}
    (out / "record.json").write_text(json.dumps(doc, indent=1, default=str))
    return {"index": int(index), "matches": matches, "out": str(out), "rmse_m": rec["rmse_m"],
            "max_err_m": rec["max_err_m"], "crashed": rec["crashed"], "cause": rec["cause"], "files": files}


def _same(a: dict, b: dict) -> bool:
    """Equal records: every key, floats bit for bit (a NaN equals a NaN, None equals a missing column)."""
    keys = set(a) | set(b)
    for k in keys:
        x, y = a.get(k), b.get(k)
        if isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y):
            continue
        if x != y:
            return False
    return True
