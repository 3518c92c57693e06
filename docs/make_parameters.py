"""Write docs/parameters.md, the reference of every scenario key, from isjc_cosim/scenario.py.

    python3 docs/make_parameters.py            # (re)write docs/parameters.md
    python3 docs/make_parameters.py --check    # exit 1, naming the command, when it is stale

Each key's type, unit, bounds, default and text come from its field's metadata (``_f`` in
isjc_cosim/scenario.py), so the page says what the validation enforces.  A test
(tests/unit/test_parameters_doc.py) keeps the page equal to this output.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import typing
from pathlib import Path

from isjc_cosim import scenario as S

PAGE = Path(__file__).resolve().parent / "parameters.md"

INTRO = """\
# Scenario parameters

Every key of a scenario file, section by section: its type, unit, bounds, default and
meaning. A scenario file is TOML (`isjc-cosim run SCENARIO.toml`, `docs/usage.md`);
every key is optional, and a key out of its bounds, of the wrong type or unknown ends
with one error naming the file and the dotted key. `isjc-cosim sweep` grids and
`Scenario.replace` take the same dotted keys (`allocation.mse_max`). Why each value the
paper leaves open has its default is in `docs/calibration.md`; the equation each one
enters is in `docs/model.md`.

Bounds: `[a, b]` closed, `(a, b]` open at a. A list's bounds hold for each of its
numbers, or "per entry" one interval per entry of a vector (per column of a list of
rows). Seeded "no" marks a key that enters a run's seed only when set away from its
default (`docs/architecture.md`, "Adding a piece").

This page is generated from the fields of `isjc_cosim/scenario.py` by
`python3 docs/make_parameters.py`; do not edit it by hand.
"""


def _toml(v) -> str:
    """A value as it is written in a scenario file."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, float):
        short = f"{v:g}"
        if float(short) != v:
            return repr(v)
        return short + ".0" if short.lstrip("-").isdigit() else short
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    return str(v)


def _type(f: dataclasses.Field, default) -> str:
    kind = f.type if isinstance(f.type, str) else getattr(f.type, "__name__", str(f.type))
    if kind != "list" or not default:
        return kind
    first = default[0]
    if isinstance(first, list):
        return f"list of [{', '.join(type(x).__name__ for x in first)}] rows"
    return f"list of {len(default)} {type(first).__name__}"


def _bounds(meta: dict) -> str:
    if meta.get("choices"):
        return "one of " + ", ".join(f"`{c}`" if c != "" else '`""`' for c in meta["choices"])
    lo, hi = meta.get("lo"), meta.get("hi")
    if lo is None and hi is None:
        return ""
    if isinstance(lo, tuple) or isinstance(hi, tuple):      # one bound per entry
        n = len(lo if isinstance(lo, tuple) else hi)
        los = lo if isinstance(lo, tuple) else (lo,) * n
        his = hi if isinstance(hi, tuple) else (hi,) * n
        return "per entry: " + ", ".join(_bounds({**meta, "lo": a, "hi": b})
                                         for a, b in zip(los, his))
    return S.bounds_text(lo, hi, meta["lo_open"], "").removeprefix("in ")


def _cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def _rows(obj, prefix: str):
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if dataclasses.is_dataclass(value):
            continue
        meta = f.metadata
        yield "| " + " | ".join(_cell(c) for c in (
            f"`{prefix}{f.name}`", _type(f, value), meta.get("unit") or "",
            _bounds(meta), f"`{_toml(value)}`", "" if meta.get("seeded", True) else "no",
            meta.get("text", ""))) + " |"


def render() -> str:
    """The page's text."""
    sc = S.Scenario()
    head = ("| key | type | unit | bounds | default | seeded | meaning |\n"
            "|---|---|---|---|---|---|---|")
    out = [INTRO, "## Top level\n", head, *_rows(sc, ""), ""]
    hints = typing.get_type_hints(S.Scenario)
    for f in dataclasses.fields(sc):
        section = getattr(sc, f.name)
        if not dataclasses.is_dataclass(section):
            continue
        doc = " ".join((hints[f.name].__doc__ or "").split())
        out += [f"## [{f.name}]\n", f"{doc}\n" if doc else "", head,
                *_rows(section, f"{f.name}."), ""]
    return "\n".join(out).rstrip("\n") + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true",
                    help="exit 1 if docs/parameters.md differs from the fields")
    args = ap.parse_args(argv)
    text = render()
    if args.check:
        if not PAGE.is_file() or PAGE.read_text() != text:
            print(f"{PAGE} is stale: run python3 docs/make_parameters.py", file=sys.stderr)
            return 1
        return 0
    PAGE.write_text(text)
    print(f"wrote {PAGE}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
