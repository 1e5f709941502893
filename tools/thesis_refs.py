#!/usr/bin/env python3
"""Rewrite references to the retired engineering digest into references a reader can follow.

Early code cited an internal digest of the thesis that is not part of the repository: its section
numbers ("<digest> §4.4.2", "§8 item 31", "Appendix A.1") and its acceptance-target ids ("AT-nn").
This tool replaces each of them, through the explicit tables below, with

* the thesis's own section, equation or table (the digest's sections each restate one thesis
  section: digest §4.4.2 is thesis §6.1.2, design b2), or
* an id of ``docs/thesis.md``: ``R-nn`` (reproduction targets, one per former ``AT-nn``),
  ``E-nn`` (errata of the thesis text, one per former "§8 item nn"), ``D-n`` (derived checks),
  ``P-nn`` (project rules that are not in the thesis).

Usage::

    python3 tools/thesis_refs.py            # rewrite src/ tests/ bench/ config/ docs/ in place
    python3 tools/thesis_refs.py PATH ...   # rewrite these files or trees
    python3 tools/thesis_refs.py --check    # exit 1 and list what remains (nothing is written)
    python3 tools/thesis_refs.py --diff     # print what would change

It is idempotent (a rewritten tree has nothing left to match) and refuses nothing silently: a
reference whose section is not in the table is left as it is and reported, and ``--check`` fails
on it. Identifiers that merely contain the letters (``EKF_PARAMS``, ``NODE_PARAMS``, ``ParamSpec``)
are not references and are never touched: a reference is the upper-case word on its own,
followed by a space, a section sign or a bracket.
"""
from __future__ import annotations

import argparse
import difflib
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_TREES = ("src", "tests", "bench", "config", "docs")
SUFFIXES = {".py", ".md", ".yaml", ".yml", ".txt", ".cfg", ".toml", ".rst", ".json", ".xml", ".msg", ".srv"}
WORD = "SP" + "EC"   # spelled apart so that this file does not match its own check

# digest section -> thesis location (the digest's headings each name the thesis section they restate)
SECTIONS: dict[str, str] = {
    "0": "thesis Nomenclature and Appendix (coordinate frames)",
    "0.1": "thesis Appendix (coordinate frames)",
    "0.2": "thesis Nomenclature, eq. (4.2)",
    "0.3": "thesis ch. 1-9",
    "1": "thesis §4.1",
    "1.1": "thesis §4.1",
    "1.2": "thesis §4.1",
    "1.3": "thesis §4.3.1, §7.1",
    "1.4": "thesis §4.3.5, eq. (4.50)",
    "1.5": "thesis §4.1, Tables 8.1-8.2",
    "1.6": "thesis §1.2.2",
    "1.7": "thesis §5.3.4, §6.3.2, §7.3",
    "2": "thesis §2.5, §4.2",
    "2.1": "thesis §2.5",
    "2.2": "thesis §4.2.1",
    "2.3": "thesis §4.2.2, §8.1.1",
    "2.4": "thesis §4.2.3, §8.2",
    "3": "thesis §2.2, §6.3",
    "3.1": "thesis §2.2.2",
    "3.2": "thesis §2.2.2",
    "3.3": "thesis §2.2.3",
    "3.4": "thesis §6.3.1",
    "3.5": "thesis §6.3.2.1",
    "3.6": "thesis §6.3.2.2",
    "3.7": "thesis §6.3.2.3",
    "3.8": "thesis §5.3, §6.1.2",
    "4": "thesis ch. 3-6",
    "4.1": "thesis §4.3",
    "4.1.1": "thesis §4.3",
    "4.1.2": "thesis eq. (5.7)",
    "4.1.3": "thesis §5.1",
    "4.2": "thesis ch. 3",
    "4.3": "thesis ch. 5",
    "4.3.1": "thesis §5.2",
    "4.3.2": "thesis §5.3",
    "4.4": "thesis ch. 6",
    "4.4.1": "thesis §6.1.1",
    "4.4.2": "thesis §6.1.2",
    "4.4.3": "thesis §6.1.3",
    "4.4.4": "thesis §6.1.4",
    "4.4.5": "thesis §6.2.1",
    "4.4.6": "thesis §6.2.2",
    "4.4.7": "thesis §6.2.3",
    "4.5": "thesis §3.1.2.1, eq. (3.12)",
    "4.6": "thesis Table 6.1",
    "5": "thesis ch. 7",
    "5.1": "thesis §2.4",
    "5.2": "thesis §7, Fig. 7.1",
    "5.3": "thesis §7.2",
    "5.4": "thesis §7.3",
    "6": "thesis ch. 8",
    "6.1": "thesis §1.2.2, §8.1",
    "6.2": "thesis §8.1.3",
    "6.3": "thesis §8.1.3",
    "6.4": "thesis §8.1.2.2",
    "6.5": "thesis §8.1.2.2",
    "6.6": "thesis §8.1.2",
    "6.7": "thesis §8.2",
    "7": "docs/thesis.md reproduction targets",
    "8": "docs/thesis.md errata",
}
APPENDIX = {"A.1": "docs/thesis.md D-1", "A.2": "docs/thesis.md D-2", "A.3": "docs/thesis.md D-3"}
N_TARGETS = 29          # AT-01 .. AT-29  ->  R-01 .. R-29
N_ERRATA = 35           # §8 items 1 .. 35  ->  E-01 .. E-35

# whole phrases handled before the general parser (word boundaries as for the parser)
def _two_errata(m: re.Match) -> str:
    return f"corrections docs/thesis.md E-{int(m.group(1)):02d}{m.group(2)}and E-{int(m.group(3)):02d}"


PHRASES: list[tuple[str, object]] = [
    (WORD + r" §8 corrections, items (\d+)(\s+)and (\d+)", _two_errata),
    (WORD + r" §7 acceptance targets", "the reproduction targets of docs/thesis.md"),
    (WORD + r' brief "hot paths"', 'docs/thesis.md P-02 "hot paths"'),
    (WORD + r' §2, "All estimators"', 'docs/thesis.md P-01, "all estimators"'),
    (WORD + r"\.json", "FILE.json"),   # a metavar, not a reference
]

_WS = r"(?:[ \t]+|[ \t]*\n[ \t]*(?:#[ \t]*)?)"           # a space, or a line break inside a comment/docstring
_NUM = r"\d+(?:\.\d+)*"
_SECT = rf"§(?P<sec>{_NUM})(?:(?P<rsep>-|/(?!§))§?(?P<sec2>{_NUM}))?"
_ITEMS = rf"(?P<itemkw>{_WS}items?{_WS}(?P<items>\d+(?:(?:,[ \t]*|{_WS}and{_WS}|-)\d+)*))?"
_APPX = rf"(?:Appendix{_WS})?(?P<appx>A\.\d)"
_TAG = r"(?P<tag>\[[ADT]\])"
ITEM_RE = re.compile(rf"(?:{_SECT}{_ITEMS}(?:{_WS}(?P<stag>\[[ADT]\]))?|{_APPX}|{_TAG})")
SEP_RE = re.compile(rf"(?:,[ \t]*|[ \t]*/[ \t]*|{_WS}and{_WS}|{_WS}\+{_WS})(?=§|Appendix|A\.\d)")
HEAD_RE = re.compile(rf"(?<![A-Za-z0-9_]){WORD}(?![A-Za-z0-9_])[ \t]*")
AT_RE = re.compile(r"(?<![A-Za-z0-9_])AT-(\d\d?)(?![0-9])")
LEFT_RE = re.compile(rf"(?<![A-Za-z0-9_]){WORD}(?![A-Za-z0-9_])(?=[ \t§\[(.,;:)\n]|$)|(?<![A-Za-z0-9_])AT-\d+")


class Unmapped(Exception):
    pass


def _sect(num: str) -> str:
    if num not in SECTIONS:
        raise Unmapped(f"§{num}")
    return SECTIONS[num]


def _strip_thesis(s: str) -> str:
    return s[len("thesis "):] if s.startswith("thesis ") else s


def _errata(items: str) -> list[str]:
    out = []
    for part in re.split(r",\s*|\s+and\s+", items.strip()):
        part = part.strip()
        if not part:
            continue
        if "-" in part:
            a, b = (int(x) for x in part.split("-", 1))
            nums = list(range(a, b + 1))
        else:
            nums = [int(part)]
        for n in nums:
            if not 1 <= n <= N_ERRATA:
                raise Unmapped(f"§8 item {n}")
            out.append(f"E-{n:02d}")
    return out


def _render(m: re.Match) -> tuple[str, str]:
    """One chain element -> (kind, text); kinds: 'thesis', 'doc', 'tag'."""
    if m.group("tag"):
        return "tag", m.group("tag")
    if m.group("appx"):
        key = m.group("appx")
        if key not in APPENDIX:
            raise Unmapped(f"Appendix {key}")
        return "doc", APPENDIX[key]
    sec, sec2, items = m.group("sec"), m.group("sec2"), m.group("items")
    stag = m.group("stag") or ""
    if items is not None:
        if sec == "8":
            return "doc", "docs/thesis.md " + ", ".join(_errata(items)) + (f" {stag}" if stag else "")
        # "§1.2 item 5": items of a thesis-section list; the section is the reference
        items = None
    text = _sect(sec)
    if sec2:
        text = f"{text} to {_strip_thesis(_sect(sec2))}" if m.group("rsep") == "-" else \
            f"{text} / {_strip_thesis(_sect(sec2))}"
    if stag:
        text += f" {stag}"
    return ("thesis" if text.startswith("thesis") else "doc"), text


def _chain(text: str, pos: int) -> tuple[int, list[tuple[str, str]]]:
    """Parse the references after the word at ``pos``; returns (end, rendered elements)."""
    parts: list[tuple[str, str]] = []
    m = ITEM_RE.match(text, pos)
    if not m:
        return pos, parts
    while m:
        parts.append(_render(m))
        end = m.end()
        s = SEP_RE.match(text, end)
        if not s:
            return end, parts
        nxt = ITEM_RE.match(text, s.end())
        if not nxt:
            return end, parts
        m = nxt
    return end, parts


def _join(parts: list[tuple[str, str]]) -> str:
    """Group consecutive thesis sections under one 'thesis', documents under theirs."""
    out: list[str] = []
    prev = None
    for kind, t in parts:
        if kind == "tag":
            out[-1:] = [(out[-1] + " " + t) if out else t]
            continue
        if kind == "thesis" and prev == "thesis":
            out[-1] += ", " + _strip_thesis(t)
        elif kind == "doc" and prev == "doc" and t.startswith("docs/thesis.md ") and \
                out[-1].startswith("docs/thesis.md "):
            out[-1] += ", " + t[len("docs/thesis.md "):]
        else:
            out.append(t)
        prev = kind
    return "; ".join(out)


def _known(item: str, ctx: str) -> bool:
    key = item.strip()
    key = key[len("eq. "):] if key.startswith("eq. ") else key
    key = key.strip("()")
    return re.search(re.escape(key) + r"(?![0-9]|\.[0-9])", ctx) is not None


def _drop_known(parts: list[tuple[str, str]], ctx: str) -> list[tuple[str, str]]:
    """Leave out thesis locations the sentence just named (``thesis §5.2 (<ref §5.2>)``)."""
    out = []
    for kind, t in parts:
        if kind != "thesis" or "[" in t or " to " in t or " / " in t:
            out.append((kind, t))
            continue
        items = [x for x in _strip_thesis(t).split(", ") if not _known(x, ctx)]
        if items:
            out.append((kind, "thesis " + ", ".join(items)))
    if len(out) < len(parts) and all(k == "tag" for k, _ in out):
        return []   # the locations were all known; a tag alone would be left dangling
    return out


def rewrite(text: str, problems: list[str] | None = None, where: str = "") -> str:
    for pat, rep in PHRASES:
        text = re.sub(rf"(?<![A-Za-z0-9_]){pat}", rep, text)
    out, i = [], 0
    for h in HEAD_RE.finditer(text):
        if h.start() < i:
            continue
        try:
            end, parts = _chain(text, h.end())
        except Unmapped as e:
            if problems is not None:
                problems.append(f"{where}: unmapped reference {e} at offset {h.start()}")
            continue
        if not parts:
            continue   # the bare word (e.g. in prose): left for --check to report
        before = text[i:h.start()]
        ctx = text[max(0, h.start() - 120):h.start()].split("\n\n")[-1]
        parts = _drop_known(parts, ctx)
        if not parts:   # everything it said is already said just before: drop it with its separator
            bs = before.rstrip()
            if bs.endswith("(") and text.startswith(")", end):
                before, end = bs[:-1].rstrip(), end + 1
            elif bs.endswith((";", ",")):
                before = bs[:-1]
            elif bs.endswith("(") and text.startswith(("; ", ", "), end):
                end += 2
            out.append(before)
            i = end
            continue
        out.append(before)
        out.append(_join(parts))
        i = end
    out.append(text[i:])
    text = "".join(out)

    def at(m: re.Match) -> str:
        n = int(m.group(1))
        if not 1 <= n <= N_TARGETS:
            if problems is not None:
                problems.append(f"{where}: unknown target AT-{n}")
            return m.group(0)
        return f"R-{n:02d}"
    text = AT_RE.sub(at, text)
    # "(thesis §4.2.2; thesis §4.2.2, §8.1.1)" -> the second list only once the first says the same
    text = re.sub(r"thesis (§[\d.]+(?:, §[\d.]+)*)([;,] )thesis \1(?![\d.])", r"thesis \1", text)
    text = re.sub(r"\b([Tt]hesis(?:'s)?) \(thesis §", r"\1 (§", text)
    return text


def remaining(text: str) -> list[str]:
    return [m.group(0) for m in LEFT_RE.finditer(text)]


def files(paths) -> list[Path]:
    out = []
    for p in paths:
        p = Path(p)
        if p.is_file():
            out.append(p)
        elif p.is_dir():
            out += [f for f in sorted(p.rglob("*")) if f.is_file() and f.suffix in SUFFIXES
                    and not any(part in ("__pycache__", "build", "install", "log", ".venv") for part in f.parts)]
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("paths", nargs="*", help="files or trees (default: src tests bench config docs)")
    ap.add_argument("--check", action="store_true", help="write nothing; exit 1 if a reference remains")
    ap.add_argument("--diff", action="store_true", help="write nothing; print the changes")
    a = ap.parse_args(argv)
    paths = a.paths or [ROOT / t for t in DEFAULT_TREES]
    problems: list[str] = []
    changed = left = 0
    for f in files(paths):
        try:
            old = f.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            continue
        new = rewrite(old, problems, str(f))
        rest = remaining(new)
        if rest:
            left += len(rest)
            for r in rest:
                problems.append(f"{f}: reference left: {r!r}")
        if new == old:
            continue
        changed += 1
        if a.diff:
            sys.stdout.writelines(difflib.unified_diff(old.splitlines(True), new.splitlines(True),
                                                       str(f), str(f)))
        elif not a.check:
            f.write_text(new, encoding="utf-8")
    for p in dict.fromkeys(problems):
        print(p, file=sys.stderr)
    if a.check:
        n = changed + left
        print(f"despec: {changed} file(s) with rewritable references, {left} unmapped" if n
              else "despec: no references left")
        return 1 if n else 0
    print(f"despec: {changed} file(s) {'would change' if a.diff else 'rewritten'}, {left} reference(s) unmapped")
    return 1 if left else 0


if __name__ == "__main__":
    sys.exit(main())
