"""Benchmark of the Monte-Carlo campaign runner (quad_bringup.campaign) on the in-process sim loop.

    ./quad bench campaign [--spec FILE] [--runs N] [--workers K] [--from RUN_DIR] [--profile]

Flies a campaign (default: config/campaigns/nominal_dispersion.yaml, 20 runs, 2 local Dask workers)
or summarises one already flown (``--from RUN_DIR``), then replays the worst run in this process
from its (seed, index) and compares the record with the stored one, timing columns aside.
Throughput is per CPU core: simulated seconds and flights per CPU second of the workers' flight
processes (each run's process time), with estimation in the loop at the IMU rate (1 kHz).
``--profile``: a cProfile of one flight (top functions by own time) when below the 8x target.

Last line: one JSON object with runs, failures, failure_rate, rmse_p50_m, rmse_p95_m, rmse_p99_m,
flights_per_core_minute, sim_rtf_per_core, worst_replay_matches (plus campaign_wall_s, out).
"""
import argparse
import cProfile
import io
import json
import pstats
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RTF_TARGET = 8.0


def profile_one(spec, index: int) -> list:
    from quad_bringup.campaign.draws import make_draw
    from quad_bringup.campaign.runner import applicable, run_flight

    draw = make_draw(applicable(spec)[0], index, spec.seed)
    pr = cProfile.Profile()
    pr.enable()
    run_flight(draw)
    pr.disable()
    s = io.StringIO()
    st = pstats.Stats(pr, stream=s)
    total = sum(v[2] for v in st.stats.values())          # own time over all functions
    rows = sorted(((v[2], f"{Path(k[0]).name}:{k[1]}({k[2]})") for k, v in st.stats.items()), reverse=True)[:15]
    return [{"fn": name, "own_s": round(own, 3), "share": round(own / total, 3) if total > 0 else None}
            for own, name in rows]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="./quad bench campaign", description=__doc__.split("\n\n")[0])
    ap.add_argument("--spec", default=str(ROOT / "config" / "campaigns" / "nominal_dispersion.yaml"))
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--from", dest="from_dir", default=None, help="summarise this campaign directory instead")
    ap.add_argument("--out", default=None)
    ap.add_argument("--profile", action="store_true", help="profile one flight when below the throughput target")
    a = ap.parse_args(argv)

    from quad_bringup.campaign.replay import replay
    from quad_bringup.campaign.report import summarize, worst_runs, write_report
    from quad_bringup.campaign.runner import RecordStore, load_run_spec, run_campaign
    from quad_bringup.campaign.spec import load_spec

    wall = None
    if a.from_dir:
        out = Path(a.from_dir)
        spec = load_run_spec(out)
        records = RecordStore(out).read()
    else:
        spec = load_spec(a.spec).with_overrides(runs=a.runs)
        out = Path(a.out) if a.out else ROOT / "runs" / f"bench-campaign-{time.strftime('%Y%m%d-%H%M%S')}"
        res = run_campaign(spec, out, workers=a.workers, progress=False)
        records, wall = res.records, res.wall_s
    write_report(out, records=records, spec=spec)
    summ = summarize(records)
    worst = worst_runs(records, 1)[0]
    t0 = time.perf_counter()
    rep = replay(out, worst["index"], plots=False, bag=False)
    print(f"worst run {worst['index']} replayed in {time.perf_counter() - t0:.1f} s: matches={rep['matches']}",
          file=sys.stderr)
    prof = None
    if a.profile and (summ["sim_rtf_per_core"] or 0.0) < RTF_TARGET:
        prof = profile_one(spec, worst["index"])
        for p in prof:
            print(f"  {p['own_s']:8.3f} s  {100 * (p['share'] or 0):5.1f} %  {p['fn']}")
    line = {"runs": summ["runs"], "failures": summ["failures"], "failure_rate": summ["failure_rate"],
            "failure_rate_ci95": summ["failure_rate_ci95"],
            "rmse_p50_m": summ["rmse_p50_m"], "rmse_p95_m": summ["rmse_p95_m"], "rmse_p99_m": summ["rmse_p99_m"],
            "max_err_p99_m": summ["max_err_p99_m"],
            "flights_per_core_minute": summ["flights_per_core_minute"], "sim_rtf_per_core": summ["sim_rtf_per_core"],
            "sim_rtf_target": RTF_TARGET, "worst_replay_matches": bool(rep["matches"]),
            "worst_index": worst["index"], "campaign_wall_s": wall, "out": str(out)}
    if prof is not None:
        line["profile_top"] = prof[:8]
    print(json.dumps(line))
    return 0


if __name__ == "__main__":
    sys.exit(main())
