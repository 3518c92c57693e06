"""``isjc-cosim sweep``: parse the study and the options, run it through the engine's
sweep (:func:`isjc_cosim.engine.sweep.run_sweep`), print the table."""

from __future__ import annotations

import contextlib
import math
import sys
import time
from pathlib import Path

import pandas as pd

from .. import results
from ..errors import InputError
from ..study import RUN_ID_COLUMNS, load_study
from ..engine import staging
from ..arguments import MAX_WORKERS, check_int
from ..engine.executors import DASK_WORKER_WAIT_S
from ..engine.store import Store
from ..engine.sweep import RunsFailed, record_session, run_sweep


def format_study_table(runs: pd.DataFrame) -> str:
    """Average scheduled / securely served users per scheme and MSE_max (mean over seeds)."""
    if runs.empty:
        return "(no runs)"
    keys = [c for c in ("flightplan", "scheme", "mse_max") if runs[c].nunique() > 1] or ["scheme"]
    extra = [c for c in runs.columns if c not in results.SUMMARY_KEYS
             and c not in RUN_ID_COLUMNS and c != results.ORACLE_KEY
             and runs[c].nunique() > 1]
    g = runs.groupby(keys + extra, sort=True)
    table = g.agg(runs=("run_id", "count"), avg_scheduled=("avg_scheduled", "mean"),
                  avg_secure_true=("avg_secure_true", "mean"),
                  outage=("secrecy_outage_rate", "mean"), pos_rmse_m=("pos_rmse_m", "mean"),
                  anees=("anees", "mean"))
    return table.to_string(float_format=lambda x: f"{x:.3f}")


@contextlib.contextmanager
def _sigint_stops():
    """SIGINT raises KeyboardInterrupt during the sweep even where the process was
    started with it ignored (a job put in the background by a script: there ``kill
    -INT PID`` would otherwise be lost, and the sweep would run on to its end); the
    pool stops at once, and the runs in flight are left for ``--resume``."""
    import signal
    try:
        old = signal.signal(signal.SIGINT, signal.default_int_handler)
    except (ValueError, OSError):       # not the main thread: the caller's to handle
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


def _session_recorder(out: Path, args, t0: float):
    """The ``on_end`` of :func:`~isjc_cosim.engine.sweep.run_sweep`: this session's timing
    in ``timing.json``.  A session a signal stopped is recorded too (runs stored until
    then, its wall time), so that a resumed study's page gives the whole wall time;
    there it is best effort: the signal's exit status stays what it is."""
    import signal

    def on_end(stored: int, interrupt: BaseException | None) -> None:
        wall_s = time.monotonic() - t0
        if interrupt is None:
            record_session(out, wall_s, args, stored)
            return
        name = signal.Signals(getattr(interrupt, "signum", int(signal.SIGINT))).name
        try:
            record_session(out, wall_s, args, stored, interrupted=name)
        except (OSError, InputError) as err:
            print("isjc-cosim: warning: the interrupted session's timing was not recorded: "
                  f"{err}", file=sys.stderr)
    return on_end


def sweep_command(args) -> int:
    """``isjc-cosim sweep STUDY.toml [--out DIR] [--workers N] [--dask ADDR] [--resume]``."""
    study = load_study(args.study)
    if args.out is not None:
        staging.check_target(args.out)      # "" is refused, not taken as the default
    out = Path(args.out) if args.out is not None else Path("out") / study.name
    check_int(args.workers, "--workers", lo=1, hi=MAX_WORKERS, optional=True)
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
        with _sigint_stops():
            runs, slots = run_sweep(study, out, workers=args.workers, dask_address=args.dask,
                                    resume=args.resume, progress=progress,
                                    dask_wait_s=wait_s or DASK_WORKER_WAIT_S,
                                    given=str(args.study),
                                    on_end=_session_recorder(out, args, t0))
    except RunsFailed as exc:
        failed = exc
        runs, slots = exc.tables
    from .. import plots         # matplotlib only when a figure is drawn
    written = plots.study_figures(study, runs, slots, out / "figures")
    print(format_study_table(runs))
    print(f"\n{len(runs)} runs in {time.monotonic() - t0:.1f} s; wrote {out / 'runs.parquet'}, "
          f"{out / 'slots.parquet'}, {len(written)} figure files in {out / 'figures'}")
    if failed is not None:
        print(f"isjc-cosim: sweep incomplete: {failed}", file=sys.stderr)
        return 1
    return 0
