"""Which stage of the fast pipeline decides the sets of a run, and how often the witness finds
beamformers (the figures of docs/calibration.md, "Fast allocation: choices" and "Speed levers").

    python3 -m benchmarks.witness [--tlog PATH]

Runs the slot loop (default scenario, lockstep, its built-in allocator) on the shipped
``paper_intercept`` recording with every call of ``fast.solve_feasibility_fast`` counted
by its deciding stage, verdict and time.  Then, on the slots that scheduled users, the
zero-forcing witness on the scheduled set: with the conservative C3 rows only
(``CUT_ROUNDS = 0``) and with the cutting-plane rounds, per AN direction alpha.
"""

from __future__ import annotations

import argparse
import collections
import time

from isjc_cosim.isjc.allocation import fast, witness
from isjc_cosim.resources import RECORDED_DIR


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tlog", default=str(RECORDED_DIR / "paper_intercept.tlog"))
    args = ap.parse_args(argv)
    from isjc_cosim import cosim
    from isjc_cosim.isjc.allocation.allocator import SlotAllocator
    from isjc_cosim.mavlink import read_truth
    from isjc_cosim.scenario import Scenario

    sc = Scenario()
    track = read_truth(args.tlog, sc.geometry.frame())
    inner = SlotAllocator.from_scenario(sc)
    captured = []

    class Capture:
        def allocate(self, problem, rng):
            a = inner.allocate(problem, rng)
            captured.append((problem, a))
            return a

    stages = collections.defaultdict(lambda: [0, 0.0])
    plain = fast.solve_feasibility_fast

    def counted(problem, users, **kw):
        t0 = time.perf_counter()
        r = plain(problem, users, **kw)
        key = (r.info.get("stage", "-"), "feasible" if r.feasible else "infeasible")
        stages[key][0] += 1
        stages[key][1] += time.perf_counter() - t0
        return r
    fast.solve_feasibility_fast = counted
    try:
        t0 = time.perf_counter()
        slots, _ = cosim.simulate(sc, track, flightplan="paper_intercept", allocator=Capture())
        wall = time.perf_counter() - t0
    finally:
        fast.solve_feasibility_fast = plain
    print(f"# {len(slots)} slots in {wall:.1f} s; feasibility calls by deciding stage:")
    for (stage, verdict), (n, t) in sorted(stages.items(), key=lambda kv: -kv[1][1]):
        print(f"  {stage:15s} {verdict:10s} {n:4d} calls {t:7.2f} s")

    sched = [(p, a.scheduled) for p, a in captured if a.scheduled]
    rounds = witness.CUT_ROUNDS
    for label, cut_rounds in (("conservative C3 rows only", 0), ("with cutting planes", rounds)):
        witness.CUT_ROUNDS = cut_rounds
        found, alphas, t = 0, collections.Counter(), time.perf_counter()
        for p, users in sched:
            w = witness.zf_witness(p, users)
            if w is not None:
                found += 1
                alphas[w.info["alpha"]] += 1
        per = (time.perf_counter() - t) / max(len(sched), 1)
        print(f"# zero-forcing witness, {label}: {found} of {len(sched)} scheduled slots "
              f"({', '.join(f'alpha {a:g}: {n}' for a, n in sorted(alphas.items()))}), "
              f"{1e3 * per:.1f} ms per slot")
    witness.CUT_ROUNDS = rounds
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
