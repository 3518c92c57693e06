"""Fast exact solver of the fixed-user-set feasibility problem (17), paper Sec. 4.2.

The problem for a user set S: Hermitian PSD W_k (k in S) and W_e with

- C1  sum_k tr W_k + tr W_e <= p_max,
- C2  h_k^H W_k h_k >= Gamma (sum_{k' != k} h_k^H W_k' h_k + h_k^H W_e h_k + sigma_k^2),
- C3  for all ||Delta||^2 <= sigma_h^2, h = h_be_hat + Delta:
      M_e h^H W_k h <= Gamma_e (M_e h^H W_e h + sigma_e^2)   (S-procedure LMI),
- C4  Tr(C_hat) <= MSE_max with C_hat^-1 = C_pred^-1 + snr_per_w (a^H W_e a) J   (eq. 14).

It is solved here, with the same verdict as the straightforward full-space model, in a
much smaller conic programme fed directly to Clarabel (or SCS):

1. **Span reduction (exact).**  Let U be an orthonormal basis of span{h_k (k in S), h_be_hat,
   a_sense} (r <= |S| + 1 for steering-vector channels, since a_sense is parallel to
   h_be_hat).  Every constraint is invariant under unitaries acting on the orthogonal
   complement only (the uncertainty ball is too), and the feasible set is convex, so
   averaging over them maps any feasible point to one of the form
   W = U X U^H + mu (I - U U^H).  mu_k = 0 loses nothing (it only adds power and leakage);
   mu_e > 0 only lowers the eavesdropper's gain for errors outside the span, while the
   worst-case error of C3 lies inside it (the inner maximum over a larger in-span ball is
   larger), so mu_e = 0 too.  Hence W = U X U^H with X of size r, and C3 becomes the
   S-procedure LMI of size r + 1 on the projected ball -- exactly, not as a relaxation.
2. **C4 as a scalar.**  Tr((C_pred^-1 + s J)^-1) decreases in s, so C4 <=> s >= s_min,
   i.e. a^H W_e a >= s_min / snr_per_w, one linear inequality in place of six LMIs.
3. **Scaling.**  Powers in units of p_max, channels normalised; C3 written on the unit
   ball, basis chosen with h_be_hat as its first vector so each LMI is sparse.
4. **Real symmetric X (exact).**  UPA steering vectors satisfy Pi a = e^{j psi} conj(a)
   (Pi reverses the stacked elements); with a free phase and the unitary
   T = [[I, jI], [Pi, -jPi]] / sqrt(2) every channel becomes real.  The problem is then
   invariant under W -> conj(W) (the complex ball is too), so Re W is feasible whenever W
   is: X real symmetric, PSD cones of size r and r + 1 instead of the 2r, 2r + 2 real
   embeddings [[Re, -Im], [Im, Re]] of Hermitian matrices (kept as ``field="complex"``
   for channels without that symmetry).
5. **Margin form.**  maximise t with every scaled C2 row >= t: always feasible, so the
   verdict is sign(t*) and never rests on infeasibility detection.
6. **Direct conic data** in the solver's scaled triangle format (Clarabel: upper
   triangle by columns; SCS: lower triangle by columns; off-diagonals times sqrt 2).
7. **Witness, screen, then feasibility, then margin** (:func:`solve_feasibility_fast`,
   default): a zero-forcing witness (:mod:`.witness`, one LP in the powers and a numpy
   check) proves most feasible sets feasible without a conic solve; the nominal relaxation,
   tightened by cutting planes on C3 and giving witness directions on the way, (C3 at h_be_hat only: linear rows in place of the LMIs) proves
   most infeasible sets infeasible in a fraction of the time; the robust problem is then
   solved as a pure feasibility problem, fewer iterations than the margin form, with
   "infeasible" accepted only with a checked Farkas certificate
   (:func:`.conic.feasibility_dual_bound`); the margin form decides whatever is left.

The steps live in their own modules: the reductions (1, 2, 4) in :mod:`.reduction`, the
conic data and its duality bounds (3, 5, 6) in :mod:`.conic`, the Clarabel and SCS
adapters in :mod:`.solvers`; this module is the pipeline (7).
"""

from __future__ import annotations

import time

import numpy as np

from ...errors import InputError
from .conic import (ConicData, _sym_basis, build_conic, c3_cut_points, feasibility_dual_bound,
                    margin_dual_bound, matrix_from_params, with_c3_cuts)
from .problem import FeasibilityResult, SlotProblem
from .reduction import c4_sensing_fraction
from .solvers import (FEASIBILITY_MAX_ITER, FeasibilityStop, SolveOutcome, run_clarabel,
                      run_scs)
from .verify import MODEL_MARGIN

__all__ = ["solve_feasibility_fast", "quick_infeasible", "OBJECTIVES"]

#: ``objective=`` of :func:`solve_feasibility_fast` (None: the default pipeline)
OBJECTIVES = (None, "margin", "power", "none")


def quick_infeasible(problem: SlotProblem, users, *, tau: float | None = None) -> str | None:
    """Cheap necessary conditions of (17); a reason string when ``users`` is hopeless.

    - C4 alone: tau > 1 (even all power on the sensing beam misses s_min).
    - C1 + C2 alone, ignoring interference, AN and C3: sum_k Gamma sigma_k^2 / ||h_k||^2
      plus the sensing power tau p_max must fit in p_max.
    """
    if tau is None:
        tau = c4_sensing_fraction(problem)
    if not np.isfinite(tau) or tau > 1.0:
        return "c4_unreachable"
    need = sum(problem.gamma_min * problem.sigma_k2 / float(np.vdot(problem.h_users[k],
                                                                     problem.h_users[k]).real)
               for k in users)
    if need / problem.p_max + max(tau, 0.0) > 1.0:
        return "power_bound"
    return None


def _solve_margin(problem, cd: ConicData, solver, settings, margin_tol, early_stop,
                  deadline=None) -> SolveOutcome:
    """The margin form on ``cd``, its verdict read from t*.

    verdict "feasible" (t* >= -margin_tol), "infeasible" (t* < -margin_tol, or proven by
    the weak-duality certificate at an early stop), "deadline" (cut, undecided) or "failed".
    """
    if solver == "clarabel":
        def certify(z):
            return margin_dual_bound(cd, z, problem, t_floor=-margin_tol) > margin_tol
        out = run_clarabel(cd, settings, certify if early_stop else None, deadline=deadline)
    else:
        out = run_scs(cd, settings)
    verdict = out.verdict
    if verdict == "deadline":
        pass
    elif verdict == "feasible":
        verdict = "feasible" if float(out.x[cd.margin_index]) >= -margin_tol else "infeasible"
    elif verdict == "inaccurate":
        verdict = "failed"        # measured: inaccurate SCS margins can have the wrong sign
    elif not (verdict == "infeasible" and out.status == "DualCertificate"):
        verdict = "failed"        # the margin form is always feasible: anything else failed
    out.verdict = verdict
    return out


class _Pipeline:
    """One call of :func:`solve_feasibility_fast`: its options, clock and ``info`` record."""

    def __init__(self, problem: SlotProblem, users, *, solver, settings, field, margin_tol,
                 early_stop, deadline, witness=False):
        self.t0 = time.perf_counter()
        self.problem, self.users = problem, tuple(int(k) for k in users)
        self.solver, self.settings, self.field = solver, settings, field
        self.margin_tol, self.early_stop, self.deadline = margin_tol, early_stop, deadline
        self.witness = witness
        self.tau = c4_sensing_fraction(problem, MODEL_MARGIN)
        self.info = {"tau": self.tau, "solver": solver, "iterations": 0, "n_solves": 0}
        self.t1 = self.t0

    def count(self, out: SolveOutcome, iterations: bool = True) -> None:
        if iterations:
            self.info["iterations"] += out.iterations
        self.info["n_solves"] += 1

    def conic(self, objective: str, **kw) -> ConicData:
        return build_conic(self.problem, self.users, solver=self.solver, objective=objective,
                           tau=self.tau, field=self.field, **kw)

    def infeasible(self, status: str, stage: str, failed: bool = False) -> FeasibilityResult:
        self.info["stage"] = stage
        return FeasibilityResult(users=self.users, feasible=False, status=status,
                                 solve_s=time.perf_counter() - self.t0,
                                 n_solves=self.info["n_solves"], info=self.info,
                                 solver_failed=failed, deadline_hit=status == "Deadline")

    def feasible(self, cd: ConicData, x: np.ndarray, status: str) -> FeasibilityResult:
        return _result_from_x(self.problem, self.users, cd, x, status, self.t0, self.info)


def _precheck(run: _Pipeline, precheck: bool) -> FeasibilityResult | None:
    """Step 1: the cheap necessary conditions (no SDP); a result when they fail."""
    if precheck:
        why = quick_infeasible(run.problem, run.users, tau=run.tau)
        if why is not None:
            run.info["precheck"] = why
            return run.infeasible(why, "precheck")
    if not np.isfinite(run.tau):
        return run.infeasible("c4_unreachable", "precheck")
    return None


#: cutting-plane rounds of the screen after the nominal relaxation (``python3 -m
#: benchmarks.witness``: with them the screen decides all 47 infeasible sets of the default
#: recorded run, and one set of the run is left to the robust solve)
SCREEN_CUT_ROUNDS = 4


def _screen(run: _Pipeline, rounds: int = SCREEN_CUT_ROUNDS) -> FeasibilityResult | None:
    """Step 2: the nominal relaxation (C3 at h_be_hat only), then up to ``rounds``
    cutting-plane rounds (C3 added as linear rows at the ball points where the last
    solution breaks it, :func:`.conic.c3_cut_points`): every round is a relaxation, so
    a round that is infeasible proves the set infeasible.  A result when one does (or
    the deadline cuts it); None when the rounds end feasible."""
    cdn = run.conic("margin", robust=np.zeros(len(run.users), bool))
    for rnd in range(rounds + 1):
        out = _solve_margin(run.problem, cdn, run.solver, run.settings, run.margin_tol,
                            run.early_stop, run.deadline)
        run.count(out)
        if out.verdict == "deadline":
            return run.infeasible(out.status, "screen")
        if out.verdict == "infeasible":
            run.info["nominal_margin"] = (None if out.x is None
                                          else float(out.x[cdn.margin_index]))
            run.info["screen_rounds"] = rnd
            return run.infeasible("nominal_" + out.status, "screen")
        if out.verdict != "feasible" or out.x is None:
            return None
        if run.witness:
            found = _relaxation_witness(run, cdn, out.x)
            if found is not None:
                run.info["screen_rounds"] = rnd
                found.info.update(run.info, stage="screen_witness", iterations=run.info["iterations"])
                found.n_solves = run.info["n_solves"]
                found.solve_s = time.perf_counter() - run.t0
                return found
        if rnd == rounds:
            return None
        cuts = c3_cut_points(cdn, out.x)
        if not cuts:
            return None          # the relaxation's optimum keeps C3: the robust model decides
        cdn = with_c3_cuts(cdn, cuts)
    return None


def _relaxation_witness(run: _Pipeline, cd: ConicData, x: np.ndarray):
    """A witness (:func:`.witness.direction_witness`) along the principal eigenvectors of
    a relaxed solution's W_k and W_e: their directions with powers from the LP."""
    from .witness import direction_witness
    res = _result_from_x(run.problem, run.users, cd, x, "relaxed", run.t0, {"n_solves": 0})
    U = np.array([np.linalg.eigh(W)[1][:, -1] for W in res.W_users])
    u_e = np.linalg.eigh(res.W_e)[1][:, -1]
    return direction_witness(run.problem, run.users, U, u_e, tau=run.tau,
                             stage="screen_witness")


def _feasibility(run: _Pipeline) -> FeasibilityResult | None:
    """Step 3: the robust problem as a pure feasibility problem (Clarabel, at most
    :data:`.solvers.FEASIBILITY_MAX_ITER` iterations); a result when it is solved or certified
    infeasible, None to hand the set to the margin form."""
    cd = run.conic("none")
    run.info.update(r=cd.r, field=cd.field)

    def certify(z):
        return run.early_stop and feasibility_dual_bound(cd, z, run.problem) > 1e-12
    out = run_clarabel(cd, {**(run.settings or {}), "max_iter": FEASIBILITY_MAX_ITER}, certify,
                       stop=FeasibilityStop(), resolve=False, deadline=run.deadline)
    run.count(out)
    if out.verdict == "deadline":
        return run.infeasible(out.status, "feasibility")
    if out.verdict == "feasible" and out.status == "Solved":
        run.info.update(stage="feasibility", solver_s=time.perf_counter() - run.t1)
        return run.feasible(cd, out.x, out.status)
    if out.status == "DualCertificate":
        run.info.update(certified_infeasible=True, solver_s=time.perf_counter() - run.t1)
        return run.infeasible(out.status, "feasibility")
    return None


def _decide(run: _Pipeline, objective: str) -> FeasibilityResult:
    """Step 4: the margin form (verdict sign(t*) or a certificate), or the ``power`` /
    ``none`` objective with the solver's own verdict."""
    cd = run.conic(objective)
    run.info.update(r=cd.r, field=cd.field)
    if cd.margin_index is not None:
        out = _solve_margin(run.problem, cd, run.solver, run.settings, run.margin_tol,
                            run.early_stop, run.deadline)
        if out.verdict == "deadline":
            run.count(out)
            return run.infeasible(out.status, objective)
        if out.x is not None and out.verdict != "failed":
            run.info["margin"] = float(out.x[cd.margin_index])
        if out.status == "DualCertificate":
            run.info["certified_infeasible"] = True
    else:
        out = (run_clarabel(cd, run.settings, deadline=run.deadline)
               if run.solver == "clarabel" else run_scs(cd, run.settings))
        if out.verdict == "deadline":
            run.count(out, iterations=False)
            return run.infeasible(out.status, objective)
        if out.verdict in ("unknown", "inaccurate"):
            out.verdict = "failed"
    run.count(out)
    run.info.update(stage=objective, solver_s=time.perf_counter() - run.t1)
    if out.verdict != "feasible":
        return run.infeasible(out.status, objective, failed=out.verdict == "failed")
    return run.feasible(cd, out.x, out.status)


def solve_feasibility_fast(problem: SlotProblem, users, *, solver: str = "clarabel",
                           objective: str | None = None, settings: dict | None = None,
                           precheck: bool = True, field: str = "auto",
                           margin_tol: float = 1e-9, early_stop: bool = True,
                           screen: bool = True, deadline=None,
                           witness: bool = True) -> FeasibilityResult:
    """Exact fixed-user-set feasibility of (17) on the span-reduced conic model.

    The default pipeline (``objective=None``, Clarabel), each step exact:

    1. ``precheck``: :func:`quick_infeasible` (no SDP), :func:`_precheck`; then
       ``witness``: :func:`.witness.zf_witness`, verified zero-forcing beamformers from
       one LP in the powers -- a sufficient condition, so a found witness decides
       "feasible" (``stage="witness"``, no conic solve) and a failed one decides nothing.
    2. ``screen``: the *nominal relaxation* -- C3 at h_be_hat only (``build_conic(robust=
       all False)``, linear rows in place of the LMIs, 4-5x cheaper), :func:`_screen`,
       then up to :data:`SCREEN_CUT_ROUNDS` cutting-plane rounds (C3 as linear rows at
       the ball points where the last solution breaks it).  Each round is a relaxation,
       so its infeasibility (t* < 0, or the weak-duality certificate) proves the set
       infeasible; after each feasible round the principal eigenvectors of its W's are
       tried as witness directions (:func:`.witness.direction_witness`, stage
       ``screen_witness``), which proves the set feasible.
    3. The robust problem as a pure feasibility problem (``objective="none"``),
       :func:`_feasibility`: 8-18 Clarabel iterations on feasible sets against 15-22 for
       the margin form, and its interior solution keeps slack in every constraint, so the
       principal eigenvectors pass the numpy verification.  Only "Solved" is accepted from it.
    4. Otherwise (not solved within :data:`.solvers.FEASIBILITY_MAX_ITER` iterations, or
       infeasible): the margin form, whose verdict is sign(t*) or a weak-duality
       certificate, never Clarabel's infeasibility detection (:func:`_decide`).

    The options beyond the problem are levers for ablations and cross-checks; the slot
    loop uses the defaults (only ``deadline`` and, on a warm start's first set,
    ``screen=False``).  Every combination keeps the verdict exact:

    ============  ==========================================================================
    option        effect
    ============  ==========================================================================
    witness       step 1's zero-forcing witness (default pipeline only); False: the
                  beamformers always come from the SDR solution.
    objective     None: steps 1-4.  "margin": steps 1, 2, 4 (no pure-feasibility solve).
                  "power" / "none": steps 1 and 4 with that objective (no screen); the
                  verdict is the solver's own (minimum power, or pure feasibility).
    solver        "clarabel"; "scs": steps 1 and 4, margin form only (no screen, no
                  early stop, no deadline).
    precheck      step 1's necessary conditions (C4 unreachable is checked regardless).
    screen        step 2 (margin form and default pipeline, Clarabel only).
    early_stop    Clarabel: stop the interior point method as soon as the iterate looks
                  infeasible and accept "infeasible" only with a weak-duality
                  certificate (status ``DualCertificate``); if the certificate fails the
                  margin form is solved to the end.
    field         "auto" (real symmetric X when the channels allow it, see module doc),
                  "real" or "complex".
    margin_tol    the margin form's verdict: feasible iff t* >= -margin_tol.
    settings      Clarabel or SCS settings, key by key over :data:`.solvers.CLARABEL_SETTINGS`.
    deadline      :class:`~.deadline.Deadline` (Clarabel only).  Each solve gets the time
                  and iterations left; when one is cut the result has ``deadline_hit``
                  (``feasible`` False but the set undecided: never read as infeasible).
    ============  ==========================================================================

    Parameters
    ----------
    problem : SlotProblem
    users : tuple of int
        Indices into ``problem.h_users``.

    Returns
    -------
    FeasibilityResult
        ``W_users`` (m, Nt, Nt) and ``W_e`` (Nt, Nt) in watts when feasible; ``n_solves``
        the conic solves made; ``info`` holds the reduced dimension ``r``, the solver
        iterations, the C4 share ``tau`` and ``stage`` (the step that decided).
    """
    if solver not in ("clarabel", "scs"):
        raise InputError(f"unknown solver {solver!r} (expected 'clarabel' or 'scs')",
                         key="allocation.solver")
    if objective not in OBJECTIVES:
        raise ValueError(f"unknown objective {objective!r}")
    run = _Pipeline(problem, users, solver=solver, settings=settings, field=field,
                    margin_tol=margin_tol, early_stop=early_stop, deadline=deadline,
                    witness=witness and objective is None)
    done = _precheck(run, precheck)
    if done is not None:
        return done
    if witness and objective is None:
        from .witness import zf_witness
        found = zf_witness(problem, run.users, tau=run.tau)
        if found is not None:
            found.info.update(tau=run.tau, solver=solver, iterations=0)
            found.solve_s = time.perf_counter() - run.t0
            return found
    pipeline = objective is None and solver == "clarabel"
    objective = "margin" if objective is None else objective
    if screen and solver == "clarabel" and objective == "margin" and run.users:
        done = _screen(run)
        if done is not None:
            return done
    run.t1 = time.perf_counter()
    if pipeline:
        done = _feasibility(run)
        if done is not None:
            return done
    return _decide(run, objective)


def _result_from_x(problem: SlotProblem, users, cd: ConicData, x: np.ndarray, status: str,
                   t0: float, info: dict) -> FeasibilityResult:
    """FeasibilityResult with W_k, W_e (watts) from the conic solution x."""
    r, m, Bas = cd.r, cd.m, cd.B
    n2 = _sym_basis(r, cd.field).shape[0]
    Xs = matrix_from_params(x[:(m + 1) * n2].reshape(m + 1, n2), r, cd.field)
    Ws = problem.p_max * (Bas @ Xs @ Bas.conj().T)
    Ws = 0.5 * (Ws + np.conj(np.swapaxes(Ws, -1, -2)))
    info["lambda"] = x[(m + 1) * n2:(m + 1) * n2 + cd.n_lam].copy()
    return FeasibilityResult(users=users, feasible=True, W_users=Ws[:m], W_e=Ws[m],
                             status=status, solve_s=time.perf_counter() - t0,
                             n_solves=info["n_solves"], info=info)
