"""The quad's rate loops and mixer in JSBSim's FCS against the same loops in Python.

Flies each multirotor plan of the library for the paper's 92 slots twice with the quad:
the body-rate PI loops, the X mixer and its saturation in ``quad.xml``'s flight control
system (the default), and in :class:`isjc_cosim.flight.copter.PythonRateLoop` writing the
four rotor thrusts each FDM step.  Prints the wall time of each, their ratio (the
reference is the Python loop, in the same process), the real-time factor, and the largest
position difference between the two flights (the check that they are the same loops).

    python3 benchmarks/copter_fcs.py [--repeat N]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from isjc_cosim.flight.aircraft import LIBRARY_AIRCRAFT
from isjc_cosim.flight.fly import Flight

PLANS = tuple(p for p, a in LIBRARY_AIRCRAFT.items() if a == "quad")


def fly(plan: str, rate_loop: str, duration_s: float = 92.0):
    f = Flight(plan, aircraft="quad", duration_s=duration_s, rate_loop=rate_loop)
    t0 = time.perf_counter()
    pos = np.array([s.pos_enu for s in f.states()])
    return time.perf_counter() - t0, pos


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    print(f"92 s flights with the quad, best of {args.repeat}")
    for plan in PLANS:
        best = {}
        for rl in ("python", "fcs"):
            runs = [fly(plan, rl) for _ in range(args.repeat)]
            best[rl] = min(runs, key=lambda r: r[0])
        (w_py, p_py), (w_x, p_x) = best["python"], best["fcs"]
        print(f"  {plan:14s} FCS {w_x:5.2f} s ({92 / w_x:4.0f}x real time), Python {w_py:5.2f} s "
              f"({92 / w_py:4.0f}x): FCS/Python wall {w_x / w_py:.2f}; max |position difference| "
              f"{np.max(np.abs(p_x - p_py)):.3g} m")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
