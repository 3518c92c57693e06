"""Real-time allocation benchmark (issue 7): fast path vs the straightforward cvxpy model.

Builds slot problems with ``tests/allocation_cases.make_slot_problems`` (default scenario,
fixed seed), then

1. times one slot's whole ISJC allocation (scheduling search, recovery and numpy
   verification included) with ``scheduling.schedule(method="fast")``, linear and
   bisection search;
2. picks feasibility problems at the feasibility boundary of each slot (the set the
   search ends on and the next larger one) and solves each with the reference model
   (``reference.solve_feasibility_reference``, full 16-dim Hermitian cvxpy) and the fast
   path, comparing verdicts and times in this process;
3. measures the levers (real vs complex span model, objective forms, precheck);
4. checks every fast SDR solution in numpy (``fast.sdr_residuals``, full-space C3).

Ends with one line ``median_slot_s=... p95_slot_s=... speedup=... agreement=...
max_residual=...``.  Run: ``python3 benchmarks/allocator.py [--slots 24] [--ref 20]``.
Takes several minutes (the reference needs ~20-60 s per solve on 2 cores).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from allocation_cases import make_slot_problems  # noqa: E402

from isjc_cosim.isjc.allocation import fast  # noqa: E402
from isjc_cosim.isjc.allocation.scheduling import correlation_order, schedule  # noqa: E402


def pct(x, q):
    return float(np.percentile(np.asarray(x, float), q)) if len(x) else float("nan")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--slots", type=int, default=24, help="slot problems (K=10)")
    ap.add_argument("--ref", type=int, default=20, help="feasibility problems for the reference")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--users", type=int, default=None, help="K (default: the scenario's 10)")
    ap.add_argument("--solver", default="clarabel", choices=("clarabel", "scs"))
    args = ap.parse_args(argv)

    probs = make_slot_problems(args.slots, args.seed, n_users=args.users)
    K = probs[0].n_users
    print(f"# {len(probs)} slot problems, make_slot_problems(seed={args.seed}), K={K}, "
          f"Nt={probs[0].n_tx}, solver={args.solver}")

    # ---- 1. whole-slot allocation, linear vs bisection search
    slot_t = {"linear": [], "bisect": []}
    n_solves = {"linear": [], "bisect": []}
    sched = {}
    resid_bf = []
    print("\n slot  tau   n_lin t_lin[s] n_bis t_bis[s] scheduled status  rank1")
    for i, p in enumerate(probs):
        row = []
        for search in ("linear", "bisect"):
            t0 = time.perf_counter()
            a = schedule(p, solver=args.solver, method="fast", search=search,
                         rng=np.random.default_rng(i))
            dt = time.perf_counter() - t0
            slot_t[search].append(dt)
            n_solves[search].append(a.n_solves)
            row.append((a, dt))
        a_lin, a_bis = row[0][0], row[1][0]
        sched[i] = a_bis
        if a_bis.info.get("max_residual") is not None:
            resid_bf.append(a_bis.info["max_residual"])
        same = "" if a_lin.scheduled == a_bis.scheduled else " MISMATCH"
        tau = fast.c4_sensing_fraction(p)
        print(f" {i:4d} {tau:5.2f} {a_lin.n_solves:5d} {row[0][1]:8.3f} {a_bis.n_solves:5d} "
              f"{row[1][1]:8.3f} {len(a_bis.scheduled):9d} {a_bis.status:7s} {a_bis.rank_one}{same}")

    # ---- 2. boundary feasibility problems
    cases = []
    for i, p in enumerate(probs):
        order = [int(k) for k in correlation_order(p)]
        j = K - len(sched[i].scheduled) if sched[i].scheduled else K
        for jj in (j, j - 1):
            if 0 <= jj < K:
                cases.append((i, tuple(sorted(order[jj:]))))
    cases = cases[: args.ref]
    from isjc_cosim.isjc.allocation.reference import solve_feasibility_reference

    print("\n slot |S|  ref  fast  t_ref[s] t_fast[s] t_cplx[s] ratio  margin     resid_fast")
    t_ref, t_fast, t_cplx, agree, resid = [], [], [], [], []
    for i, users in cases:
        p = probs[i]
        t0 = time.perf_counter()
        rr = solve_feasibility_reference(p, users, solver=args.solver)
        t1 = time.perf_counter()
        rf = fast.solve_feasibility_fast(p, users, solver=args.solver)
        t2 = time.perf_counter()
        rc = fast.solve_feasibility_fast(p, users, solver=args.solver, field="complex")
        t3 = time.perf_counter()
        t_ref.append(t1 - t0)
        t_fast.append(t2 - t1)
        t_cplx.append(t3 - t2)
        agree.append(rr.feasible == rf.feasible and not rr.solver_failed)
        res = fast.sdr_residuals(p, users, rf.W_users, rf.W_e)["max"] if rf.feasible else np.nan
        if rf.feasible:
            resid.append(res)
        print(f" {i:4d} {len(users):3d} {'F' if rr.feasible else '-':>4} {'F' if rf.feasible else '-':>5}"
              f" {t1 - t0:9.2f} {t2 - t1:9.3f} {t3 - t2:9.3f} {(t1 - t0) / (t2 - t1):6.0f}"
              f" {rf.info.get('margin', np.nan):+.2e} {res:+.2e}"
              f"{'' if rc.feasible == rf.feasible else ' REAL/COMPLEX MISMATCH'}"
              f"{'' if agree[-1] else ' DISAGREE ' + rr.status}")

    # ---- 3. levers on the same boundary problems (fast path only)
    print("\n lever                                  median_s  mean_iter  verdicts_as_default")
    base = [fast.solve_feasibility_fast(probs[i], u, solver=args.solver) for i, u in cases]
    variants = {
        "default (real span, margin, precheck)": {},
        "complex span (2r real embedding)": {"field": "complex"},
        "objective=power": {"objective": "power"},
        "objective=none": {"objective": "none"},
        "no precheck": {"precheck": False},
    }
    for name, kw in variants.items():
        ts, its, same = [], [], 0
        for (i, u), b in zip(cases, base):
            t0 = time.perf_counter()
            r = fast.solve_feasibility_fast(probs[i], u, solver=args.solver, **kw)
            ts.append(time.perf_counter() - t0)
            its.append(r.info.get("iterations", 0) or 0)
            same += int(r.feasible == b.feasible)
        print(f" {name:38s} {np.median(ts):8.3f} {np.mean(its):10.1f} {same:4d}/{len(cases)}")
    pre = sum(1 for p in probs for j in range(K)
              if fast.quick_infeasible(p, tuple(correlation_order(p)[j:])) is not None)
    print(f" precheck rules out {pre} of {len(probs) * K} candidate sets without an SDP")
    print(f"\n solves per slot: linear mean {np.mean(n_solves['linear']):.2f}, "
          f"bisect mean {np.mean(n_solves['bisect']):.2f}")
    print(f" slot time: linear median {np.median(slot_t['linear']):.3f} s p95 "
          f"{pct(slot_t['linear'], 95):.3f} s; bisect median {np.median(slot_t['bisect']):.3f} s "
          f"p95 {pct(slot_t['bisect'], 95):.3f} s")
    print(f" span model per solve: real median {np.median(t_fast):.3f} s, complex median "
          f"{np.median(t_cplx):.3f} s; reference median {np.median(t_ref):.2f} s")
    print(f" recovered-beamformer max residual (verify.py) over slots: "
          f"{max(resid_bf) if resid_bf else float('nan'):.1e}")

    best = "bisect" if np.median(slot_t["bisect"]) <= np.median(slot_t["linear"]) else "linear"
    speedup = float(np.sum(t_ref) / np.sum(t_fast))
    max_res = max([r for r in resid if np.isfinite(r)] + resid_bf + [-np.inf])
    print(f"median_slot_s={np.median(slot_t[best]):.2f} p95_slot_s={pct(slot_t[best], 95):.2f} "
          f"speedup={speedup:.1f} agreement={np.mean(agree):.2f} max_residual={max_res:.0e}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
