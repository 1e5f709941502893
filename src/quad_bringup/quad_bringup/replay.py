"""Estimator replay from a recorded flight (``./quad replay``), as ArduPilot's Replay and PX4's EKF replay.

The run's MCAP bag holds the raw sensor topics (``imu/data_raw`` every sample, ``vision/pose``,
``gps/fix`` + ``gps/vel``, ``baro/pressure``, ``mag/field``), the in-flight estimate (``odom``) and,
in simulation, the truth (``ground_truth/odom``). :func:`replay` feeds the raw samples, in recorded
order, through the navigation core (:class:`quad_estimation.navigation.Navigation`, the same code
the estimator nodes run) with the run's parameters (``config/`` as the run had them, from its
``summary.json``) plus overrides, and compares the replayed estimate with the recorded one and the
truth.

Bound: the nodes run the same cores, but across processes the order in which one node's output
(the AHRS attitude on ``imu/data``) reaches another (the observer) against the raw samples is set by
the transport, while the replay composes them in the navigation core's order (every raw sample, then
the attitude of that sample). The no-override replay therefore reproduces the recorded estimate to
within that ordering effect; its size is measured and reported (``vs_recorded``), with the samples
the bag holds per topic (``counts``), so a sample the node dropped shows as a count difference.

Pure orchestration over samples (:func:`replay`); bag I/O and plotting in :func:`main`.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from quad_common.types import BaroSample, GpsSample, ImuSample, MagSample, VisionSample

RAW_TOPICS = ("/imu/data_raw", "/vision/pose", "/gps/fix", "/gps/vel", "/baro/pressure", "/mag/field")
ESTIMATE_TOPIC = "/odom"
TRUTH_TOPIC = "/ground_truth/odom"
ESTIMATORS = {"ahrs+observer": None, "ekf": "gps"}
RAW_LOG = "raw_sensors.mcap"      # the simulator node's raw-sensor log in a run folder (quad_bringup.fly)


@dataclass
class Series:
    """Time series of a position/velocity/attitude track (NED / q_WB)."""
    t: np.ndarray
    r: np.ndarray
    v: np.ndarray
    q: np.ndarray

    @staticmethod
    def of(rows) -> "Series":
        if not rows:
            z = np.zeros((0, 3))
            return Series(np.zeros(0), z, z, np.zeros((0, 4)))
        t, r, v, q = zip(*rows)
        return Series(np.asarray(t), np.asarray(r), np.asarray(v), np.asarray(q))


def replay(samples, params: dict, profile: str, every: int = 1) -> Series:
    """Feed ``samples`` (sensor records in recorded order) through a fresh navigation core; the
    estimate after every ``every``-th IMU sample once it is valid."""
    from quad_estimation.navigation import Navigation

    nav = Navigation(None, params, profile)
    rows, k = [], 0
    for s in samples:
        nav.push(s)
        if type(s) is ImuSample:
            k += 1
            if k % every == 0:
                e = nav.estimate()
                if e.valid:
                    n = e.nav
                    rows.append((s.t, n.r.copy(), n.v.copy(), np.asarray(n.q, float).copy()))
    return Series.of(rows)


def _angle_deg(qa, qb) -> np.ndarray:
    """Rotation angle between attitudes, row-wise: 2 atan2(|vector part|, |scalar part|) of qa^-1 qb
    (accurate to machine precision near zero, where 2 acos of the dot product is not: 1e-8 rad)."""
    a0, a1, a2, a3 = qa[:, 0], -qa[:, 1], -qa[:, 2], -qa[:, 3]
    b0, b1, b2, b3 = qb[:, 0], qb[:, 1], qb[:, 2], qb[:, 3]
    w = a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3
    x = a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2
    y = a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1
    z = a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0
    return np.degrees(2.0 * np.arctan2(np.sqrt(x * x + y * y + z * z), np.abs(w)))


def compare(a: Series, b: Series) -> dict:
    """RMSE and max of position, velocity and attitude of ``a`` against ``b`` at ``b``'s stamps that
    ``a`` also has (same stamp to 1 us: the replay runs at every IMU sample)."""
    if a.t.size == 0 or b.t.size == 0:
        return {"n": 0}
    idx = np.searchsorted(a.t, b.t)
    idx = np.clip(idx, 0, a.t.size - 1)
    ok = np.abs(a.t[idx] - b.t) < 1e-6
    if not ok.any():
        return {"n": 0}
    ia, ib = idx[ok], np.nonzero(ok)[0]
    dr = np.linalg.norm(a.r[ia] - b.r[ib], axis=1)
    dv = np.linalg.norm(a.v[ia] - b.v[ib], axis=1)
    dq = _angle_deg(a.q[ia], b.q[ib])

    def rm(x):
        return float(math.sqrt(np.mean(x * x)))
    return {"n": int(ok.sum()), "pos_rmse_m": rm(dr), "pos_max_m": float(dr.max()), "vel_rmse_mps": rm(dv),
            "att_rmse_deg": rm(dq), "att_max_deg": float(dq.max())}


# ---------------------------------------------------------------------------- bag I/O
ESTIMATOR_NODES = ("ahrs", "position_observer", "ekf")
DIAG_TOPIC = "/diagnostics"


def read_flight(bag: Path, raw: Path | None = None):
    """(samples in recorded order, recorded estimate, truth, counts per topic) from a run's bag; with
    ``raw`` (the simulator's raw-sensor log, ``raw_sensors.mcap``) the raw samples come from it instead
    (every sample: it is written where they are published) and the bag gives the estimate and truth."""
    from .recorder import read_bag

    counts, est, truth = {}, [], []
    raw_from = raw if raw is not None else bag

    def tracks():
        for topic, msg in read_bag(bag, topics=[ESTIMATE_TOPIC, TRUTH_TOPIC]):
            counts[topic] = counts.get(topic, 0) + 1
            yield topic, msg
    samples = _raw_samples(read_bag(raw_from, topics=list(RAW_TOPICS)), counts)
    from quad_common import msg_conv as C
    for topic, msg in tracks():
        r = C.odom_from_msg(msg)
        if r is not None:
            nav = r[0] if isinstance(r, tuple) else r
            row = (nav.t, nav.r.copy(), nav.v.copy(), np.asarray(nav.q, float).copy())
            (est if topic == ESTIMATE_TOPIC else truth).append(row)
    return samples, Series.of(est), Series.of(truth), counts


def node_imu_counts(bag: Path) -> dict:
    """The raw IMU samples each estimator node received and missed (``imu_received``, ``imu_missing``,
    ``imu_gaps``: quad_estimation.imu_stream), from the last /diagnostics of each node the bag holds (the
    nodes publish them at 1 Hz, so the counts end up to 1 s before the bag does). {} if none is recorded."""
    from .recorder import read_bag

    out: dict = {}
    try:
        for _, msg in read_bag(bag, topics=[DIAG_TOPIC]):
            for st in msg.status:
                name = st.name.rsplit("/", 1)[-1].strip()
                if name not in ESTIMATOR_NODES:
                    continue
                kv = {k.key: k.value for k in st.values}
                if "imu_received" in kv:
                    out[name] = {k: int(float(kv[k])) for k in ("imu_received", "imu_missing", "imu_gaps")
                                 if k in kv}
    except (OSError, ValueError, KeyError, ImportError):
        return out
    return out


def _raw_samples(messages, counts: dict) -> list:
    """Sensor records in recorded order from (topic, message) pairs of the raw topics."""
    from quad_common import msg_conv as C

    samples = []
    gps_fix, gps_vel = {}, {}
    for topic, msg in messages:
        counts[topic] = counts.get(topic, 0) + 1
        if topic == "/imu/data_raw":
            r = C.imu_from_msg(msg)
            if r is not None:
                samples.append(ImuSample(r[0], r[1], r[2]))
        elif topic == "/vision/pose":
            r = C.pose_from_msg(msg)
            if r is not None:
                from quad_common.rotations import yaw_from_quat
                samples.append(VisionSample(r[0], r[0], r[1], yaw_from_quat(r[2])))
        elif topic in ("/gps/fix", "/gps/vel"):
            if topic == "/gps/fix":
                r = C.navsatfix_from_msg(msg)
                if r is not None:
                    gps_fix[r[0]] = r
            else:
                from quad_common.timeutil import stamp_to_sec
                from quad_common import frames as F
                t = stamp_to_sec(msg.header.stamp)
                v = msg.twist.linear
                gps_vel[t] = F.enu_to_ned((v.x, v.y, v.z))
            for t in sorted(set(gps_fix) & set(gps_vel)):
                _, lat, lon, alt, cov = gps_fix.pop(t)
                vel = gps_vel.pop(t)
                from quad_estimation.ekf_full import gps_accuracy
                h, vv = gps_accuracy(cov)          # as the ekf node reads the fix's covariance (3x3, m^2)
                samples.append(GpsSample(t, t, lat, lon, alt, np.asarray(vel), h, vv))
        elif topic == "/baro/pressure":
            r = C.pressure_from_msg(msg)
            if r is not None:
                samples.append(BaroSample(r[0], r[1]))
        elif topic == "/mag/field":
            r = C.magnetic_from_msg(msg)
            if r is not None:
                samples.append(MagSample(r[0], r[1]))
    return samples


def imu_gaps(samples, nominal_dt: float | None = None) -> dict:
    """Raw IMU samples missing from the bag: the stamps' gaps against the nominal period (default: the
    median step), counted by :class:`quad_estimation.imu_stream.ImuStreamCounter` as the estimator nodes
    count theirs. ``missing`` counts the samples a gap of k periods lost (k - 1), ``gaps`` the gaps."""
    from quad_estimation.imu_stream import ImuStreamCounter

    t = np.array([s.t for s in samples if type(s) is ImuSample])
    if t.size < 3:
        return {"imu": int(t.size), "missing": 0, "gaps": 0, "nominal_dt_s": None}
    dt = float(np.median(np.diff(t))) if nominal_dt is None else float(nominal_dt)
    if not dt > 0.0:
        return {"imu": int(t.size), "missing": 0, "gaps": 0, "nominal_dt_s": dt}
    c = ImuStreamCounter(dt)
    for x in t.tolist():
        c.push(x)
    return {"imu": int(t.size), "missing": c.missing, "gaps": c.gaps, "nominal_dt_s": dt}


def _imu_period(params) -> float | None:
    """The IMU period the run was configured with (the simulator's ``imu_rate_hz``), None if unknown."""
    try:
        hz = (params.get("simulator") or {}).get("imu_rate_hz")
        if hz is None:              # not overridden: the simulator's default
            from quad_sim.simulator import SIM_PARAMS
            hz = next((p.default for p in SIM_PARAMS if p.name == "imu_rate_hz"), 0.0)
        hz = float(hz)
    except (TypeError, ValueError, AttributeError, ImportError):
        return None
    return 1.0 / hz if hz > 0.0 and math.isfinite(hz) else None


def write_samples(path: Path, samples, estimate: Series | None = None, truth: Series | None = None) -> None:
    """Raw sensor records (IMU, vision, magnetometer) and optionally an estimate (``/odom``) and the truth
    (``/ground_truth/odom``) as the stack's messages into an MCAP bag that :func:`read_flight` reads: an
    in-process flight (``quad_bringup.sim_loop``) replayed like a recorded one."""
    from geometry_msgs.msg import PoseStamped
    from mcap.writer import Writer
    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import Imu, MagneticField

    from quad_common import msg_conv as C
    from quad_common.rotations import quat_from_euler

    from .recorder import message_definition

    rows = []
    for s in samples:
        if type(s) is ImuSample:
            rows.append((s.t, "/imu/data_raw", C.imu_to_msg(Imu(), s.t, s.gyro, s.accel)))
        elif type(s) is VisionSample:
            rows.append((s.t_delivery, "/vision/pose",
                         C.pose_to_msg(PoseStamped(), s.t_capture, s.r, quat_from_euler(0.0, 0.0, s.yaw))))
        elif type(s) is MagSample:
            rows.append((s.t, "/mag/field", C.magnetic_to_msg(MagneticField(), s.t, s.field_b)))
    for topic, ser in (("/odom", estimate), ("/ground_truth/odom", truth)):
        if ser is None:
            continue
        for i in range(ser.t.size):
            rows.append((float(ser.t[i]) + 1e-7, topic,
                         C.odom_to_msg(Odometry(), ser.t[i], ser.r[i], ser.v[i], ser.q[i], np.zeros(3))))
    types = {"/imu/data_raw": "sensor_msgs/msg/Imu", "/vision/pose": "geometry_msgs/msg/PoseStamped",
             "/mag/field": "sensor_msgs/msg/MagneticField", "/odom": "nav_msgs/msg/Odometry",
             "/ground_truth/odom": "nav_msgs/msg/Odometry"}
    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile="ros2", library="quad_bringup.replay")
        ch = {}
        for topic, typ in types.items():
            sid = w.register_schema(name=typ, encoding="ros2msg", data=message_definition(typ).encode())
            ch[topic] = w.register_channel(topic=topic, message_encoding="cdr", schema_id=sid)
        last = {}
        for seq, (t, topic, msg) in enumerate(rows):
            # log time = the order the samples came in (strictly increasing per stream: the reader sorts by it)
            kind = topic in ("/odom", "/ground_truth/odom")
            ns = max(int(round(t * 1e9)), last.get(kind, -1) + 1)
            last[kind] = ns
            w.add_message(channel_id=ch[topic], log_time=ns, publish_time=ns, data=serialize_message(msg),
                          sequence=seq)
        w.finish()


def write_mcap(path: Path, s: Series) -> None:
    """The replayed estimate as nav_msgs/Odometry on ``/replay/odom`` (openable beside the original)."""
    from mcap.writer import Writer
    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message

    from quad_common import msg_conv as C

    from .recorder import message_definition
    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile="ros2", library="quad_bringup.replay")
        sid = w.register_schema(name="nav_msgs/msg/Odometry", encoding="ros2msg",
                                data=message_definition("nav_msgs/msg/Odometry").encode())
        cid = w.register_channel(topic="/replay/odom", message_encoding="cdr", schema_id=sid)
        msg = Odometry()
        for i in range(s.t.size):
            C.odom_to_msg(msg, s.t[i], s.r[i], s.v[i], s.q[i], np.zeros(3))
            ns = int(round(s.t[i] * 1e9))
            w.add_message(channel_id=cid, log_time=ns, publish_time=ns, data=serialize_message(msg), sequence=i)
        w.finish()


def plot(out: Path, rep: Series, rec: Series, truth: Series) -> list:
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return []
    fig, axes = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
    for i, name in enumerate("xyz"):
        ax = axes[i]
        if truth.t.size:
            ax.plot(truth.t, truth.r[:, i], "k-", lw=0.8, label="truth")
        if rec.t.size:
            ax.plot(rec.t, rec.r[:, i], "C0-", lw=1.0, label="recorded estimate")
        if rep.t.size:
            ax.plot(rep.t, rep.r[:, i], "C3--", lw=1.0, label="replayed estimate")
        ax.set_ylabel(f"{name} NED (m)")
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("t (s)")
    p = out / "replay_position.png"
    fig.tight_layout()
    fig.savefig(p, dpi=110)
    plt.close(fig)
    return [str(p)]


def _parse_set(items) -> dict:
    """``NODE.PARAM=VALUE`` (PARAM may be dotted, VALUE YAML) -> {node: {param: value}}."""
    import yaml
    out: dict = {}
    for it in items or []:
        if "=" not in it or "." not in it.split("=", 1)[0]:
            raise ValueError(f"--set {it!r}: expected NODE.PARAM=VALUE (e.g. position_observer.observer.gains=table)")
        key, val = it.split("=", 1)
        node, param = key.split(".", 1)
        out.setdefault(node, {})[param] = yaml.safe_load(val)
    return out


def run(src: Path, estimator: str | None = None, overrides: dict | None = None, out: Path | None = None,
        plots: bool = True) -> dict:
    """Replay the flight at ``src`` (run folder or .mcap); returns the summary (also written to ``out``)."""
    from .flight_stack import load_params

    src = Path(src)
    bag = src / "flight.mcap" if src.is_dir() else src
    run_dir = bag.parent
    meta = {}
    if (run_dir / "summary.json").exists():
        meta = json.loads((run_dir / "summary.json").read_text())
    sensors = meta.get("sensors", "vicon")
    if estimator is not None:
        want = ESTIMATORS[estimator]
        sensors = want or (sensors if sensors != "gps" else "vicon")
    vp, params = load_params(sensors, meta.get("design", "b2"), bool(meta.get("l1", True)),
                             meta.get("vehicle", "hummingbird"), overrides=overrides)
    raw = run_dir / RAW_LOG if (run_dir / RAW_LOG).exists() and bag.name == "flight.mcap" else None
    samples, rec, truth, counts = read_flight(bag, raw)
    rep = replay(samples, params, sensors)
    out = Path(out) if out is not None else run_dir / "replay"
    out.mkdir(parents=True, exist_ok=True)
    summary = {"source": str(bag), "profile": sensors, "overrides": overrides or {}, "counts": counts,
               "raw_source": str(raw if raw is not None else bag),
               "imu_gaps": imu_gaps(samples, _imu_period(params)),
               "node_imu": node_imu_counts(bag),
               "samples": len(samples), "replayed": int(rep.t.size),
               "vs_recorded": compare(rep, rec), "vs_truth": compare(rep, truth) if truth.t.size else None,
               "recorded_vs_truth": compare(rec, truth) if truth.t.size and rec.t.size else None}
    write_mcap(out / "replay.mcap", rep)
    if plots:
        summary["plots"] = plot(out, rep, rec, truth)
    (out / "replay_summary.json").write_text(json.dumps(summary, indent=2))
    return summary


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="quad replay", description=__doc__.split("\n\n")[0])
    ap.add_argument("source", help="run folder of ./quad fly (or its flight.mcap)")
    ap.add_argument("--estimator", choices=sorted(ESTIMATORS), default=None,
                    help="navigation to replay (default: the run's own)")
    ap.add_argument("--set", action="append", default=[], metavar="NODE.PARAM=VALUE",
                    help="parameter override, e.g. position_observer.observer.gains=table (repeatable)")
    ap.add_argument("--out", default=None, help="output folder (default: RUN/replay)")
    ap.add_argument("--no-plots", action="store_true")
    a = ap.parse_args(argv)
    src = Path(a.source)
    if not (src / "flight.mcap").exists() and not (src.is_file() and src.suffix == ".mcap"):
        print(f"quad replay: source {a.source!r} is neither a run folder with flight.mcap nor an .mcap file",
              file=sys.stderr)
        return 2
    try:
        overrides = _parse_set(a.set)
    except ValueError as e:
        print(f"quad replay: {e}", file=sys.stderr)
        return 2
    s = run(src, a.estimator, overrides, a.out, plots=not a.no_plots)
    vr, vt = s["vs_recorded"], s["vs_truth"]
    print(f"replayed {s['replayed']} estimates from {s['samples']} samples ({s['profile']})")
    if vr.get("n"):
        print(f"  vs recorded estimate: position RMSE {vr['pos_rmse_m'] * 1e3:.4f} mm (max {vr['pos_max_m'] * 1e3:.4f}), "
              f"attitude RMSE {vr['att_rmse_deg']:.5f} deg over {vr['n']} stamps")
    if vt and vt.get("n"):
        print(f"  vs truth: position RMSE {vt['pos_rmse_m'] * 1e3:.3f} mm, attitude RMSE {vt['att_rmse_deg']:.4f} deg")
    print(f"  written: {Path(a.out) if a.out else Path(a.source) / 'replay'}")
    print(json.dumps({k: s[k] for k in ("vs_recorded", "vs_truth")}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
