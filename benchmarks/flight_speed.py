"""Real-time factor of flying a plan in lockstep (must be >= 100x; the quad >= 50x).

Flies ``paper_intercept`` (the default of ``isjc-cosim run``) for the paper's 92 slots
with the Aerosonde, still air and with moderate turbulence, and prints
simulated seconds / wall seconds.  The wall time counts everything ``fly()`` does:
JSBSim at 100 Hz, the Python inner loops, mission sequencing and L1 guidance at 20 Hz,
the 20 s run-in before t = 0, and the TruthState read-out at 10 Hz.  A reference run
in the same process (bare JSBSim stepping, no guidance) shows what the Python side costs.

    python3 benchmarks/flight_speed.py [--plan NAME] [--aircraft NAME] [--repeat N]

``--aircraft quad --plan hover_dash``: the multirotor (5 s hover run-in; its reference is
bare JSBSim stepping the quad, whose FCS still runs its rate loops and motors).
"""

from __future__ import annotations

import argparse
import time

from isjc_cosim.flight.aircraft import resolve_aircraft
from isjc_cosim.flight.fdm import FlightDynamics
from isjc_cosim.flight.fly import COPTER_RUN_IN_S, RUN_IN_S, Flight
from isjc_cosim.scenario import Scenario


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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plan", default="paper_intercept")
    ap.add_argument("--aircraft", default=None)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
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
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
