#!/usr/bin/env python3
"""Generate docs/thesis.md: which thesis equations, tables, figures and sections the code implements.

The map is read from the docstrings of ``src/*/<package>/`` (module, class and function docstrings;
the packages' unit tests are not implementations). A docstring tag is one of

* an equation: ``eq. (6.19)``, ``eq. 4.50``, ``eqs. 5.1-5.4``, ``(4.36)/(4.37)``, ``(6.112)-(6.118)``;
* ``Table 8.2``, ``Fig. 6.12`` / ``Figure 6.12``;
* a section: ``§8.1.1``; a chapter: ``ch. 3``.

Each tag is mapped to ``file:qualname`` (``file`` alone for a module docstring). A tag is kept only
when the thesis text has it (an equation label, a table or figure caption, a section heading), so
a bare number such as ``(0.5)`` never becomes an equation; tags that look like thesis references but
are not in the thesis are listed at the end for correction. The reproduction targets, errata,
derived checks and project rules (``R-nn``, ``E-nn``, ``D-n``, ``P-nn``) are written by hand in
``tools/thesis_targets.md`` and included verbatim.

What the thesis has is read from its text where the machine has it (``docs/thesis.txt`` or
``QUAD_THESIS_TXT``), else from ``tools/thesis_labels.json``: the labels alone (equation numbers, table and
figure numbers, section numbers, no thesis text), so that the map is checked on any clone. ``--check`` with
the text also checks that the label file is the text's.

    python3 tools/thesis_map.py            # write docs/thesis.md (and, with the text, the label file)
    python3 tools/thesis_map.py --check    # exit 1 if docs/thesis.md or the label file is not what they give
"""
from __future__ import annotations

import argparse
import ast
import json
import os
import re
import sys
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "docs" / "thesis.md"
TARGETS = ROOT / "tools" / "thesis_targets.md"
LABELS = ROOT / "tools" / "thesis_labels.json"
THESIS_CANDIDATES = (ROOT / "docs" / "thesis.txt",)   # else QUAD_THESIS_TXT names the thesis text
MAX_RANGE = 40    # an equation range wider than this is read as two single tags

CHAPTERS = {
    1: "Introduction (platforms, hardware)",
    2: "Theoretical background (NDI, reference models, PCH, Backstepping, L1, observers)",
    3: "Generic comparison of dynamic inversion and Backstepping",
    4: "Mathematical models (simulation, AHRS, position observer, EKF, control-design models)",
    5: "Attitude control designs (allocation, Euler, gravity vector)",
    6: "Position control designs (b1, b2, a, heading, g1, g2, h, reference model)",
    7: "L1 adaptive augmentation",
    8: "Implementation (vision systems, delayed-vision observer, practical modifications, GPS)",
    9: "Conclusions",
}

_EQ = r"\(?([1-9])\.(\d{1,3})\)?"
EQ_RANGE_RE = re.compile(rf"\beqs?\.\s*{_EQ}(?:\s*(?:-|–|to|/)\s*{_EQ})?")
PAREN_RANGE_RE = re.compile(r"\(([1-9])\.(\d{1,3})\)(?:\s*(?:-|–|/)\s*\(([1-9])\.(\d{1,3})\))?")
TABLE_RE = re.compile(r"\bTables?\s+([1-9])\.(\d{1,2})(?:\s*(?:-|–|,|and)\s*([1-9])\.(\d{1,2}))?")
FIG_RE = re.compile(r"\bFig(?:ure|s?\.)\s*([1-9])\.(\d{1,2})(?:\s*(?:-|–|/|,)\s*([1-9])\.(\d{1,2}))?")
SECT_RE = re.compile(r"§\s*([1-9](?:\.\d+){0,4})")
CHAP_RE = re.compile(r"\bch(?:apter|\.)\s*([1-9])\b")


def thesis_text() -> str:
    env = os.environ.get("QUAD_THESIS_TXT")
    for p in ([Path(env)] if env else []) + list(THESIS_CANDIDATES):
        if p.exists():
            return p.read_text(encoding="utf-8", errors="replace")
    return ""


def thesis_index(text: str) -> dict[str, set[str]]:
    """What the thesis has: equation labels, table and figure captions, section headings."""
    eqs = set(f"{a}.{b}" for a, b in re.findall(r"(?:\(|\\tag\{)([1-9])\.(\d{1,3})[)}]", text))
    tables = set(f"{a}.{b}" for a, b in re.findall(r"\bTable\s+([1-9])\.(\d{1,2})", text))
    figs = set(f"{a}.{b}" for a, b in re.findall(r"\bFig(?:ure|\.)\s*([1-9])\.(\d{1,2})", text))
    sects = set(m.rstrip(".") for m in re.findall(r"(?m)^([1-9](?:\.\d+)+)\.?\s+\*?[A-Za-z]", text))
    sects |= {str(c) for c in CHAPTERS}
    return {"eq": eqs, "table": tables, "fig": figs, "sect": sects}


def _expand(ch1, n1, ch2, n2) -> list[str]:
    if ch2 is None or ch1 != ch2 or not 0 < int(n2) - int(n1) <= MAX_RANGE:
        return [f"{ch1}.{n1}"] + ([f"{ch2}.{n2}"] if ch2 is not None else [])
    return [f"{ch1}.{n}" for n in range(int(n1), int(n2) + 1)]


def tags_in(doc: str) -> set[tuple[str, str]]:
    """(kind, number) pairs a docstring cites."""
    out: set[tuple[str, str]] = set()
    for m in EQ_RANGE_RE.finditer(doc):
        out |= {("eq", e) for e in _expand(*m.groups())}
    for m in PAREN_RANGE_RE.finditer(doc):
        out |= {("eq", e) for e in _expand(*m.groups())}
    for m in TABLE_RE.finditer(doc):
        out |= {("table", e) for e in _expand(*m.groups())}
    for m in FIG_RE.finditer(doc):
        out |= {("fig", e) for e in _expand(*m.groups())}
    out |= {("sect", s) for s in SECT_RE.findall(doc)}
    out |= {("sect", c) for c in CHAP_RE.findall(doc)}
    return out


def docstrings(path: Path):
    """(qualname or '', docstring) for the module and every class and function in it."""
    try:
        tree = ast.parse(path.read_text(encoding="utf-8"))
    except (SyntaxError, UnicodeDecodeError):
        return
    doc = ast.get_docstring(tree)
    if doc:
        yield "", doc

    def walk(node, prefix):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                q = f"{prefix}{child.name}"
                d = ast.get_docstring(child)
                if d:
                    yield q, d
                yield from walk(child, q + ".")
    yield from walk(tree, "")


def source_files() -> list[Path]:
    out = []
    for pkg in sorted((ROOT / "src").iterdir()):
        inner = pkg / pkg.name
        if inner.is_dir():
            out += sorted(p for p in inner.rglob("*.py") if "__pycache__" not in p.parts)
    return out


def _key(kind_num: tuple[str, str]):
    kind, num = kind_num
    order = {"sect": 0, "eq": 1, "table": 2, "fig": 3}[kind]
    return (int(num.split(".")[0]), order, [int(x) for x in num.split(".")])


LABEL = {"sect": "§{}", "eq": "eq. ({})", "table": "Table {}", "fig": "Fig. {}"}


def collect(index: dict[str, set[str]]):
    found: dict[tuple[str, str], set[str]] = defaultdict(set)
    unknown: dict[tuple[str, str], set[str]] = defaultdict(set)
    for f in source_files():
        rel = f.relative_to(ROOT).as_posix()
        for qual, doc in docstrings(f):
            where = f"{rel}:{qual}" if qual else rel
            for tag in tags_in(doc):
                (found if tag[1] in index[tag[0]] else unknown)[tag].add(where)
    return found, unknown


def _cell(places: set[str]) -> str:
    return ", ".join(f"`{p}`" for p in sorted(places))


def render(index, found, unknown, targets: str) -> str:
    lines = [
        "# The thesis in the code",
        "",
        "<!-- generated by tools/thesis_map.py from the docstrings of src/; edit the docstrings or",
        "     tools/thesis_targets.md, then run `python3 tools/thesis_map.py` -->",
        "",
        "The project implements the PhD thesis *Novel Control Approaches to Quadrotors Inspired by Dynamic",
        "Inversion and Backstepping* (Lehrstuhl für Flugsystemdynamik, Technische Universität München).",
        "Every docstring cites the thesis location it implements; this page lists, per chapter, each",
        "section, equation, table and figure cited and the module, class or function (`file:qualname`)",
        "whose docstring cites it. Below the map: the reproduction targets (`R-nn`), the errata of the",
        "thesis text and how the code reads them (`E-nn`), derived checks (`D-n`) and project rules that",
        "are not in the thesis (`P-nn`); the code cites these ids.",
        "",
        "## Contents",
        "",
    ]
    chapters = sorted({int(k[1].split(".")[0]) for k in found})
    for c in chapters:
        lines.append(f"- [Chapter {c}: {CHAPTERS[c]}](#chapter-{c})")
    lines += ["- [Reproduction targets, errata, derived checks, project rules](#reproduction-targets)", ""]
    for c in chapters:
        lines += [f'<a id="chapter-{c}"></a>', "", f"## Chapter {c}: {CHAPTERS[c]}", "",
                  "| thesis | implemented in |", "|---|---|"]
        for tag in sorted((t for t in found if int(t[1].split(".")[0]) == c), key=_key):
            lines.append(f"| {LABEL[tag[0]].format(tag[1])} | {_cell(found[tag])} |")
        lines.append("")
    lines += ['<a id="reproduction-targets"></a>', "", targets.strip(), ""]
    if unknown:
        lines += ["## Tags that are not in the thesis", "",
                  "These docstrings cite a number the thesis text does not have (a typo, or a number that is",
                  "not a thesis reference):", "", "| tag | cited in |", "|---|---|"]
        for tag in sorted(unknown, key=_key):
            lines.append(f"| {LABEL[tag[0]].format(tag[1])} | {_cell(unknown[tag])} |")
        lines.append("")
    return "\n".join(lines)


def _labels_json(index: dict[str, set[str]]) -> str:
    return json.dumps({k: sorted(v, key=lambda n: tuple(int(x) for x in n.split("."))) for k, v in
                       sorted(index.items())}, indent=1) + "\n"


def labels() -> dict[str, set[str]] | None:
    """What the thesis has: from its text where the machine has it, else from the label file (None: neither)."""
    text = thesis_text()
    if text:
        return thesis_index(text)
    if LABELS.exists():
        return {k: set(v) for k, v in json.loads(LABELS.read_text(encoding="utf-8")).items()}
    return None


def generate(index: dict[str, set[str]] | None = None) -> str:
    index = index if index is not None else labels()
    if index is None:
        raise SystemExit(f"thesis_map: neither the thesis text (set QUAD_THESIS_TXT) nor {LABELS.name} was found")
    found, unknown = collect(index)
    return render(index, found, unknown, TARGETS.read_text(encoding="utf-8"))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--check", action="store_true", help="exit 1 if docs/thesis.md is out of date")
    a = ap.parse_args(argv)
    index = labels()
    new = generate(index)
    text = bool(thesis_text())
    if a.check:
        ok = True
        old = OUT.read_text(encoding="utf-8") if OUT.exists() else ""
        if old != new:
            print("thesis_map: docs/thesis.md is out of date; run python3 tools/thesis_map.py")
            ok = False
        if text and (LABELS.read_text(encoding="utf-8") if LABELS.exists() else "") != _labels_json(index):
            print(f"thesis_map: tools/{LABELS.name} is not the thesis text's; run python3 tools/thesis_map.py")
            ok = False
        if ok:
            print("thesis_map: docs/thesis.md is up to date" + (f" (labels from tools/{LABELS.name})" if not text else ""))
        return 0 if ok else 1
    OUT.write_text(new, encoding="utf-8")
    print(f"thesis_map: wrote {OUT.relative_to(ROOT)}")
    if text:
        LABELS.write_text(_labels_json(index), encoding="utf-8")
        print(f"thesis_map: wrote tools/{LABELS.name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
