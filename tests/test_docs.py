"""The user documentation stays true: README size and results table, the generated docs/results.md and
docs/thesis.md, the reference rewriter, and the set-up output."""
from __future__ import annotations

import ast
import importlib.machinery
import importlib.util
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tools"))
sys.path.insert(0, str(ROOT / "bench"))

import report  # noqa: E402
import thesis_map  # noqa: E402

#: docs/thesis.md's ids: reproduction targets R-01.., errata E-01.., derivations D-1.., practice notes P-01..
N_TARGETS, N_ERRATA, N_DERIVATIONS, N_PRACTICE = 29, 35, 3, 2


def load_quad():
    loader = importlib.machinery.SourceFileLoader("quad_script", str(ROOT / "quad"))
    spec = importlib.util.spec_from_loader("quad_script", loader)
    mod = importlib.util.module_from_spec(spec)
    loader.exec_module(mod)
    return mod


# ---------------------------------------------------------------- README

def readme() -> str:
    return (ROOT / "README.md").read_text(encoding="utf-8")


def test_readme_is_short_and_undated():
    text = readme()
    assert len(text.splitlines()) < 320
    assert not re.search(r"\b20\d\d-\d\d-\d\d\b", text), "the README states what is, not when it was measured"
    assert "./quad fly" in text.split("\n## ")[0] and "./quad test" in text.split("\n## ")[0]


def test_readme_links_resolve():
    for target in re.findall(r"\]\(((?!https?:)[^)#]+)(?:#[^)]*)?\)", readme()):
        assert (ROOT / target).exists(), f"README links to missing {target}"


def results_rows() -> dict[str, str]:
    """anchor id -> the 'measured' cell of its row in docs/results.md (or the section text)."""
    text = (ROOT / "docs" / "results.md").read_text(encoding="utf-8")
    rows = {}
    for line in text.splitlines():
        m = re.match(r'^\| <a id="([^"]+)"></a>[^|]*\| ([^|]*) \|', line)
        if m:
            rows[m.group(1)] = m.group(2).strip()
    return rows


def test_every_readme_result_equals_docs_results():
    text = readme()
    block = text.split("<!-- results:start -->", 1)[1].split("<!-- results:end -->", 1)[0]
    links = re.findall(r"\[([^\]]+)\]\(docs/results\.md#([^)]+)\)", block)
    assert len(links) >= 10, "the README's results table has its figures, each linked"
    rows = results_rows()
    results = (ROOT / "docs" / "results.md").read_text(encoding="utf-8")
    for shown, anchor in links:
        assert f'<a id="{anchor}"></a>' in results, f"README links to #{anchor}, which docs/results.md lacks"
        if anchor in rows:
            assert rows[anchor] == shown, f"README shows {shown} for {anchor}, docs/results.md {rows[anchor]}"
        else:   # a section link (the thesis's count of reproduced results)
            section = results.split(f'<a id="{anchor}"></a>', 1)[1].split("\n<a id=", 1)[0]
            assert shown.lower() in section.lower() or f"{shown} hold" in results, f"README's {shown} is not in #{anchor}"


def test_results_and_readme_are_generated_from_bench_out():
    r = subprocess.run([sys.executable, str(ROOT / "bench" / "report.py"), "--check"], capture_output=True, text=True)
    assert r.returncode == 0, "docs/results.md or the README table is stale: run ./quad bench report\n" + r.stdout


# ---------------------------------------------------------------- bench/report.py

def test_verdicts_and_formats():
    assert report.verdict(0.004, "<= 0.005") == "met"
    assert report.verdict(0.006, "<= 0.005") == "missed"
    assert report.verdict(12, ">= 10") == "met"
    assert report.verdict(False, "== false") == "met"
    assert report.verdict(True, "== false") == "missed"
    assert report.verdict(1.3, "in [0.8, 1.25]") == "missed"
    assert report.verdict(1.0, "in [0.8, 1.25]") == "met"
    assert report.verdict(None, "<= 1") == "" and report.verdict(3.0, None) == ""
    assert report.verdict("n/a", "<= 1") == "missed"
    assert report.fmt(0.019512) == "0.01951" and report.fmt(True) == "yes" and report.fmt(4.7e-08) == "4.70e-08"
    assert report.show_target("<= 0.5") == "≤ 0.5" and report.show_target("== true") == "yes"


def test_every_target_parses():
    for bench, rows in report.TARGETS.items():
        for key, label, target in rows:
            if target is not None:
                probe = report.verdict(1.0, target)
                assert probe in ("met", "missed"), (bench, key, target)


def test_report_renders_command_date_machine_and_targets(tmp_path, monkeypatch):
    out = tmp_path / "bench" / "out"
    (out / "tracking").mkdir(parents=True)
    (out / "tracking" / "fig.png").write_bytes(b"\x89PNG")
    rec = {"bench": "tracking", "command": "./quad bench tracking --seed 2", "date": "D", "wall_s": 1.0,
           "exit_code": 0, "machine": {"cores": 2, "cpu_model": "CPU-X", "load_average": [1.5, 1, 1]},
           "result": {"hover_rms_m": 0.0031, "fig8_rmse_m": 0.07, "extra_key": 5}}
    (out / "tracking.json").write_text(json.dumps(rec))
    (out / "broken.json").write_text("{not json")
    monkeypatch.setattr(report, "BENCH_OUT", out)
    monkeypatch.setattr(report, "ROOT", tmp_path)
    recs = report.load()
    assert set(recs) == {"tracking"}
    md = report.render_results(recs)
    assert "./quad bench tracking --seed 2" in md and "CPU-X" in md and "2 cores" in md
    assert re.search(r"tracking-hover_rms_m.*\| 0.0031 \| ≤ 0.005 \| met \|", md)
    assert re.search(r"tracking-fig8_rmse_m.*\| 0.07 \| ≤ 0.05 \| missed \|", md)
    assert "`extra_key` | 5" in md, "figures without a target are still shown"
    assert "../bench/out/tracking/fig.png" in md
    assert "1 of 2" in md
    head = report.render_headline(recs)
    assert "[0.0031](docs/results.md#tracking-hover_rms_m)" in head
    assert "[not measured yet](docs/results.md#estimation-ahrs_att_rmse_deg)" in head


def test_quad_bench_saves_result_with_machine(tmp_path, monkeypatch):
    q = load_quad()
    monkeypatch.setattr(q, "ROOT", tmp_path)
    q.save_bench_result("demo", ["--quick"], '{"x": 1.5}', 1000.0, q.machine_info(), 0)
    rec = json.loads((tmp_path / "bench" / "out" / "demo.json").read_text())
    assert rec["command"] == "./quad bench demo --quick" and rec["result"] == {"x": 1.5}
    assert rec["machine"]["cores"] >= 1 and rec["machine"]["cpu_model"] and len(rec["machine"]["load_average"]) == 3
    assert re.match(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ$", rec["date"])
    q.save_bench_result("bad", [], "Traceback (most recent call last):", 1000.0, {}, 1)
    assert not (tmp_path / "bench" / "out" / "bad.json").exists()


# ---------------------------------------------------------------- docs/thesis.md

def test_thesis_map_points_at_code_that_exists():
    text = (ROOT / "docs" / "thesis.md").read_text(encoding="utf-8")
    places = set(re.findall(r"`(src/[^`:]+\.py)(?::([A-Za-z_][\w.]*))?`", text))
    assert len(places) > 50
    trees = {}
    for path, qual in places:
        f = ROOT / path
        assert f.exists(), f"docs/thesis.md names {path}, which does not exist"
        if not qual:
            continue
        tree = trees.setdefault(path, ast.parse(f.read_text(encoding="utf-8")))
        node = tree
        for part in qual.split("."):
            node = next((n for n in ast.iter_child_nodes(node)
                         if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)) and n.name == part), None)
            assert node is not None, f"docs/thesis.md names {path}:{qual}, which does not exist"


def test_thesis_map_reads_tags():
    tags = thesis_map.tags_in("NDI (eq. (6.19)), eqs. 5.1-5.4 and (4.36)/(4.37); Table 8.2, Fig. 6.12, §8.1.1, ch. 3")
    assert {("eq", "6.19"), ("eq", "5.1"), ("eq", "5.4"), ("eq", "4.36"), ("eq", "4.37"), ("table", "8.2"),
            ("fig", "6.12"), ("sect", "8.1.1"), ("sect", "3")} <= tags
    assert ("eq", "5.2") in tags


def test_thesis_map_is_up_to_date():
    """docs/thesis.md is what the code's docstrings give, against the thesis's labels (its text where the
    machine has it, else tools/thesis_labels.json, which is then checked against the text too)."""
    assert thesis_map.LABELS.exists(), "tools/thesis_labels.json is missing: run tools/thesis_map.py with the text"
    index = thesis_map.labels()
    assert index is not None and len(index["eq"]) > 300 and len(index["fig"]) > 50, {k: len(v) for k, v in index.items()}
    assert thesis_map.generate(index) == (ROOT / "docs" / "thesis.md").read_text(encoding="utf-8"), \
        "docs/thesis.md is stale: run python3 tools/thesis_map.py"
    if thesis_map.thesis_text():
        assert thesis_map.LABELS.read_text(encoding="utf-8") == thesis_map._labels_json(index), \
            "tools/thesis_labels.json is not the thesis text's: run python3 tools/thesis_map.py"


def test_thesis_ids_are_defined():
    text = (ROOT / "docs" / "thesis.md").read_text(encoding="utf-8")
    for i in range(1, N_TARGETS + 1):
        assert f"| R-{i:02d} |" in text
    for i in range(1, N_ERRATA + 1):
        assert f"| E-{i:02d} |" in text
    for i in range(1, N_DERIVATIONS + 1):
        assert f"| D-{i} |" in text
    for i in range(1, N_PRACTICE + 1):
        assert f"| P-{i:02d} |" in text


# ---------------------------------------------------------------- ./quad setup output

def test_pip_noise_and_mavproxy_optional_deps_are_filtered(monkeypatch, capsys):
    q = load_quad()
    assert any(p.search("WARNING: Location '/opt/x' is ignored: it is either a non-existing path") for p in q.PIP_NOISE)

    class R:
        returncode = 0
        stdout = ("mavproxy 1.8.75 requires opencv-python, which is not installed.\n"
                  "mavproxy 1.8.75 requires vtk, which is not installed.\n"
                  "foo 1.0 has requirement bar>=2, but you have bar 1.0.\n")
        stderr = ""
    monkeypatch.setattr(q.subprocess, "run", lambda *a, **k: R())
    q.check_dependencies()
    err = capsys.readouterr().err
    assert "opencv" not in err and "vtk" not in err
    assert "foo 1.0 has requirement bar>=2" in err and "ERROR" not in err


def test_setup_output_is_short_and_has_no_error_line():
    r = subprocess.run([str(ROOT / "quad"), "setup"], capture_output=True, text=True, timeout=1800)
    assert r.returncode == 0, r.stderr[-3000:]
    lines = [ln for ln in (r.stdout + r.stderr).splitlines() if ln.strip()]
    assert not [ln for ln in lines if "ERROR" in ln], lines
    assert lines and lines[-1].startswith("[quad] environment ") and "./quad fly" in lines[-1]
    assert len(lines) <= 12, lines
