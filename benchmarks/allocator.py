"""Real-time allocation benchmark: the fast path vs the straightforward cvxpy model.

Builds its slot problems from a RECORDED trajectory: the co-simulation slot loop
(``isjc_cosim.cosim.simulate``, default scenario, fixed seed, lockstep, its default
allocator with warm start and deadline budget) runs on the shipped ``paper_intercept``
recording (read with ``isjc_cosim.mavlink.read_truth``) and every SlotProblem it hands to the
allocator is captured (``simulate(allocator=)``: a wrapper around the built-in
``SlotAllocator``).  That run is the whole-run real-time check (wall time vs the
trajectory's duration, and its ``deadline_misses``).  The slots that need an SDP or get a
witness (``--slots`` of them, spread over the run) are the benchmark's problems.  Only when the
tlog cannot be read or yields too few such slots does it fall back, with a printed note,
to ``isjc_cosim.synthetic.slot_problems.make_slot_problems`` (fixed seed).  Then

1. times one slot's whole ISJC allocation (scheduling search, recovery and numpy
   verification included), A/B in this process, slot by slot: the production path
   (``SlotAllocator``: linear search warm-started at the previous slot's count, no screen
   on the warm start's first set, lockstep deadline budget), the previous production
   path (plain linear search from all users), the warm start with the screen kept,
   and (``--full``) bisection and the margin form alone with the older Clarabel settings;
   each with its conic solves and deterministic work units
   (:mod:`isjc_cosim.isjc.allocation.deadline`);
2. picks feasibility problems at the feasibility boundary of each slot (the set the
   search ends on and the next larger one) and solves a FIXED SAMPLE of them (the first
   ``--ref``, default 2: one slot's feasible boundary set and its infeasible next larger
   set) with the reference model (``reference.solve_feasibility_reference(objective=
   "margin")``, the full 16-dim Hermitian cvxpy model, max-margin form) and the fast
   path, comparing verdicts, optimal margins and times in this process; ``--full`` runs
   the reference on 20 of them (about 30-50 minutes: 64-234 s per reference solve);
3. measures the solver levers (real vs complex span model, objective forms, precheck)
   on ``--lever-cases`` boundary problems (fast path only);
4. checks every fast SDR solution in numpy (``verify.sdr_residuals``, full-space C3), and
   every witness's beamformers (``verify.verify_allocation``).

Ends with one line ``median_slot_s=... p95_slot_s=... speedup=... agreement=...
max_residual=...``.  Run from the repository root: ``python3 -m benchmarks.allocator
[--full] [--slots 24] [--ref N] [--synthetic]``; the default mode takes a few minutes on
an idle 2-core machine.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from isjc_cosim.isjc.allocation import fast
from isjc_cosim.isjc.allocation.allocator import SlotAllocator
from isjc_cosim.isjc.allocation.deadline import Deadline
from isjc_cosim.isjc.allocation.reduction import c4_sensing_fraction
from isjc_cosim.isjc.allocation.scheduling import correlation_order, schedule
from isjc_cosim.isjc.allocation.verify import sdr_residuals
from isjc_cosim.resources import RECORDED_DIR
from isjc_cosim.synthetic.slot_problems import make_slot_problems


class CapturingAllocator:
    """The scenario's built-in allocator, recording (problem, allocation, seconds)."""

    def __init__(self, inner: SlotAllocator):
        self.inner, self.captured = inner, []

    def allocate(self, problem, rng):
        t0 = time.perf_counter()
        a = self.inner.allocate(problem, rng)
        self.captured.append((problem, a, time.perf_counter() - t0))
        return a


def recorded_problems(tlog: str, n: int, seed: int | None):
    """Run the slot loop on ``tlog`` and capture its SlotProblems (module docstring).

    Returns (problems, hints, allocator): ``n`` problems that need an SDP or a witness,
    evenly spread over the run, for each the previous slot's scheduled count (the warm-start hint),
    and the run's allocator settings.
    """
    from isjc_cosim import cosim
    from isjc_cosim.mavlink import read_truth
    from isjc_cosim.scenario import Scenario

    sc = Scenario() if seed is None else Scenario().replace(seed=seed)
    track = read_truth(tlog, sc.geometry.frame())
    cap = CapturingAllocator(SlotAllocator.from_scenario(sc))
    t0 = time.perf_counter()
    slots, summary = cosim.simulate(sc, track, flightplan=Path(tlog).stem, allocator=cap)
    wall = time.perf_counter() - t0
    captured = cap.captured
    dur = len(slots) * sc.system.slot_s
    ts = [dt for _, _, dt in captured]
    print(f"# whole run: {len(slots)} slots of {Path(tlog).name} (seed {sc.seed}) in {wall:.1f} s "
          f"wall = {dur / wall:.2f} x real time ({dur:.0f} s); in-loop allocation median "
          f"{np.median(ts):.3f} s p95 {pct(ts, 95):.3f} s; scheduled per slot "
          f"{np.mean([a.n_scheduled for _, a, _ in captured]):.2f}; deadline_misses "
          f"{summary['deadline_misses']} (lockstep budget {cap.inner.new_deadline().work:.1f} "
          f"work units = {cap.inner.deadline_s:.2f} s / {cap.inner.lockstep_iter_s:g} s)")
    prev = [None] + [a.n_scheduled for _, a, _ in captured[:-1]]
    # the slots where the allocator had work: a conic solve or a verified witness
    idx = [i for i, (_, a, _) in enumerate(captured) if a.n_solves > 0 or a.n_scheduled > 0]
    if len(idx) > n:
        idx = [idx[int(round(j))] for j in np.linspace(0, len(idx) - 1, n)]
    return [captured[i][0] for i in idx], [prev[i] for i in idx], cap.inner


#: the fast path's Clarabel settings before the nominal screen and the feasibility form
PREVIOUS_SETTINGS = {"tol_gap_abs": 1e-6, "tol_gap_rel": 1e-6, "tol_feas": 1e-7,
                     "iterative_refinement_enable": True}


def pct(x, q):
    return float(np.percentile(np.asarray(x, float), q)) if len(x) else float("nan")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--slots", type=int, default=24, help="slot problems (K=10)")
    ap.add_argument("--ref", type=int, default=None,
                    help="boundary problems for the reference (default 2; --full: 20)")
    ap.add_argument("--full", action="store_true",
                    help="the reference on 20 boundary problems (30-50 minutes)")
    ap.add_argument("--lever-cases", type=int, default=8,
                    help="boundary problems for the solver levers (fast path only)")
    ap.add_argument("--seed", type=int, default=None,
                    help="scenario seed of the recorded run (default: the scenario's); "
                         "synthetic: make_slot_problems seed (default 7)")
    ap.add_argument("--users", type=int, default=None, help="K (default: the scenario's 10)")
    ap.add_argument("--solver", default="clarabel", choices=("clarabel", "scs"))
    ap.add_argument("--tlog", default=str(RECORDED_DIR / "paper_intercept.tlog"),
                    help="recorded E-UAV trajectory (MAVLink tlog)")
    ap.add_argument("--ref-scs", action="store_true",
                    help="when the reference fails with Clarabel, let it decide with SCS "
                         "(slow: minutes per K=10 solve at eps 1e-8)")
    ap.add_argument("--synthetic", action="store_true",
                    help="use make_slot_problems instead of the recorded trajectory")
    args = ap.parse_args(argv)
    if args.ref is None:
        args.ref = 20 if args.full else 2
    t_bench = time.perf_counter()

    probs, hints, prod = None, None, None
    if args.seed is None and (args.synthetic or args.users is not None):
        args.seed = 7
    if not args.synthetic and args.users is None:
        try:
            probs, hints, prod = recorded_problems(args.tlog, args.slots, args.seed)
        except Exception as exc:  # noqa: BLE001 -- any failure: fall back, said loudly
            print(f"# NOTE: recorded trajectory unavailable ({type(exc).__name__}: {exc})")
        if probs is not None and len(probs) < args.slots:
            print(f"# NOTE: only {len(probs)} slots of {args.tlog} need an SDP or a witness "
                  f"(< {args.slots})")
            probs = None
    if probs is None:
        args.seed = 7 if args.seed is None else args.seed
        print(f"# NOTE: falling back to synthetic problems make_slot_problems(seed={args.seed})")
        probs = make_slot_problems(args.slots, args.seed, n_users=args.users)
        hints = [None] * len(probs)
        src = f"make_slot_problems(seed={args.seed})"
    else:
        src = f"recorded {Path(args.tlog).name} (scenario seed "\
              f"{'default' if args.seed is None else args.seed})"
    if prod is None:
        from isjc_cosim.scenario import Scenario
        prod = SlotAllocator.from_scenario(Scenario())
    K = probs[0].n_users
    print(f"# {len(probs)} slot problems from {src}, K={K}, Nt={probs[0].n_tx}, "
          f"solver={args.solver}")

    # ---- 1. whole-slot allocation: production path vs the previous one and alternatives
    from functools import partial
    margin_only = partial(fast.solve_feasibility_fast, objective="margin", screen=False,
                          settings=PREVIOUS_SETTINGS)
    budget = prod.new_deadline()
    budget = None if budget is None else budget.work
    searches = {                       # name: (schedule kwargs, warm hint, deadline budget)
        "production": ({}, True, budget),
        "plain": ({}, False, None),
        "warm_screen": ({"screen_start": True}, True, None),
        # the same warm search with every set decided by the SDR (no zero-forcing or
        # relaxation witness): allocation.witness = "none"
        "sdr_only": ({"feasibility": partial(fast.solve_feasibility_fast, witness=False)},
                     True, None),
    }
    if args.full:                      # the older alternatives, measured before
        searches["bisect"] = ({"search": "bisect"}, False, None)
        searches["margin_only"] = ({"feasibility": margin_only}, False, None)
    slot_t = {k: [] for k in searches}
    n_solves = {k: [] for k in searches}
    work = {k: [] for k in searches}
    sched = {}
    resid_bf = []
    prod_status = []
    print("\n (production = SlotAllocator: warm start at the previous slot's count, no screen "
          "on its first set, lockstep deadline budget, witnesses on; sdr_only = the same "
          "without witnesses; plain = linear search from all users "
          "(the previous production path); n = conic solves, w = work units (robust Clarabel "
          "iterations); margin_only = the margin form alone with older settings)")
    print(" slot  tau  n_prod w_prod t_prod[s] n_pln w_pln t_pln[s] t_wscr[s] "
          + ("t_bis[s] t_mrg[s] " if args.full else "") + "scheduled status   rank1")
    for i, p in enumerate(probs):
        row = {}
        for name, (kw, warm, bud) in searches.items():
            dl = Deadline(work=bud if bud is not None else 1e12)   # 1e12: counts, never cuts
            t0 = time.perf_counter()
            a = schedule(p, solver=args.solver, method="fast", rng=np.random.default_rng(i),
                         start_size=hints[i] if warm and hints[i] else None, deadline=dl, **kw)
            dt = time.perf_counter() - t0
            slot_t[name].append(dt)
            n_solves[name].append(a.n_solves)
            work[name].append(dl.used)
            row[name] = (a, dt)
        a_prod = row["production"][0]
        a_pl = row["plain"][0]
        prod_status.append(a_prod.status)
        sched[i] = a_pl
        if a_prod.info.get("max_residual") is not None:
            resid_bf.append(a_prod.info["max_residual"])
        # a slot the deadline cut may hold a smaller verified set; every other path must
        # return the plain search's set
        uncut = {r[0].scheduled for r in row.values() if r[0].status != "deadline"}
        same = "" if len(uncut) <= 1 else " MISMATCH"
        if a_prod.status == "deadline":
            same += f" (cut: plain {len(a_pl.scheduled)})"
        tau = c4_sensing_fraction(p)
        print(f" {i:4d} {tau:5.2f} {a_prod.n_solves:6d} {work['production'][-1]:6.1f} "
              f"{row['production'][1]:9.3f} {a_pl.n_solves:5d} {work['plain'][-1]:5.1f} "
              f"{row['plain'][1]:8.3f} {row['warm_screen'][1]:9.3f} "
              + (f"{row['bisect'][1]:8.3f} {row['margin_only'][1]:8.3f} " if args.full else "")
              + f"{len(a_prod.scheduled):9d} {a_prod.status:8s} "
              f"{a_prod.rank_one}{same}")

    # ---- 2. boundary feasibility problems
    cases = []
    for i, p in enumerate(probs):
        order = [int(k) for k in correlation_order(p)]
        j = K - len(sched[i].scheduled) if sched[i].scheduled else K
        for jj in (j, j - 1):
            if 0 <= jj < K:
                cases.append((i, tuple(sorted(order[jj:]))))
    lever_cases = cases[: args.lever_cases]
    cases = cases[: args.ref]
    from isjc_cosim.isjc.allocation.reference import solve_feasibility_reference

    print("\n reference: the full 16-dim Hermitian cvxpy model, max-margin form; t*: its margin "
          "and the fast margin form's (same scaling)")
    print(" slot |S|  ref  fast  t_ref[s] t_fast[s] t_cplx[s] ratio  t*_ref     t*_fast    "
          "stage        resid_fast")
    t_ref, t_fast, t_cplx, agree, resid, stages = [], [], [], [], [], []
    ref_clarabel_failed = ref_failed = 0
    for i, users in cases:
        p = probs[i]
        t0 = time.perf_counter()
        rr = solve_feasibility_reference(p, users, solver=args.solver, objective="margin")
        t1 = time.perf_counter()
        ref_clarabel_failed += int(rr.solver_failed and args.solver == "clarabel")
        if rr.solver_failed and args.solver == "clarabel" and args.ref_scs:
            # the straightforward model with its other solver (SCS the
            # alternative) decides; only Clarabel's failed attempt is timed (t_ref)
            rr = solve_feasibility_reference(p, users, solver="scs", objective="margin")
            rr.status = "scs:" + str(rr.status)
        t1f = time.perf_counter()
        rf = fast.solve_feasibility_fast(p, users, solver=args.solver)
        t2 = time.perf_counter()
        rc = fast.solve_feasibility_fast(p, users, solver=args.solver, field="complex")
        t3 = time.perf_counter()
        rm = fast.solve_feasibility_fast(p, users, solver=args.solver, objective="margin",
                                         screen=False, early_stop=False)
        stages.append(rf.info.get("stage", "-"))
        t_ref.append(t1 - t0)
        t_fast.append(t2 - t1f)
        t_cplx.append(t3 - t2)
        agree.append(rr.feasible == rf.feasible and not rr.solver_failed)
        ref_failed += int(rr.solver_failed)
        if not rf.feasible:
            res = np.nan
        elif rf.W_users is not None:
            res = sdr_residuals(p, users, rf.W_users, rf.W_e)["max"]
        else:                      # a witness: its beamformers' numpy check (verify.py)
            res = rf.info["report"].max_residual
        if rf.feasible:
            resid.append(res)
        print(f" {i:4d} {len(users):3d} {'F' if rr.feasible else '-':>4} {'F' if rf.feasible else '-':>5}"
              f" {t1 - t0:9.2f} {t2 - t1f:9.3f} {t3 - t2:9.3f} {(t1 - t0) / (t2 - t1f):6.0f}"
              f" {rr.info.get('margin', np.nan):+.2e} {rm.info.get('margin', np.nan):+.2e}"
              f" {rf.info.get('stage', ''):12s} {res:+.2e}"
              f"{'' if rc.feasible == rf.feasible else ' REAL/COMPLEX MISMATCH'}"
              f"{' (reference: ' + rr.status + ')' if rr.status.startswith('scs:') else ''}"
              f"{'' if agree[-1] else ' DISAGREE ' + rr.status}")

    # ---- 3. levers on the same boundary problems (fast path only)
    print("\n lever                                  median_s  mean_iter  verdicts_as_default")
    base = [fast.solve_feasibility_fast(probs[i], u, solver=args.solver) for i, u in lever_cases]
    variants = {
        "default (screen, feasibility, margin)": {},
        "margin form only (no screen)": {"objective": "margin", "screen": False},
        "margin form, previous settings": {"objective": "margin", "screen": False,
                                           "settings": PREVIOUS_SETTINGS},
        "no nominal screen": {"screen": False},
        "complex span (2r real embedding)": {"field": "complex"},
        "objective=power": {"objective": "power"},
        "no precheck": {"precheck": False},
        "Clarabel defaults (tol 1e-8, refine)": {"settings": {
            "tol_gap_abs": 1e-8, "tol_gap_rel": 1e-8, "tol_feas": 1e-8,
            "iterative_refinement_enable": True}},
        "no early infeasibility stops": {"early_stop": False},
        # Clarabel's "auto" takes qdldl for the screen's small models, faer for the robust ones
        "clarabel qdldl on every model": {"settings": {"direct_solve_method": "qdldl"}},
        "clarabel max_threads=2 (pinned: 1)": {"settings": {"max_threads": 2}},
    }
    for name, kw in variants.items():
        ts, its, same = [], [], 0
        for (i, u), b in zip(lever_cases, base):
            t0 = time.perf_counter()
            r = fast.solve_feasibility_fast(probs[i], u, solver=args.solver, **kw)
            ts.append(time.perf_counter() - t0)
            its.append(r.info.get("iterations", 0) or 0)
            same += int(r.feasible == b.feasible)
        print(f" {name:38s} {np.median(ts):8.3f} {np.mean(its):10.1f} {same:4d}/{len(lever_cases)}")
    pre = sum(1 for p in probs for j in range(K)
              if fast.quick_infeasible(p, tuple(correlation_order(p)[j:])) is not None)
    print(f" precheck rules out {pre} of {len(probs) * K} candidate sets without an SDP")
    print("\n solves per slot: " + ", ".join(f"{k} mean {np.mean(v):.2f}"
                                              for k, v in n_solves.items()))
    print(" work units per slot: " + ", ".join(f"{k} median {np.median(v):.1f} max {np.max(v):.1f}"
                                               for k, v in work.items()))
    print(" slot time: " + "; ".join(f"{k} median {np.median(v):.3f} s p95 {pct(v, 95):.3f} s "
                                     f"(sum ratio to plain {np.sum(v) / np.sum(slot_t['plain']):.2f})"
                                     for k, v in slot_t.items()))
    print(f" production slots cut by the lockstep deadline budget ({budget} work units): "
          f"{prod_status.count('deadline')} of {len(probs)}")
    print(" deciding stage on the boundary problems: " + ", ".join(
        f"{k} {stages.count(k)}" for k in sorted(set(stages))))
    print(f" span model per solve: real median {np.median(t_fast):.3f} s, complex median "
          f"{np.median(t_cplx):.3f} s; reference median {np.median(t_ref):.2f} s")
    print(f" recovered-beamformer max residual (verify.py) over slots: "
          f"{max(resid_bf) if resid_bf else float('nan'):.1e}")

    print(f" reference: Clarabel failed on {ref_clarabel_failed} of {len(cases)}"
          f"{' (then SCS decided)' if args.ref_scs else ''}; no reference verdict on "
          f"{ref_failed} (counted as disagreement); "
          f"agreement where the reference decided: "
          f"{np.sum(agree) / max(len(cases) - ref_failed, 1):.2f}")
    best = "production"             # what the runner (cosim.simulate) calls
    speedup = float(np.sum(t_ref) / np.sum(t_fast))
    max_res = max([r for r in resid if np.isfinite(r)] + resid_bf + [-np.inf])
    print(f"median_slot_s={np.median(slot_t[best]):.2f} p95_slot_s={pct(slot_t[best], 95):.2f} "
          f"speedup={speedup:.1f} agreement={np.mean(agree):.2f} max_residual={max_res:.0e}")
    print(f"# benchmark wall time {time.perf_counter() - t_bench:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
