"""The online vision-delay estimate over a Monte-Carlo campaign (config/campaigns/vision_delay.yaml).

    ./quad bench campaign_delay [--spec FILE] [--runs N] [--workers K] [--out DIR]

The VICON fixes are stamped at arrival, their latency (20-120 ms) is drawn per run and unknown to the
stack, which is configured with the Table 8.1 latency of 40 ms. The same draws (same campaign seed and
indices: the same vehicles, sensor errors, wind and noise) are flown three ways, each a campaign of its
own on the same Dask workers:

* ``estimated``: the spec as it is (the estimate starts at 40 ms and replaces it once the evidence
  rejects it, quad_estimation.vision_delay);
* ``configured``: the estimate switched off (``vision_delay.enabled: false``): the 40 ms are fused, as
  a hand-set ``EKF2_EV_DELAY`` would be;
* ``known``: the true delay given: the fixes stamped at capture and the configured delay 0, so every
  fix is fused at its true capture time.

Last line: one JSON object with ``runs`` and, per variant, ``<variant>_failure_rate``,
``<variant>_rmse_p50_mm``, ``<variant>_rmse_p95_mm``; the estimate's error at the end of the flights
(``delay_err_p50_ms``, ``delay_err_p95_ms``, ``delay_err_max_ms``: fused minus true delay), the share
of flights that ended with the estimate in use (``delay_in_use_share``), and the ratios of the RMSE
medians to the known-delay flights' (``estimated_vs_known_rmse_p50``, ``configured_vs_known_rmse_p50``).
"""
import argparse
import copy
import json
import math
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def variant_doc(doc: dict, variant: str) -> dict:
    """The campaign document of one variant (the spec's draws unchanged but for the stamp and the stack)."""
    d = copy.deepcopy(doc)
    d["name"] = f"{doc.get('name', 'vision_delay')}-{variant}"
    po = d.setdefault("stack", {}).setdefault("position_observer", {})
    if variant == "configured":
        po["vision_delay.enabled"] = False
    elif variant == "known":
        po["vision_delay.initial"] = 0.0
        po["vision_delay.enabled"] = False
        d.setdefault("dispersions", {})["sim.vision_stamp"] = {"fixed": "capture"}
    elif variant != "estimated":
        raise ValueError(variant)
    return d


def _p(a, q):
    a = sorted(x for x in a if isinstance(x, (int, float)) and math.isfinite(x))
    if not a:
        return None
    import numpy as np
    return float(np.percentile(a, q))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="./quad bench campaign_delay", description=__doc__.split("\n\n")[0])
    ap.add_argument("--spec", default=str(ROOT / "config" / "campaigns" / "vision_delay.yaml"))
    ap.add_argument("--runs", type=int, default=60)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default=None, help="parent directory of the three campaigns")
    a = ap.parse_args(argv)

    import os

    import yaml
    from distributed import Client, LocalCluster

    from quad_bringup.campaign.report import summarize, write_report
    from quad_bringup.campaign.runner import run_campaign
    from quad_bringup.campaign.spec import parse_spec

    doc = yaml.safe_load(Path(a.spec).read_text())
    out = Path(a.out) if a.out else ROOT / "runs" / f"bench-campaign-delay-{time.strftime('%Y%m%d-%H%M%S')}"
    line = {"runs": a.runs}
    recs = {}
    load = os.getloadavg()[0]
    cluster = LocalCluster(n_workers=a.workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                           dashboard_address=None)
    try:
        with Client(cluster) as client:
            for variant in ("estimated", "configured", "known"):
                spec = parse_spec(variant_doc(doc, variant), where=f"{a.spec} ({variant})").with_overrides(runs=a.runs)
                res = run_campaign(spec, out / variant, client=client, progress=False)
                write_report(out / variant, records=res.records, spec=spec)
                recs[variant] = res.records
                s = summarize(res.records)
                line[f"{variant}_failure_rate"] = s["failure_rate"]
                line[f"{variant}_rmse_p50_mm"] = round(1e3 * s["rmse_p50_m"], 2) if s["rmse_p50_m"] is not None else None
                line[f"{variant}_rmse_p95_mm"] = round(1e3 * s["rmse_p95_m"], 2) if s["rmse_p95_m"] is not None else None
                print(f"{variant}: {json.dumps(s)}", file=sys.stderr, flush=True)
    finally:
        cluster.close()
    est = recs["estimated"]
    err = [1e3 * abs(r["vision_delay_s"] - r["vision_delay_true_s"]) for r in est
           if r.get("vision_delay_s") is not None and r.get("vision_delay_true_s") is not None]
    line["delay_err_p50_ms"] = round(_p(err, 50), 3) if err else None
    line["delay_err_p95_ms"] = round(_p(err, 95), 3) if err else None
    line["delay_err_max_ms"] = round(max(err), 3) if err else None
    line["delay_in_use_share"] = round(sum(1 for r in est if r.get("vision_delay_in_use")) / max(len(est), 1), 3)
    # paired per run: the same draw flown with the estimate and with the true delay
    known = {r["index"]: r for r in recs["known"]}
    for variant in ("estimated", "configured"):
        k50 = line["known_rmse_p50_mm"]
        v50 = line[f"{variant}_rmse_p50_mm"]
        line[f"{variant}_vs_known_rmse_p50"] = round(v50 / k50, 3) if v50 and k50 else None
        pairs = [r["rmse_m"] / known[r["index"]]["rmse_m"] for r in recs[variant]
                 if r["index"] in known and r.get("rmse_m") and known[r["index"]].get("rmse_m")]
        line[f"{variant}_vs_known_paired_p50"] = round(_p(pairs, 50), 3) if pairs else None
    line["sim_rtf_per_core"] = round(summarize(est)["sim_rtf_per_core"] or 0.0, 3)
    line["load_avg_1min_start"] = round(load, 2)
    line["out"] = str(out)
    print(json.dumps(line))
    return 0


if __name__ == "__main__":
    sys.exit(main())
