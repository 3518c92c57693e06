"""Studies: a grid of co-simulation runs from a TOML file, run in parallel, resumably.

A study file (see the library studies ``isjc_cosim/data/studies/*.toml`` and ``docs/usage.md``)::

    [study]
    name = "paper_fig4"           # default: the file's stem
    description = "..."
    scenario = "base.toml"        # optional base scenario, relative to the study file
    seed = 2022                   # master seed of the study (default 0)
    seeds = 5                     # replicates: a count (0..4) or a list of labels [0, 3, 7]
    slots = 92                    # optional: overrides system.n_slots
    figures = ["fig4"]            # "fig4", "maneuvers", "regimes" (default: chosen from the grid)

    [base]                        # inline overrides of the base scenario
    "allocation.solver" = "clarabel"     # dotted keys, or nested tables ([base.eve] ...)

    [grid]                        # the axes; the runs are their Cartesian product x seeds
    "allocation.mse_max" = [5, 8, 11, 14]
    "allocation.scheme" = ["isjc", "separate"]
    "eve.turbulence" = ["none", "moderate"]
    # a numeric axis may be a range, inclusive: {start = 5, stop = 26, step = 3}
    # a joint axis (any name that is no scenario key) sets several keys together, one
    # table per value: the runs cross its tables, not the keys' values
    maneuver = [{"eve.family" = "weave", "eve.intensity_g" = 0.5},
                {"eve.family" = "speed", "eve.intensity_g" = 0.05}]

Seeding: each run's scenario seed is a hash of the study's master seed, the replicate
label and the run's parameters other than those under ``allocation.`` -- never of its
position in the grid or of where it runs.  Runs that differ only in their allocation
settings (MSE_max, scheme, solver) therefore share a seed: the same flight (flown once,
cached in ``DIR/flights/``), the same radar-noise stream -- common random numbers, so
the comparison between schemes and MSE_max values is paired.

The executors and the result store of a sweep are the application's
(:mod:`isjc_cosim.engine.executors`, :mod:`isjc_cosim.engine.store`); this module defines the
study and its runs.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .errors import InputError
from .resources import resolve_study
from .scenario import (MAX_SEED, Scenario, check_key, set_dotted, load_scenario, read_toml, scenario_from_dict,
                       short_repr, unseeded_defaults)

_STUDY_KEYS = ("name", "description", "scenario", "seed", "seeds", "slots", "figures")
_TABLES = ("study", "base", "grid")
_FIGURES = ("fig4", "maneuvers", "regimes", "trackers", "plans", "dose")
#: most values of one grid axis, and most runs of a study (axes x replicates): a grid
#: beyond this is a typo (a range with a tiny step), refused before it is expanded
MAX_AXIS_VALUES = 10_000
MAX_RUNS = 100_000
#: runs.parquet columns before the summary keys
RUN_ID_COLUMNS = ("run_id", "replicate", "seed", "flightplan")

#: ``tracker.model`` values of the analysis oracles, seeded as the deployable model
#: they reference (:func:`run_seed`)
ORACLE_MODELS, ORACLE_SEED_TWIN = ("matched", "genie"), "cv"


# --------------------------------------------------------------------------- model

@dataclass(frozen=True)
class RunSpec:
    """One run of a study: everything a worker needs, picklable, no open resources.

    Attributes
    ----------
    run_id : str
        Stable id: a hash of ``params`` and ``replicate``.
    params : dict
        The run's grid values, dotted scenario keys -> value, in axis order.
    replicate : int
        The replicate label from ``study.seeds``.
    seed : int
        The scenario seed (see the module docstring).
    scenario : dict
        The complete, validated scenario (``Scenario.to_dict()``), seed included.
    cache_dir : str or None
        Where flights are cached (``DIR/flights``).
    """

    run_id: str
    params: dict
    replicate: int
    seed: int
    scenario: dict
    cache_dir: str | None = None

    def build_scenario(self) -> Scenario:
        return scenario_from_dict(self.scenario, source=f"<run {self.run_id}>")


@dataclass
class Study:
    """A validated study definition."""

    name: str
    source: str
    base: dict                      # the resolved base scenario dict (no seed applied)
    axes: dict[str, list]           # dotted key -> values
    replicates: list[int]
    master_seed: int = 0
    slots: int | None = None
    description: str = ""
    figures: list[str] = field(default_factory=list)
    scenario_file: str | None = None   # the base scenario TOML (``study.scenario``)
    joint: tuple = ()               # names of the joint axes (values: {dotted key: value})

    def definition(self) -> dict:
        """Everything that determines the runs' results (stored as ``study.json``)."""
        return {"name": self.name, "base": self.base, "axes": self.axes,
                "replicates": self.replicates, "master_seed": self.master_seed,
                "slots": self.slots}

    def input_files(self) -> list[Path]:
        """Absolute paths of every file the runs read: the base scenario file, each
        flight plan and each aircraft definition (ours or JSBSim's)."""
        from .flight.aircraft import resolve_aircraft
        from .resources import resolve_flightplan
        # the base plan only where some run flies it: not when an axis sets every run's
        # plan, nor when every run flies a generated one (eve.family)
        plans = set(self.values_of("eve.flightplan")) or {self.base["eve"]["flightplan"]}
        families = self.values_of("eve.family") or [self.base["eve"].get("family", "")]
        if all(families):
            plans = set()
        crafts = {self.base["eve"]["aircraft"], *self.values_of("eve.aircraft")}
        out = {Path(resolve_flightplan(p)).resolve() for p in plans}
        for name in crafts:
            spec = resolve_aircraft(name)
            out.add((Path(spec.aircraft_path) / spec.name / f"{spec.name}.xml").resolve())
        if self.scenario_file is not None:
            out.add(Path(self.scenario_file).resolve())
        return sorted(out)

    def runs(self, cache_dir: str | None = None) -> list[RunSpec]:
        """Expand the grid: axis values in file order (last axis fastest), then replicates."""
        return [self._spec(params, rep, cache_dir) for params, rep in self._grid()]

    def seeds(self) -> list[tuple[str, int]]:
        """(run id, seed) of every run, in :meth:`runs` order, without building them."""
        return [(run_id(params, rep), self._seeded(params, rep)[1])
                for params, rep in self._grid()]

    def _grid(self):
        keys = list(self.axes)
        for values in itertools.product(*(self.axes[k] for k in keys)):
            params: dict = {}
            for k, v in zip(keys, values):
                if k in self.joint:
                    params.update(v)
                else:
                    params[k] = v
            for rep in self.replicates:
                yield dict(params), rep

    def values_of(self, key: str) -> list:
        """Every value the grid gives the dotted scenario ``key``, plain or joint axes."""
        if key in self.axes and key not in self.joint:
            return list(self.axes[key])
        return [t[key] for k in self.joint for t in self.axes[k] if key in t]

    def _seeded(self, params: dict, rep: int) -> tuple[dict, int]:
        """The run's scenario dict (base + params + slots) and its seed."""
        d = json.loads(json.dumps(self.base))
        for k, v in params.items():
            set_dotted(d, k, v)
        if self.slots is not None:
            d["system"]["n_slots"] = self.slots
        return d, run_seed(self.master_seed, rep, d)

    def _spec(self, params: dict, rep: int, cache_dir: str | None) -> RunSpec:
        d, seed = self._seeded(params, rep)
        d["seed"] = seed
        sc = scenario_from_dict(d, source=f"{self.source} [grid]")
        return RunSpec(run_id=run_id(params, rep), params=dict(params), replicate=rep,
                       seed=seed, scenario=sc.to_dict(), cache_dir=cache_dir)


def axis_keys(axes: dict) -> list[str]:
    """The dotted scenario keys of a grid's axes (``Study.axes`` or ``study.json``'s),
    in order: a joint axis's keys stand in its place."""
    out: list[str] = []
    for k, v in axes.items():
        if isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            out += [kk for kk in v[0] if kk not in out]
        elif k not in out:
            out.append(k)
    return out


def same_definition(a: dict, b: dict) -> bool:
    """Whether two ``study.json`` definitions give the same runs: equal once the keys
    added since (``seeded=False``) are dropped where they hold their default, so a
    folder written before such a key existed still resumes."""
    def norm(d):
        d = json.loads(_canonical(d))
        if isinstance(d, dict) and isinstance(d.get("base"), dict):
            d["base"] = _without_unseeded_defaults(d["base"])
        return d
    return norm(a) == norm(b)


def _canonical(x: Any) -> str:
    return json.dumps(x, sort_keys=True, separators=(",", ":"), default=str)


def run_id(params: dict, replicate: int) -> str:
    """A run's stable id: 16 hex digits of SHA-256 over its parameters and replicate."""
    h = hashlib.sha256(_canonical({"params": params, "replicate": replicate}).encode())
    return h.hexdigest()[:16]


def run_seed(master_seed: int, replicate: int, scenario: dict) -> int:
    """Scenario seed of a run: SHA-256 of (master seed, replicate, non-allocation params).

    The ``allocation`` section and the seed itself are left out, so runs that differ
    only in MSE_max, scheme or solver share flights and noise (common random numbers).
    So is every key added after the seeds were fixed while it holds its default
    (:func:`~isjc_cosim.scenario.unseeded_defaults`): a new key re-seeds no published run.
    An analysis oracle (``tracker.model`` = ``matched`` or ``genie``) is seeded as the
    ``cv`` run it references, so the two fly one flight with one cue and one radar noise
    (the paired costs of :mod:`isjc_cosim.evaluation.costs`).
    Returns a non-negative 31-bit integer (valid for every seeded library in the tree).
    """
    d = {k: v for k, v in scenario.items() if k not in ("allocation", "seed")}
    d = _without_unseeded_defaults(d)
    tracker = d.get("tracker")
    if isinstance(tracker, dict) and tracker.get("model") in ORACLE_MODELS:
        tracker["model"] = ORACLE_SEED_TWIN
    h = hashlib.sha256(_canonical({"master": master_seed, "replicate": replicate,
                                   "scenario": d}).encode())
    return int.from_bytes(h.digest()[:4], "big") >> 1


def _without_unseeded_defaults(d: dict) -> dict:
    """A copy of ``d`` without the ``seeded=False`` keys that hold their default."""
    d = json.loads(_canonical(d))
    for key, default in unseeded_defaults().items():
        *path, leaf = key.split(".")
        node = d
        for p in path:
            node = node.get(p) if isinstance(node, dict) else None
        if (isinstance(node, dict) and leaf in node and node[leaf] == default
                and isinstance(node[leaf], bool) == isinstance(default, bool)):
            del node[leaf]            # (false == 0.0 in Python: a bool is not a number)
    return d


def _has_dotted(d: dict, key: str) -> bool:
    node: Any = d
    for p in key.split("."):
        if not isinstance(node, dict) or p not in node:
            return False
        node = node[p]
    return not isinstance(node, dict)


def _flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[prefix + k] = v
    return out


# --------------------------------------------------------------------------- loading

def load_study(path: str | os.PathLike) -> Study:
    """Read and validate a study TOML; every error names the file and the key."""
    path = resolve_study(path)
    src = str(path)
    data = read_toml(path, "study")
    return study_from_dict(data, source=src, base_dir=path.parent, default_name=path.stem)


def study_from_dict(data: dict, *, source: str = "<study>", base_dir: Path | None = None,
                    default_name: str = "study") -> Study:
    """Validate a parsed study table (see the module docstring)."""
    for k in data:
        if k not in _TABLES:
            raise InputError(f"unknown table (known: {', '.join(_TABLES)})", source=source, key=k)
    head = data.get("study", {})
    if not isinstance(head, dict):
        raise InputError("expected a table", source=source, key="study")
    for k in head:
        if k not in _STUDY_KEYS:
            raise InputError(f"unknown key (known: {', '.join(_STUDY_KEYS)})", source=source,
                             key=f"study.{k}")

    name = head.get("name", default_name)
    if not isinstance(name, str) or not name.strip() or any(c in name for c in "/\\\0") \
            or name in (".", ".."):
        raise InputError("expected a non-empty name without slashes or NUL, not . or .. (it "
                         "names the default output folder out/NAME)", source=source,
                         key="study.name")
    desc = head.get("description", "")
    if not isinstance(desc, str):
        raise InputError("expected a string", source=source, key="study.description")

    master = check_key("seed", head.get("seed", 0), source=source, key="study.seed")
    seeds = head.get("seeds", 1)
    if isinstance(seeds, int) and not isinstance(seeds, bool):
        if not 1 <= seeds <= MAX_RUNS:
            raise InputError(f"expected 1..{MAX_RUNS} replicates, got {seeds}", source=source,
                             key="study.seeds")
        replicates = list(range(seeds))
    elif isinstance(seeds, list) and seeds and len(seeds) <= MAX_RUNS and all(
            isinstance(s, int) and not isinstance(s, bool) and 0 <= s <= MAX_SEED for s in seeds):
        if len(set(seeds)) != len(seeds):
            raise InputError("replicate labels repeat", source=source, key="study.seeds")
        replicates = list(seeds)
    else:
        raise InputError(f"expected a count or a list of at most {MAX_RUNS} integers in "
                         f"0..{MAX_SEED}, got {short_repr(seeds)}", source=source, key="study.seeds")

    slots = head.get("slots")
    if slots is not None:
        check_key("system.n_slots", slots, source=source, key="study.slots")

    # base scenario: file (relative to the study) + inline overrides
    base_sc = Scenario()
    scenario_file = None
    if "scenario" in head:
        sp = head["scenario"]
        if not isinstance(sp, str):
            raise InputError("expected a path string", source=source, key="study.scenario")
        p = Path(sp)
        if not p.is_absolute() and base_dir is not None:
            p = base_dir / p
        base_sc = load_scenario(p)
        scenario_file = str(p)
    base = base_sc.to_dict()
    inline = data.get("base", {})
    if not isinstance(inline, dict):
        raise InputError("expected a table", source=source, key="base")
    for k, v in _flatten(inline).items():
        _check_key(base, k, source, "base")
        set_dotted(base, k, check_key(k, v, source=source, key=f"base.{k}"))
    base = scenario_from_dict(base, source=f"{source} [base]").to_dict()

    grid = data.get("grid", {})
    if not isinstance(grid, dict):
        raise InputError("expected a table", source=source, key="grid")
    axes: dict[str, list] = {}
    joint: list[str] = []
    n_runs = len(replicates)
    for k, v in _flatten_grid(grid).items():
        if isinstance(v, list) and v and all(isinstance(x, dict) for x in v) \
                and not _has_dotted(base, k):
            axes[k] = _joint_axis(base, k, v, source, axes)
            joint.append(k)
            n_runs *= len(v)
            if n_runs > MAX_RUNS:
                raise InputError(f"the grid so far has {n_runs} runs (with the replicates), "
                                 f"more than {MAX_RUNS}", source=source, key=f"grid.{k}")
            continue
        _check_key(base, k, source, "grid")
        if any(k in t for j in joint for t in axes[j]):
            raise InputError("is set by a joint axis too", source=source, key=f"grid.{k}")
        values = _axis_values(v, source, f"grid.{k}")
        n_runs *= len(values)
        if n_runs > MAX_RUNS:
            raise InputError(f"the grid so far has {n_runs} runs (with the replicates), more "
                             f"than {MAX_RUNS}", source=source, key=f"grid.{k}")
        if k == "system.n_slots" and slots is not None:
            raise InputError("study.slots sets every run's slot count; a grid over "
                             "system.n_slots would be overridden by it -- give one or the "
                             "other", source=source, key=f"grid.{k}")
        seen: dict[str, int] = {}
        for i, val in enumerate(values):   # each value against its field's bounds and unit
            norm = _normalised(k, check_key(k, val, source=source, key=f"grid.{k}[{i}]"),
                               source, f"grid.{k}[{i}]")
            if norm in seen:
                raise InputError(f"values {seen[norm]} and {i} ({short_repr(values[seen[norm]])}"
                                 f" and {short_repr(val)}) are the same value: the runs would "
                                 "repeat, counted as replicates", source=source,
                                 key=f"grid.{k}")
            seen[norm] = i
        for val in values:           # and each against the cross-checks of the scenario
            d = json.loads(json.dumps(base))
            set_dotted(d, k, val)
            scenario_from_dict(d, source=f"{source} [grid]")
        axes[k] = values

    figures = head.get("figures")
    if figures is None:
        figures = []
        if "allocation.mse_max" in axes:
            figures.append("fig4")
        plans = axes.get("eve.flightplan", []) + [t["eve.flightplan"] for j in joint
                                                   for t in axes[j] if "eve.flightplan" in t]
        if len(plans) > 1:
            figures.append("maneuvers")
    elif not (isinstance(figures, list) and all(f in _FIGURES for f in figures)):
        raise InputError(f"expected a list of {', '.join(map(repr, _FIGURES))}, got {figures!r}",
                         source=source, key="study.figures")

    for key in ("eve.flightplan", "eve.aircraft"):
        if key not in axes and not any(key in t for j in joint for t in axes[j]):
            # a grid axis was checked value by value above
            where = f"base.{key}" if key in _flatten(inline) else key
            _normalised(key, base["eve"][key.split(".")[1]], source, where)

    st = Study(name=name, source=source, base=base, axes=axes, replicates=replicates,
               master_seed=master, slots=slots, description=desc, figures=list(figures),
               scenario_file=scenario_file, joint=tuple(joint))
    for spec in st.runs():  # validates every combination (cross-checks between axes)
        if spec.scenario["eve"].get("family"):
            _check_generated(spec, source)
    return st


def _check_generated(spec: RunSpec, source: str) -> None:
    """A run's generated plan lies inside the aircraft's envelope (the flight side's
    check, made here so a study beyond it is refused before any run)."""
    from .flight.maneuvers import check_intensity
    try:
        check_intensity(spec.build_scenario(), source=source)
    except InputError as exc:
        where = ", ".join(f"{k} = {short_repr(v)}" for k, v in spec.params.items())
        raise InputError(f"{exc.message} (the grid's run {where})", source=source,
                         key=exc.key) from None


def _normalised(key: str, value: Any, source: str, where: str) -> str:
    """A grid value as the run sees it (canonical JSON of the checked value; a flight
    plan or aircraft as the file it names), so ``8`` and ``8.0`` or a plan's name and
    its path compare equal; a plan or aircraft that does not exist is refused here."""
    if key in ("eve.flightplan", "eve.aircraft"):
        from .resources import resolve_flightplan
        try:
            if key == "eve.flightplan":
                return str(Path(resolve_flightplan(value)).resolve())
            from .flight.aircraft import resolve_aircraft
            spec = resolve_aircraft(value)
            return str((Path(spec.aircraft_path) / spec.name).resolve())
        except InputError as exc:
            raise InputError(exc.message, source=source, key=where) from None
    return _canonical(value)


def _joint_axis(base: dict, name: str, tables: list, source: str, axes: dict) -> list:
    """A joint axis: tables of dotted keys set together (the same keys in each), every
    value checked as a plain axis's is, no table repeated."""
    if len(tables) > MAX_AXIS_VALUES:
        raise InputError(f"a joint axis has at most {MAX_AXIS_VALUES} tables", source=source,
                         key=f"grid.{name}")
    keys = list(tables[0])
    seen: dict[str, int] = {}
    out = []
    for i, t in enumerate(tables):
        where = f"grid.{name}[{i}]"
        if not t or list(t) != keys:
            raise InputError(f"every table of a joint axis sets the same keys in the same "
                             f"order ({', '.join(keys) or 'none'})", source=source, key=where)
        row = {}
        for k, val in t.items():
            _check_key(base, k, source, where)
            if k in axes or any(k in u for u in axes.values()
                                if isinstance(u, list) and u and isinstance(u[0], dict)):
                raise InputError(f"{k} is set by another axis too", source=source, key=where)
            row[k] = val
            _normalised(k, check_key(k, val, source=source, key=f"{where}.{k}"), source,
                        f"{where}.{k}")
        norm = _canonical({k: _normalised(k, check_key(k, x), source, where) for k, x in row.items()})
        if norm in seen:
            raise InputError(f"tables {seen[norm]} and {i} are the same: the runs would repeat",
                             source=source, key=f"grid.{name}")
        seen[norm] = i
        d = json.loads(json.dumps(base))
        for k, x in row.items():
            set_dotted(d, k, x)
        scenario_from_dict(d, source=f"{source} [{where}]")
        out.append(row)
    return out


def _flatten_grid(grid: dict, prefix: str = "") -> dict:
    """Nested grid tables -> dotted keys; a range table {start, stop, step} is a leaf."""
    out = {}
    for k, v in grid.items():
        if isinstance(v, dict) and not set(v) & {"start", "stop", "step"}:
            out.update(_flatten_grid(v, f"{prefix}{k}."))
        else:
            out[prefix + k] = v
    return out


def _check_key(base: dict, key: str, source: str, table: str) -> None:
    if key == "seed" or key.endswith(".seed"):
        raise InputError("seeds are set by study.seed and study.seeds, not per run",
                         source=source, key=f"{table}.{key}")
    if not _has_dotted(base, key):
        sections = ", ".join(k for k, v in base.items() if isinstance(v, dict))
        raise InputError(f"not a scenario key (sections: {sections}; see docs/usage.md)",
                         source=source, key=f"{table}.{key}")


def _axis_values(v: Any, source: str, key: str) -> list:
    if isinstance(v, dict):
        extra = set(v) - {"start", "stop", "step"}
        if extra or not {"start", "stop"} <= set(v):
            raise InputError("a range is {start = A, stop = B, step = S} (inclusive)",
                             source=source, key=key)
        a, b, s = v["start"], v["stop"], v.get("step", 1)
        if not all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
                   for x in (a, b, s)) or s <= 0 or b < a:
            raise InputError("a range needs finite numbers with step > 0 and stop >= start",
                             source=source, key=key)
        span = (b - a) / s
        if not span < MAX_AXIS_VALUES:
            raise InputError(f"the range has more than {MAX_AXIS_VALUES} values",
                             source=source, key=key)
        n = int(math.floor(span + 1e-9)) + 1
        vals = [a + i * s for i in range(n)]
        return [int(x) if all(isinstance(y, int) for y in (a, s)) else float(x) for x in vals]
    if not isinstance(v, list) or not v or len(v) > MAX_AXIS_VALUES:
        raise InputError(f"expected a non-empty array of at most {MAX_AXIS_VALUES} values "
                         f"(or a range), got {short_repr(v)}", source=source, key=key)
    if len({_canonical(x) for x in v}) != len(v):
        raise InputError("values repeat", source=source, key=key)
    return list(v)
