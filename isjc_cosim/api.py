"""The public Python API: fly, read, simulate and sweep without the command line.

Everything a notebook or a test suite needs is exported from :mod:`isjc_cosim`
(``isjc_cosim.__all__``); the rest of the package is private and may change.  The
functions here are thin: each calls the same code as the matching ``isjc-cosim``
sub-command, so a script and the CLI give identical results for the same seed.
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from . import arguments as A
from .scenario import MAX_SEED, Scenario, check_scenario_arg, load_scenario

__all__ = ["Result", "SweepResult", "fly", "read_truth", "simulate", "sweep"]


@dataclass
class Result:
    """One co-simulation: the ``slots`` table (one row per slot), its ``summary`` and
    the scenario it ran (column and key meanings: ``docs/usage.md``)."""

    slots: pd.DataFrame
    summary: dict
    scenario: Scenario

    def plot(self, out_dir: str | os.PathLike) -> list[Path]:
        """Draw the run's figures (scene and per-slot tracking/secrecy) into ``out_dir``
        as PNG and SVG; return the files written."""
        from .plots import run_figures
        return run_figures(self.scenario, self.slots, Path(out_dir))


@dataclass
class SweepResult:
    """A study's ``runs`` table (one row per run) and its ``slots`` table."""

    runs: pd.DataFrame
    slots: pd.DataFrame


def _scenario(scenario: Scenario | str | os.PathLike | None) -> Scenario:
    if isinstance(scenario, Scenario):
        return scenario
    return load_scenario(scenario)


def fly(plan: str | os.PathLike, *, scenario: Scenario | str | os.PathLike | None = None,
        out: str | os.PathLike | None = None, duration_s: float | None = None,
        seed: int | None = None):
    """Fly ``plan`` (a library plan name or a ``.waypoints`` path) in JSBSim and return the
    E-UAV truth as a :class:`~isjc_cosim.mavlink.TruthTrack`, read back from the MAVLink
    telemetry it recorded, exactly as the slot loop reads any source.

    ``scenario`` gives the origin, aircraft, wind and turbulence (default: the paper's);
    ``out`` keeps the ``.tlog`` (otherwise it is written to a temporary folder);
    ``duration_s`` defaults to the scenario's N slots.
    """
    from .engine.flights import flight_duration, record_flight
    from .engine.sources import read_own_flight
    from .flight.fly import check_duration
    A.check_path(plan, "plan")
    check_scenario_arg(scenario)
    A.check_path(out, "out", optional=True)
    if duration_s is not None:
        check_duration(duration_s, key="duration_s")
    A.check_int(seed, "seed", lo=0, hi=MAX_SEED, optional=True)
    sc = _scenario(scenario)
    over: dict[str, Any] = {"eve.flightplan": str(plan)}
    if seed is not None:
        over["seed"] = seed
    sc = sc.replace(**over)
    dur = flight_duration(sc, sc.system.n_slots) if duration_s is None else float(duration_s)
    if out is not None:
        from .engine.staging import check_tlog_target
        check_tlog_target(out, option="out")     # never replaces a file we did not write
        record_flight(sc, out, duration_s=dur)
        return read_own_flight(out, sc)
    with tempfile.TemporaryDirectory(prefix="isjc-fly-") as tmp:
        tlog = Path(tmp) / "telemetry.tlog"
        record_flight(sc, tlog, duration_s=dur)
        return read_own_flight(tlog, sc)


def read_truth(source: str | os.PathLike, *,
               scenario: Scenario | str | os.PathLike | None = None, **options):
    """The E-UAV truth from a ``.tlog`` or a pymavlink connection string, in the
    scenario's ENU frame, read exactly as ``isjc-cosim run --eve-source`` reads it.

    ``anchor``, ``alt``, ``window`` and ``strict`` default to the scenario's ``eve.*``
    keys; without an anchor, a first fix more than 10 km from the scenario origin is
    refused (a :class:`~isjc_cosim.errors.SourceError` naming the distance), as the
    CLI refuses it.  The other options are those of
    :func:`isjc_cosim.mavlink.read_truth` (``eve_sysid``, ``max_gap_s``, ``timeout_s``,
    ``duration_s``, ``origin_from_first_fix``, ``refuse_far_m=None`` to only warn,
    ...); ``docs/api.md`` lists them.
    """
    from .engine.sources import read_source
    from .mavlink import read_truth as _read
    A.check_path(source, "source")
    check_scenario_arg(scenario)
    A.check_options(options, _read, "options")
    return read_source(str(source), _scenario(scenario), via="api", **options)


#: an unplaced truth whose first position lies farther from the scenario origin [m]
#: is refused by :func:`simulate`, as the CLI refuses such a source
def _check_placed(sc: Scenario, truth) -> None:
    from .engine.sources import FAR_HINT, MAX_UNANCHORED_M
    from .errors import SourceError
    d = float(np.hypot(*np.asarray(truth.pos[0], dtype=float)[:2]))
    if d > MAX_UNANCHORED_M:
        raise SourceError(f"the truth's first position is {d / 1e3:,.0f} km from the scenario "
                          f"origin (more than {MAX_UNANCHORED_M / 1e3:g} km): read it with "
                          f"read_truth(source, scenario=...) and {FAR_HINT['api']}",
                          source=getattr(truth, "source", None) or None)


def simulate(scenario: Scenario | str | os.PathLike | None, truth, *,
             n_slots: int | None = None, tracker=None, allocator=None,
             flightplan: str = "", progress: bool = False) -> Result:
    """Run the slot loop of paper Fig. 2 on a truth track and return a :class:`Result`.

    ``truth`` is a :class:`~isjc_cosim.mavlink.TruthTrack` (from :func:`fly` or
    :func:`read_truth`), or a ``.tlog`` path or connection string, read with the
    scenario's ``eve.*`` keys as ``isjc-cosim run --eve-source`` reads it (a live source
    is read for ``n_slots``).  A truth more than 10 km from the scenario origin is
    refused, as by the CLI.  ``tracker`` and ``allocator`` replace the built-in ones by
    any object implementing :class:`~isjc_cosim.isjc.interfaces.Tracker` /
    :class:`~isjc_cosim.isjc.interfaces.Allocator`; they are scored against the same
    truth and produce the same columns.
    """
    from .cosim import simulate as _simulate
    from .scenario import MAX_SLOTS
    check_scenario_arg(scenario)
    if truth is None or not isinstance(truth, (str, os.PathLike)):
        A.check_implements(truth if truth is not None else object(), "truth",
                           ("at",), "a truth track (TruthTrack, or a .tlog path)")
    A.check_int(n_slots, "n_slots", lo=2, hi=MAX_SLOTS, optional=True)
    A.check_implements(tracker, "tracker", ("initialise", "predict", "update"),
                       "the Tracker protocol")
    A.check_implements(allocator, "allocator", ("allocate",), "the Allocator protocol")
    A.check_str(flightplan, "flightplan")
    A.check_bool(progress, "progress")
    sc = _scenario(scenario)
    if isinstance(truth, (str, os.PathLike)):
        live = None if n_slots is None else (n_slots - 1) * sc.system.slot_s
        truth = read_truth(truth, scenario=sc, duration_s=live)
    _check_placed(sc, truth)
    kw: dict[str, Any] = {}
    if tracker is not None:
        kw["tracker"] = tracker
    if allocator is not None:
        kw["allocator"] = allocator
    slots, summary = _simulate(sc, truth, n_slots=n_slots, flightplan=flightplan,
                               progress=progress, **kw)
    return Result(slots=slots, summary=summary, scenario=sc)


def sweep(study, out: str | os.PathLike, *, workers: int | None = None,
          dask: str | None = None, resume: bool = False) -> SweepResult:
    """Run a study (a :class:`~isjc_cosim.study.Study`, a study TOML path or a library
    study name) into the folder ``out``, as ``isjc-cosim sweep`` does."""
    from .resources import resolve_study
    from .engine.sweep import run_sweep
    from .study import Study, load_study
    if not isinstance(study, Study):
        A.check_path(study, "study")
    A.check_path(out, "out")
    A.check_int(workers, "workers", lo=1, hi=A.MAX_WORKERS, optional=True)
    A.check_str(dask, "dask", optional=True)
    A.check_bool(resume, "resume")
    if not isinstance(study, Study):
        study = load_study(resolve_study(study))
    runs, slots = run_sweep(study, out, workers=workers, dask_address=dask, resume=resume)
    return SweepResult(runs=runs, slots=slots)
