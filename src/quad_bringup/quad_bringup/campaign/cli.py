"""./quad campaign: fly a Monte-Carlo campaign, write its report, or replay one of its runs.

    ./quad campaign [--spec FILE] [--runs N] [--seed S] [--workers K] [--scheduler ADDRESS] [--out DIR] [--resume]
    ./quad campaign --replay RUN_DIR INDEX [--out DIR]
    ./quad campaign --report RUN_DIR
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

DEFAULT_CAMPAIGN = "campaigns/nominal_dispersion.yaml"


def _default_spec() -> Path:
    from ..stack import config_dir

    return config_dir() / DEFAULT_CAMPAIGN


def parse_args(argv=None):
    p = argparse.ArgumentParser(prog="./quad campaign", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    p.add_argument("--spec", default=None, help=f"campaign spec (YAML; default config/{DEFAULT_CAMPAIGN})")
    p.add_argument("--runs", type=int, default=None, help="number of runs (default: the spec's)")
    p.add_argument("--seed", type=int, default=None, help="campaign seed (default: the spec's)")
    p.add_argument("--workers", type=int, default=None,
                   help="worker processes of the local Dask cluster (default: the CPU count)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="a running Dask scheduler (tcp://HOST:8786) instead of a local cluster")
    p.add_argument("--out", default=None, help="campaign directory (default runs/campaign-<name>-<time>)")
    p.add_argument("--resume", action="store_true", help="continue the campaign in --out (fly the missing runs)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--replay", nargs=2, metavar=("RUN_DIR", "INDEX"),
                   help="fly run INDEX of the campaign in RUN_DIR again, with plots and an MCAP bag")
    p.add_argument("--report", metavar="RUN_DIR", help="(re)write the report of the campaign in RUN_DIR")
    a = p.parse_args(argv)
    if a.resume and not a.out:
        p.error("--resume needs --out DIR (the campaign to continue)")
    if a.workers is not None and a.workers < 1:
        p.error("--workers must be >= 1")
    if a.runs is not None and a.runs < 1:
        p.error("--runs must be >= 1")
    return a


def print_summary(summ: dict, out: Path, wall_s: float | None = None, workers: int | None = None) -> None:
    lo, hi = summ["failure_rate_ci95"]

    def f(v, unit="", scale=1.0):
        return "-" if v is None else f"{v * scale:.2f}{unit}"
    print(f"campaign: {summ['runs']} runs, {summ['failures']} failed "
          f"({summ['failure_rate'] * 100:.1f} %, 95 % CI {lo * 100:.1f}-{hi * 100:.1f} %), "
          f"{summ['crashes']} crashed, {summ['errors']} raised")
    print(f"  RMSE      p50 {f(summ['rmse_p50_m'], ' cm', 100)}  p95 {f(summ['rmse_p95_m'], ' cm', 100)}  "
          f"p99 {f(summ['rmse_p99_m'], ' cm', 100)}")
    print(f"  max error p50 {f(summ['max_err_p50_m'], ' cm', 100)}  p95 {f(summ['max_err_p95_m'], ' cm', 100)}  "
          f"p99 {f(summ['max_err_p99_m'], ' cm', 100)}")
    print(f"  throughput {f(summ['flights_per_core_minute'])} flights per core-minute, "
          f"{f(summ['sim_rtf_per_core'])} simulated s per CPU s"
          + (f"; campaign wall {wall_s:.1f} s on {workers} worker(s)" if wall_s is not None else ""))
    print(f"  report: {out / 'report.html'}")


def main(argv=None) -> int:
    a = parse_args(argv)
    from .report import summarize, write_report

    if a.replay:
        from .replay import replay

        res = replay(a.replay[0], int(a.replay[1]), out=a.out)
        print(json.dumps(res))
        return 0 if res["matches"] in (True, None) else 1
    if a.report:
        p = write_report(a.report)
        from .runner import RecordStore
        print_summary(summarize(RecordStore(a.report).read()), Path(a.report))
        print(p)
        return 0

    from .runner import load_run_spec, run_campaign
    from .spec import load_spec

    if a.resume and (Path(a.out) / "spec.yaml").exists():
        spec = load_run_spec(a.out)
        if a.spec:
            given = load_spec(a.spec).with_overrides(runs=a.runs or spec.runs, seed=a.seed if a.seed is not None
                                                     else spec.seed)
            if {k: v for k, v in given.raw.items() if k != "runs"} != \
                    {k: v for k, v in spec.raw.items() if k != "runs"}:
                print(f"--resume: {a.spec} is not the spec {a.out} was flown with", file=sys.stderr)
                return 2
        spec = spec.with_overrides(runs=a.runs, seed=a.seed)
    else:
        spec = load_spec(a.spec or _default_spec()).with_overrides(runs=a.runs, seed=a.seed)
    out = Path(a.out) if a.out else Path("runs") / f"campaign-{spec.name}-{time.strftime('%Y%m%d-%H%M%S')}"
    workers = a.workers or os.cpu_count() or 1
    try:
        res = run_campaign(spec, out, workers=workers, scheduler=a.scheduler, resume=a.resume,
                           progress=not a.no_progress)
    except KeyboardInterrupt:
        from .runner import RecordStore
        n = len(RecordStore(out).read())
        print(f"interrupted: {n} of {spec.runs} runs recorded in {out}; continue with "
              f"./quad campaign --resume --out {out}", file=sys.stderr)
        return 130
    write_report(out, records=res.records, spec=spec)
    summ = summarize(res.records)
    print_summary(summ, out, res.wall_s, res.workers)
    summ["campaign_wall_s"] = res.wall_s
    summ["out"] = str(out)
    print(json.dumps(summ))
    return 0


if __name__ == "__main__":
    sys.exit(main())
