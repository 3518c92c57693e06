"""Studies: a grid of co-simulation runs from a TOML file, run in parallel, resumably.

A study file (see the library studies ``isjc_cosim/data/studies/*.toml`` and ``docs/usage.md``)::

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

Store (``DIR``): the result marker ``.isjc-result.json`` and ``study.json`` (the resolved
definition; a resume must match it), both written before anything else,
``runs/<run_id>.parquet`` (one file per finished run, written atomically: the run's
slot rows, with its summary and parameters in the Parquet metadata), and the combined
``runs.parquet`` / ``slots.parquet`` rebuilt atomically from them.  A sweep killed at
any moment loses only the runs in flight; ``--resume`` skips the stored ones and first
deletes the temporary files a kill left (:meth:`Store.stale_files`).
"""

from __future__ import annotations

import contextlib
import hashlib
import itertools
import json
import math
import os
import sys
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import pandas as pd

from . import outputs, results
from .errors import InputError
from .resources import resolve_study
from .scenario import (MAX_SEED, Scenario, check_key, load_scenario, read_toml, scenario_from_dict,
                       short_repr)

_STUDY_KEYS = ("name", "description", "scenario", "seed", "seeds", "slots", "figures")
_TABLES = ("study", "base", "grid")
_FIGURES = ("fig4", "maneuvers")
#: most values of one grid axis, and most runs of a study (axes x replicates): a grid
#: beyond this is a typo (a range with a tiny step), refused before it is expanded
MAX_AXIS_VALUES = 10_000
MAX_RUNS = 100_000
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
    if not isinstance(name, str) or not name or any(c in name for c in "/\\"):
        raise InputError("expected a non-empty name without slashes", source=source, key="study.name")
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
        _set_dotted(base, k, check_key(k, v, source=source, key=f"base.{k}"))
    try:
        base = scenario_from_dict(base, source=f"{source} [base]").to_dict()
    except InputError:
        raise

    grid = data.get("grid", {})
    if not isinstance(grid, dict):
        raise InputError("expected a table", source=source, key="grid")
    axes: dict[str, list] = {}
    n_runs = len(replicates)
    for k, v in _flatten_grid(grid).items():
        _check_key(base, k, source, "grid")
        values = _axis_values(v, source, f"grid.{k}")
        n_runs *= len(values)
        if n_runs > MAX_RUNS:
            raise InputError(f"the grid so far has {n_runs} runs (with the replicates), more "
                             f"than {MAX_RUNS}", source=source, key=f"grid.{k}")
        for i, val in enumerate(values):   # each value against its field's bounds and unit
            check_key(k, val, source=source, key=f"grid.{k}[{i}]")
        for val in values:           # and each against the cross-checks of the scenario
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


# --------------------------------------------------------------------------- executors

RunFn = Callable[[RunSpec], "tuple[pd.DataFrame, dict]"]


#: How long a Dask sweep waits for a worker: at the start, for the first one to join,
#: and later, when every worker has left [s] (``--dask-wait``).
DASK_WORKER_WAIT_S = 60.0
_DASK_POLL_S = 1.0
#: Loggers of the Dask stack silenced during a Dask sweep: a lost scheduler is reported
#: in one line (:class:`ClusterLost`), not as their pages of asyncio tracebacks.
_DASK_LOGGERS = ("distributed", "asyncio", "tornado")


class ClusterLost(RuntimeError):
    """The Dask scheduler went away, or every worker left for longer than the wait."""


def execute(specs: list[RunSpec], run_fn: RunFn, *, workers: int | None = None,
            dask_address: str | None = None,
            on_result: Callable[[RunSpec, pd.DataFrame, dict], None],
            on_error: Callable[[RunSpec, BaseException], None] | None = None,
            dask_client=None, dask_wait_s: float = DASK_WORKER_WAIT_S) -> None:
    """Run ``run_fn`` on every spec; call ``on_result`` in this process as each finishes.

    ``workers == 1`` (or one spec) runs in this process; otherwise a local
    :class:`~concurrent.futures.ProcessPoolExecutor` with ``workers`` processes
    (default: the CPU count), or a Dask cluster when ``dask_address`` (or a client
    from :func:`connect_dask`) is given.  Results always travel back to this process,
    which alone writes the store.  A run that raises is passed to ``on_error`` (the
    others go on); without ``on_error`` the exception propagates.  A lost Dask
    scheduler, or a cluster without workers for ``dask_wait_s``, raises
    :class:`ClusterLost`.
    """
    if not specs:
        return

    def failed(spec, exc):
        if on_error is None or isinstance(exc, (KeyboardInterrupt, SystemExit)):
            raise exc
        on_error(spec, exc)

    if dask_client is not None or dask_address is not None:
        client = dask_client or connect_dask(dask_address, dask_wait_s)
        try:
            _execute_dask(specs, run_fn, client, on_result, failed, dask_wait_s)
        finally:
            if dask_client is None:
                close_dask(client)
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


def connect_dask(address: str, wait_s: float = DASK_WORKER_WAIT_S):
    """A client of the Dask scheduler at ``address`` with at least one worker.

    InputError (one line) if the scheduler cannot be reached within 10 s or no worker
    joins it within ``wait_s`` seconds."""
    try:
        from dask.distributed import Client
    except ImportError:
        raise InputError("--dask needs the optional extra: python3 -m pip install "
                         "'isjc-cosim[dask]'", key="--dask") from None
    with _quiet_dask():
        try:
            client = Client(address, timeout=10)
        except (OSError, TimeoutError, ValueError) as exc:
            raise InputError(f"cannot reach the Dask scheduler at {address} "
                             f"({' '.join(str(exc).split())})", key="--dask") from None
        try:
            client.wait_for_workers(1, timeout=wait_s)
        except (OSError, TimeoutError):
            close_dask(client)
            raise InputError(f"no Dask worker joined the scheduler at {address} within "
                             f"{wait_s:g} s (start one with: dask worker {address}; "
                             "--dask-wait sets the wait)", key="--dask") from None
    return client


def close_dask(client) -> None:
    with _quiet_dask():
        try:
            client.close(timeout=5)
        except Exception:   # a client of a lost scheduler may fail to close; nothing to keep
            pass


class _quiet_dask:
    """Silence the Dask stack's loggers (see :data:`_DASK_LOGGERS`) inside the block."""

    def __enter__(self):
        import logging
        names = set(_DASK_LOGGERS) | {n for n in logging.root.manager.loggerDict
                                      if n.split(".")[0] in _DASK_LOGGERS}
        self._levels = []
        for name in sorted(names):     # children carry levels of their own (dask config)
            log = logging.getLogger(name)
            self._levels.append((log, log.level))
            log.setLevel(logging.CRITICAL + 1)
        return self

    def __exit__(self, *exc):
        for log, level in self._levels:
            log.setLevel(level)
        return False


def _execute_dask(specs, run_fn, client, on_result, failed, wait_s: float) -> None:
    from dask.distributed import wait as dask_wait

    address = client.scheduler.address if client.scheduler is not None else "?"

    def lost(why: str) -> ClusterLost:
        return ClusterLost(f"lost the Dask scheduler at {address} ({why})")

    with _quiet_dask():
        futures = {client.submit(run_fn, s, key=f"isjc-run-{s.run_id}", pure=False): s
                   for s in specs}
        pending = set(futures)
        no_workers_since = None
        while pending:
            try:
                done, pending = dask_wait(pending, timeout=_DASK_POLL_S,
                                          return_when="FIRST_COMPLETED")
            except TimeoutError:
                done = set()
            except Exception as exc:  # cancelled futures, closed client: the scheduler is gone
                raise lost(" ".join(str(exc).split())[:120]) from None
            for fut in done:
                spec = futures[fut]
                try:
                    slots, summary = fut.result()
                except Exception as exc:
                    if fut.status != "error":      # not the run's own exception
                        raise lost(type(exc).__name__) from None
                    failed(spec, exc)
                    continue
                on_result(spec, slots, summary)
            if done or not pending:
                no_workers_since = None
                continue
            if client.status != "running":
                raise lost(f"client {client.status}")
            try:
                n_workers = len(client.scheduler_info().get("workers", {}))
            except Exception as exc:
                raise lost(type(exc).__name__) from None
            if n_workers:
                no_workers_since = None
            elif no_workers_since is None:
                no_workers_since = time.monotonic()
            elif time.monotonic() - no_workers_since > wait_s:
                raise ClusterLost(f"every Dask worker of the scheduler at {address} left, and "
                                  f"none joined within {wait_s:g} s")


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

    def check(self, study: Study | None = None, *, resume: bool = False) -> str:
        """Refuse, before any work, an ``--out`` that cannot hold a study (see
        :mod:`isjc_cosim.outputs`): empty, the working folder or above, a file, a
        non-empty folder that is neither a study folder nor a sweep's leftovers, and
        (given ``study``) a folder of another study, or of this one without ``resume``.
        Returns ``"new"`` or ``"study"``; writes nothing."""
        state = self._state()
        if state == "study" and study is not None:
            try:
                old = json.loads((self.root / "study.json").read_text(encoding="utf-8"))
            except (OSError, UnicodeError, json.JSONDecodeError):
                old = None
            if old != json.loads(_canonical(study.definition())):
                raise InputError("holds the results of a different study definition; "
                                 "choose another --out", source=str(self.root))
            if not resume and any(self.runs_dir.glob("*.parquet")):
                raise InputError("already holds results of this study; pass --resume to "
                                 "continue it, or choose another --out", source=str(self.root))
        return state

    def _state(self) -> str:
        """``"new"`` (nothing there, or only what a killed start left) or ``"study"``."""
        root = outputs.check_target(self.root)
        if not root.exists():
            return "new"
        if not root.is_dir():
            raise InputError("exists and is not a folder; choose another --out",
                             source=str(self.root), key="--out")
        mark = outputs.read_marker(root)
        if mark is not None and mark["kind"] != "study":
            raise InputError(f"holds a result of '{mark.get('command')}', not a study; a "
                             "sweep never replaces it -- choose another --out",
                             source=str(self.root), key="--out")
        if (root / "study.json").exists():
            return "study"
        if self._only_leftovers():
            return "new"
        raise InputError("exists and is not a study folder; choose another --out",
                         source=str(self.root), key="--out")

    def _subdirs(self) -> tuple[Path, ...]:
        return (self.runs_dir, self.flights_dir, self.figures_dir)

    def _only_leftovers(self) -> bool:
        """True if the folder holds nothing but what a sweep killed before writing
        ``study.json`` leaves: the marker, temporary files, empty store folders."""
        ours = {p.name for p in self._subdirs()}
        for e in self.root.iterdir():
            if e.name == outputs.MARKER or (e.is_file() and outputs.TEMP_FILE.match(e.name)):
                continue
            if e.name in ours and e.is_dir() and not e.is_symlink() and all(
                    f.is_file() and outputs.TEMP_FILE.match(f.name) for f in e.iterdir()):
                continue
            return False
        return True

    def stale_files(self) -> list[Path]:
        """Temporary files a killed sweep left (``.NAME.XXXXXXXX.tmp|part``)."""
        out = []
        for d in (self.root, *self._subdirs()):
            if d.is_dir():
                out += [p for p in d.iterdir() if p.is_file() and outputs.TEMP_FILE.match(p.name)]
        return sorted(out)

    def open(self, study: Study, *, resume: bool) -> None:
        """Create the folder, or check that it holds this study (``--resume``).

        Order on creation: the marker, then ``study.json``, then ``runs/`` and
        ``flights/``, so a kill at any point leaves a folder a resume accepts.  Stale
        temporary files of a killed sweep are removed; the folder is locked against a
        second sweep into it while this one runs."""
        meta = self.root / "study.json"
        state = self.check(study, resume=resume)
        self.root.mkdir(parents=True, exist_ok=True)
        self._lock()
        for stale in self.stale_files():
            stale.unlink(missing_ok=True)
        if outputs.read_marker(self.root) is None:
            outputs.write_marker(self.root, outputs.manifest("study", "sweep", study=study.name))
        if state == "new":
            results.write_json(meta, json.loads(_canonical(study.definition())))
        self.runs_dir.mkdir(exist_ok=True)
        self.flights_dir.mkdir(exist_ok=True)

    def _lock(self) -> None:
        import fcntl
        fd = os.open(self.root, os.O_RDONLY)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            raise InputError("is in use by another sweep; wait for it to finish",
                             source=str(self.root), key="--out") from None
        self._lock_fd = fd

    def close(self) -> None:
        """Release the folder's lock."""
        fd, self._lock_fd = getattr(self, "_lock_fd", None), None
        if fd is not None:
            os.close(fd)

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
              rebuild_every_s: float = 30.0,
              dask_wait_s: float = DASK_WORKER_WAIT_S) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Run a study into ``out`` and return (runs, slots) tables.

    ``run_fn`` defaults to :func:`isjc_cosim.cosim.run_spec`; tests inject their own.
    The output is checked and the Dask cluster (if any) reached before the folder is
    created, so a refused target or an unreachable scheduler leaves nothing behind.
    """
    if run_fn is None:
        from .cosim import run_spec as run_fn  # noqa: N813
    store = Store(out)
    store.check()
    with _quiet_dask() if dask_address is not None else contextlib.nullcontext():
        # the client's event loop logs reconnection attempts from its own thread
        client = connect_dask(dask_address, dask_wait_s) if dask_address is not None else None
        try:
            store.open(study, resume=resume)
            return _sweep_into(store, study, run_fn, workers=workers, client=client,
                               resume=resume, progress=progress,
                               rebuild_every_s=rebuild_every_s, dask_wait_s=dask_wait_s)
        finally:
            store.close()
            if client is not None:
                close_dask(client)


def _sweep_into(store: Store, study: Study, run_fn: RunFn, *, workers, client, resume,
                progress, rebuild_every_s, dask_wait_s) -> tuple[pd.DataFrame, pd.DataFrame]:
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

    lost = None
    try:
        execute(todo, run_fn, workers=workers, dask_client=client, on_result=on_result,
                on_error=on_error, dask_wait_s=dask_wait_s)
    except ClusterLost as exc:
        lost = exc
    finally:
        if bar is not None:
            bar.close()
    tables = store.rebuild(specs)
    if lost is not None:
        stored = {str(r) for r in tables[0]["run_id"]} if len(tables[0]) else set()
        missing = [s.run_id for s in specs if s.run_id not in stored]
        raise RunsFailed(f"{lost}; {len(stored)} of {len(specs)} runs are stored in "
                         f"{store.root}, --resume runs the other {len(missing)}", missing, tables)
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
    if args.out is not None:
        outputs.check_target(args.out)      # "" is refused, not taken as the default
    out = Path(args.out) if args.out is not None else Path("out") / study.name
    if args.workers is not None and args.workers < 1:
        raise InputError(f"expected at least 1, got {args.workers}", key="--workers")
    wait_s = getattr(args, "dask_wait", None)
    if wait_s is not None and not (0 < wait_s <= 86400):
        raise InputError(f"expected seconds in (0, 86400], got {wait_s}", key="--dask-wait")
    Store(out).check(study, resume=args.resume)   # before any work or output
    progress = not getattr(args, "no_progress", False) and sys.stderr.isatty()
    n = len(study.replicates) * math.prod(len(v) for v in study.axes.values())
    print(f"study {study.name}: {n} runs -> {out}", file=sys.stderr)
    t0 = time.monotonic()
    failed = None
    try:
        runs, slots = run_sweep(study, out, workers=args.workers, dask_address=args.dask,
                                resume=args.resume, progress=progress,
                                dask_wait_s=getattr(args, "dask_wait", None)
                                or DASK_WORKER_WAIT_S)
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
