"""Real-time factor of flying a plan in lockstep (must be >= 100x; the quad >= 50x).

Flies ``paper_intercept`` (the default of ``isjc-cosim run``) for the paper's 92 slots
with the Aerosonde, still air and with moderate turbulence, and prints
simulated seconds / wall seconds.  The wall time counts everything ``fly()`` does:
JSBSim at 100 Hz, the Python inner loops, mission sequencing and L1 guidance at 20 Hz,
the 20 s run-in before t = 0, and the TruthState read-out at 10 Hz.  A reference run
in the same process (bare JSBSim stepping, no guidance) shows what the Python side costs.

Then the flight as a run records it (``flights.record_flight``: the flight plus the
MAVLink encoding and the tlog) against the same on the tree at ``--reference`` (default
:data:`REFERENCE_COMMIT`, the flight code before its speed-up), extracted from this
repository's history with ``git archive``.  Both are measured in subprocesses of the same
interpreter, alternately (reference, this tree, reference, ...), best of ``--repeat``
flights per subprocess, and compared in wall time and in CPU time (the process's own, which
other load on a shared machine disturbs less); the line ``ratio`` gives this tree's real-time
factor over the reference's.

    python3 -m benchmarks.flight_speed [--plan NAME] [--aircraft NAME] [--repeat N]
                                       [--rounds N] [--reference COMMIT | --no-reference]

``--aircraft quad --plan hover_dash``: the multirotor (5 s hover run-in; its reference is
bare JSBSim stepping the quad, whose FCS still runs its rate loops and motors).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

try:
    from benchmarks.throughput import _extract, _uptime, engine_module
except ImportError:          # run as a script: benchmarks/ itself is on sys.path
    from throughput import _extract, _uptime, engine_module

from isjc_cosim.flight.aircraft import resolve_aircraft
from isjc_cosim.flight.fdm import FlightDynamics
from isjc_cosim.flight.fly import COPTER_RUN_IN_S, RUN_IN_S, Flight
from isjc_cosim.scenario import Scenario

#: the flight code before its speed-up (lockstep inner loops, sequencer, read-out, encoder)
REFERENCE_COMMIT = "308376f"
#: what a flight reads of the reference tree: the package and the library folders
_REFERENCE_PATHS = ("isjc_cosim", "aircraft", "flightplans")


def bare_jsbsim_rtf(seconds: float, fdm_hz: float, aircraft: str | None = None) -> float:
    sc = Scenario()
    spec = resolve_aircraft(aircraft or sc.eve.aircraft)
    dyn = FlightDynamics(spec, sc.geometry.frame(), fdm_hz=fdm_hz)
    if spec.kind == "copter":
        dyn.initialise([0.0, 0.0, 100.0], 0.0, 0.0, 0.0)
    else:
        dyn.initialise([0.0, 0.0, 100.0], 0.0, 23.0, 0.7)
    n = int(seconds * fdm_hz)
    t0 = time.perf_counter()
    for _ in range(n):
        dyn.step()
    return seconds / (time.perf_counter() - t0)


def flight_rtf(plan: str, turbulence: str, duration_s: float,
               aircraft: str | None = None) -> tuple[float, float, int]:
    f = Flight(plan, turbulence=turbulence, seed=1, duration_s=duration_s, aircraft=aircraft)
    t0 = time.perf_counter()
    n = sum(1 for _ in f.states())
    wall = time.perf_counter() - t0
    return f.duration_s / wall, wall, n


def measure_recorded(plan: str, aircraft: str | None, repeat: int) -> dict:
    """This interpreter's tree: ``record_flight`` of ``plan`` for the 92 slots, best of
    ``repeat`` in wall and in CPU seconds."""
    import isjc_cosim
    flights = engine_module("flights")
    from isjc_cosim.scenario import with_overrides

    sc = Scenario()
    over = {"eve.flightplan": (plan, "--plan")}
    if aircraft:
        over["eve.aircraft"] = (aircraft, "--aircraft")
    sc = with_overrides(sc, over)
    dur = flights.flight_duration(sc, sc.system.n_slots)
    walls, cpus = [], []
    with tempfile.TemporaryDirectory(prefix="isjc-flight-speed-") as tmp:
        for i in range(repeat):
            w0, c0 = time.perf_counter(), time.process_time()
            flights.record_flight(sc, Path(tmp) / f"{i}.tlog", duration_s=dur)
            walls.append(time.perf_counter() - w0)
            cpus.append(time.process_time() - c0)
    return {"code": str(Path(isjc_cosim.__file__).parent), "duration_s": dur,
            "wall_s": min(walls), "cpu_s": min(cpus)}


def _measure_in_subprocess(code: Path, args) -> dict:
    env = dict(os.environ, PYTHONPATH=str(code))
    cmd = [sys.executable, str(Path(__file__).resolve()), "--measure", "--plan", args.plan,
           "--repeat", str(args.repeat)] + (["--aircraft", args.aircraft] if args.aircraft else [])
    res = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=str(code))
    if res.returncode != 0:
        raise RuntimeError(f"flight measurement in {code} failed:\n{res.stderr[-3000:]}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def compare_with_reference(args) -> None:
    """``record_flight`` on this tree against the reference tree, alternately."""
    this = Path(__file__).resolve().parents[1]
    with tempfile.TemporaryDirectory(prefix="isjc-flight-speed-ref-") as tmp:
        ref_code = None
        if not args.no_reference:
            try:
                ref_code = _extract(args.reference, Path(tmp), _REFERENCE_PATHS)
            except (OSError, subprocess.CalledProcessError) as exc:
                print(f"  reference {args.reference} unavailable ({exc}); this tree only")
        print(f"record_flight ({args.plan}, MAVLink tlog included), best of {args.repeat} per "
              f"round, {args.rounds} rounds; load averages before: {_uptime()}")
        runs = {"reference": [], "this tree": []}
        for _ in range(args.rounds):
            if ref_code is not None:
                runs["reference"].append(_measure_in_subprocess(ref_code, args))
            runs["this tree"].append(_measure_in_subprocess(this, args))
    best = {}
    for name, rs in runs.items():
        if not rs:
            continue
        dur = rs[0]["duration_s"]
        wall, cpu = min(r["wall_s"] for r in rs), min(r["cpu_s"] for r in rs)
        best[name] = (dur / wall, dur / cpu)
        label = f"{name} ({args.reference})" if name == "reference" else name
        print(f"  {label:22s} {wall:6.3f} s wall {dur / wall:6.0f}x real time, "
              f"{cpu:6.3f} s CPU {dur / cpu:6.0f}x  ({rs[0]['code']})")
    print(f"  load averages after: {_uptime()}")
    if "reference" in best:
        (rw, rc), (tw, tc) = best["reference"], best["this tree"]
        print(f"ratio (this / reference): x_realtime wall={tw / rw:.2f} cpu={tc / rc:.2f}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plan", default="paper_intercept")
    ap.add_argument("--aircraft", default=None)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--rounds", type=int, default=3,
                    help="alternating reference / this-tree subprocesses (default 3)")
    ap.add_argument("--reference", default=REFERENCE_COMMIT,
                    help="commit of the reference tree (default: the flight code before its "
                         "speed-up)")
    ap.add_argument("--no-reference", action="store_true", help="measure this tree only")
    ap.add_argument("--measure", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.measure:
        print(json.dumps(measure_recorded(args.plan, args.aircraft, args.repeat)))
        return 0
    sc = Scenario()
    dur = sc.system.n_slots * sc.system.slot_s
    run_in = COPTER_RUN_IN_S if resolve_aircraft(args.aircraft or sc.eve.aircraft).kind == "copter" else RUN_IN_S
    print(f"plan {args.plan}, aircraft {args.aircraft or sc.eve.aircraft}, {dur:g} s flight "
          f"(+{run_in:g} s run-in), FDM {sc.eve.fdm_hz:g} Hz, "
          f"telemetry {sc.eve.telemetry_hz:g} Hz, best of {args.repeat}")
    ref = max(bare_jsbsim_rtf(dur + run_in, sc.eve.fdm_hz, args.aircraft) for _ in range(args.repeat))
    print(f"  reference: bare JSBSim stepping            {ref:8.0f}x real time")
    worst = float("inf")
    for turb in ("none", "moderate"):
        runs = [flight_rtf(args.plan, turb, dur, args.aircraft) for _ in range(args.repeat)]
        rtf, wall, n = max(runs)
        worst = min(worst, rtf)
        print(f"  fly(), turbulence {turb:9s} {n} states, {wall:5.2f} s wall  {rtf:8.0f}x real time "
              f"({rtf / ref:.2f} of bare JSBSim)")
    need = 50.0 if run_in == COPTER_RUN_IN_S else 100.0     # the multirotor's target: 50x
    verdict = "meets" if worst >= need else "MISSES"
    print(f"real-time factor {worst:.0f}x: {verdict} the >= {need:.0f}x requirement")
    compare_with_reference(args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
