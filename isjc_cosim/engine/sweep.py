"""The sweep: a study's runs through the executors into its store (the ``isjc-cosim sweep``
command that calls it: :mod:`isjc_cosim.app.sweep_command`)."""

from __future__ import annotations

import contextlib
import os
import sys
import time
from pathlib import Path
from typing import Callable

import pandas as pd

from .. import results
from ..study import RunSpec, Study
from .executors import (DASK_WORKER_WAIT_S, ClusterLost, RunFn, close_dask, connect_dask, execute,
                        quiet_dask)
from . import flights
from .store import Store


def run_sweep(study: Study, out: str | Path, run_fn: RunFn | None = None, *,
              workers: int | None = None, dask_address: str | None = None,
              resume: bool = False, progress: bool = False,
              rebuild_every_s: float = 30.0,
              dask_wait_s: float = DASK_WORKER_WAIT_S,
              given: str | None = None,
              on_end: Callable[[int, BaseException | None], None] | None = None,
              ) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Run a study into ``out`` and return (runs, slots) tables (``given``: the study as
    the user named it, recorded in ``study.json`` for the results page).

    ``on_end(runs_stored, interrupt)`` is called while the folder is still locked, once
    the session has stored what it will (``interrupt``: the KeyboardInterrupt of a
    signal that stopped it, else None), so that what it writes there (the session's
    timing) cannot interleave with a sweep that takes the folder next.

    ``run_fn`` defaults to :func:`isjc_cosim.engine.flights.run_spec`; tests inject their own.
    The output is checked and the Dask cluster (if any) reached before the folder is
    created, so a refused target or an unreachable scheduler leaves nothing behind.
    """
    if run_fn is None:
        run_fn = flights.run_spec     # looked up now: tests replace it
    store = Store(out)
    store.check()
    with quiet_dask() if dask_address is not None else contextlib.nullcontext():
        # the client's event loop logs reconnection attempts from its own thread
        client = connect_dask(dask_address, dask_wait_s) if dask_address is not None else None
        try:
            store.open(study, resume=resume, given=given)
            try:
                tables = _sweep_into(store, study, run_fn, workers=workers, client=client,
                                     resume=resume, progress=progress,
                                     rebuild_every_s=rebuild_every_s, dask_wait_s=dask_wait_s)
            except RunsFailed as exc:
                if on_end is not None and exc.tables is not None:
                    on_end(len(exc.tables[0]), None)
                raise
            except KeyboardInterrupt as exc:
                if on_end is not None and getattr(exc, "runs_stored", None) is not None:
                    on_end(exc.runs_stored, exc)
                raise
            if on_end is not None:
                on_end(len(tables[0]), None)
            return tables
        finally:
            store.close()
            if client is not None:
                close_dask(client)


def _sweep_into(store: Store, study: Study, run_fn: RunFn, *, workers, client, resume,
                progress, rebuild_every_s, dask_wait_s) -> tuple[pd.DataFrame, pd.DataFrame]:
    specs = study.runs(cache_dir=str(store.flights_dir.resolve()))
    done = store.finished(specs) if resume else set()
    todo = [s for s in specs if s.run_id not in done]

    bar = None
    if progress and todo:
        from tqdm import tqdm
        bar = tqdm(total=len(specs), initial=len(specs) - len(todo), unit="run",
                   desc=study.name, file=sys.stderr, dynamic_ncols=True)
    last = [time.monotonic()]

    saved = [0]

    def on_result(spec: RunSpec, slots: pd.DataFrame, summary: dict) -> None:
        store.save(spec, slots, summary)
        saved[0] += 1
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
    except KeyboardInterrupt as exc:      # a signal: the session's timing counts these
        exc.runs_stored = len(done) + saved[0]
        raise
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


def record_session(out: Path, wall_s: float, args, n_runs: int,
                    interrupted: str | None = None) -> None:
    """Append this sweep session's wall time to ``out/timing.json`` (the results page
    reports it; a resumed study has several sessions, a session a signal stopped
    among them: ``interrupted`` names the signal)."""
    import json
    path = out / "timing.json"
    try:
        old = json.loads(path.read_text(encoding="utf-8")) if path.is_file() else {}
    except (OSError, UnicodeError, ValueError):
        old = {}
    sessions = list(old.get("sessions") or [])
    from .. import provenance
    # the software and the arithmetic that made this session's runs: a page regenerated
    # elsewhere names these, not the versions that drew it
    # workers as given (None: one per CPU, the page's command repeats what was typed) and
    # the CPUs the pool had, so that a count beside the cores is seen for what it was
    sessions.append({"wall_s": round(float(wall_s), 1), "workers": args.workers,
                     "cpus": os.cpu_count(),
                     "dask": args.dask, "runs_stored": int(n_runs),
                     "software": provenance.software(), "machine": provenance.machine()})
    if interrupted is not None:
        sessions[-1]["interrupted"] = interrupted
    results.write_json(path, {"sessions": sessions})
