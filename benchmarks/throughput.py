"""Study throughput on this machine: a fixed 12-run study against a frozen reference tree.

The study: ``s_turns`` and ``paper_intercept`` x MSE_max {8, 14, 20} x both schemes, 92
slots, one seed (two flights, shared by the runs of a plan), ``run_sweep(workers=2)``
into a fresh folder, flights included.  For it, and for a single flight and a fresh
interpreter, the benchmark prints one line

    runs_per_hour=... alloc_python_share=... solves_per_slot=... flight_x_realtime=... import_s=...

- ``runs_per_hour``: 12 runs / the study's wall time, x 3600;
- ``alloc_python_share``: 1 - (time inside Clarabel: building its solver object and its
  ``solve``) / (allocation time, the slots' ``solve_s`` summed), over every run of the study;
  the rest is Python and numpy around it (verification, witnesses, model building, HiGHS);
- ``solves_per_slot``: Clarabel solves / slots, over the study;
- ``flight_x_realtime``: the 92-slot ``paper_intercept`` flight as a run flies it
  (JSBSim, autopilot, guidance and the MAVLink tlog; ``flights.record_flight``), its
  92 s over the wall time, best of two (the 20 s run-in is not counted as flight time);
- ``import_s``: ``import isjc_cosim.app.run`` in a fresh interpreter (what ``isjc-cosim
  run`` imports before its first slot), best of three.

The same figures are measured for the *frozen reference*: the tree at
:data:`REFERENCE_COMMIT` (before the throughput work), extracted from this repository's
git history with ``git archive`` and run in a subprocess with the same interpreter, in
the same invocation, one after the other (reference first).  The last line gives each
figure of this tree over the reference's, so that a loaded, shared machine still
compares like with like.  ``uptime``'s load averages are printed before and after.

    python3 -m benchmarks.throughput [--no-reference] [--workers 2] [--reference COMMIT]
                                     [--threads N]

About 2-3 minutes on an idle 2-core machine.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

#: the tree before the throughput work: the frozen reference
REFERENCE_COMMIT = "100acf2ed3638ddeef9b3ad7392cca20eea0a07d"

STUDY_TOML = """\
[study]
name = "throughput"
description = "benchmarks/throughput.py: 2 plans x 3 MSE_max x 2 schemes"
seed = 2022
seeds = 1

[base]
"system.n_slots" = 92

[grid]
"eve.flightplan" = ["s_turns", "paper_intercept"]
"allocation.mse_max" = [8, 14, 20]
"allocation.scheme" = ["isjc", "separate"]
"""

FIGURES = ("runs_per_hour", "alloc_python_share", "solves_per_slot", "flight_x_realtime",
           "import_s")
_TIMING_DIR_ENV = "ISJC_THROUGHPUT_TIMING_DIR"
_clarabel = {"s": 0.0, "solves": 0}


def _install_clarabel_timer() -> None:
    """Wrap ``clarabel.DefaultSolver`` (looked up at call time by the solver adapters)
    so that its construction and ``solve`` are timed and its solves counted."""
    import clarabel
    if getattr(clarabel.DefaultSolver, "_throughput_timed", False):
        return
    inner = clarabel.DefaultSolver

    class Timed:
        _throughput_timed = True

        def __init__(self, *args):
            t0 = time.perf_counter()
            self._s = inner(*args)
            _clarabel["s"] += time.perf_counter() - t0

        def solve(self):
            t0 = time.perf_counter()
            try:
                return self._s.solve()
            finally:
                _clarabel["s"] += time.perf_counter() - t0
                _clarabel["solves"] += 1

        def __getattr__(self, name):
            return getattr(self._s, name)

    clarabel.DefaultSolver = Timed


def engine_module(name: str):
    """``isjc_cosim.<layer>.<name>`` of the tree on ``sys.path``: the engine layer, or
    app/ on trees from before it (the frozen reference).  Chosen by the folder, not by
    trying the import: an editable install of another tree would lend its engine."""
    import importlib

    import isjc_cosim
    layer = "engine" if (Path(isjc_cosim.__file__).parent / "engine").is_dir() else "app"
    return importlib.import_module(f"isjc_cosim.{layer}.{name}")


def timed_run(spec):
    """The sweep's run function with Clarabel's share recorded (one JSON file per run)."""
    import numpy as np

    flights = engine_module("flights")
    _install_clarabel_timer()
    _clarabel.update(s=0.0, solves=0)
    slots, summary = flights.run_spec(spec)
    rec = {"alloc_s": float(np.nansum(slots["solve_s"].to_numpy(float))),
           "clarabel_s": _clarabel["s"], "solves": _clarabel["solves"], "slots": len(slots)}
    Path(os.environ[_TIMING_DIR_ENV], f"{spec.run_id}.json").write_text(json.dumps(rec))
    return slots, summary


def _import_s(code: Path | None) -> float:
    env = dict(os.environ)
    if code is not None:
        env["PYTHONPATH"] = str(code)
    prog = ("import time; t = time.perf_counter(); import isjc_cosim.app.run; "
            "print(time.perf_counter() - t)")
    return min(float(subprocess.run([sys.executable, "-c", prog], env=env, check=True,
                                    capture_output=True, text=True).stdout) for _ in range(3))


def measure(workers: int, threads: int | None = None) -> dict:
    """This interpreter's tree (first on ``sys.path``): the five figures; ``threads`` sets
    ``allocation.solver_threads`` in the study's base."""
    import isjc_cosim
    from isjc_cosim.scenario import Scenario
    from isjc_cosim.study import load_study

    flights, run_sweep = engine_module("flights"), engine_module("sweep").run_sweep
    out = {"code": str(Path(isjc_cosim.__file__).parent)}
    with tempfile.TemporaryDirectory(prefix="isjc-throughput-") as tmp:
        tmp = Path(tmp)
        sc = Scenario()
        dur = flights.flight_duration(sc, sc.system.n_slots)
        walls = []
        for i in range(2):
            t0 = time.perf_counter()
            flights.record_flight(sc, tmp / f"flight{i}.tlog", duration_s=dur)
            walls.append(time.perf_counter() - t0)
        out["flight_x_realtime"] = dur / min(walls)

        toml = STUDY_TOML
        if threads is not None:
            toml = toml.replace('"system.n_slots" = 92\n', '"system.n_slots" = 92\n'
                                f'"allocation.solver_threads" = {int(threads)}\n')
        (tmp / "study.toml").write_text(toml)
        timing = tmp / "timing"
        timing.mkdir()
        os.environ[_TIMING_DIR_ENV] = str(timing)
        study = load_study(tmp / "study.toml")
        t0 = time.perf_counter()
        runs, _ = run_sweep(study, tmp / "study", run_fn=timed_run, workers=workers)
        wall = time.perf_counter() - t0
        recs = [json.loads(p.read_text()) for p in timing.glob("*.json")]
        if len(recs) != len(runs) or len(runs) != 12:
            raise RuntimeError(f"expected 12 timed runs, got {len(recs)} of {len(runs)}")
        alloc = sum(r["alloc_s"] for r in recs)
        out.update(runs_per_hour=len(runs) / wall * 3600.0, study_wall_s=wall,
                   alloc_python_share=1.0 - sum(r["clarabel_s"] for r in recs) / alloc,
                   alloc_s=alloc, solves_per_slot=sum(r["solves"] for r in recs)
                   / sum(r["slots"] for r in recs))
    out["import_s"] = _import_s(None)
    return out


def _line(fig: dict) -> str:
    return (f"runs_per_hour={fig['runs_per_hour']:.0f} "
            f"alloc_python_share={fig['alloc_python_share']:.3f} "
            f"solves_per_slot={fig['solves_per_slot']:.3f} "
            f"flight_x_realtime={fig['flight_x_realtime']:.0f} import_s={fig['import_s']:.2f}")


def _measure_in_subprocess(code: Path, workers: int, threads: int | None = None) -> dict:
    env = dict(os.environ, PYTHONPATH=str(code))
    extra = [] if threads is None else ["--threads", str(threads)]
    res = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--measure",
                          "--workers", str(workers), *extra], env=env, capture_output=True,
                         text=True, cwd=str(code))
    if res.returncode != 0:
        raise RuntimeError(f"reference measurement failed:\n{res.stderr[-3000:]}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def _extract(commit: str, into: Path, paths=("isjc_cosim",)) -> Path:
    """The package of ``commit`` (and any other top-level ``paths`` it reads, such as the
    library folders) from this repository's history, under ``into``."""
    repo = Path(__file__).resolve().parents[1]
    arch = into / "ref.tar"
    with open(arch, "wb") as f:
        subprocess.run(["git", "-C", str(repo), "archive", "--format=tar", commit, *paths],
                       stdout=f, check=True, stderr=subprocess.PIPE)
    with tarfile.open(arch) as t:
        if hasattr(tarfile, "data_filter"):      # Python >= 3.11.4
            t.extractall(into, filter="data")
        else:
            t.extractall(into)
    return into


def _uptime() -> str:
    try:
        return " ".join(Path("/proc/loadavg").read_text().split()[:3])
    except OSError:
        return "unknown"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2, help="sweep workers (default 2)")
    ap.add_argument("--reference", default=REFERENCE_COMMIT,
                    help="commit of the frozen reference tree (default: the tree before the "
                         "throughput work)")
    ap.add_argument("--no-reference", action="store_true", help="measure this tree only")
    ap.add_argument("--threads", type=int, default=None,
                    help="allocation.solver_threads of this tree's study (default: the "
                         "scenario's default; the reference always runs its own)")
    ap.add_argument("--measure", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.measure:
        print(json.dumps(measure(args.workers, args.threads)))
        return 0
    t0 = time.perf_counter()
    print(f"# load averages (1, 5, 15 min) before: {_uptime()}; {os.cpu_count()} CPUs")
    ref = None
    if not args.no_reference:
        with tempfile.TemporaryDirectory(prefix="isjc-throughput-ref-") as tmp:
            try:
                code = _extract(args.reference, Path(tmp))
            except (OSError, subprocess.CalledProcessError) as exc:
                print(f"# reference {args.reference[:12]} unavailable ({exc}); this tree only")
            else:
                ref = _measure_in_subprocess(code, args.workers)
                print(f"# reference {args.reference[:12]}: study {ref['study_wall_s']:.1f} s, "
                      f"allocation {ref['alloc_s']:.1f} s")
                print("reference: " + _line(ref))
    cur = _measure_in_subprocess(Path(__file__).resolve().parents[1], args.workers,
                                 args.threads)
    print(f"# this tree ({cur['code']}): study {cur['study_wall_s']:.1f} s, allocation "
          f"{cur['alloc_s']:.1f} s")
    print(f"# load averages after: {_uptime()}; benchmark wall {time.perf_counter() - t0:.0f} s")
    if ref is not None:
        print("ratio (this / reference): " + " ".join(
            f"{k}={cur[k] / ref[k]:.2f}" for k in FIGURES))
    print(_line(cur))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
