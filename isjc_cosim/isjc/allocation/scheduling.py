"""Channel-correlation user scheduling and the per-slot allocation (paper Sec. 4.2).

Users are ordered by rho_k = |h_be_hat^H h_k| / (||h_be_hat|| ||h_k||) with the
*predicted* E-UAV channel, highest first (highest leakage risk).  All users are
selected first; while (17) is infeasible the user with the highest correlation still
selected is de-selected.  When no non-empty set is feasible the I-UAV sends AN only by
maximum ratio transmission, w_e = sqrt(p_max) h_be_hat / ||h_be_hat||.

A feasible SDR solution is turned into beamformers (:mod:`recovery`) and checked in
numpy (:mod:`verify`); one that fails the check is not used: the failure is recorded
and the search goes on as if that set were infeasible (de-selecting more users).
Solver failures (exceptions, inaccurate statuses) end the search: the slot falls back
to AN only with status ``solver_failed``.  An allocation deadline (:mod:`deadline`)
makes the search anytime: when it comes, the slot keeps the largest set already
verified feasible, or AN only, with status ``deadline``.

The feasibility routine is pluggable: ``method="fast"`` is
``fast.solve_feasibility_fast``, ``method="reference"`` the cvxpy model of
:mod:`reference`, or pass ``feasibility=callable(problem, users, solver=...)``.
"""

from __future__ import annotations

import time
from typing import Callable

import numpy as np

from ...errors import InputError
from ..interfaces import Allocation
from ..physics.channel import mrt_beam
from .problem import FeasibilityResult, SlotProblem
from .recovery import recover_beamformers
from .verify import predicted_mse, sensing_snr, verify_allocation

SCHEMES = ("isjc", "separate")
METHODS = ("fast", "reference")
SEARCHES = ("linear", "bisect")


def correlation_order(problem: SlotProblem) -> np.ndarray:
    """User indices by descending |h_be_hat^H h_k| / (||h_be_hat|| ||h_k||) (Sec. 4.2)."""
    h = problem.h_be_hat
    H = problem.h_users
    corr = np.abs(np.conj(H) @ h) / (np.linalg.norm(H, axis=1) * np.linalg.norm(h))
    return np.argsort(-corr, kind="stable")


def mrt_an(problem: SlotProblem) -> np.ndarray:
    """AN-only fallback: w_e = sqrt(p_max) h_be_hat / ||h_be_hat||."""
    return mrt_beam(problem.h_be_hat, problem.p_max)


def _feasibility_fn(method: str, feasibility: Callable | None) -> Callable:
    if feasibility is not None:
        return feasibility
    if method == "fast":
        from .fast import solve_feasibility_fast
        return solve_feasibility_fast
    if method == "reference":
        from .reference import solve_feasibility_reference
        return solve_feasibility_reference
    raise InputError(f"unknown allocation method {method!r} (expected one of {METHODS})",
                     key="allocation.method")


def _accepts(fn: Callable, name: str) -> bool:
    """Whether a feasibility routine takes the keyword ``name`` (``deadline``, ``screen``)."""
    import inspect
    try:
        return name in inspect.signature(fn).parameters
    except (TypeError, ValueError):
        return False


def an_only(problem: SlotProblem, status: str = "an_only", **kw) -> Allocation:
    """The MRT AN-only allocation (no user scheduled)."""
    w_e = mrt_an(problem)
    snr = sensing_snr(problem, w_e)
    return Allocation(scheduled=(), w_users=np.zeros_like(problem.h_users), w_e=w_e,
                      status=status, pred_mse=predicted_mse(problem, snr), p_info_w=0.0,
                      p_an_w=float(np.sum(np.abs(w_e) ** 2)), sensing_snr=snr, w_sense=w_e,
                      **kw)


def schedule(problem: SlotProblem, *, solver: str = "clarabel", method: str = "fast",
             search: str = "linear", rng: np.random.Generator | None = None,
             feasibility: Callable | None = None, start_size: int | None = None,
             deadline=None, screen_start: bool = False) -> Allocation:
    """The ISJC allocation of one slot: correlation scheduling over (17) (module docstring).

    ``search="bisect"`` bisects over the fixed de-selection order (feasibility only
    improves as users are removed); in both searches a set whose recovered beamformers
    fail verification counts as infeasible (recorded in ``verify_failures``).

    ``start_size`` (linear search only; e.g. the previous slot's scheduled count) is a
    warm start along the same de-selection order: the set of the ``start_size`` users
    with the lowest correlation is tried first; if it is feasible, users are added back
    (highest correlation last) until the next larger set fails, otherwise users are
    de-selected as usual.  Feasibility is monotone along the order, so this returns the
    set the plain search from all users returns (the largest feasible prefix removal);
    only a verification failure or solver failure on a set the plain search would not
    have tried can make them differ.  ``None`` (default) or ``>= K``: start from all users.
    The warm start's first set is expected feasible, so the fast path's nominal screen
    (a shortcut for infeasible sets only) is skipped on it unless ``screen_start``.

    ``deadline`` (:class:`~.deadline.Deadline`) makes the search anytime: no set is
    started once it has expired, and a feasibility routine that accepts ``deadline=``
    (the fast path) is cut inside the solve.  A cut search returns the largest set it
    has already verified feasible (in the warm start's growing phase: the last set
    verified; otherwise none, i.e. AN only), with status ``deadline``; a set whose solve
    was cut is never taken as feasible nor as infeasible.
    """
    if search not in SEARCHES:
        raise InputError(f"unknown search {search!r} (expected one of {SEARCHES})")
    feas = _feasibility_fn(method, feasibility)
    rng = rng if rng is not None else np.random.default_rng(0)
    order = [int(k) for k in correlation_order(problem)]
    K = len(order)
    t0 = time.perf_counter()
    n_solves = 0
    failures: list[str] = []
    tried: dict[int, tuple[bool, object]] = {}
    failed_solver: list[FeasibilityResult] = []
    cut: list[int] = []                     # sets left undecided by the deadline
    feas_kw = {}
    if deadline is not None and _accepts(feas, "deadline"):
        feas_kw["deadline"] = deadline

    def attempt(j: int, kw=None):
        """(ok, payload) for the set order[j:]: payload = (result, recovered) when ok."""
        nonlocal n_solves
        if j in tried:
            return tried[j]
        if deadline is not None and deadline.expired():
            cut.append(j)
            return False, None
        users = tuple(sorted(order[j:]))
        res: FeasibilityResult = feas(problem, users, solver=solver, **feas_kw, **(kw or {}))
        n_solves += int(res.n_solves)
        if getattr(res, "deadline_hit", False):
            cut.append(j)
            return False, None
        if res.solver_failed:
            failed_solver.append(res)
            tried[j] = (False, None)
            return tried[j]
        if not res.feasible:
            tried[j] = (False, None)
            return tried[j]
        try:
            if res.w_users is not None and res.w_e is not None:
                w, we = np.asarray(res.w_users), np.asarray(res.w_e)
                rank_one, ratio = res.rank_one, res.eig_ratio
                # a witness arrives verified on this very problem (witness.py)
                rep = res.info.get("report") or verify_allocation(problem, users, w, we)
            else:
                rec = recover_beamformers(problem, users, res.W_users, res.W_e, rng=rng)
                w, we, rank_one, ratio, rep = (rec.w_users, rec.w_e, rec.rank_one,
                                               rec.eig_ratio, rec.report)
        except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
            # numerical trouble in recovery/verification: this set is not used
            failures.append(f"users={users}: recovery error {exc}")
            tried[j] = (False, None)
            return tried[j]
        if not rep.ok:
            failures.append(f"users={users}: " + ", ".join(rep.failures()))
            tried[j] = (False, None)
            return tried[j]
        tried[j] = (True, (users, w, we, rank_one, ratio, rep))
        if deadline is not None and (deadline.best is None
                                     or len(users) > deadline.best.n_scheduled):
            # what a caller that stops waiting at the deadline serves (allocator.py)
            deadline.best = _verified(problem, tried[j][1], "deadline", dict(
                n_solves=n_solves, solve_s=time.perf_counter() - t0,
                verify_failures=list(failures)))
        return tried[j]

    def first_feasible_from(j_start: int):
        """The paper's de-selection: order[j:] for j = j_start, j_start + 1, ..."""
        for j in range(j_start, K):
            ok, payload = attempt(j)
            if failed_solver or cut:
                return None
            if ok:
                return payload
        return None

    found = None
    j0 = 0 if start_size is None else min(max(K - int(start_size), 0), K - 1)
    if search == "linear" and j0 > 0:
        no_screen = {} if screen_start or not _accepts(feas, "screen") else {"screen": False}
        ok, payload = attempt(j0, no_screen)
        if ok and not failed_solver:          # grow: add users back while still feasible
            found = payload
            for j in range(j0 - 1, -1, -1):
                ok, p = attempt(j)
                if failed_solver or not ok:
                    break
                found = p
        elif not failed_solver and not cut:   # shrink: the plain search from j0 on
            found = first_feasible_from(j0 + 1)
    elif search == "linear":
        found = first_feasible_from(0)
    else:
        lo, hi = -1, K - 1            # invariant: attempt(lo) not ok (lo=-1 virtual), hi tested last
        ok_hi, payload = attempt(hi)
        if ok_hi and not failed_solver:
            while hi - lo > 1 and not failed_solver and not cut:
                mid = (lo + hi) // 2
                ok, p = attempt(mid)
                if cut:
                    break
                if ok:
                    hi, payload = mid, p
                else:
                    lo = mid
            found = payload
        elif not failed_solver:
            found = None
    dt = time.perf_counter() - t0
    common = dict(n_solves=n_solves, solve_s=dt, verify_failures=failures)
    if failed_solver:
        a = an_only(problem, status="solver_failed", **common)
        a.info["solver_status"] = failed_solver[0].status
        return a
    if found is None:
        return an_only(problem, status="deadline" if cut else "an_only", **common)
    return _verified(problem, found, "deadline" if cut else "optimal", common)


def _verified(problem: SlotProblem, found, status: str, common: dict) -> Allocation:
    """The Allocation of a verified set: ``found`` = (users, w, w_e, rank_one, ratio, report)."""
    users, w, we, rank_one, ratio, rep = found
    W = np.zeros_like(problem.h_users, dtype=complex)
    W[list(users)] = w
    snr = sensing_snr(problem, we)
    return Allocation(scheduled=tuple(users), w_users=W, w_e=np.asarray(we, complex),
                      status=status, pred_mse=predicted_mse(problem, snr),
                      p_info_w=float(np.sum(np.abs(w) ** 2)), p_an_w=float(np.sum(np.abs(we) ** 2)),
                      rank_one=rank_one, eig_ratio=ratio, sensing_snr=snr,
                      w_sense=np.asarray(we, complex),
                      info={"max_residual": rep.max_residual}, **common)
