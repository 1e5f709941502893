"""Campaign runner: one sim-loop flight per run on Dask workers, records to Parquet as they finish.

    result = run_campaign(spec, out_dir, workers=2)              # a LocalCluster on 127.0.0.1
    result = run_campaign(spec, out_dir, scheduler="tcp://HOST:8786")   # an existing cluster
    result = run_campaign(spec, out_dir, resume=True)            # continue an interrupted campaign

A run is ``run_flight(make_draw(spec, index, seed))``: one in-process flight of
:func:`quad_bringup.sim_loop.fly` (no ROS, no DDS) turned into a flat record (the drawn parameters,
the metrics, crash flag and cause, wall and CPU time). :func:`run_flight` is the one place that maps
a draw onto the sim loop's API.

Robustness: a run is a pure function of (spec, seed, index), so a run lost with a worker is flown
again elsewhere (Dask reschedules it) with the same record; the client keeps the first record of
each index only, so every run is recorded exactly once. Records are flushed to
``OUT/records/part-NNNNN.parquet`` in small batches while the campaign runs (and on Ctrl-C), so an
interrupted campaign keeps what it flew; ``resume=True`` flies only the indices not yet recorded.
"""
from __future__ import annotations

import importlib.util
import json
import logging
import math
import os
import sys
import time
import traceback
from dataclasses import dataclass
from pathlib import Path

from .draws import make_draw
from .spec import CampaignSpec, parse_spec

__all__ = ["run_flight", "fly_draw", "fault_events", "applicable", "result_sim_seconds", "NAMESPACE_HOOKS", "record_from", "run_index", "run_campaign", "RecordStore",
           "CampaignResult", "TIMING_COLUMNS", "deterministic", "load_run_spec", "run_serial"]

#: record columns that measure the machine, not the flight (excluded when records are compared)
TIMING_COLUMNS = ("wall_s", "cpu_s", "worker")
METRICS = ("rmse_m", "max_err_m", "max_tilt_deg", "saturation_pct", "failsafe_events", "crashed", "cause")


# ---------------------------------------------------------------------------------------------
# the adapter: draw -> sim-loop flight -> record (the one place that knows the sim loop's API)
# ---------------------------------------------------------------------------------------------
#: what the sim loop's ``fly`` needs to apply a target namespace: namespace -> keyword of ``fly``
NAMESPACE_HOOKS = {"vehicle": "plant_vehicle", "init": "initial_error"}


def _fly_keywords() -> set:
    import inspect

    from quad_bringup.sim_loop import fly
    return set(inspect.signature(fly).parameters)


def applicable(spec: CampaignSpec) -> tuple:
    """(spec, not_applied): the spec without the dispersions the sim loop cannot apply (a namespace of
    :data:`NAMESPACE_HOOKS` whose keyword ``fly`` lacks), and their names. A draw never holds a value the
    flight did not use, so the records and the sensitivity ranking show only what was flown."""
    import copy

    kws = _fly_keywords()
    dropped = sorted(n for n in spec.dispersions if NAMESPACE_HOOKS.get(n.partition(".")[0], "") not in kws | {""})
    if not dropped:
        return spec, []
    s = copy.copy(spec)
    s.dispersions = {k: v for k, v in spec.dispersions.items() if k not in dropped}
    return s, dropped


def fault_events(faults: dict) -> list:
    """The draw's faults as sim-loop events (times after the mission's start)."""
    from quad_bringup.sim_loop import Event

    ev = []
    for name, f in sorted(faults.items()):
        t = float(f.get("t_s", 0.0))
        if name == "arm_mass":
            ev.append(Event(t, "attach_mass", {"mass_kg": float(f["mass_kg"]), "rotor": int(f["rotor"]),
                                               "below_m": float(f.get("below_m", 0.0))}))
        elif name == "vision_dropout":
            ev.append(Event(t, "dropout", {"sensor": "vision", "duration_s": float(f["duration_s"])}))
        elif name == "rotor_thrust_loss":
            ev.append(Event(t, "rotor_thrust", {"rotor": int(f["rotor"]), "fraction": 1.0 - float(f["share"])}))
    return ev


def fly_draw(draw: dict, **extra):
    """Fly the run ``draw`` describes with :func:`quad_bringup.sim_loop.fly`; returns its FlightResult.

    Simulator parameters (sensor quality, rotor gains, wind, turbulence) go to the plant through
    ``sim_params``, faults become the sim loop's events. The dispersed vehicle goes to the plant only
    (``plant_vehicle``), the initial-state errors to ``initial_error`` (a step of the true state at the
    mission start), where the sim loop offers them
    (:func:`applicable` leaves them out of the draws otherwise). ``extra`` goes to ``fly`` unchanged."""
    from quad_bringup.sim_loop import fly

    f = draw["flight"]
    kw = dict(mission=f["mission"], sensors=f["sensors"], design=f["design"], l1=bool(f["l1"]),
              vehicle=f["vehicle"], seed=int(draw["sim_seed"]), laps=float(f["laps"]),
              altitude=float(f["altitude"]))
    if f.get("speed") is not None:
        kw["speed"] = float(f["speed"])
    if draw["sim"]:
        kw["sim_params"] = dict(draw["sim"])
    if draw["faults"]:
        kw["events"] = fault_events(draw["faults"])
    if draw["vehicle"]:
        kw[NAMESPACE_HOOKS["vehicle"]] = dict(draw["vehicle"])
    if draw["init"]:
        kw[NAMESPACE_HOOKS["init"]] = dict(draw["init"])
    if draw.get("stack"):
        kw["overrides"] = {k: dict(v) for k, v in draw["stack"].items()}
    kw.update(extra)
    return fly(**kw)


def record_from(draw: dict, metrics: dict, sim_s: float, wall_s: float, cpu_s: float, error: str | None = None) -> dict:
    """The flat record of one run: identity, drawn parameters (``p.`` columns), metrics, verdict."""
    m = dict(metrics or {})
    crashed = bool(m.get("crashed", False))
    cause = m.get("cause") or None
    rec = {"index": int(draw["index"]), "campaign_seed": int(draw["campaign_seed"]),
           "sim_seed": int(draw["sim_seed"]), "mission": str(draw["flight"]["mission"])}
    for k in ("rmse_m", "max_err_m", "max_tilt_deg", "saturation_pct",
              "vision_delay_true_s", "vision_delay_s", "vision_delay_est_s", "vision_delay_std_s"):
        v = m.get(k)
        rec[k] = float(v) if isinstance(v, (int, float)) and math.isfinite(v) else None
    rec["vision_delay_in_use"] = bool(m.get("vision_delay_in_use", False))
    rec["failsafe_events"] = int(m.get("failsafe_events") or 0)
    rec["crashed"] = crashed
    rec["cause"] = None if cause is None else str(cause)
    rec["error"] = error
    reasons = []
    if error:
        reasons.append("error")
    if crashed:
        reasons.append(f"crashed ({cause})" if cause else "crashed")
    for k, lim in sorted(draw.get("failure", {}).items()):
        v = rec.get(k)
        if v is None and not error and not crashed and k in rec:
            reasons.append(f"{k} missing")
        elif isinstance(v, (int, float)) and v > lim:
            reasons.append(f"{k} {v:.3g} > {lim:g}")
    if not error and rec["rmse_m"] is None:
        reasons.append("no tracking samples")
    rec["failed"] = bool(reasons)
    rec["failure_reason"] = "; ".join(reasons) if reasons else None
    rec["sim_s"] = float(sim_s)
    rec["wall_s"] = float(wall_s)
    rec["cpu_s"] = float(cpu_s)
    rec["worker"] = f"{os.uname().nodename}:{os.getpid()}"
    for k, v in sorted(draw["params"].items()):
        rec["p." + k] = v
    return rec


def result_sim_seconds(result) -> float:
    """Simulated seconds of a flight (the sim loop's ``sim_time_s``)."""
    v = (getattr(result, "metrics", None) or {}).get("sim_time_s")
    if isinstance(v, (int, float)) and math.isfinite(v):
        return float(v)
    t = getattr(result, "t", None)
    return float(t[-1]) if t is not None and len(t) else 0.0


def run_flight(draw: dict) -> dict:
    """One run: fly ``draw`` and return its record. Never raises for a flight that fails: an exception
    in the flight is a failed record with the error's last line (and the traceback's tail)."""
    w0, c0 = time.perf_counter(), time.process_time()
    try:
        res = fly_draw(draw)
        metrics, sim_s, err = dict(res.metrics), result_sim_seconds(res), None
    except Exception as e:  # noqa: BLE001 - a run's failure is data, the campaign goes on
        tb = traceback.format_exc().strip().splitlines()
        metrics, sim_s, err = {}, 0.0, f"{type(e).__name__}: {e} | {' / '.join(x.strip() for x in tb[-3:])}"
    return record_from(draw, metrics, sim_s, time.perf_counter() - w0, time.process_time() - c0, err)


def run_index(spec: CampaignSpec, seed: int, index: int, flight=None) -> dict:
    """What a worker executes: draw run ``index`` and fly it (``flight`` defaults to :func:`run_flight`)."""
    if flight is None:
        spec = applicable(spec)[0]
    return (flight or run_flight)(make_draw(spec, index, seed))


def deterministic(rec: dict) -> dict:
    """A record without its timing columns (what two flights of the same draw must share exactly)."""
    return {k: v for k, v in rec.items() if k not in TIMING_COLUMNS}


# ---------------------------------------------------------------------------------------------
# records on disk
# ---------------------------------------------------------------------------------------------
class RecordStore:
    """``OUT/records/part-NNNNN.parquet``: records appended in batches, read back as one list."""

    def __init__(self, out_dir: str | Path):
        self.dir = Path(out_dir) / "records"
        self.dir.mkdir(parents=True, exist_ok=True)
        self._pending: list = []
        parts = sorted(self.dir.glob("part-*.parquet"))
        self._next = 1 + max((int(p.stem.split("-")[1]) for p in parts), default=-1)

    def add(self, rec: dict) -> None:
        self._pending.append(rec)

    @property
    def pending(self) -> int:
        return len(self._pending)

    def flush(self) -> None:
        if not self._pending:
            return
        import pyarrow as pa
        import pyarrow.parquet as pq

        tbl = pa.Table.from_pylist(self._pending)
        p = self.dir / f"part-{self._next:05d}.parquet"
        tmp = p.with_suffix(".tmp")
        pq.write_table(tbl, tmp)
        os.replace(tmp, p)          # a part is there whole or not at all
        self._next += 1
        self._pending = []

    def read(self) -> list:
        """Every stored record (first one per index), sorted by index."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        parts = sorted(self.dir.glob("part-*.parquet"))
        if not parts:
            return []
        tbl = pa.concat_tables([pq.read_table(p) for p in parts], promote_options="default")
        seen, out = set(), []
        for r in tbl.to_pylist():
            if r["index"] not in seen:
                seen.add(r["index"])
                out.append(r)
        return sorted(out, key=lambda r: r["index"])

    def done(self) -> set:
        return {r["index"] for r in self.read()}


def load_run_spec(run_dir: str | Path) -> CampaignSpec:
    """The spec a campaign directory was flown with (``spec.yaml``, runs and seed resolved)."""
    import yaml

    p = Path(run_dir) / "spec.yaml"
    return parse_spec(yaml.safe_load(p.read_text()), where=str(p))


# ---------------------------------------------------------------------------------------------
# the campaign
# ---------------------------------------------------------------------------------------------
@dataclass
class CampaignResult:
    out_dir: Path
    records: list            # all records of the campaign directory, sorted by index
    flown: int               # runs flown by this call
    wall_s: float            # wall time of this call
    dashboard: str | None
    workers: int             # worker processes (threads) that served the campaign


def _without_runs(raw: dict) -> dict:
    """A spec document but its run count: resuming may extend a campaign by more runs."""
    return {k: v for k, v in raw.items() if k != "runs"}


def _log(msg: str) -> None:
    print(f"[campaign] {msg}", file=sys.stderr, flush=True)


def run_campaign(spec: CampaignSpec, out_dir: str | Path, *, workers: int = 2, scheduler: str | None = None,
                 resume: bool = False, flight=None, progress: bool = True, flush_every: int = 8,
                 flush_s: float = 5.0, client=None, on_record=None) -> CampaignResult:
    """Fly ``spec.runs`` runs of ``spec`` (seed ``spec.seed``) and store their records in ``out_dir``.

    ``workers``: worker processes of the LocalCluster started here (one thread each) when neither
    ``scheduler`` (address of a running Dask scheduler) nor ``client`` (a connected
    ``distributed.Client``) is given. ``resume``: keep the records already in ``out_dir`` and fly the
    rest (the directory's ``spec.yaml`` must match but for ``runs``, so a campaign can be extended). ``flight``: the per-run function (default
    :func:`run_flight`). ``on_record(rec)`` is called on the client for each new record."""
    from distributed import Client, LocalCluster, as_completed

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    spec_file = out / "spec.yaml"
    if spec_file.exists():
        old = load_run_spec(out)
        if _without_runs(old.raw) != _without_runs(spec.raw):
            if not resume:
                raise FileExistsError(f"{out} holds another campaign (spec.yaml differs); use a new --out")
            raise ValueError(f"--resume: {spec_file} differs from the given spec")
        if not resume and (out / "records").is_dir() and any((out / "records").glob("part-*.parquet")):
            raise FileExistsError(f"{out} already holds records of this campaign: pass --resume to continue it")
    spec_file.write_text(spec.to_yaml())
    store = RecordStore(out)
    done = store.done() if resume else set()
    todo = [i for i in range(spec.runs) if i not in done]
    dropped = applicable(spec)[1] if flight is None else []
    if dropped:
        _log(f"not applied (the sim loop's fly has no hook for them yet): {', '.join(dropped)}")
    meta = {"name": spec.name, "seed": spec.seed, "runs": spec.runs, "scheduler": scheduler or "LocalCluster",
            "not_applied": dropped, "python": sys.version.split()[0]}
    (out / "campaign.json").write_text(json.dumps(meta, indent=1))

    cluster = None
    own_client = client is None
    t0 = time.perf_counter()
    dashboard = None
    n_workers = 0
    bar = None
    seen: set = set(done)
    failures = sum(1 for r in store.read() if r.get("failed")) if done else 0
    try:
        if client is None:
            if scheduler:
                client = Client(scheduler, timeout="30s")
            else:
                cluster = LocalCluster(n_workers=int(workers), threads_per_worker=1, processes=True,
                                       host="127.0.0.1",
                                       dashboard_address="127.0.0.1:0",   # loopback (its HTTP server also serves /health)
                                       silence_logs=logging.ERROR)
                client = Client(cluster)
        n_workers = sum(w.get("nthreads", 1) for w in client.scheduler_info().get("workers", {}).values())
        if "dashboard" in (client.scheduler_info().get("services") or {}):
            try:
                dashboard = client.dashboard_link
            except Exception:  # noqa: BLE001 - no dashboard is no reason to stop a campaign
                dashboard = None
        _log(f"{spec.name}: {len(todo)} of {spec.runs} runs to fly (seed {spec.seed}) on {n_workers} worker "
             f"thread(s) at {client.scheduler.address}")
        if dashboard and cluster is not None and importlib.util.find_spec("bokeh") is None:
            dashboard += " (without the 'bokeh' package it serves /health and /metrics only, no dashboard pages)"
        _log(f"dashboard: {dashboard}" if dashboard else
             "dashboard: not available (the scheduler serves none; Dask's dashboard needs the 'bokeh' package)")
        if progress:
            from tqdm import tqdm
            bar = tqdm(total=spec.runs, initial=len(done), desc=spec.name, unit="run", file=sys.stderr,
                       dynamic_ncols=True)
            bar.set_postfix(failures=failures)
        futs = [client.submit(run_index, spec, spec.seed, i, flight, key=f"run-{spec.name}-{spec.seed}-{i}",
                              pure=False) for i in todo]
        last_flush = time.monotonic()
        for fut in as_completed(futs):
            try:
                rec = fut.result()
            except Exception as e:  # noqa: BLE001 - the run could not be served (e.g. KilledWorker)
                i = int(str(fut.key).rsplit("-", 1)[1])
                rec = record_from(make_draw(spec, i, spec.seed), {}, 0.0, 0.0, 0.0, error=f"{type(e).__name__}: {e}")
            fut.release()
            if rec["index"] in seen:
                continue
            seen.add(rec["index"])
            store.add(rec)
            failures += bool(rec.get("failed"))
            if on_record is not None:
                on_record(rec)
            if bar is not None:
                bar.update(1)
                bar.set_postfix(failures=failures)
            if store.pending >= flush_every or time.monotonic() - last_flush > flush_s:
                store.flush()
                last_flush = time.monotonic()
    finally:
        store.flush()
        if bar is not None:
            bar.close()
        if own_client and client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
    return CampaignResult(out_dir=out, records=store.read(), flown=len(seen) - len(done),
                          wall_s=time.perf_counter() - t0, dashboard=dashboard, workers=n_workers)


def run_serial(spec: CampaignSpec, indices=None, flight=None) -> list:
    """The same runs in this process, one after another (the reference a distributed campaign equals)."""
    idx = range(spec.runs) if indices is None else indices
    return [run_index(spec, spec.seed, i, flight) for i in idx]
