"""The command-line options that set a scenario key: one table per command.

A row of a table (:class:`Flag`) names the option, the dotted scenario key it sets and,
where the key's own text does not say it for the command line, a help text.  The
option's type, its number of values, its choices, and the bounds and default its
``--help`` names all come from the key's field in :mod:`isjc_cosim.scenario` (the
metadata ``docs/parameters.md`` is generated from), so the help says what validation
enforces and cannot drift from it.  :func:`overrides` turns the options given into the
``{key: (value, option)}`` that :func:`isjc_cosim.scenario.with_overrides` validates,
in the table's order (the order its errors are found in).
"""

from __future__ import annotations

import argparse
import dataclasses
from typing import Any

from ..scenario import bounds_text, scenario_field


@dataclasses.dataclass(frozen=True)
class Flag:
    """One option: ``flag`` sets the scenario key ``key``.

    ``help``: the text before the bounds and default (the field's own text if empty);
    ``metavar``: as argparse takes it; ``apply``: False for an option the command reads
    itself (a recorded source's placement), whose key only gives its type, help and
    default; ``default_note``: where the command's default is not the key's, when."""

    flag: str
    key: str
    help: str = ""
    metavar: Any = None
    apply: bool = True
    default_note: str = ""

    @property
    def dest(self) -> str:
        return self.flag.lstrip("-").replace("-", "_")


def _default(key: str):
    f = scenario_field(key)
    return f.default if f.default is not dataclasses.MISSING else f.default_factory()


def _show(value) -> str:
    """A default as it is typed on the command line."""
    if isinstance(value, bool):
        return "on" if value else "off"
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, (list, tuple)):
        return " ".join(_show(v) for v in value)
    if value == "":
        return '""'
    return str(value)


def _bounds(meta: dict) -> str:
    """The field's bounds as its errors state them; one interval per entry of a vector."""
    lo, hi = meta["lo"], meta["hi"]
    if not isinstance(lo, tuple) and not isinstance(hi, tuple):
        return bounds_text(lo, hi, meta["lo_open"], meta["unit"])
    n = len(lo if isinstance(lo, tuple) else hi)
    los = lo if isinstance(lo, tuple) else (lo,) * n
    his = hi if isinstance(hi, tuple) else (hi,) * n
    each = ", ".join(bounds_text(a, b, meta["lo_open"], "").removeprefix("in ")
                     for a, b in zip(los, his))
    return f"per entry in {each}" + (f" {meta['unit']}" if meta["unit"] else "")


def key_help(row: Flag) -> str:
    """``TEXT, BOUNDS (default: the scenario's KEY, DEFAULT in the paper's)``."""
    meta = scenario_field(row.key).metadata
    text = row.help or meta.get("text") or meta.get("doc", "")
    if meta.get("choices"):
        bounds = ""          # argparse lists them
    elif meta.get("unit") is not None and (meta.get("lo") is not None or meta.get("hi") is not None):
        bounds = ", " + _bounds(meta)
    else:
        bounds = ""
    default = _show(_default(row.key))
    # argparse formats help with %: a literal one is doubled
    note = f"; {row.default_note}" if row.default_note else ""
    return (f"{text}{bounds} (default: the scenario's {row.key}, {default} in the "
            f"paper's{note})").replace("%", "%%")


def add_flags(parser: argparse.ArgumentParser, rows) -> None:
    """Add each row's option: type, values and choices from its key's field."""
    for row in rows:
        f = scenario_field(row.key)
        default = _default(row.key)
        kw: dict[str, Any] = {"help": key_help(row), "dest": row.dest}
        if row.metavar is not None:
            kw["metavar"] = row.metavar
        if isinstance(default, bool):
            kw.update(action="store_true")
        else:
            kind = type(default[0]) if isinstance(default, list) else type(default)
            kw.update(type=kind, default=None)
            if isinstance(default, list):
                kw["nargs"] = len(default)
            if f.metadata.get("choices"):
                kw["choices"] = tuple(f.metadata["choices"])
        parser.add_argument(row.flag, **kw)


def overrides(args, rows) -> dict:
    """``{key: (value, option)}`` of the table's options given on the command line (a
    ``store_true`` option counts when set), in the table's order."""
    out = {}
    for row in rows:
        if not row.apply:
            continue
        value = getattr(args, row.dest, None)
        if value is None or value is False:
            continue
        out[row.key] = (value, row.flag)
    return out


#: ``isjc-cosim run``: the options that set a key of the scenario it runs
RUN_FLAGS = (
    Flag("--flightplan", "eve.flightplan", "E-UAV flight plan JSBSim flies: a library plan "
         "name or a .waypoints file"),
    Flag("--scheme", "allocation.scheme", "allocation scheme: the proposed ISJC or the "
         "separate-sensing baseline"),
    Flag("--mse-max", "allocation.mse_max"),
    Flag("--solver", "allocation.solver"),
    Flag("--seed", "seed"),
    Flag("--slots", "system.n_slots",
         default_note="with --eve-source, every slot the recorded track covers"),
)

#: ``isjc-cosim run --eve-source``: how the recorded or live source is placed and cut;
#: the command hands them to the reader, which defaults each to its key
SOURCE_FLAGS = (
    Flag("--eve-anchor", "eve.anchor", "place a recorded track in the scenario",
         metavar="none|first-fix[:X,Y[,Z]]|LAT,LON[,ALT]", apply=False),
    Flag("--eve-alt", "eve.alt", "its altitude: as the anchor says, height above its home, "
         "or that + DZ [m]", metavar="anchor|home|DZ", apply=False),
    Flag("--eve-window", "eve.window", "part of the source's clock [s] to use: auto is the "
         "longest airborne gap-free sortie (`inspect` lists them)",
         metavar="auto|all|START:END", apply=False),
    Flag("--eve-strict", "eve.strict", "the source's warnings (position jumps, gaps, "
         "reboots) are errors", apply=False),
)

#: ``isjc-cosim fly``: the options that set a key of the scenario it flies
FLY_FLAGS = (
    Flag("--rate", "eve.telemetry_hz", "telemetry rate"),
    Flag("--wind", "eve.wind_ned_mps", "steady wind towards north, east, down [m/s]",
         metavar=("N", "E", "D")),
    Flag("--seed", "seed", "turbulence seed"),
    Flag("--aircraft", "eve.aircraft", "aircraft: ours (package data: aerosonde, quad) or "
         "one JSBSim ships"),
    Flag("--turbulence", "eve.turbulence", "Milspec/Dryden turbulence severity"),
)

#: ``isjc-cosim worst-case``: the options that set a key of the scenario it searches
WORST_CASE_FLAGS = (
    Flag("--tracker", "tracker.model", "the tracker the runs use"),
    Flag("--slots", "system.n_slots", "slots per run"),
    Flag("--seed", "seed", "the runs' seed and the optimiser's"),
)

#: ``isjc-cosim plan``: the option that sets a key of the plan it generates (its family
#: and intensity are the command's arguments)
PLAN_FLAGS = (
    Flag("--hold", "eve.maneuver_hold", "what stays fixed as G varies: the centreline or "
         "the mean range to the I-UAV"),
)
