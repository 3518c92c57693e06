"""A zero-forcing witness of (17): a cheap, exact *sufficient* test that a user set is feasible.

The conic model of :mod:`.fast` decides a set; most of a run's sets are feasible, and for
those any beamformers that satisfy C1-C4 prove it.  With fixed directions

- ``u_k``: h_k projected off span{h_j (j in S, j != k), h_be_hat}, normalised (no
  interference between the scheduled users, a null at the predicted E-UAV channel);
- ``u_e(alpha)``: alpha h_be_hat / ||h_be_hat|| + (1 - alpha) P h_be_hat / ||P h_be_hat||,
  normalised, with P the projector off the users' channels (AN towards the E-UAV, kept
  partly or wholly off the users),

every constraint of (16) is linear in the powers p_k = ||w_k||^2, p_e = ||w_e||^2
(g_kj = |h_k^H u_j|^2, tightened by ``MODEL_MARGIN`` m exactly as the conic models):

- C1: sum_k p_k + p_e <= p_max (1 - m);
- C2: p_k g_kk >= Gamma (1 + m) (sum_{j != k} p_j g_kj + p_e g_ke + sigma_k^2);
- C3: M_e p_k (|h_be_hat^H u_k| + sigma_h)^2
  <= Gamma_e (1 - m) (M_e p_e (|h_be_hat^H u_e| - sigma_h)_+^2 + sigma_e^2), a conservative
  form of the S-procedure constraint: over ||Delta|| <= sigma_h the leakage gain is at most
  the first square and the AN gain at least the second;
- C4: p_e |a^H u_e|^2 >= tau ||a||^2 p_max (:func:`.reduction.c4_sensing_fraction`).

One LP per alpha (HiGHS through ``highspy``, maximise the smallest normalised slack
t <= 1).  When its
beamformers fail the exact check, C3 is refined by cutting planes: for fixed directions the
exact C3 is max over the ball of M_e p_k |h^H u_k|^2 - Gamma_e M_e p_e |h^H u_e|^2, a
maximum of functions linear in the powers, so each ball point h gives a valid linear row;
the rows start at h_be_hat + sigma_h u_k and gain, each round, the worst-case h of every
user whose C3 failed (:func:`.verify.worst_case_leakage_sinr`), for at most
:data:`CUT_ROUNDS` rounds.  Beamformers that pass :func:`.verify.verify_allocation` are a
rank-one point of the tightened SDR, so the set is feasible: the verdict the conic model
gives, without solving it.  A
witness that fails says nothing; the caller solves the conic model.  The beamformers sent
are then the witness's (zero-forcing, rank-one AN), not the SDR solution's
(``allocation.witness = "none"`` keeps the SDR's).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .problem import FeasibilityResult, SlotProblem
from .reduction import c4_sensing_fraction
from .verify import MODEL_MARGIN, verify_allocation

__all__ = ["zf_witness", "direction_witness", "ALPHAS"]

#: AN directions tried, in order: wholly off the users first, then half towards h_be_hat
#: (``python3 -m benchmarks.witness``: every witness of the default recorded run came
#: from alpha = 0)
ALPHAS = (0.0, 0.5)

#: cutting-plane rounds on C3 after the conservative LP fails (``python3 -m
#: benchmarks.witness``: witnesses on 63 of the 76 scheduled slots of the default recorded
#: run with the conservative rows alone, 69 with the rounds)
CUT_ROUNDS = 4

#: a direction shorter than this (relative) is numerically in the span it is projected off
_RANK_TOL = 1e-9


def _off(v: np.ndarray, M: np.ndarray) -> np.ndarray:
    """v projected off the column span of M (QR, M of full column rank or close)."""
    if M.shape[1] == 0:
        return v
    Q, _ = np.linalg.qr(M)
    return v - Q @ (Q.conj().T @ v)


def zf_directions(problem: SlotProblem, users) -> np.ndarray | None:
    """Unit u_k (rows, in ``users`` order) orthogonal to the other users' channels and
    h_be_hat; None when a channel lies (numerically) in that span."""
    H = problem.h_users[list(users)]
    U = np.empty_like(H, dtype=complex)
    for i in range(len(users)):
        M = np.column_stack([H[j] for j in range(len(users)) if j != i] + [problem.h_be_hat])
        v = _off(H[i], M)
        n = np.linalg.norm(v)
        if n <= _RANK_TOL * np.linalg.norm(H[i]):
            return None
        U[i] = v / n
    return U


def an_direction(problem: SlotProblem, users, alpha: float) -> np.ndarray | None:
    """u_e(alpha) of the module docstring; None when it is undefined."""
    h = problem.h_be_hat
    hn = np.linalg.norm(h)
    z = _off(h, problem.h_users[list(users)].T)
    zn = np.linalg.norm(z)
    if zn <= _RANK_TOL * hn:
        if alpha <= 0.0:
            return None
        z, zn = np.zeros_like(h), 1.0
    u = alpha * h / hn + (1.0 - alpha) * z / zn
    un = np.linalg.norm(u)
    return None if un <= _RANK_TOL else u / un


def power_lp(problem: SlotProblem, users, U: np.ndarray, u_e: np.ndarray, tau: float,
             margin: float = MODEL_MARGIN, cuts: dict | None = None) -> np.ndarray | None:
    """Powers (p_1..p_m, p_e) [W] of the LP of the module docstring, or None when its
    optimal smallest slack is not positive.  ``cuts`` ({user position: [h, ...]}): C3 as
    one row per ball point h instead of the conservative row."""
    p = problem
    m = U.shape[0]
    H = p.h_users[list(users)]
    h = p.h_be_hat
    sh = float(np.sqrt(p.sigma_h2))
    gam = p.gamma_min * (1.0 + margin)
    gle = p.gamma_leak * (1.0 - margin)
    G = np.abs(np.conj(H) @ U.T) ** 2                     # G[k, j] = |h_k^H u_j|^2
    ge = np.abs(np.conj(H) @ u_e) ** 2
    # x = [p_1..p_m, p_e, t]; each row: (normalised constraint) + t <= bound
    n = m + 2
    rows = np.zeros((2 * m + 2, n))
    b = np.zeros(2 * m + 2)
    rows[0, :m + 1] = 1.0 / p.p_max                       # C1
    rows[0, -1] = 1.0
    b[0] = 1.0 - margin
    s2 = gam * p.sigma_k2                                 # C2, over Gamma sigma_k^2
    rows[1:m + 1, :m] = gam * G / s2
    rows[1:m + 1, :m][np.diag_indices(m)] = -np.diag(G) / s2
    rows[1:m + 1, m] = gam * ge / s2
    rows[1:m + 1, -1] = 1.0
    b[1:m + 1] = -1.0
    se = gle * p.sigma_e2                                 # C3, over Gamma_e sigma_e^2
    lk = (np.abs(np.conj(U) @ h) + sh) ** 2
    le = max(float(abs(np.vdot(h, u_e))) - sh, 0.0) ** 2
    rows[m + 1:2 * m + 1, :m][np.diag_indices(m)] = p.m_e * lk / se
    rows[m + 1:2 * m + 1, m] = -gle * p.m_e * le / se
    rows[m + 1:2 * m + 1, -1] = 1.0
    b[m + 1:2 * m + 1] = 1.0
    if tau > 0.0:                                         # C4, over tau ||a||^2 p_max
        a = p.a_sense
        c4 = float(abs(np.vdot(a, u_e)) ** 2 / (np.vdot(a, a).real * p.p_max))
        rows[-1, m] = -c4 / tau
        rows[-1, -1] = 1.0
        b[-1] = -1.0
    else:
        rows, b = rows[:-1], b[:-1]
    if cuts is not None:                                  # C3 at given ball points
        extra = []
        for k, points in cuts.items():
            for hc in points:
                r = np.zeros(n)
                r[k] = p.m_e * abs(np.vdot(hc, U[k])) ** 2 / se
                r[m] = -gle * p.m_e * abs(np.vdot(hc, u_e)) ** 2 / se
                r[-1] = 1.0
                extra.append(r)
        keep = np.r_[np.arange(m + 1), np.arange(2 * m + 1, len(b))]
        rows = np.vstack([rows[keep], extra])
        b = np.r_[b[keep], np.ones(len(extra))]
    x = _max_last(rows, b)
    if x is None or not x[-1] > 0.0:
        return None
    return np.maximum(x[:m + 1], 0.0)


def _max_last(rows: np.ndarray, b: np.ndarray) -> np.ndarray | None:
    """argmax t = x[-1] s.t. rows x <= b, x[:-1] >= 0, t <= 1, by HiGHS (None unless
    optimal).  HiGHS is called directly: the LP is solved a few hundred times per run,
    and ``scipy.optimize.linprog(method="highs")`` (the same solver, the same solutions
    bit for bit on the recorded runs' LPs) spent three quarters of each call checking
    its inputs and options.  A fresh solver per LP keeps every solve independent of
    the last (no basis carried over; the live mode's abandoned worker thread may still
    be in one)."""
    import highspy

    nr, n = rows.shape
    lp = highspy.HighsLp()
    lp.num_col_, lp.num_row_ = n, nr
    cost = np.zeros(n)
    cost[-1] = -1.0
    lp.col_cost_ = cost
    lp.col_lower_ = np.r_[np.zeros(n - 1), -np.inf]
    lp.col_upper_ = np.r_[np.full(n - 1, np.inf), 1.0]
    lp.row_lower_ = np.full(nr, -np.inf)
    lp.row_upper_ = np.asarray(b, float)
    A = sp.csc_matrix(rows)
    mat = lp.a_matrix_
    mat.format_ = highspy.MatrixFormat.kColwise
    mat.num_col_, mat.num_row_ = n, nr
    mat.start_, mat.index_, mat.value_ = A.indptr, A.indices, A.data
    h = highspy.Highs()
    h.setOptionValue("output_flag", False)
    h.passModel(lp)
    h.run()
    if h.getModelStatus() != highspy.HighsModelStatus.kOptimal:
        return None
    return np.array(h.getSolution().col_value)


def zf_witness(problem: SlotProblem, users, *, alphas=ALPHAS, margin: float = MODEL_MARGIN,
               tau: float | None = None) -> FeasibilityResult | None:
    """A verified feasible :class:`FeasibilityResult` (``status="Witness"``, beamformers
    set, no conic solve) for ``users``, or None when no direction of ``alphas`` gives one.
    ``tau``: :func:`.reduction.c4_sensing_fraction` at ``margin``, when the caller has it."""
    users = tuple(int(k) for k in users)
    if not users:
        return None
    if tau is None:
        tau = c4_sensing_fraction(problem, margin)
    if not np.isfinite(tau) or tau > 1.0:
        return None
    U = zf_directions(problem, users)
    if U is None:
        return None
    for alpha in alphas:
        u_e = an_direction(problem, users, alpha)
        if u_e is None:
            continue
        found = direction_witness(problem, users, U, u_e, tau=tau, margin=margin)
        if found is not None:
            found.info["alpha"] = alpha
            return found
    return None


def direction_witness(problem: SlotProblem, users, U: np.ndarray, u_e: np.ndarray, *,
                      tau: float | None = None, margin: float = MODEL_MARGIN,
                      stage: str = "witness") -> FeasibilityResult | None:
    """The LP of the module docstring for given unit directions (rows of ``U`` for the
    users, ``u_e`` for the AN): the conservative C3 rows, then up to :data:`CUT_ROUNDS`
    cutting-plane rounds; a verified :class:`FeasibilityResult` or None."""
    users = tuple(int(k) for k in users)
    if tau is None:
        tau = c4_sensing_fraction(problem, margin)
    if not np.isfinite(tau) or tau > 1.0:
        return None
    sh = float(np.sqrt(problem.sigma_h2))

    def start() -> dict:            # the first cut of each user: h_be_hat + sigma_h u_k
        return {k: [problem.h_be_hat + sh * U[k]] for k in range(len(users))}
    cuts = None
    for rnd in range(CUT_ROUNDS + 1):
        pw = power_lp(problem, users, U, u_e, tau, margin, cuts)
        if pw is None:
            if cuts is None:                # the conservative rows fail: try the cuts
                cuts = start()
                continue
            return None
        w = np.sqrt(pw[:-1])[:, None] * U
        w_e = np.sqrt(pw[-1]) * u_e
        rep = verify_allocation(problem, users, w, w_e)
        if rep.ok:
            return FeasibilityResult(users=users, feasible=True, w_users=w, w_e=w_e,
                                     rank_one=True, eig_ratio=0.0, status="Witness",
                                     n_solves=0, info={"stage": stage, "cut_rounds": rnd,
                                                       "report": rep})
        bad = [k for k in range(len(users)) if rep.c3[k] > -rep.tol]
        if not bad or rep.c1 > 0 or np.max(rep.c2) > 0 or rep.c4 > 0:
            return None                     # not a C3 failure: cuts cannot help
        if cuts is None:
            cuts = start()
        for k in bad:
            cuts[k].append(rep.worst_h[k])
    return None
