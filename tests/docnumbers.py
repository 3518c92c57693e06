"""The numbers that README.md and docs/*.md quote, tied to where they come from.

A quoted number carries a reference: an HTML comment right after it (after its unit, if
any), invisible on the rendered page::

    a true secrecy outage of up to 2.16 %<!-- = page=maneuvers "table=Per configuration"
    col=outage where=scheme=isjc agg=max scale=100 -->

The reference's number is the last number before the comment (since the previous
comment; a dash right after a comment is a range's, ``58<!-- ... -->-61``).  Its fields (``shlex`` words, ``key=value``):

* the source, one of
  ``page=NAME`` (the tables of ``docs/results/NAME/index.md``),
  ``study=NAME`` (``docs/results/studies/NAME/``; ``table=runs`` (default) or ``slots``),
  ``doc=PATH`` (the tables of a Markdown file of the repository, e.g. docs/testing.md);
* ``table=HEADING``: for a page or doc, the first table after the heading that starts
  with HEADING (default: the first table of the file);
* ``text=REGEX`` instead of a table: the first group of the regex's first match in the
  file (e.g. a wall time in the page's prose);
* ``col=COLUMN`` (cells: numbers, ``–`` is missing), ``where=K=V,K=V|V2`` (rows whose K is
  V, or one of V|V2; backquotes around a cell are ignored),
  ``by=K,K``: mean within each group first (runs or slots pooled), then
* ``agg=min|max|mean|sum|only|count`` over the (grouped) rows (``only``: exactly one row),
* ``complement=1``: one minus the value (the slots outside from the share inside),
* ``scale=X``: times X (100 for a percentage).

The quoted number must equal the resolved value rounded to the quoted decimals.
``python tests/docnumbers.py [FILE ...]`` prints every reference with its quoted and its
resolved value (default: README.md and docs/testing.md): after regenerating the pages,
run it and copy the new values into the prose.
"""

from __future__ import annotations

import math
import re
import shlex
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "results"
#: the files whose numbers are tied to the pages
DOCS = ("README.md", "docs/testing.md")

REF = re.compile(r"<!--\s*=\s*(.*?)-->", re.S)
NUMBER = re.compile(r"[-+−]?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")
_FIELDS = {"page", "study", "doc", "table", "text", "col", "where", "by", "agg", "complement",
           "scale"}


@dataclass
class Reference:
    file: str
    line: int
    quoted: str          # the number as the prose prints it
    spec: dict

    @property
    def decimals(self) -> int:
        q = self.quoted.lower().split("e")[0]
        return len(q.split(".")[1]) if "." in q else 0

    def matches(self, value: float) -> bool:
        """Whether the quoted number is ``value`` rounded to the quoted decimals."""
        q = float(self.quoted.replace("−", "-"))
        if "e" in self.quoted.lower():      # 3e5: agreement to the quoted mantissa
            return math.isclose(q, value, rel_tol=0.05)
        return abs(q - value) <= 0.5 * 10 ** -self.decimals * (1 + 1e-9) + 1e-12


def references(path: Path) -> list[Reference]:
    """Every reference of a Markdown file, in order."""
    text = path.read_text(encoding="utf-8")
    out, start = [], 0
    for m in REF.finditer(text):
        before = re.sub(r"`[^`]*`", " ", text[start:m.start()])  # no number inside code
        if start and before.startswith("-"):
            before = before[1:]      # "58<!-- ... -->-61": a range's dash, not a sign
        nums = NUMBER.findall(before)
        line = text.count("\n", 0, m.start()) + 1
        if not nums:
            raise ValueError(f"{path.name}:{line}: a reference with no number before it")
        try:
            words = shlex.split(m.group(1))
        except ValueError as exc:
            raise ValueError(f"{path.name}:{line}: {exc}") from None
        spec = {}
        for w in words:
            k, sep, v = w.partition("=")
            if not sep or k not in _FIELDS:
                raise ValueError(f"{path.name}:{line}: unknown reference field {w!r} "
                                 f"(known: {', '.join(sorted(_FIELDS))})")
            spec[k] = v
        name = str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path)
        out.append(Reference(name, line, nums[-1], spec))
        start = m.end()
    return out


def md_tables(text: str) -> list[tuple[str, pd.DataFrame]]:
    """The Markdown tables of a file, each with the last heading above it."""
    out, rows, heading = [], [], ""
    for line in text.splitlines() + [""]:
        if line.startswith("|"):
            rows.append([c.strip() for c in line.strip().strip("|").split("|")])
            continue
        if rows:
            if len(rows) > 2:
                out.append((heading, pd.DataFrame(rows[2:], columns=rows[0])))
            rows = []
        if line.startswith("#"):
            heading = line.lstrip("#").strip()
    return out


def _number(cell) -> float:
    if isinstance(cell, (bool, np.bool_)):
        return float(cell)
    if cell is None or cell is pd.NA:
        return math.nan
    if isinstance(cell, (int, float, np.integer, np.floating)):
        return float(cell)
    s = str(cell).strip().strip("`").replace("−", "-")
    m = NUMBER.search(s)
    return float(m.group(0)) if m and s not in ("–", "-", "") else math.nan


def _source(spec: dict) -> tuple[str, Path]:
    kinds = [k for k in ("page", "study", "doc") if k in spec]
    if len(kinds) != 1:
        raise ValueError("name exactly one source: page=, study= or doc=")
    kind = kinds[0]
    if kind == "page":
        return kind, RESULTS / spec["page"] / "index.md"
    if kind == "study":
        return kind, RESULTS / "studies" / spec["study"]
    return kind, ROOT / spec["doc"]


def _frame(spec: dict) -> pd.DataFrame:
    kind, path = _source(spec)
    if kind == "study":
        table = spec.get("table", "runs")
        return pd.read_parquet(path / f"{table}.parquet")
    tables = md_tables(path.read_text(encoding="utf-8"))
    want = spec.get("table")
    for heading, df in tables:
        if want is None or heading.replace("`", "").startswith(want.replace("`", "")):
            return df
    raise ValueError(f"{path.relative_to(ROOT)} has no table under a heading {want!r}")


def resolve(spec: dict) -> float:
    """The value a reference names (see the module docstring)."""
    if "text" in spec:
        _, path = _source(spec)
        m = re.search(spec["text"], path.read_text(encoding="utf-8"))
        if not m:
            raise ValueError(f"{path.relative_to(ROOT)}: no match for {spec['text']!r}")
        value = _number(m.group(1))
    else:
        df = _frame(spec)
        for cond in filter(None, spec.get("where", "").split(",")):
            k, _, v = cond.partition("=")
            if k not in df:
                raise ValueError(f"no column {k!r} (columns: {', '.join(map(str, df.columns))})")
            cells = df[k].astype(str).str.strip().str.strip("`")
            df = df[cells.isin(v.split("|"))]
        col = spec.get("col")
        if col not in df:
            raise ValueError(f"no column {col!r} (columns: {', '.join(map(str, df.columns))})")
        vals = pd.Series([_number(c) for c in df[col]], index=df.index, dtype=float)
        by = [k for k in spec.get("by", "").split(",") if k]
        if by:
            vals = vals.groupby([df[k] for k in by]).mean()
        vals = vals.dropna()
        agg = spec.get("agg", "only")
        if agg == "only":
            if len(vals) != 1:
                raise ValueError(f"agg=only, but {len(vals)} rows match")
            value = float(vals.iloc[0])
        elif agg == "count":
            value = float(len(vals))
        elif agg in ("min", "max", "mean", "sum"):
            if not len(vals):
                raise ValueError("no row matches")
            value = float(getattr(vals, agg)())
        else:
            raise ValueError(f"unknown agg {agg!r}")
    if spec.get("complement") == "1":
        value = 1.0 - value
    return value * float(spec.get("scale", 1))


def check(paths=None) -> list[tuple[Reference, float | None, str]]:
    """(reference, resolved value or None, problem or "") for every reference."""
    out = []
    for p in paths or [ROOT / d for d in DOCS]:
        for ref in references(Path(p)):
            try:
                v = resolve(ref.spec)
            except (ValueError, OSError, KeyError) as exc:
                out.append((ref, None, str(exc)))
                continue
            out.append((ref, v, "" if ref.matches(v) else
                        f"quoted {ref.quoted}, the source gives {v:.{ref.decimals + 2}f}"))
    return out


def main(argv: list[str]) -> int:
    paths = [Path(a).resolve() for a in argv] or None
    bad = 0
    for ref, v, problem in check(paths):
        src = " ".join(f"{k}={v_}" for k, v_ in ref.spec.items())
        got = "?" if v is None else f"{v:.{ref.decimals + 2}f}"
        flag = "ok " if not problem else "BAD"
        bad += bool(problem)
        print(f"{flag} {ref.file}:{ref.line}: quoted {ref.quoted:>8}  source {got:>10}  [{src}]"
              + (f"\n      {problem}" if problem else ""))
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
