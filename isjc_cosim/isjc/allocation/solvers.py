"""Solver adapters of the fast path: conic data in, a :class:`SolveOutcome` out.

Clarabel (default) and SCS get the :class:`~.conic.ConicData` of :mod:`.conic` as they
take it.  Clarabel runs may stop early on a termination callback (an iterate that looks
infeasible) and accept "infeasible" only when a caller's ``certify(z)`` proves it, and
take their time and iteration limits from a :class:`~.deadline.Deadline`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .conic import ConicData


@dataclass
class SolveOutcome:
    """One conic solve.

    ``verdict``: "feasible" (solved; ``x`` is the solution), "infeasible", "inaccurate"
    (SCS: a solution of doubtful accuracy), "unknown" (anything else; ``x`` may be the
    last iterate) or "deadline" (cut by the deadline, undecided).  ``status`` is the
    solver's own (or "DualCertificate" when a certificate proved infeasibility early).
    """

    x: np.ndarray | None
    status: str
    verdict: str
    iterations: int


class FeasibilityStop:
    """Clarabel callback of the feasibility form: stop two iterations after the dual cost
    turns positive (q = 0: the dual iterate is heading for a Farkas ray; never seen on
    feasible sets).  Measured: at the first positive iteration the certificate fails on
    strongly infeasible synthetic sets, two iterations later it holds on those and on the
    recorded ones, and a third can already end in Clarabel's NumericalError."""

    def __init__(self, lag: int = 2):
        self.lag, self.first = lag, None

    def __call__(self, info) -> bool:
        if self.first is None and info.iterations >= 6 and info.cost_dual > 0.0:
            self.first = info.iterations
        return self.first is not None and info.iterations >= self.first + self.lag


def _early_stop(info) -> bool:
    """Clarabel termination callback: stop once the iterate looks clearly infeasible
    (both cost estimates say t < 0 and the dual residual is small against them); the
    verdict is then only accepted with a certificate (:func:`.conic.margin_dual_bound`)."""
    return (info.iterations >= 4 and info.cost_primal > 0.0 and info.cost_dual > 0.0
            and info.res_dual < 0.5 * info.cost_dual)


#: Clarabel's thread count, pinned: its default (0) takes as many threads as the process may
#: use cores, and faer's parallel factorisation sums in an order that depends on the thread
#: count -- a robust K = 10 solve moved by 2e-5 between one core and two -- so a seeded run
#: would depend on the machine (a laptop, a container's CPU limit, a Dask worker).  One
#: thread: a sweep runs one worker per core, where more threads per solve only oversubscribe
#: the cores (a two-worker study 1.27x faster on two cores), and a lone run is no slower
#: (0.79x per robust iteration on two cores, docs/calibration.md, "Speed levers").
SOLVER_THREADS = 1

#: Clarabel settings of the fast path (overridden key by key by ``settings=``): duality gap
#: and feasibility 1e-6 instead of 1e-8, no iterative refinement of the KKT solves --
#: measured together 25-30 % less slot time, the same scheduled sets and numpy residuals
#: <= 1e-7 on the recorded slots (the model is tightened by MODEL_MARGIN = 1e-5, so the
#: looser stop cannot push a verified beamformer past VERIFY_TOL, and every beamformer is
#: verified in numpy anyway).  Clarabel's default linear algebra ("auto") factors the
#: nominal screen's models with qdldl and the robust ones with faer (its verbose header
#: names the one it took); qdldl on the robust models is 2x slower.
#:
#: ``max_threads`` is :data:`SOLVER_THREADS`.
CLARABEL_SETTINGS = {"tol_gap_abs": 1e-6, "tol_gap_rel": 1e-6, "tol_feas": 1e-6,
                     "iterative_refinement_enable": False, "max_threads": SOLVER_THREADS}

#: iteration cap of the pure-feasibility solve of the "auto" pipeline; measured 8-18
#: iterations on feasible recorded sets, so a solve still running at the cap is handed to
#: the margin form (which decides with a certificate) instead of waiting for Clarabel's
#: own infeasibility detection
FEASIBILITY_MAX_ITER = 20


def is_solver_panic(exc: BaseException) -> bool:
    """True for a Rust panic surfacing from Clarabel (``pyo3_runtime.PanicException``).

    PyO3 derives it from ``BaseException`` (not ``Exception``), so ``except Exception``
    misses it; seen as "SVD error" inside Clarabel on hard infeasible slots.
    """
    return type(exc).__name__ == "PanicException"


def run_clarabel(cd: ConicData, settings: dict | None, certify=None, stop=_early_stop,
                  resolve: bool = True, deadline=None) -> SolveOutcome:
    """Solve with Clarabel.  ``certify(z) -> bool`` enables an early infeasibility stop:
    when the callback ``stop(info)`` fires and ``certify`` proves infeasibility the verdict
    is "infeasible" (status ``DualCertificate``); otherwise the problem is solved again to
    the end (``resolve``) or returned as "unknown".

    ``deadline`` (:class:`~.deadline.Deadline`): the solve gets the time and iterations
    left and is charged for those it used; a solve it cuts has the verdict "deadline"."""
    import clarabel

    from .deadline import NOMINAL_ITER_WEIGHT

    weight = 1.0 if cd.n_lam else NOMINAL_ITER_WEIGHT
    conf = {**CLARABEL_SETTINGS, **(settings or {})}
    own_max = int(conf.get("max_iter", 200))
    if deadline is not None:
        if deadline.expired():
            return SolveOutcome(None, "Deadline", "deadline", 0)
        lim = deadline.clarabel_limits(weight)
        if "max_iter" in lim:
            conf["max_iter"] = min(own_max, lim["max_iter"])
        if "time_limit" in lim:
            conf["time_limit"] = min(float(conf.get("time_limit", math.inf)), lim["time_limit"])
    halt = None if deadline is None else (lambda: deadline.abandoned)
    out = _run_clarabel_conf(cd, conf, certify, stop, resolve, limited=deadline is not None,
                             halt=halt)
    if deadline is not None:
        deadline.charge(out.iterations, weight)
        if out.status in ("MaxTime", "Deadline") or (out.status == "MaxIterations"
                                                     and conf["max_iter"] < own_max):
            deadline.hit = True
            return SolveOutcome(None, "Deadline", "deadline", out.iterations)
    return out


def _run_clarabel_conf(cd: ConicData, conf: dict, certify, stop, resolve: bool,
                       limited: bool = False, halt=None) -> SolveOutcome:
    """:func:`run_clarabel` on merged settings; ``limited``: the re-solve after an
    unproven early stop gets only the time and iterations the first run left;
    ``halt() -> bool`` is polled every iteration and stops the solve (status "Deadline")."""
    import clarabel

    st = clarabel.DefaultSettings()
    st.verbose = False
    for k, v in conf.items():
        setattr(st, k, v)
    cones = [clarabel.NonnegativeConeT(cd.n_lin)] + [clarabel.PSDTriangleConeT(n)
                                                       for n in cd.psd_dims]
    P = sp.csc_matrix((cd.A.shape[1], cd.A.shape[1]))
    extra = 0
    halted = []

    def callback(info) -> bool:
        if halt is not None and halt():
            halted.append(True)
            return True
        return certify is not None and stop(info)

    try:
        solver = clarabel.DefaultSolver(P, cd.q, cd.A, cd.b, cones, st)
        if certify is not None or halt is not None:
            solver.set_termination_callback(callback)
        sol = solver.solve()
        if halted:
            return SolveOutcome(None, "Deadline", "deadline", sol.iterations)
        if str(sol.status) == "CallbackTerminated":
            if certify(np.asarray(sol.z)):
                return SolveOutcome(None, "DualCertificate", "infeasible", sol.iterations)
            if not resolve:
                return SolveOutcome(None, "CallbackTerminated", "unknown", sol.iterations)
            extra = sol.iterations                # not proven: solve to the end
            if limited:                           # within what is left of a deadline
                st.time_limit = max(st.time_limit - sol.solve_time, 1e-3)
                st.max_iter = max(st.max_iter - extra, 0)
            solver = clarabel.DefaultSolver(P, cd.q, cd.A, cd.b, cones, st)
            if halt is not None:
                solver.set_termination_callback(callback)
            sol = solver.solve()
            if halted:
                return SolveOutcome(None, "Deadline", "deadline", extra + sol.iterations)
    except BaseException as exc:  # noqa: B036 -- a Rust panic derives from BaseException
        if is_solver_panic(exc):
            return SolveOutcome(None, f"solver_panic: {exc}", "unknown", extra)
        raise
    status = str(sol.status)
    iters = sol.iterations + extra
    if status in ("Solved", "AlmostSolved"):
        return SolveOutcome(np.asarray(sol.x), status, "feasible", iters)
    if status in ("PrimalInfeasible", "AlmostPrimalInfeasible"):
        return SolveOutcome(None, status, "infeasible", iters)
    return SolveOutcome(np.asarray(sol.x), status, "unknown", iters)


def run_scs(cd: ConicData, settings: dict | None) -> SolveOutcome:
    """Solve with SCS; "inaccurate" when SCS reports an inaccurate solution."""
    import scs

    kw = dict(verbose=False, eps_abs=1e-6, eps_rel=1e-6, max_iters=50000, scale=0.01)
    kw.update(settings or {})
    data = {"A": cd.A, "b": cd.b, "c": cd.q}
    cone = {"l": cd.n_lin, "s": list(cd.psd_dims)}
    sol = scs.SCS(data, cone, **kw).solve()
    status = sol["info"]["status"]
    if status == "solved":
        return SolveOutcome(np.asarray(sol["x"]), status, "feasible", sol["info"]["iter"])
    if status.startswith("solved"):       # inaccurate: usable only when the margin is clear
        return SolveOutcome(np.asarray(sol["x"]), status, "inaccurate", sol["info"]["iter"])
    if status.startswith("infeasible"):
        return SolveOutcome(None, status, "infeasible", sol["info"]["iter"])
    return SolveOutcome(np.asarray(sol["x"]), status, "unknown", sol["info"]["iter"])
