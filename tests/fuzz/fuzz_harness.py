"""Shared pieces of the input fuzz suite: the per-case contract, hostile values, TOML text.

The contract of every case: the call ends in success, or in :class:`InputError` (exit
status 2 through the CLI) with one line naming the file, line, key or option; it ends
within :data:`CASE_LIMIT_S` (a hang detector, not a speed test); nothing escapes as
another exception, and stderr holds no traceback.  :data:`COUNTS` tallies the cases per
class of bad input (decoding, numbers, work, plans, naming, tlogs) for the summary printed at the end of the session.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import signal
import typing
from collections import Counter

from isjc_cosim import cli
from isjc_cosim.errors import InputError
from isjc_cosim.scenario import Scenario

#: wall-clock bound of one case [s]: far above any honest case on a loaded 2-core box
CASE_LIMIT_S = 120.0

#: (class, outcome) -> cases; classes: "3 decoding", "4 numbers", "5 work", "6 plans",
#: "8 naming", "tlog"
COUNTS: Counter = Counter()


class Hang(Exception):
    """A case ran past :data:`CASE_LIMIT_S`."""


@contextlib.contextmanager
def time_bound(seconds: float = CASE_LIMIT_S):
    def _alarm(signum, frame):
        raise Hang(f"case ran longer than {seconds:g} s")
    old = signal.signal(signal.SIGALRM, _alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def count(klass: str, outcome: str) -> None:
    COUNTS[(klass, outcome)] += 1


def expect_clean(fn, klass: str, *names: str):
    """Call ``fn()``: success returns its value; InputError must name one of ``names``
    (when given) and be one line; any other exception fails the test."""
    with time_bound():
        try:
            out = fn()
        except InputError as exc:
            msg = str(exc)
            assert "\n" not in msg, msg
            assert "<override>" not in msg, msg
            if names:
                assert any(n in msg for n in names), (names, msg)
            count(klass, "refused")
            return exc
    count(klass, "accepted")
    return out


def run_cli(argv: list[str], capsys, klass: str, *names: str) -> tuple[int, str]:
    """``isjc-cosim ARGV`` in this process: exit 0, or 2 with one line (naming one of
    ``names``); no traceback on stderr, no exception out of ``main``."""
    capsys.readouterr()
    with time_bound():
        try:
            rc = cli.main(argv)
        except SystemExit as exc:       # argparse's own usage errors
            rc = exc.code
    err = capsys.readouterr().err
    assert "Traceback" not in err, err
    assert rc in (0, 2), (rc, err)
    if rc == 2:
        lines = [ln for ln in err.strip().splitlines() if ln.startswith("isjc-cosim")]
        assert lines and "<override>" not in err, err
        if names and not err.startswith("usage:"):
            assert any(n in lines[-1] for n in names), (names, err)
    count(klass, "exit 2" if rc == 2 else "exit 0")
    return rc, err


# --------------------------------------------------------------------------- scenario model

def scenario_fields() -> dict[str, dataclasses.Field]:
    """Every leaf field of the scenario, by dotted key (the fields other modules add too)."""
    out = {}

    def walk(cls, prefix):
        hints = typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            t = hints[f.name]
            if dataclasses.is_dataclass(t):
                walk(t, f"{prefix}{f.name}.")
            else:
                out[prefix + f.name] = f
    walk(Scenario, "")
    return out


def field_default(f: dataclasses.Field):
    return f.default_factory() if f.default is dataclasses.MISSING else f.default  # type: ignore[misc]


def within_bounds(f: dataclasses.Field, value) -> bool:
    """Is every number of ``value`` finite and inside the field's stated bounds?"""
    meta = f.metadata
    lo, hi, lo_open = meta.get("lo"), meta.get("hi"), meta.get("lo_open")

    def ok(v, col):
        a = lo[col] if isinstance(lo, tuple) else lo
        b = hi[col] if isinstance(hi, tuple) else hi
        return (math.isfinite(v) and (a is None or v > a or (v == a and not lo_open))
                and (b is None or v <= b))
    if isinstance(value, bool) or isinstance(value, str):
        return True
    if isinstance(value, (int, float)):
        return ok(value, 0)
    rows = value if value and isinstance(value[0], list) else [value]
    return all(ok(v, c) for row in rows for c, v in enumerate(row))


#: numbers a careless or hostile user might type
HOSTILE_NUMBERS = [math.nan, math.inf, -math.inf, 1e300, -1e300, 1e308, 1e-300, 0, 0.0, -1,
                   -0.0, 500, 5000, 1e7, 2**62, 2**63, 2**63 - 1, -2**63, 3.5, 1e-3, 1]
HOSTILE_OTHER = [True, "x", "", "nan", [], [math.nan], {"a": 1}, "a" * 10_000, "\u00e9\u00e8"]


# --------------------------------------------------------------------------- TOML text

def toml_value(v) -> str:
    """A Python value as TOML (numbers, bools, strings, arrays, inline tables)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(v)


def toml_text(flat: dict) -> str:
    """``{"system.slot_s": 1.0, "seed": 3}`` -> TOML with one table per section."""
    top = {k: v for k, v in flat.items() if "." not in k}
    lines = [f"{k} = {toml_value(v)}" for k, v in top.items()]
    sections: dict = {}
    for k, v in flat.items():
        if "." in k:
            sec, key = k.split(".", 1)
            sections.setdefault(sec, {})[key] = v
    for sec, kv in sections.items():
        lines.append(f"[{sec}]")
        lines += [f"{json.dumps(k) if '.' in k else k} = {toml_value(v)}" for k, v in kv.items()]
    return "\n".join(lines) + "\n"


def undecodable_variants(text: str) -> dict[str, bytes]:
    """The same text as Latin-1 (with a non-ASCII comment), UTF-16 and binary junk."""
    t = "# caf\u00e9 na\u00efve \u00b5s\n" + text
    return {"latin-1": t.encode("latin-1", errors="replace"), "utf-16": t.encode("utf-16"),
            "utf-16-le": t.encode("utf-16-le"), "binary": bytes(range(256)) * 4,
            "nul": text.encode() + b"\x00\x01\x02", "deep-array": b"x = " + b"[" * 100_000,
            "deep-table": b"x = " + b"{a = " * 50_000}
