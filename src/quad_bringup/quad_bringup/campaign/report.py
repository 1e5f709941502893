"""Campaign report: summary statistics, figures (PNG) and one self-contained ``report.html``.

    summ = summarize(records)                   # the numbers the CLI and the bench print
    write_report(run_dir)                       # OUT/report.html + OUT/*.png from OUT/records

Statistics:

* failure rate k/n with its 95 % Wilson score interval (:func:`wilson`), which stays inside [0, 1]
  and is sensible for k = 0 or k = n, unlike the normal approximation;
* empirical CDFs and the 50/95/99 % quantiles of RMSE and maximum error over the runs that produced
  a tracking error (crashed runs included: their error up to the crash counts);
* sensitivity: Spearman's rank correlation of every dispersed scalar (record column ``p.*``) with
  the RMSE, ranked by its magnitude; rank correlation needs no linearity and is insensitive to a
  parameter's units and outliers. A column that is constant over the runs is left out.
* the 10 worst runs: failed runs first, then by maximum error; each with the command that replays
  it (``./quad campaign --replay RUN_DIR INDEX``: the same draw, the time series, plots and an MCAP bag).
"""
from __future__ import annotations

import base64
import html
import math
from pathlib import Path

import numpy as np

__all__ = ["wilson", "spearman", "summarize", "sensitivity", "worst_runs", "write_report", "replay_command"]


def wilson(k: int, n: int, z: float = 1.959964) -> tuple:
    """(k/n, lower, upper) of the Wilson score interval (default 95 %). n = 0 gives (0, 0, 1)."""
    if n <= 0:
        return 0.0, 0.0, 1.0
    p = k / n
    den = 1.0 + z * z / n                                  # >= 1: no division by zero
    c = (p + z * z / (2 * n)) / den
    h = z * math.sqrt(max(p * (1.0 - p) / n + z * z / (4 * n * n), 0.0)) / den
    return p, max(0.0, c - h), min(1.0, c + h)


def _vals(records, key) -> np.ndarray:
    v = [r.get(key) for r in records]
    return np.array([x for x in v if isinstance(x, (int, float)) and math.isfinite(x)], dtype=float)


def _q(a: np.ndarray, q: float):
    return float(np.percentile(a, q)) if len(a) else None


def summarize(records: list) -> dict:
    """Counts, failure rate with its 95 % CI, RMSE / max-error quantiles, throughput (per CPU core)."""
    n = len(records)
    k = sum(1 for r in records if r.get("failed"))
    p, lo, hi = wilson(k, n)
    rmse, emax = _vals(records, "rmse_m"), _vals(records, "max_err_m")
    sim_s = float(sum(r.get("sim_s") or 0.0 for r in records))
    cpu_s = float(sum(r.get("cpu_s") or 0.0 for r in records))
    wall_s = float(sum(r.get("wall_s") or 0.0 for r in records))
    out = {"runs": n, "failures": k, "failure_rate": p, "failure_rate_ci95": [lo, hi],
           "crashes": sum(1 for r in records if r.get("crashed")),
           "errors": sum(1 for r in records if r.get("error"))}
    for name, a in (("rmse", rmse), ("max_err", emax)):
        for q in (50, 95, 99):
            out[f"{name}_p{q}_m"] = _q(a, q)
    out["max_tilt_deg_max"] = _q(_vals(records, "max_tilt_deg"), 100)
    # the vision delay fused at the end of each flight against the fixes' true delay behind their stamps
    derr = np.array([abs(r["vision_delay_s"] - r["vision_delay_true_s"]) for r in records
                     if isinstance(r.get("vision_delay_s"), (int, float)) and isinstance(r.get("vision_delay_true_s"), (int, float))
                     and math.isfinite(r["vision_delay_s"]) and math.isfinite(r["vision_delay_true_s"])], dtype=float)
    if len(derr):
        for q in (50, 95, 100):
            out[f"vision_delay_err_p{q}_ms"] = 1e3 * _q(derr, q)
        out["vision_delay_in_use_share"] = sum(1 for r in records if r.get("vision_delay_in_use")) / max(n, 1)
    out["sim_s_total"] = sim_s
    out["cpu_s_total"] = cpu_s
    # per core: CPU seconds of the flights (each run's process time on its worker)
    out["flights_per_core_minute"] = n / (cpu_s / 60.0) if cpu_s > 0 else None
    out["sim_rtf_per_core"] = sim_s / cpu_s if cpu_s > 0 else None
    out["run_wall_s_mean"] = wall_s / n if n else None
    return out


def _ranks(x: np.ndarray) -> np.ndarray:
    """Ranks 1..n, ties get their average rank."""
    order = np.argsort(x, kind="mergesort")
    r = np.empty(len(x))
    r[order] = np.arange(1, len(x) + 1)
    xs = x[order]
    i = 0
    while i < len(xs):
        j = i
        while j + 1 < len(xs) and xs[j + 1] == xs[i]:
            j += 1
        if j > i:
            r[order[i:j + 1]] = 0.5 * (i + j) + 1.0
        i = j + 1
    return r


def spearman(x, y) -> tuple:
    """(rho, p) of Spearman's rank correlation: Pearson's correlation of the (tie-averaged) ranks; p is
    two-sided from rho's null distribution N(0, 1/(n - 1)) (accurate for the tens to thousands of runs
    of a campaign). Guard: a constant input has no rank correlation, (0, 1) is returned."""
    rx, ry = _ranks(np.asarray(x, float)), _ranks(np.asarray(y, float))
    rx -= rx.mean()
    ry -= ry.mean()
    den = math.sqrt(float(rx @ rx) * float(ry @ ry))
    n = len(rx)
    if den <= 0.0 or n < 3:
        return 0.0, 1.0
    rho = max(-1.0, min(1.0, float(rx @ ry) / den))
    return rho, math.erfc(abs(rho) * math.sqrt((n - 1) / 2.0))


def sensitivity(records: list, metric: str = "rmse_m") -> list:
    """[(parameter, spearman_rho, p_value, n)] for every varying ``p.*`` column, by |rho| descending."""
    cols = sorted({k for r in records for k in r if k.startswith("p.")})
    out = []
    for c in cols:
        pairs = [(r.get(c), r.get(metric)) for r in records]
        pairs = [(float(x), float(y)) for x, y in pairs
                 if isinstance(x, (int, float)) and isinstance(y, (int, float)) and math.isfinite(x) and math.isfinite(y)]
        if len(pairs) < 3:
            continue
        x, y = np.array(pairs).T
        if np.ptp(x) == 0.0 or np.ptp(y) == 0.0:
            continue                                           # constant: rank correlation undefined
        rho, pv = spearman(x, y)
        out.append((c[2:], rho, pv, len(pairs)))
    out.sort(key=lambda t: -abs(t[1]))
    return out


def worst_runs(records: list, n: int = 10) -> list:
    """The ``n`` worst runs: failed first, then by maximum error (a missing error counts as worst)."""
    def key(r):
        e = r.get("max_err_m")
        return (0 if r.get("failed") else 1, -(e if isinstance(e, (int, float)) and math.isfinite(e) else math.inf))
    return sorted(records, key=key)[:n]


def replay_command(run_dir, index: int) -> str:
    return f"./quad campaign --replay {run_dir} {int(index)}"


def _fmt(v, nd: int = 3) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.{nd}g}" if abs(v) < 1e4 else f"{v:.3e}"
    return str(v)


def _figures(records: list, out: Path, sens: list, summ: dict) -> dict:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files = {}

    def save(fig, key: str, name: str) -> None:
        fig.tight_layout()
        files[key] = out / name
        fig.savefig(files[key], dpi=100)
        plt.close(fig)

    fig, axs = plt.subplots(1, 2, figsize=(10, 3.8))
    for ax, key, lab in ((axs[0], "rmse_m", "RMSE"), (axs[1], "max_err_m", "maximum error")):
        a = np.sort(_vals(records, key))
        if len(a):
            ax.step(a * 100.0, np.arange(1, len(a) + 1) / len(a), where="post")
            for q, ls in ((50, ":"), (95, "--"), (99, "-.")):
                ax.axvline(np.percentile(a, q) * 100.0, color="0.5", ls=ls, lw=0.9, label=f"p{q}")
            ax.legend(loc="lower right")
        ax.set_xlabel(f"{lab} of the position (cm)")
        ax.set_ylabel("share of runs")
        ax.set_ylim(0, 1.02)
        ax.grid(alpha=0.3)
    fig.suptitle(f"CDF over {len(records)} runs")
    save(fig, "cdf", "cdf_error.png")

    groups = [("all runs", records)]
    fault_cols = sorted({k for r in records for k in r if k.startswith("p.fault.") and k.count(".") == 2})
    for c in fault_cols:
        groups.append((f"{c[8:]}", [r for r in records if r.get(c)]))
        groups.append((f"no {c[8:]}", [r for r in records if not r.get(c)]))
    groups = [(g, rs) for g, rs in groups if rs]
    fig, ax = plt.subplots(figsize=(10, 0.5 + 0.45 * len(groups)))
    for i, (g, rs) in enumerate(groups):
        k = sum(1 for r in rs if r.get("failed"))
        p, lo, hi = wilson(k, len(rs))
        ax.errorbar([p * 100.0], [i], xerr=[[(p - lo) * 100.0], [(hi - p) * 100.0]], fmt="o", capsize=4)
        ax.text(min(hi * 100.0 + 1.0, 98.0), i, f"{k}/{len(rs)}", va="center", fontsize=8)
    ax.set_yticks(range(len(groups)))
    ax.set_yticklabels([g for g, _ in groups])
    ax.invert_yaxis()
    ax.set_xlim(0, 100)
    ax.set_xlabel("failure rate (%) with 95 % Wilson interval")
    ax.grid(alpha=0.3, axis="x")
    save(fig, "failure", "failure_rate.png")

    top = sens[:15]
    fig, ax = plt.subplots(figsize=(10, 0.6 + 0.35 * max(len(top), 1)))
    if top:
        ax.barh(range(len(top)), [t[1] for t in top],
                color=["tab:red" if t[1] > 0 else "tab:blue" for t in top])
        ax.set_yticks(range(len(top)))
        ax.set_yticklabels([t[0] for t in top], fontsize=8)
        ax.invert_yaxis()
    else:
        ax.text(0.5, 0.5, "no varying parameter", ha="center", transform=ax.transAxes)
    ax.axvline(0, color="k", lw=0.8)
    ax.set_xlim(-1, 1)
    ax.set_xlabel("Spearman rank correlation with the RMSE")
    ax.grid(alpha=0.3, axis="x")
    save(fig, "sensitivity", "sensitivity.png")
    return files


def _img(path: Path, alt: str) -> str:
    b = base64.b64encode(path.read_bytes()).decode()
    return f'<figure id="fig-{path.stem}"><img alt="{html.escape(alt)}" src="data:image/png;base64,{b}"/>' \
           f'<figcaption>{html.escape(alt)}</figcaption></figure>'


def write_report(run_dir: str | Path, records: list | None = None, spec=None, title: str | None = None,
                 run_dir_label: str | None = None) -> Path:
    """Write ``RUN_DIR/report.html`` (PNGs embedded, no server or network needed) and the PNGs."""
    from .runner import RecordStore, load_run_spec

    out = Path(run_dir)
    records = RecordStore(out).read() if records is None else records
    spec = load_run_spec(out) if spec is None else spec
    label = run_dir_label or str(out)
    summ = summarize(records)
    sens = sensitivity(records)
    files = _figures(records, out, sens, summ)
    worst = worst_runs(records)
    e = html.escape
    h = ["<!DOCTYPE html><html><head><meta charset='utf-8'>",
         f"<title>{e(title or 'Campaign ' + spec.name)}</title>",
         "<style>body{font-family:sans-serif;max-width:1100px;margin:auto;padding:1em}"
         "table{border-collapse:collapse;font-size:0.85em}td,th{border:1px solid #bbb;padding:2px 6px}"
         "th{background:#eee}code{background:#f4f4f4;padding:1px 3px}img{max-width:100%}</style></head><body>",
         f"<h1>Monte-Carlo campaign <code>{e(spec.name)}</code></h1>",
         f"<p>{e(spec.description)}</p>" if spec.description else "",
         f"<p>{summ['runs']} runs, campaign seed {spec.seed}; flight: "
         + ", ".join(f"{e(k)} <code>{e(str(v))}</code>" for k, v in spec.flight.items()) + "</p>",
         "<h2>Summary</h2><table id='summary'><tr><th>quantity</th><th>value</th></tr>"]
    lo, hi = summ["failure_rate_ci95"]
    rows = [("runs", summ["runs"]), ("failures", summ["failures"]),
            ("failure rate (95 % Wilson CI)", f"{summ['failure_rate'] * 100:.1f} % [{lo * 100:.1f}, {hi * 100:.1f}] %"),
            ("crashes", summ["crashes"]), ("errors", summ["errors"])]
    rows += [(f"{n} p{q} (m)", summ[f"{n}_p{q}_m"]) for n in ("rmse", "max_err") for q in (50, 95, 99)]
    rows += [("flights per core-minute", summ["flights_per_core_minute"]),
             ("simulated s per CPU s", summ["sim_rtf_per_core"])]
    h += [f"<tr><td>{e(k)}</td><td>{e(_fmt(v))}</td></tr>" for k, v in rows]
    h.append("</table>")
    if spec.failure:
        h.append("<p>A run fails when it crashes or diverges, its flight raises, or " +
                 ", ".join(f"<code>{e(k)}</code> &gt; {v:g}" for k, v in spec.failure.items()) + ".</p>")
    h.append("<h2>Error distribution</h2>" + _img(files["cdf"], "CDF of the RMSE and the maximum position error"))
    h.append("<h2>Failure rate</h2>" + _img(files["failure"], "Failure rate with its 95 % Wilson interval, "
                                                                 "overall and split by each fault"))
    h.append("<h2>Sensitivity</h2>" + _img(files["sensitivity"], "Spearman rank correlation of each dispersed "
                                                                     "parameter with the RMSE"))
    h.append("<table id='sensitivity'><tr><th>parameter</th><th>Spearman rho</th><th>p-value</th><th>runs</th></tr>")
    h += [f"<tr><td>{e(c)}</td><td>{rho:+.3f}</td><td>{pv:.2g}</td><td>{n}</td></tr>" for c, rho, pv, n in sens[:25]]
    h.append("</table>")
    h.append("<h2>Worst runs</h2><p>Failed runs first, then by maximum error. Each command flies the run "
             "again from its draw and writes plots and an MCAP bag.</p>")
    h.append("<table id='worst-runs'><tr><th>index</th><th>mission</th><th>RMSE (m)</th><th>max error (m)</th>"
             "<th>max tilt (deg)</th><th>saturation (%)</th><th>verdict</th><th>replay</th></tr>")
    for r in worst:
        h.append(f"<tr><td>{r['index']}</td><td>{e(str(r.get('mission')))}</td><td>{_fmt(r.get('rmse_m'))}</td>"
                 f"<td>{_fmt(r.get('max_err_m'))}</td><td>{_fmt(r.get('max_tilt_deg'))}</td>"
                 f"<td>{_fmt(r.get('saturation_pct'))}</td><td>{e(r.get('failure_reason') or 'ok')}</td>"
                 f"<td><code>{e(replay_command(label, r['index']))}</code></td></tr>")
    h.append("</table>")
    try:
        from .runner import applicable
        dropped = applicable(spec)[1]
    except Exception:  # noqa: BLE001 - a report of records whose sim loop is not importable here
        dropped = []
    disp = [(k, d) for k, d in spec.dispersions.items()]
    if disp or spec.faults:
        h.append("<h2>Dispersions</h2><table id='dispersions'><tr><th>target</th><th>law</th><th>mode</th>"
                 "<th>size</th></tr>")
        h += [f"<tr><td>{e(k)}{' (not applied)' if k in dropped else ''}</td><td>{e(d.law)} "
              f"{e(str(list(d.args)))}</td><td>{e(d.mode)}</td><td>{d.size}</td></tr>" for k, d in disp]
        for name, f in spec.faults.items():
            fields = ", ".join(f"{k}: {d.law} {list(d.args)}" for k, d in f.items() if k != "probability")
            h.append(f"<tr><td>fault {e(name)}</td><td>probability {f['probability']:g}; {e(fields)}</td>"
                     f"<td></td><td></td></tr>")
        h.append("</table>")
        if dropped:
            h.append("<p id='not-applied'>Not applied: the sim loop offers no hook for " +
                     ", ".join(f"<code>{e(k)}</code>" for k in dropped) + " yet; these were not dispersed "
                     "(the records hold no value for them).</p>")
    h.append("</body></html>")
    p = out / "report.html"
    p.write_text("\n".join(x for x in h if x))
    return p
