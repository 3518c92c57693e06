r"""The straightforward cvxpy model of the per-slot feasibility problem (17), fixed user set.

For a user set S (u_k = 1 for k in S) problem (17) is a feasibility SDP in the
Hermitian PSD matrices W_k (k in S, full Nt x Nt), W_e (the AN) and t_1..t_6:

* C1  sum_k Tr W_k + Tr W_e <= p_max
* C2  h_k^H W_k h_k >= Gamma (sum_{k' != k} h_k^H W_k' h_k + h_k^H W_e h_k + sigma_k^2),
  Gamma = 2^R_min - 1 (SDR of eq. (3) >= R_min)
* C3  for every h = h_hat + Delta, ||Delta||^2 <= sigma_h^2:
  h^H B_k h <= Gamma_e sigma_e^2 / M_e with B_k = W_k - Gamma_e W_e, Gamma_e = 2^R_Leakage - 1
  (eq. (4) <= R_Leakage).  By the S-procedure this holds iff there is lambda_k >= 0 with

  .. math::
     \begin{bmatrix} \lambda_k I - B_k & -B_k \hat h \\
                     -\hat h^H B_k & -\hat h^H B_k \hat h + \Gamma_e\sigma_e^2/M_e - \lambda_k\sigma_h^2
     \end{bmatrix} \succeq 0,

  one LMI per scheduled user.
* C4/C5  [[C_hat^-1, e_i], [e_i^T, t_i]] >= 0 (i = 1..6), sum t_i <= MSE_max, with
  C_hat^-1 = C_e[n|n-1]^-1 + snr_per_w (a^H W_e a) J affine in W_e (eq. 14); only the AN's
  echo is used for sensing.

Scaling (in physical units Clarabel fails: docs/calibration.md): W = p_max X; user k's
channel is used as the unit vector u_k = h_k/||h_k|| with its C2 divided by ||h_k||^2,
so its noise term is 1/snr0_k, snr0_k = p_max ||h_k||^2 / sigma_k^2; the E-UAV channel
as h = s (v + delta), s = ||h_hat||, ||delta|| <= rho = sigma_h / s, with the C3 bound
c = Gamma_e sigma_e^2 / (M_e p_max s^2); the state in C5 is scaled by
D = diag(C_pred)^(1/2) (the LMI becomes [[D C_hat^-1 D, e_i], [e_i^T, t_i / D_ii^2]]), each
C5 LMI is scaled by the congruence diag(sqrt(al) I, 1), al = 1 / lambda_max(D C_hat^-1 D at
full sensing power), and the C4 sum is divided by MSE_max.  Each constraint is tightened by ``MODEL_MARGIN`` (relative).

The objective is the total transmit power (a feasibility problem's verdict does not
depend on it; minimum power favours rank-one W_k and W_e).  ``MSE_max = inf`` drops C4/C5
(the separate-sensing baseline's communication sub-slot).

This model is slow (about 30 s per solve at K = 10, Nt = 16, Clarabel, on 2 cores); it is
the reference the fast path (``fast.py``) is checked against.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from .problem import FeasibilityResult, SlotProblem
from .solvers import SOLVER_THREADS, is_solver_panic
from .verify import MODEL_MARGIN

SOLVERS = ("clarabel", "scs")


@dataclass
class ScaledSlot:
    """The dimensionless data of one slot (see the module docstring); shared with ``fast.py``."""

    u: np.ndarray            # (K, Nt) unit user channels
    inv_snr0: np.ndarray     # (K,) 1 / snr0_k
    v: np.ndarray            # (Nt,) unit predicted E-UAV channel
    rho2: float              # (sigma_h / ||h_hat||)^2
    c_leak: float            # Gamma_e sigma_e^2 / (M_e p_max ||h_hat||^2)
    a_unit: np.ndarray       # (Nt,) a / ||a||
    kappa: float             # largest sensing SNR: snr_per_w p_max ||a||^2
    cinv_s: np.ndarray       # (6, 6) D C_pred^-1 D
    J_s: np.ndarray          # (6, 6) D J D
    d2: np.ndarray           # (6,) diag(C_pred)
    gamma: float
    gamma_e: float


def scale_slot(problem: SlotProblem) -> ScaledSlot:
    """Normalise one slot's data (module docstring, 'Scaling')."""
    H = np.asarray(problem.h_users, complex)
    nh = np.linalg.norm(H, axis=1)
    s = float(np.linalg.norm(problem.h_be_hat))
    a = np.asarray(problem.a_sense, complex)
    na2 = float(np.real(np.vdot(a, a)))
    d2 = np.diag(problem.c_pred).astype(float).copy()
    D = np.sqrt(d2)
    cinv = np.linalg.inv(problem.c_pred)
    return ScaledSlot(
        u=H / nh[:, None], inv_snr0=problem.sigma_k2 / (problem.p_max * nh ** 2),
        v=np.asarray(problem.h_be_hat, complex) / s, rho2=float(problem.sigma_h2) / s ** 2,
        c_leak=problem.gamma_leak * problem.sigma_e2 / (problem.m_e * problem.p_max * s ** 2),
        a_unit=a / math.sqrt(na2), kappa=float(problem.snr_per_w * problem.p_max * na2),
        cinv_s=D[:, None] * cinv * D[None, :], J_s=D[:, None] * problem.fisher_per_snr * D[None, :],
        d2=d2, gamma=problem.gamma_min, gamma_e=problem.gamma_leak)


#: Clarabel settings: a larger static regularisation than the default (1e-8) avoids the
#: NumericalError / InsufficientProgress Clarabel otherwise ends with on most infeasible
#: and many feasible slots (measured on synthetic.slot_problems problems: with the
#: default 11/20 solver errors; 1e-7: 3/8 optimal_inaccurate; 1e-6: 0/8).  The thread
#: count is pinned as on the fast path (:data:`.solvers.SOLVER_THREADS`).
CLARABEL_SETTINGS = {"static_regularization_constant": 1e-6, "max_threads": SOLVER_THREADS}
SCS_SETTINGS = {"eps_abs": 1e-8, "eps_rel": 1e-8, "max_iters": 100000}


def _solve(prob, solver: str, verbose: bool):
    import cvxpy as cp
    if solver == "clarabel":
        return prob.solve(solver=cp.CLARABEL, verbose=verbose, **CLARABEL_SETTINGS)
    if solver == "scs":
        return prob.solve(solver=cp.SCS, verbose=verbose, **SCS_SETTINGS)
    raise ValueError(f"unknown solver {solver!r} (expected one of {SOLVERS})")


def build_model(problem: SlotProblem, users, *, margin: float = MODEL_MARGIN,
                phase_one: bool = False, objective: str = "power"):
    """The cvxpy problem (17) for ``users``; returns (problem, X dict, Xe, slack or None).

    ``phase_one=False``: minimise total power subject to C1-C5 (``objective="power"``),
    or, ``objective="margin"``, maximise a common margin t of the scaled C2 rows
    (u_k^H X_k u_k - Gamma (interference + 1/snr0_k) >= t, t <= 1), the form of
    :mod:`fast`: always feasible when C4 alone is, so (17) is feasible iff t* >= 0 and the
    verdict never rests on infeasibility detection; the fourth return value is then t.
    ``phase_one=True``: every constraint relaxed by a common slack s (C1, C2 and the C4
    sum by s, each LMI by s I) and s minimised; always strictly feasible and bounded
    (s >= -1), and (17) is feasible iff s* <= 0.
    """
    import cvxpy as cp

    users = tuple(int(k) for k in users)
    sc = scale_slot(problem)
    nt = problem.n_tx
    m = float(margin)
    g = sc.gamma * (1 + m)
    ge = sc.gamma_e * (1 - m)
    s = cp.Variable(name="s") if phase_one else 0.0
    tm = cp.Variable(name="t") if (objective == "margin" and not phase_one) else 0.0
    X = {k: cp.Variable((nt, nt), hermitian=True, name=f"X{k}") for k in users}
    Xe = cp.Variable((nt, nt), hermitian=True, name="Xe")
    cons = [Xe >> 0] + [X[k] >> 0 for k in users]
    total = cp.real(cp.trace(Xe)) + sum(cp.real(cp.trace(X[k])) for k in users)
    cons.append(total <= 1.0 - m + s)                                   # C1

    def qf(vec, M):
        return cp.real(vec.conj() @ M @ vec)

    for k in users:                                                     # C2
        uk = sc.u[k]
        interf = qf(uk, Xe) + sum(qf(uk, X[j]) for j in users if j != k) + sc.inv_snr0[k]
        cons.append(qf(uk, X[k]) + s >= g * interf + tm)

    v = sc.v.reshape(nt, 1)
    for k in users:                                                     # C3, S-procedure
        lam = cp.Variable(nonneg=True, name=f"lam{k}")
        B = X[k] - ge * Xe
        Bv = B @ v
        corner = sc.c_leak * (1 - m) - lam * sc.rho2 - cp.real(v.conj().T @ B @ v)
        L = cp.bmat([[lam * np.eye(nt) - B, -Bv], [-Bv.H, corner]])
        L = 0.5 * (L + L.H)
        cons.append((L + s * np.eye(nt + 1)) >> 0 if phase_one else L >> 0)

    if math.isfinite(problem.mse_max):                                  # C4/C5
        t = cp.Variable(6, name="t")
        zeta = qf(sc.a_unit, Xe)
        # congruence diag(sqrt(al) I, 1): [[al C^-1, sqrt(al) e_i], [., t_i]] >= 0 is the same
        # constraint, with al bringing the largest C^-1 (zeta = 1) to 1: kappa J reaches
        # 1e2-1e3 on the recorded slots, where Clarabel otherwise stops at iteration 1
        # with NumericalError
        al = 1.0 / max(1.0, float(np.linalg.eigvalsh(sc.cinv_s + sc.kappa * sc.J_s)[-1]))
        Cinv = al * sc.cinv_s + (al * sc.kappa * zeta) * sc.J_s
        for i in range(6):
            e = np.zeros((6, 1))
            e[i, 0] = math.sqrt(al)
            L = cp.bmat([[Cinv, e], [e.T, cp.reshape(t[i], (1, 1), order="C")]])
            L = 0.5 * (L + L.T)
            cons.append((L + s * np.eye(7)) >> 0 if phase_one else L >> 0)
        cons.append(cp.sum(cp.multiply(sc.d2 / problem.mse_max, t)) <= 1.0 - m + s)

    if phase_one:
        cons.append(s >= -1.0)
        prob = cp.Problem(cp.Minimize(s), cons)
    elif objective == "power":
        prob = cp.Problem(cp.Minimize(total), cons)
    elif objective == "margin":
        cons.append(tm <= 1.0)
        prob = cp.Problem(cp.Maximize(tm), cons)
        return prob, X, Xe, tm
    else:
        prob = cp.Problem(cp.Minimize(0), cons)
    return prob, X, Xe, (s if phase_one else None)


def _run(prob, solver, verbose):
    import cvxpy as cp
    try:
        _solve(prob, solver, verbose)
        return str(prob.status)
    except cp.error.SolverError as exc:
        return f"solver_error: {str(exc).splitlines()[0]}"
    except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:  # numerical trouble
        return f"error: {exc}"
    except BaseException as exc:  # noqa: B036 -- only a solver panic, anything else re-raised
        if is_solver_panic(exc):
            return f"solver_panic: {str(exc).splitlines()[0] if str(exc) else 'panic'}"
        raise


def solve_feasibility_reference(problem: SlotProblem, users, *, solver: str = "clarabel",
                                margin: float = MODEL_MARGIN, verbose: bool = False,
                                objective: str = "power", margin_tol: float = 1e-9
                                ) -> FeasibilityResult:
    """Solve (17) for the fixed user set ``users`` with the full-dimension cvxpy model.

    ``objective="margin"``: the max-margin model (:func:`build_model`) is solved first;
    when ``optimal`` the verdict is t* >= -margin_tol (``info["margin"]``), which needs no
    infeasibility detection (the benchmark's reference: on the recorded slots the
    minimum-power form mostly ends in Clarabel errors or runs for minutes).

    ``objective="power"``: the minimum-power problem is solved first; its status
    ``optimal`` / ``infeasible`` is the verdict.  Any other outcome (exception, ``optimal_inaccurate``,
    ``infeasible_inaccurate``, ...) triggers the phase-one problem
    (:func:`build_model`, ``phase_one=True``), which is always strictly feasible and
    bounded: if it solves to ``optimal`` its slack gives the verdict (s* <= 0 feasible,
    its point then gives the W's); otherwise ``solver_failed`` is set.

    Returns a :class:`FeasibilityResult` with ``W_users`` / ``W_e`` in watts (physical
    units) when feasible; ``w_users`` / ``w_e`` are left ``None`` (recovery is done by
    :func:`isjc_cosim.isjc.allocation.recovery.recover_beamformers`).
    """
    import cvxpy as cp

    if solver not in SOLVERS:
        from ...errors import InputError
        raise InputError(f"unknown solver {solver!r} (expected one of {SOLVERS})",
                         key="allocation.solver")
    users = tuple(int(k) for k in users)
    nt = problem.n_tx
    t0 = time.perf_counter()

    def done(feasible, status, X=None, Xe=None, n=1, failed=False):
        res = FeasibilityResult(users=users, feasible=feasible, status=status, n_solves=n,
                                solve_s=time.perf_counter() - t0, info=info,
                                solver_failed=failed)
        if feasible:
            W = np.array([np.asarray(X[k].value) for k in users]).reshape(len(users), nt, nt)
            res.W_users = W * problem.p_max
            res.W_e = np.asarray(Xe.value) * problem.p_max
        return res

    if objective == "margin":
        prob, X, Xe, tm = build_model(problem, users, margin=margin, objective="margin")
        st = _run(prob, solver, verbose)
        info = {"solver": solver, "margin_status": st}
        if st == cp.OPTIMAL:
            info["margin"] = float(tm.value)
            return done(info["margin"] >= -margin_tol, st, X, Xe)
    elif objective == "power":            # SCS: pure feasibility (its power optimum is slow)
        prob, X, Xe, _ = build_model(problem, users, margin=margin,
                                     objective="power" if solver == "clarabel" else "none")
        st = _run(prob, solver, verbose)
        info = {"solver": solver, "power_status": st}
        if st == cp.OPTIMAL:
            return done(True, st, X, Xe)
        if st == cp.INFEASIBLE:
            return done(False, st)
    else:
        raise ValueError(f"unknown objective {objective!r} (expected 'power' or 'margin')")
    prob1, X1, Xe1, s = build_model(problem, users, margin=margin, phase_one=True)
    st1 = _run(prob1, solver, verbose)
    info["phase_one_status"] = st1
    if st1 != cp.OPTIMAL:
        return done(False, st1, n=2, failed=True)
    info["slack"] = float(s.value)
    if info["slack"] > 0.0:
        return done(False, cp.INFEASIBLE, n=2)
    return done(True, cp.OPTIMAL, X1, Xe1, n=2)
