"""Studies: a grid of co-simulation runs from a TOML file, run in parallel, resumably.

A study file (see ``studies/*.toml`` and ``docs/usage.md``)::

    [study]
    name = "paper_fig4"           # default: the file's stem
    description = "..."
    scenario = "base.toml"        # optional base scenario, relative to the study file
    seed = 2022                   # master seed of the study (default 0)
    seeds = 5                     # replicates: a count (0..4) or a list of labels [0, 3, 7]
    slots = 92                    # optional: overrides system.n_slots
    figures = ["fig4"]            # "fig4", "maneuvers" (default: chosen from the grid)

    [base]                        # inline overrides of the base scenario
    "allocation.solver" = "clarabel"     # dotted keys, or nested tables ([base.eve] ...)

    [grid]                        # the axes; the runs are their Cartesian product x seeds
    "allocation.mse_max" = [5, 8, 11, 14]
    "allocation.scheme" = ["isjc", "separate"]
    "eve.turbulence" = ["none", "moderate"]
    # a numeric axis may be a range, inclusive: {start = 5, stop = 26, step = 3}

Seeding: each run's scenario seed is a hash of the study's master seed, the replicate
label and the run's parameters other than those under ``allocation.`` -- never of its
position in the grid or of where it runs.  Runs that differ only in their allocation
settings (MSE_max, scheme, solver) therefore share a seed: the same flight (flown once,
cached in ``DIR/flights/``), the same radar-noise stream -- common random numbers, so
the comparison between schemes and MSE_max values is paired.

Store (``DIR``): ``study.json`` (the resolved definition; a resume must match it),
``runs/<run_id>.parquet`` (one file per finished run, written atomically: the run's
slot rows, with its summary and parameters in the Parquet metadata), and the combined
``runs.parquet`` / ``slots.parquet`` rebuilt atomically from them.  A sweep killed at
any moment loses only the runs in flight; ``--resume`` skips the stored ones.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
import sys
import time
import tomllib
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import pandas as pd

from . import results
from .errors import InputError
from .resources import resolve_study
from .scenario import Scenario, load_scenario, scenario_from_dict

_STUDY_KEYS = ("name", "description", "scenario", "seed", "seeds", "slots", "figures")
_TABLES = ("study", "base", "grid")
_FIGURES = ("fig4", "maneuvers")
#: runs.parquet columns before the summary keys
RUN_ID_COLUMNS = ("run_id", "replicate", "seed", "flightplan")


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

    def definition(self) -> dict:
        """Everything that determines the runs' results (stored as ``study.json``)."""
        return {"name": self.name, "base": self.base, "axes": self.axes,
                "replicates": self.replicates, "master_seed": self.master_seed,
                "slots": self.slots}

    def runs(self, cache_dir: str | None = None) -> list[RunSpec]:
        """Expand the grid: axis values in file order (last axis fastest), then replicates."""
        keys = list(self.axes)
        out = []
        for values in itertools.product(*(self.axes[k] for k in keys)):
            params = dict(zip(keys, values))
            for rep in self.replicates:
                out.append(self._spec(params, rep, cache_dir))
        return out

    def _spec(self, params: dict, rep: int, cache_dir: str | None) -> RunSpec:
        d = json.loads(json.dumps(self.base))
        for k, v in params.items():
            _set_dotted(d, k, v)
        if self.slots is not None:
            d["system"]["n_slots"] = self.slots
        seed = run_seed(self.master_seed, rep, d)
        d["seed"] = seed
        sc = scenario_from_dict(d, source=f"{self.source} [grid]")
        return RunSpec(run_id=run_id(params, rep), params=dict(params), replicate=rep,
                       seed=seed, scenario=sc.to_dict(), cache_dir=cache_dir)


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
    Returns a non-negative 31-bit integer (valid for every seeded library in the tree).
    """
    d = {k: v for k, v in scenario.items() if k not in ("allocation", "seed")}
    h = hashlib.sha256(_canonical({"master": master_seed, "replicate": replicate,
                                   "scenario": d}).encode())
    return int.from_bytes(h.digest()[:4], "big") >> 1


def _set_dotted(d: dict, key: str, value: Any) -> None:
    node = d
    *path, last = key.split(".")
    for p in path:
        node = node[p]
    node[last] = value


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
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise InputError(f"cannot read study file ({exc.strerror})", source=src) from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"invalid TOML: {exc}", source=src) from None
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
    if not isinstance(name, str) or not name or any(c in name for c in "/\\"):
        raise InputError("expected a non-empty name without slashes", source=source, key="study.name")
    desc = head.get("description", "")
    if not isinstance(desc, str):
        raise InputError("expected a string", source=source, key="study.description")

    master = head.get("seed", 0)
    if isinstance(master, bool) or not isinstance(master, int) or master < 0:
        raise InputError(f"expected a non-negative integer, got {master!r}", source=source,
                         key="study.seed")
    seeds = head.get("seeds", 1)
    if isinstance(seeds, int) and not isinstance(seeds, bool):
        if seeds < 1:
            raise InputError(f"expected at least 1 replicate, got {seeds}", source=source,
                             key="study.seeds")
        replicates = list(range(seeds))
    elif isinstance(seeds, list) and seeds and all(
            isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seeds):
        if len(set(seeds)) != len(seeds):
            raise InputError("replicate labels repeat", source=source, key="study.seeds")
        replicates = list(seeds)
    else:
        raise InputError(f"expected a count or a list of non-negative integers, got {seeds!r}",
                         source=source, key="study.seeds")

    slots = head.get("slots")
    if slots is not None and (isinstance(slots, bool) or not isinstance(slots, int) or slots < 1):
        raise InputError(f"expected a positive integer, got {slots!r}", source=source,
                         key="study.slots")

    # base scenario: file (relative to the study) + inline overrides
    base_sc = Scenario()
    if "scenario" in head:
        sp = head["scenario"]
        if not isinstance(sp, str):
            raise InputError("expected a path string", source=source, key="study.scenario")
        p = Path(sp)
        if not p.is_absolute() and base_dir is not None:
            p = base_dir / p
        base_sc = load_scenario(p)
    base = base_sc.to_dict()
    inline = data.get("base", {})
    if not isinstance(inline, dict):
        raise InputError("expected a table", source=source, key="base")
    for k, v in _flatten(inline).items():
        _check_key(base, k, source, "base")
        _set_dotted(base, k, v)
    try:
        base = scenario_from_dict(base, source=f"{source} [base]").to_dict()
    except InputError:
        raise

    grid = data.get("grid", {})
    if not isinstance(grid, dict):
        raise InputError("expected a table", source=source, key="grid")
    axes: dict[str, list] = {}
    for k, v in _flatten_grid(grid).items():
        _check_key(base, k, source, "grid")
        values = _axis_values(v, source, f"grid.{k}")
        for val in values:           # each value validated by the scenario model
            d = json.loads(json.dumps(base))
            _set_dotted(d, k, val)
            scenario_from_dict(d, source=f"{source} [grid]")
        axes[k] = values

    figures = head.get("figures")
    if figures is None:
        figures = []
        if "allocation.mse_max" in axes:
            figures.append("fig4")
        if "eve.flightplan" in axes and len(axes["eve.flightplan"]) > 1:
            figures.append("maneuvers")
    elif not (isinstance(figures, list) and all(f in _FIGURES for f in figures)):
        raise InputError(f"expected a list of {', '.join(map(repr, _FIGURES))}, got {figures!r}",
                         source=source, key="study.figures")

    st = Study(name=name, source=source, base=base, axes=axes, replicates=replicates,
               master_seed=master, slots=slots, description=desc, figures=list(figures))
    st.runs()  # validates every combination (cross-checks between axes)
    return st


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
        if not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in (a, b, s)) \
                or s <= 0 or b < a:
            raise InputError("a range needs numbers with step > 0 and stop >= start",
                             source=source, key=key)
        n = int(math.floor((b - a) / s + 1e-9)) + 1
        vals = [a + i * s for i in range(n)]
        return [int(x) if all(isinstance(y, int) for y in (a, s)) else float(x) for x in vals]
    if not isinstance(v, list) or not v:
        raise InputError(f"expected a non-empty array of values (or a range), got {v!r}",
                         source=source, key=key)
    if len({_canonical(x) for x in v}) != len(v):
        raise InputError("values repeat", source=source, key=key)
    return list(v)


# --------------------------------------------------------------------------- executors

RunFn = Callable[[RunSpec], "tuple[pd.DataFrame, dict]"]


def execute(specs: list[RunSpec], run_fn: RunFn, *, workers: int | None = None,
            dask_address: str | None = None,
            on_result: Callable[[RunSpec, pd.DataFrame, dict], None],
            on_error: Callable[[RunSpec, BaseException], None] | None = None) -> None:
    """Run ``run_fn`` on every spec; call ``on_result`` in this process as each finishes.

    ``workers == 1`` (or one spec) runs in this process; otherwise a local
    :class:`~concurrent.futures.ProcessPoolExecutor` with ``workers`` processes
    (default: the CPU count), or a Dask cluster when ``dask_address`` is given.
    Results always travel back to this process, which alone writes the store.  A run
    that raises is passed to ``on_error`` (the others go on); without ``on_error``
    the exception propagates.
    """
    if not specs:
        return

    def failed(spec, exc):
        if on_error is None or isinstance(exc, (KeyboardInterrupt, SystemExit)):
            raise exc
        on_error(spec, exc)

    if dask_address is not None:
        _execute_dask(specs, run_fn, dask_address, on_result, failed)
        return
    n = workers or os.cpu_count() or 1
    if n < 1:
        raise InputError(f"expected at least 1 worker, got {n}", key="--workers")
    if n == 1 or len(specs) == 1:
        for spec in specs:
            try:
                slots, summary = run_fn(spec)
            except Exception as exc:
                failed(spec, exc)
                continue
            on_result(spec, slots, summary)
        return
    with ProcessPoolExecutor(max_workers=min(n, len(specs))) as pool:
        pending = {pool.submit(run_fn, s): s for s in specs}
        try:
            while pending:
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for fut in done:
                    spec = pending.pop(fut)
                    try:
                        slots, summary = fut.result()
                    except Exception as exc:
                        failed(spec, exc)
                        continue
                    on_result(spec, slots, summary)
        except BaseException:
            for fut in pending:
                fut.cancel()
            raise


def _execute_dask(specs, run_fn, address, on_result, failed) -> None:
    try:
        from dask.distributed import Client, as_completed
    except ImportError:
        raise InputError("--dask needs the optional extra: python3 -m pip install "
                         "'isjc-cosim[dask]'", key="--dask") from None
    try:
        client = Client(address, timeout=10)
    except (OSError, TimeoutError, ValueError) as exc:
        raise InputError(f"cannot reach the Dask scheduler at {address} ({exc})",
                         key="--dask") from None
    try:
        futures = {client.submit(run_fn, s, key=f"isjc-run-{s.run_id}", pure=False): s
                   for s in specs}
        for fut in as_completed(list(futures)):
            try:
                slots, summary = fut.result()
            except Exception as exc:
                failed(futures[fut], exc)
                continue
            on_result(futures[fut], slots, summary)
    finally:
        client.close()


# --------------------------------------------------------------------------- store

class Store:
    """The resumable result folder of one study (see the module docstring)."""

    def __init__(self, root: str | Path):
        self.root = Path(root)
        self.runs_dir = self.root / "runs"
        self.flights_dir = self.root / "flights"
        self.figures_dir = self.root / "figures"

    def run_path(self, rid: str) -> Path:
        return self.runs_dir / f"{rid}.parquet"

    def open(self, study: Study, *, resume: bool) -> None:
        """Create the folder, or check that it holds this study (``--resume``)."""
        meta = self.root / "study.json"
        defn = json.loads(_canonical(study.definition()))
        if meta.exists():
            try:
                old = json.loads(meta.read_text(encoding="utf-8"))
            except (OSError, json.JSONDecodeError):
                old = None
            if old != defn:
                raise InputError("holds the results of a different study definition; "
                                 "choose another --out", source=str(self.root))
            if not resume and any(self.runs_dir.glob("*.parquet")):
                raise InputError("already holds results of this study; pass --resume to "
                                 "continue it, or choose another --out", source=str(self.root))
        elif self.root.exists() and any(self.root.iterdir()):
            raise InputError("exists and is not a study folder; choose another --out",
                             source=str(self.root))
        self.runs_dir.mkdir(parents=True, exist_ok=True)
        self.flights_dir.mkdir(parents=True, exist_ok=True)
        for stale in itertools.chain(self.runs_dir.glob(".*.tmp"), self.root.glob(".*.tmp")):
            stale.unlink(missing_ok=True)
        results.write_json(meta, defn)

    def finished(self) -> set[str]:
        """Ids of the runs stored completely (a file that cannot be read is not counted)."""
        done = set()
        for p in self.runs_dir.glob("*.parquet"):
            try:
                results.read_run_file(p)
            except InputError:
                continue
            done.add(p.stem)
        return done

    def save(self, spec: RunSpec, slots: pd.DataFrame, summary: dict) -> None:
        """Store one finished run atomically."""
        meta = {"run_id": spec.run_id, "params": spec.params, "replicate": spec.replicate,
                "seed": spec.seed, "flightplan": spec.scenario["eve"]["flightplan"],
                "summary": summary}
        results.write_parquet(self.run_path(spec.run_id), slots, metadata=meta)

    def rebuild(self, specs: list[RunSpec]) -> tuple[pd.DataFrame, pd.DataFrame]:
        """Rebuild ``runs.parquet`` and ``slots.parquet`` (atomically) from the run files.

        Rows follow the grid order of ``specs``, whatever order the runs finished in.
        """
        run_rows, slot_frames = [], []
        for spec in specs:
            p = self.run_path(spec.run_id)
            if not p.exists():
                continue
            slots, meta = results.read_run_file(p)
            extra = grid_columns(meta["params"])
            row = {"run_id": meta["run_id"], "replicate": meta["replicate"],
                   "seed": meta["seed"], "flightplan": meta["flightplan"]}
            row.update(meta["summary"])
            row.update(extra)
            run_rows.append(row)
            slots = slots.copy()
            slots["run_id"] = meta["run_id"]
            slots["replicate"] = meta["replicate"]
            for k, v in extra.items():
                slots[k] = v
            slot_frames.append(slots)
        runs = pd.DataFrame(run_rows)
        for k in results.SUMMARY_KEYS:
            if k in runs and k not in ("scheme", "slots", "tracker_model"):
                runs[k] = runs[k].astype(float)
        slots_all = pd.concat(slot_frames, ignore_index=True) if slot_frames else pd.DataFrame()
        results.write_parquet(self.root / "runs.parquet", runs)
        results.write_parquet(self.root / "slots.parquet", slots_all)
        return runs, slots_all


def grid_columns(params: dict) -> dict:
    """Grid parameters as extra table columns: the last key part (``eve.turbulence`` ->
    ``turbulence``) unless it names a contract column already carrying the value."""
    out = {}
    covered = {"allocation.mse_max", "allocation.scheme", "eve.flightplan"}
    for k, v in params.items():
        if k in covered:
            continue
        name = k.rsplit(".", 1)[-1]
        if name in results.SLOT_COLUMNS or name in results.SUMMARY_KEYS or name in out \
                or name in RUN_ID_COLUMNS:
            name = k
        out[name] = v if not isinstance(v, list) else json.dumps(v)
    return out


def run_sweep(study: Study, out: str | Path, run_fn: RunFn | None = None, *,
              workers: int | None = None, dask_address: str | None = None,
              resume: bool = False, progress: bool = False,
              rebuild_every_s: float = 30.0) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Run a study into ``out`` and return (runs, slots) tables.

    ``run_fn`` defaults to :func:`isjc_cosim.cosim.run_spec`; tests inject their own.
    """
    if run_fn is None:
        from .cosim import run_spec as run_fn  # noqa: N813
    store = Store(out)
    store.open(study, resume=resume)
    specs = study.runs(cache_dir=str(store.flights_dir.resolve()))
    done = store.finished() if resume else set()
    todo = [s for s in specs if s.run_id not in done]

    bar = None
    if progress and todo:
        from tqdm import tqdm
        bar = tqdm(total=len(specs), initial=len(specs) - len(todo), unit="run",
                   desc=study.name, file=sys.stderr, dynamic_ncols=True)
    last = [time.monotonic()]

    def on_result(spec: RunSpec, slots: pd.DataFrame, summary: dict) -> None:
        store.save(spec, slots, summary)
        if bar is not None:
            bar.update(1)
        if time.monotonic() - last[0] > rebuild_every_s:
            store.rebuild(specs)
            last[0] = time.monotonic()

    errors: list[tuple[RunSpec, BaseException]] = []

    def on_error(spec: RunSpec, exc: BaseException) -> None:
        errors.append((spec, exc))
        if bar is not None:
            bar.update(1)

    try:
        execute(todo, run_fn, workers=workers, dask_address=dask_address, on_result=on_result,
                on_error=on_error)
    finally:
        if bar is not None:
            bar.close()
    tables = store.rebuild(specs)
    if errors:
        spec, exc = errors[0]
        raise RunsFailed(f"{len(errors)} of {len(specs)} runs failed (first: run {spec.run_id} "
                         f"{spec.params} replicate {spec.replicate}: {type(exc).__name__}: "
                         f"{exc}); the {len(tables[0])} finished runs are stored, "
                         f"--resume retries the others", [s.run_id for s, _ in errors], tables)
    return tables


class RunsFailed(RuntimeError):
    """Some runs of a sweep raised; the others are stored (``run_ids``: the failed ones)."""

    def __init__(self, message: str, run_ids: list[str], tables=None):
        super().__init__(message)
        self.run_ids = run_ids
        self.tables = tables          # (runs, slots) of the finished runs


# --------------------------------------------------------------------------- CLI

def format_study_table(runs: pd.DataFrame) -> str:
    """Average scheduled / securely served users per scheme and MSE_max (mean over seeds)."""
    if runs.empty:
        return "(no runs)"
    keys = [c for c in ("flightplan", "scheme", "mse_max") if runs[c].nunique() > 1] or ["scheme"]
    extra = [c for c in runs.columns if c not in results.SUMMARY_KEYS
             and c not in RUN_ID_COLUMNS and runs[c].nunique() > 1]
    g = runs.groupby(keys + extra, sort=True)
    table = g.agg(runs=("run_id", "count"), avg_scheduled=("avg_scheduled", "mean"),
                  avg_secure_true=("avg_secure_true", "mean"),
                  outage=("secrecy_outage_rate", "mean"), pos_rmse_m=("pos_rmse_m", "mean"),
                  anees=("anees", "mean"))
    return table.to_string(float_format=lambda x: f"{x:.3f}")


def sweep_command(args) -> int:
    """``isjc-cosim sweep STUDY.toml [--out DIR] [--workers N] [--dask ADDR] [--resume]``."""
    study = load_study(args.study)
    out = Path(args.out) if args.out else Path("out") / study.name
    if args.workers is not None and args.workers < 1:
        raise InputError(f"expected at least 1, got {args.workers}", key="--workers")
    progress = not getattr(args, "no_progress", False) and sys.stderr.isatty()
    n = len(study.replicates) * math.prod(len(v) for v in study.axes.values())
    print(f"study {study.name}: {n} runs -> {out}", file=sys.stderr)
    t0 = time.monotonic()
    failed = None
    try:
        runs, slots = run_sweep(study, out, workers=args.workers, dask_address=args.dask,
                                resume=args.resume, progress=progress)
    except RunsFailed as exc:
        failed = exc
        runs, slots = exc.tables
    from . import plots
    written = plots.study_figures(study, runs, slots, out / "figures")
    print(format_study_table(runs))
    print(f"\n{len(runs)} runs in {time.monotonic() - t0:.1f} s; wrote {out / 'runs.parquet'}, "
          f"{out / 'slots.parquet'}, {len(written)} figure files in {out / 'figures'}")
    if failed is not None:
        print(f"isjc-cosim: sweep incomplete: {failed}", file=sys.stderr)
        return 1
    return 0
