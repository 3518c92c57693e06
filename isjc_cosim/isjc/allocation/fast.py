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
7. **Screen, then feasibility, then margin** (:func:`solve_feasibility_fast`, default):
   the nominal relaxation (C3 at h_be_hat only: linear rows in place of the LMIs) proves
   most infeasible sets infeasible in a fraction of the time; the robust problem is then
   solved as a pure feasibility problem, fewer iterations than the margin form, with
   "infeasible" accepted only with a checked Farkas certificate
   (:func:`feasibility_dual_bound`); the margin form decides whatever is left.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import scipy.sparse as sp

from .problem import FeasibilityResult, SlotProblem
from .verify import MODEL_MARGIN

SQRT2 = np.sqrt(2.0)

__all__ = [
    "required_snr",
    "build_conic",
    "c4_sensing_fraction",
    "span_basis",
    "solve_feasibility_fast",
    "quick_infeasible",
    "sdr_residuals",
    "margin_dual_bound",
]


# --------------------------------------------------------------------------- C4 as a scalar

def required_snr(c_pred: np.ndarray, J: np.ndarray, mse_max: float) -> float:
    """s_min of C4 (eq. 14): helper P's :func:`isjc_cosim.isjc.sensing.required_snr`."""
    from ..sensing import required_snr as _rs
    return float(_rs(c_pred, J, mse_max))


def c4_sensing_fraction(problem: SlotProblem, margin: float = 0.0) -> float:
    """tau = s_min / (snr_per_w ||a||^2 p_max): the share of the MRT sensing SNR C4 needs.

    C4 (Tr C_hat <= MSE_max (1 - margin)) holds iff a^H W_e a >= tau ||a||^2 p_max;
    tau > 1 means C4 cannot be met at all.  MSE_max = inf gives tau = 0.
    """
    if not np.isfinite(problem.mse_max):
        return 0.0
    s_min = required_snr(problem.c_pred, problem.fisher_per_snr,
                         problem.mse_max * (1.0 - margin))
    a2 = float(np.vdot(problem.a_sense, problem.a_sense).real)
    return s_min / (problem.snr_per_w * a2 * problem.p_max)


# --------------------------------------------------------------------------- span

def _exchange_unitary(n: int) -> np.ndarray:
    """Unitary T with T^H v real for every v with Pi v = conj(v) (Pi reverses the order).

    The "unitary ESPRIT" transform: for n = 2p, T = [[I, jI], [Pi, -jPi]] / sqrt(2)
    (an extra real middle row for odd n).
    """
    p = n // 2
    I = np.eye(p)
    Pi = I[::-1]
    T = np.zeros((n, n), complex)
    T[:p, :p] = I
    T[:p, n - p:] = 1j * I
    T[n - p:, :p] = Pi
    T[n - p:, n - p:] = -1j * Pi
    T /= np.sqrt(2.0)
    if n % 2:
        T[p, p] = 1.0
    return T


def _realify(vectors, tol: float = 1e-9):
    """Real coordinates of conjugate-centro-symmetric vectors (each up to a phase), or None.

    A UPA steering vector with phases pi (m_x u_x + m_y u_y) satisfies
    Pi a = e^{j psi} conj(a) (Pi reverses the stacked elements), so after a phase and
    the unitary T of :func:`_exchange_unitary` it is real.  Only v v^H enters (17), so the
    phase is free.
    """
    V = np.asarray(vectors)
    n = V.shape[1]
    PV = V[:, ::-1]
    nrm2 = np.einsum("ij,ij->i", V.conj(), V).real
    c = np.einsum("ij,ij->i", V, PV) / nrm2
    err = np.linalg.norm(PV - c[:, None] * V.conj(), axis=1) / np.sqrt(nrm2)
    if np.any(err > tol) or np.any(np.abs(np.abs(c) - 1.0) > tol):
        return None
    alpha = np.exp(-0.5j * np.angle(c))
    T = _exchange_unitary(n)
    R = (alpha[:, None] * V) @ T.conj()          # rows: T^H (alpha v)
    if np.any(np.abs(R.imag) > 1e-8 * np.sqrt(nrm2)[:, None]):
        return None
    return T, R.real


def span_basis(problem: SlotProblem, users, *, rtol: float = 1e-9, field: str = "auto"):
    """Orthonormal basis of span{h_be_hat, a_sense, h_k (k in users)}, h_be_hat first.

    Returns (B, coords, field): B (Nt, r) complex with W = B X B^H; coords (2+m, r) the
    coordinates B^H v / ||v|| of [h_be_hat, a_sense, h_k...] (real when field == "real").
    ``field="auto"`` picks "real" when every vector is conjugate-centro-symmetric (UPA
    steering vectors: then X may be taken real symmetric without loss, see module doc).
    """
    cols = [problem.h_be_hat, problem.a_sense] + [problem.h_users[k] for k in users]
    V = np.stack([c / np.linalg.norm(c) for c in cols])
    T = None
    if field in ("auto", "real"):
        got = _realify(V)
        if got is None and field == "real":
            raise ValueError("channels are not conjugate-centro-symmetric; use field='complex'")
        if got is not None:
            T, Vr = got
            M = Vr.T
            field = "real"
    if T is None:
        field = "complex"
        M = V.T
    e0 = M[:, 0] / np.linalg.norm(M[:, 0])
    R = M[:, 1:] - np.outer(e0, e0.conj() @ M[:, 1:])
    u, s, _ = np.linalg.svd(R, full_matrices=False)
    u = u[:, s > rtol * max(1.0, s.max(initial=0.0))]
    Uc = np.concatenate([e0[:, None], u], axis=1)          # basis in working coordinates
    coords = M.T @ Uc.conj()                               # rows: Uc^H v
    B = Uc if T is None else T @ Uc
    if field == "real":
        coords = coords.real
    return B, coords, field


# --------------------------------------------------------------------------- conic data

@lru_cache(maxsize=64)
def _sym_basis(r: int, field: str):
    """Basis E (n_par, r, r) of r x r Hermitian (complex) or real symmetric (real) matrices.

    x = (diag, then for i < l: Re X_il [, Im X_il]), X = sum_p x_p E_p.
    """
    npar = r * r if field == "complex" else r * (r + 1) // 2
    E = np.zeros((npar, r, r), complex)
    p = 0
    for i in range(r):
        E[p, i, i] = 1.0
        p += 1
    for i in range(r):
        for l in range(i + 1, r):
            E[p, i, l] = 1.0
            E[p, l, i] = 1.0
            p += 1
            if field == "complex":
                E[p, i, l] = 1j
                E[p, l, i] = -1j
                p += 1
    return E


def _coeffs(V: np.ndarray, field: str) -> np.ndarray:
    """c with c . x = tr(V X) for Hermitian V (stacked in leading axes ok)."""
    E = _sym_basis(V.shape[-1], field)
    return np.einsum("...il,pli->...p", V, E).real


@lru_cache(maxsize=64)
def _param_index(r: int, field: str):
    """Positions of the parameters of :func:`_sym_basis` in X: (rows, cols, is_imag)."""
    ii, jj, im = list(range(r)), list(range(r)), [False] * r
    for i in range(r):
        for l in range(i + 1, r):
            ii.append(i)
            jj.append(l)
            im.append(False)
            if field == "complex":
                ii.append(i)
                jj.append(l)
                im.append(True)
    return np.array(ii), np.array(jj), np.array(im)


def matrix_from_params(x: np.ndarray, r: int, field: str) -> np.ndarray:
    """X = sum_p x_p E_p, filled by index (stacked: x (..., n_par) -> X (..., r, r))."""
    x = np.asarray(x, float)
    ii, jj, im = _param_index(r, field)
    X = np.zeros(x.shape[:-1] + (r, r), complex)
    re = ~im                                   # each (i, l) once among the real parts
    X[..., ii[re], jj[re]] = x[..., re]
    X[..., ii[im], jj[im]] += 1j * x[..., im]
    off = ii != jj
    X[..., jj[off & re], ii[off & re]] = np.conj(X[..., ii[off & re], jj[off & re]])
    return X


@lru_cache(maxsize=128)
def _tri_index(n: int, solver: str):
    """Row/column of each entry of the scaled triangle vector of an n x n symmetric matrix."""
    if solver == "clarabel":   # upper triangle, column by column
        ij = [(i, j) for j in range(n) for i in range(j + 1)]
    else:                      # scs: lower triangle, column by column
        ij = [(i, j) for j in range(n) for i in range(j, n)]
    ii = np.array([a for a, _ in ij])
    jj = np.array([b for _, b in ij])
    scale = np.where(ii == jj, 1.0, SQRT2)
    return ii, jj, scale


def _svec(H: np.ndarray, solver: str, field: str) -> np.ndarray:
    """Scaled triangle vector of H (real) or of [[Re H, -Im H], [Im H, Re H]] (complex)."""
    if field == "complex":
        Re, Im = H.real, H.imag
        M = np.concatenate([np.concatenate([Re, -Im], axis=-1),
                            np.concatenate([Im, Re], axis=-1)], axis=-2)
    else:
        M = H.real
    ii, jj, sc = _tri_index(M.shape[-1], solver)
    return M[..., ii, jj] * sc


def _sparse(G: np.ndarray) -> sp.csc_matrix:
    return sp.csc_matrix(np.where(np.abs(G) > 1e-14, G, 0.0))


@lru_cache(maxsize=64)
def _psd_block(r: int, solver: str, field: str):
    """G with svec(X) = G x (real embedding for complex X)."""
    return _sparse(_svec(_sym_basis(r, field), solver, field).T)


@lru_cache(maxsize=256)
def _lmi_blocks(r: int, solver: str, field: str, rho: float):
    """S-procedure LMI of C3 on the unit ball, with h_be_hat the first basis vector:

    L = diag(lam I_r, c - lam) - Q B Q^H, Q = [rho I_r; e_0^T], B = X_k - Gamma_e X_e.
    Returns (GB, Glam, gc) with svec(L) = gc c + Glam lam - GB x_B.
    """
    E = _sym_basis(r, field)
    Q = np.zeros((r + 1, r))
    Q[:r, :r] = rho * np.eye(r)
    Q[r, 0] = 1.0
    QEQ = np.einsum("ai,pij,bj->pab", Q, E, Q)
    GB = _svec(QEQ, solver, field).T
    D = np.eye(r + 1, dtype=complex)
    D[r, r] = -1.0
    Ec = np.zeros((r + 1, r + 1), complex)
    Ec[r, r] = 1.0
    return _sparse(GB), _svec(D, solver, field), _svec(Ec, solver, field)


@dataclass
class ConicData:
    """min q.x s.t. A x + s = b, s in (R_+^n_lin x PSD cones); plus what recovery needs."""

    A: sp.csc_matrix
    b: np.ndarray
    q: np.ndarray
    n_lin: int
    psd_dims: list
    r: int
    m: int
    B: np.ndarray
    field: str
    scale: dict
    margin_index: int | None = None
    robust: np.ndarray | None = None     # users (positions) with the C3 LMI; None: all

    @property
    def n_lam(self) -> int:
        return self.m if self.robust is None else int(np.count_nonzero(self.robust))


def build_conic(problem: SlotProblem, users, *, solver: str = "clarabel",
                objective: str = "margin", tau: float | None = None,
                field: str = "auto", model_margin: float = MODEL_MARGIN,
                robust=None) -> ConicData:
    """Conic data of the span-reduced, scaled problem (17) for ``users``.

    Every constraint is tightened by ``model_margin`` (relative) exactly as in
    :mod:`reference` (C1 <= 1 - m, Gamma (1 + m), Gamma_e (1 - m), MSE_max (1 - m)).
    Variables x = [X_k params (k in users) ..., X_e params, lambda_k (robust k) ..., t],
    X r x r (real symmetric or Hermitian) with W = p_max B X B^H.  Rows: C1, C2 (one per
    user), C4, nominal C3 rows, lambda >= 0, then PSD cones X_k, X_e, and one C3 LMI of
    size r + 1 per robust user.

    ``robust`` (bool per position in ``users``; default all True) selects the users whose
    C3 is the S-procedure LMI; the others get C3 at the predicted channel only,
    (X_k - Gamma_e X_e)_00 <= c3 -- a relaxation (h_be_hat lies in the ball), used by
    :func:`solve_feasibility_fast`'s constraint generation.
    """
    users = tuple(users)
    m = len(users)
    robust = np.ones(m, bool) if robust is None else np.asarray(robust, bool)
    if robust.shape != (m,):
        raise ValueError(f"robust has shape {robust.shape}, expected ({m},)")
    lmi_pos = np.flatnonzero(robust)
    n_lam = lmi_pos.size
    Bas, coords, field = span_basis(problem, users, field=field)
    r = Bas.shape[1]
    npar = _sym_basis(r, field).shape[0]
    margin = objective == "margin"
    nx = (m + 1) * npar + n_lam + (1 if margin else 0)
    it = (m + 1) * npar + n_lam                           # index of the margin t
    ie = m * npar
    il = (m + 1) * npar
    mg = float(model_margin)                              # same tightening as reference.py
    gam = problem.gamma_min * (1.0 + mg)
    gam_e = problem.gamma_leak * (1.0 - mg)
    if tau is None:
        tau = c4_sensing_fraction(problem, mg)
    hb2 = float(np.vdot(problem.h_be_hat, problem.h_be_hat).real)
    rho = float(np.sqrt(problem.sigma_h2 / hb2))
    c3 = problem.gamma_leak * (1.0 - mg) * problem.sigma_e2 / (problem.p_max * hb2 * problem.m_e)

    trc = _coeffs(np.eye(r), field)
    rows, rhs = [], []
    row = np.zeros(nx)                                    # C1: sum tr X <= 1
    row[:il] = np.tile(trc, m + 1)
    rows.append(row)
    rhs.append(1.0 - mg)
    for a, k in enumerate(users):                         # C2, scaled by p ||h_k||^2
        h2 = float(np.vdot(problem.h_users[k], problem.h_users[k]).real)
        g = coords[2 + a]
        cg = _coeffs(np.outer(g, g.conj()), field)
        row = np.zeros(nx)
        row[:il] = np.tile(-gam * cg, m + 1)
        row[a * npar:(a + 1) * npar] = cg
        if margin:
            row[it] = -1.0                                # C2_k - rhs_k >= t
        rows.append(-row)
        rhs.append(-gam * problem.sigma_k2 / (problem.p_max * h2))
    if tau > 0.0:                                         # C4: a^H X_e a >= tau (scaled)
        ga = coords[1]
        row = np.zeros(nx)
        row[ie:ie + npar] = _coeffs(np.outer(ga, ga.conj()), field)
        rows.append(-row)
        rhs.append(-tau)
    if margin:                                            # t <= 1 keeps it bounded
        row = np.zeros(nx)
        row[it] = 1.0
        rows.append(row)
        rhs.append(1.0)
    for a in np.flatnonzero(~robust):                     # nominal C3: (X_k - G_e X_e)_00 <= c3
        row = np.zeros(nx)
        row[a * npar] = 1.0                               # parameter 0 is X_00 (_sym_basis)
        row[ie] = -gam_e
        rows.append(row)
        rhs.append(c3)
    # assembled once from (row, col, value) triplets: stacking ~2m scipy blocks cost more
    # than the rest of the build
    L = np.array(rows)
    li, lj = np.nonzero(L)
    ri, ci, vals = [li], [lj], [L[li, lj]]
    n_lin = L.shape[0] + n_lam
    ri.append(L.shape[0] + np.arange(n_lam))              # lambda >= 0
    ci.append(il + np.arange(n_lam))
    vals.append(-np.ones(n_lam))
    b_parts = [np.array(rhs), np.zeros(n_lam)]
    psd_dims = []
    G = _psd_block(r, solver, field).tocoo()              # X_j PSD: s = G x_j
    dim = r if field == "real" else 2 * r
    o = n_lin
    for j in range(m + 1):
        ri.append(o + G.row)
        ci.append(j * npar + G.col)
        vals.append(-G.data)
        o += G.shape[0]
        b_parts.append(np.zeros(G.shape[0]))
        psd_dims.append(dim)
    GB, Glam, gc = _lmi_blocks(r, solver, field, round(rho, 15))
    GB = GB.tocoo()
    nt = GB.shape[0]
    lam_rows = np.flatnonzero(Glam)
    for il_a, a in enumerate(lmi_pos):                   # C3: s = c3 gc + lam Glam - GB x_B
        ri += [o + GB.row, o + GB.row, o + lam_rows]
        ci += [a * npar + GB.col, ie + GB.col, np.full(lam_rows.size, il + il_a)]
        vals += [GB.data, -gam_e * GB.data, -Glam[lam_rows]]
        o += nt
        b_parts.append(c3 * gc)
        psd_dims.append(dim + (1 if field == "real" else 2))
    A = sp.csc_matrix((np.concatenate(vals), (np.concatenate(ri), np.concatenate(ci))),
                      shape=(o, nx))
    q = np.zeros(nx)
    if objective == "power":
        q[:il] = np.tile(trc, m + 1)
    elif margin:
        q[it] = -1.0
    return ConicData(A=A, b=np.concatenate(b_parts), q=q, n_lin=n_lin, psd_dims=psd_dims,
                     r=r, m=m, B=Bas, field=field,
                     scale={"rho": rho, "c3": c3, "tau": tau, "gamma_e": gam_e},
                     margin_index=it if margin else None, robust=robust)


# --------------------------------------------------------------------------- solvers

def _project_dual_cone(cd: ConicData, z: np.ndarray, solver: str = "clarabel") -> np.ndarray:
    """Nearest point of K* = K (R_+ x PSD cones, scaled triangle vectors) to ``z``."""
    out = np.empty_like(z)
    out[:cd.n_lin] = np.clip(z[:cd.n_lin], 0.0, None)
    o = cd.n_lin
    for n in cd.psd_dims:
        k = n * (n + 1) // 2
        ii, jj, sc = _tri_index(n, solver)
        M = np.zeros((n, n))
        M[ii, jj] = z[o:o + k] / sc
        M[jj, ii] = z[o:o + k] / sc
        lam, V = np.linalg.eigh(M)
        M = (V * np.clip(lam, 0.0, None)) @ V.T
        out[o:o + k] = M[ii, jj] * sc
        o += k
    return out


def _dual_bound(cd: ConicData, z: np.ndarray, problem: SlotProblem, solver: str):
    """(zt, r, D): z projected on K*, r = q + A^T zt, and D, a lower bound on r.x - b.zt
    over the bounded set sum tr X <= 1, X PSD, 0 <= lambda_k <= c3 + Gamma_e, without
    the margin t's column (see :func:`margin_dual_bound`)."""
    zt = _project_dual_cone(cd, np.asarray(z, float), solver)
    r = cd.q + cd.A.T @ zt
    m, rr = cd.m, cd.r
    E = _sym_basis(rr, cd.field)
    npar = E.shape[0]
    nrm = np.einsum("pij,pij->p", E.conj(), E).real          # tr(E_p E_p)
    R = matrix_from_params(r[:(m + 1) * npar].reshape(m + 1, npar) / nrm, rr, cd.field)
    lmin = float(np.linalg.eigvalsh(R)[:, 0].min())
    lam_max = cd.scale["c3"] + problem.gamma_leak
    r_lam = r[(m + 1) * npar:(m + 1) * npar + cd.n_lam]
    return zt, r, float(-cd.b @ zt + min(0.0, lmin) + np.minimum(r_lam, 0.0).sum() * lam_max)


def margin_dual_bound(cd: ConicData, z: np.ndarray, problem: SlotProblem, *,
                      solver: str = "clarabel", t_floor: float = 0.0) -> float:
    """Certified lower bound on -t over the margin problem's points with t >= t_floor.

    Weak duality with any dual point: for z~ in K* (``z`` projected) and r = q + A^T z~,
    every feasible x has q.x = r.x - b.z~ + z~.s >= r.x - b.z~; r.x is bounded below
    exactly on the bounded feasible set (sum tr X <= 1, X PSD: sum_j tr(R_j X_j) >=
    min(0, min_j lambda_min(R_j)); 0 <= lambda_k <= c3 + Gamma_e from the C3 LMI's
    corner; t_floor <= t <= 1).  A result > -t_floor proves t* < t_floor, i.e. the
    user set is infeasible, whatever the iterate ``z`` is (exact, no solver tolerance).
    """
    _, r, D = _dual_bound(cd, z, problem, solver)
    r_t = float(r[cd.margin_index])
    return D + min(t_floor * r_t, r_t)


def feasibility_dual_bound(cd: ConicData, z: np.ndarray, problem: SlotProblem, *,
                           solver: str = "clarabel") -> float:
    """The same weak-duality bound for the pure feasibility form (q = 0, no t), with z
    scaled to unit norm: every feasible x has 0 = q.x >= r.x - b.z~ >= result, so a
    result > 0 proves the set infeasible (a Farkas certificate with exact slack terms)."""
    z = np.asarray(z, float)
    nz = float(np.linalg.norm(z))
    if not np.isfinite(nz) or nz == 0.0:
        return -np.inf
    return _dual_bound(cd, z / nz, problem, solver)[2]


class _FeasibilityStop:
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
    verdict is then only accepted with a certificate (:func:`margin_dual_bound`)."""
    return (info.iterations >= 4 and info.cost_primal > 0.0 and info.cost_dual > 0.0
            and info.res_dual < 0.5 * info.cost_dual)


#: Clarabel settings of the fast path (overridden key by key by ``settings=``): duality gap
#: and feasibility 1e-6 instead of 1e-8, no iterative refinement of the KKT solves --
#: measured together 25-30 % less slot time, the same scheduled sets and numpy residuals
#: <= 1e-7 on the recorded slots (the model is tightened by MODEL_MARGIN = 1e-5, so the
#: looser stop cannot push a verified beamformer past VERIFY_TOL, and every beamformer is
#: verified in numpy anyway); faer (Clarabel's default) is 2x faster than qdldl here.
CLARABEL_SETTINGS = {"tol_gap_abs": 1e-6, "tol_gap_rel": 1e-6, "tol_feas": 1e-6,
                     "iterative_refinement_enable": False}

#: iteration cap of the pure-feasibility solve of the "auto" pipeline; measured 8-18
#: iterations on feasible recorded sets, so a solve still running at the cap is handed to
#: the margin form (which decides with a certificate) instead of waiting for Clarabel's
#: own infeasibility detection
FEASIBILITY_MAX_ITER = 20


def _run_clarabel(cd: ConicData, settings: dict | None, certify=None, stop=_early_stop,
                  resolve: bool = True, deadline=None):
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
            return None, "Deadline", "deadline", 0
        lim = deadline.clarabel_limits(weight)
        if "max_iter" in lim:
            conf["max_iter"] = min(own_max, lim["max_iter"])
        if "time_limit" in lim:
            conf["time_limit"] = min(float(conf.get("time_limit", math.inf)), lim["time_limit"])
    halt = None if deadline is None else (lambda: deadline.abandoned)
    x, status, verdict, iters = _run_clarabel_conf(cd, conf, certify, stop, resolve,
                                                   limited=deadline is not None, halt=halt)
    if deadline is not None:
        deadline.charge(iters, weight)
        if status in ("MaxTime", "Deadline") or (status == "MaxIterations"
                                                 and conf["max_iter"] < own_max):
            deadline.hit = True
            return None, "Deadline", "deadline", iters
    return x, status, verdict, iters


def _run_clarabel_conf(cd: ConicData, conf: dict, certify, stop, resolve: bool,
                       limited: bool = False, halt=None):
    """:func:`_run_clarabel` on merged settings; ``limited``: the re-solve after an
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
            return None, "Deadline", "deadline", sol.iterations
        if str(sol.status) == "CallbackTerminated":
            if certify(np.asarray(sol.z)):
                return None, "DualCertificate", "infeasible", sol.iterations
            if not resolve:
                return None, "CallbackTerminated", "unknown", sol.iterations
            extra = sol.iterations                # not proven: solve to the end
            if limited:                           # within what is left of a deadline
                st.time_limit = max(st.time_limit - sol.solve_time, 1e-3)
                st.max_iter = max(st.max_iter - extra, 0)
            solver = clarabel.DefaultSolver(P, cd.q, cd.A, cd.b, cones, st)
            if halt is not None:
                solver.set_termination_callback(callback)
            sol = solver.solve()
            if halted:
                return None, "Deadline", "deadline", extra + sol.iterations
    except BaseException as exc:  # noqa: B036 -- a Rust panic derives from BaseException
        from .reference import is_solver_panic
        if is_solver_panic(exc):
            return None, f"solver_panic: {exc}", "unknown", extra
        raise
    status = str(sol.status)
    iters = sol.iterations + extra
    if status in ("Solved", "AlmostSolved"):
        return np.asarray(sol.x), status, "feasible", iters
    if status in ("PrimalInfeasible", "AlmostPrimalInfeasible"):
        return None, status, "infeasible", iters
    return np.asarray(sol.x), status, "unknown", iters


def _run_scs(cd: ConicData, settings: dict | None):
    import scs

    kw = dict(verbose=False, eps_abs=1e-6, eps_rel=1e-6, max_iters=50000, scale=0.01)
    kw.update(settings or {})
    data = {"A": cd.A, "b": cd.b, "c": cd.q}
    cone = {"l": cd.n_lin, "s": list(cd.psd_dims)}
    sol = scs.SCS(data, cone, **kw).solve()
    status = sol["info"]["status"]
    if status == "solved":
        return np.asarray(sol["x"]), status, "feasible", sol["info"]["iter"]
    if status.startswith("solved"):       # inaccurate: usable only when the margin is clear
        return np.asarray(sol["x"]), status, "inaccurate", sol["info"]["iter"]
    if status.startswith("infeasible"):
        return None, status, "infeasible", sol["info"]["iter"]
    return np.asarray(sol["x"]), status, "unknown", sol["info"]["iter"]


# --------------------------------------------------------------------------- public API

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


def _solve_margin(problem, cd: ConicData, solver, settings, margin_tol, early_stop,
                  deadline=None):
    """The margin form on ``cd``: (x or None, status, verdict, iterations).

    verdict "feasible" (t* >= -margin_tol), "infeasible" (t* < -margin_tol, or proven by
    the weak-duality certificate at an early stop), "deadline" (cut, undecided) or "failed".
    """
    if solver == "clarabel":
        def certify(z):
            return margin_dual_bound(cd, z, problem, t_floor=-margin_tol) > margin_tol
        x, status, verdict, iters = _run_clarabel(cd, settings, certify if early_stop else None,
                                                  deadline=deadline)
    else:
        x, status, verdict, iters = _run_scs(cd, settings)
    if verdict == "deadline":
        pass
    elif verdict == "feasible":
        verdict = "feasible" if float(x[cd.margin_index]) >= -margin_tol else "infeasible"
    elif verdict == "inaccurate":
        verdict = "failed"        # measured: inaccurate SCS margins can have the wrong sign
    elif not (verdict == "infeasible" and status == "DualCertificate"):
        verdict = "failed"        # the margin form is always feasible: anything else failed
    return x, status, verdict, iters


def solve_feasibility_fast(problem: SlotProblem, users, *, solver: str = "clarabel",
                           objective: str | None = None, settings: dict | None = None,
                           precheck: bool = True, field: str = "auto",
                           margin_tol: float = 1e-9, early_stop: bool = True,
                           screen: bool = True, deadline=None) -> FeasibilityResult:
    """Exact fixed-user-set feasibility of (17) on the span-reduced conic model.

    The default pipeline (``objective=None``, Clarabel), each step exact:

    1. ``precheck``: :func:`quick_infeasible` (no SDP).
    2. ``screen``: the *nominal relaxation* -- C3 at h_be_hat only (``build_conic(robust=
       all False)``, linear rows in place of the LMIs, 4-5x cheaper).  It is a relaxation,
       so its infeasibility (t* < 0, or the weak-duality certificate) proves the set
       infeasible; measured to catch most infeasible sets of the recorded run.
    3. The robust problem as a pure feasibility problem (``objective="none"``): 8-18
       Clarabel iterations on feasible sets against 15-22 for the margin form, and its
       interior solution keeps slack in every constraint, so the principal eigenvectors
       pass the numpy verification.  Only "Solved" is accepted from it.
    4. Otherwise (not solved within :data:`FEASIBILITY_MAX_ITER` iterations, or
       infeasible): the margin form, whose verdict is sign(t*) or a weak-duality
       certificate, never Clarabel's infeasibility detection.

    Parameters
    ----------
    problem : SlotProblem
    users : tuple of int
        Indices into ``problem.h_users``.
    solver : "clarabel" or "scs" (SCS: margin form only, no screen)
    objective : None (the pipeline above), "margin" (steps 1, 2 and 4: maximise a common
        margin t of the scaled C2 rows; always feasible, verdict sign(t*) >= -margin_tol),
        "power" (minimise total power) or "none" (pure feasibility; Clarabel's own verdict).
    field : "auto" (real symmetric X when the channels allow it, see module doc),
        "real" or "complex".
    early_stop : Clarabel, margin form: stop the interior point method as soon as the
        iterate looks infeasible and accept "infeasible" only with a weak-duality
        certificate t* < -margin_tol (:func:`margin_dual_bound`; status
        ``DualCertificate``); if the certificate fails the problem is solved to the end.
    screen : run step 2 (margin and default pipeline, Clarabel only).
    deadline : :class:`~.deadline.Deadline`, optional (Clarabel only).  Each solve gets
        the time and iterations left; when one is cut the result has ``deadline_hit``
        (``feasible`` False but the set undecided: never read as infeasible).

    Returns
    -------
    FeasibilityResult
        ``W_users`` (m, Nt, Nt) and ``W_e`` (Nt, Nt) in watts when feasible; ``n_solves``
        the conic solves made; ``info`` holds the reduced dimension ``r``, the solver
        iterations, the C4 share ``tau`` and ``stage`` (the step that decided).
    """
    if solver not in ("clarabel", "scs"):
        from ...errors import InputError
        raise InputError(f"unknown solver {solver!r} (expected 'clarabel' or 'scs')",
                         key="allocation.solver")
    if objective not in (None, "margin", "power", "none"):
        raise ValueError(f"unknown objective {objective!r}")
    t0 = time.perf_counter()
    users = tuple(int(k) for k in users)
    tau = c4_sensing_fraction(problem, MODEL_MARGIN)
    info = {"tau": tau, "solver": solver, "iterations": 0, "n_solves": 0}

    def infeasible(status, stage, failed=False):
        info["stage"] = stage
        return FeasibilityResult(users=users, feasible=False, status=status,
                                 solve_s=time.perf_counter() - t0, n_solves=info["n_solves"],
                                 info=info, solver_failed=failed,
                                 deadline_hit=status == "Deadline")

    if precheck:
        why = quick_infeasible(problem, users, tau=tau)
        if why is not None:
            info["precheck"] = why
            return infeasible(why, "precheck")
    if not np.isfinite(tau):
        return infeasible("c4_unreachable", "precheck")
    pipeline = objective is None and solver == "clarabel"
    if objective is None:
        objective = "margin"
    if screen and solver == "clarabel" and objective == "margin" and users:
        cdn = build_conic(problem, users, solver=solver, objective="margin", tau=tau,
                          field=field, robust=np.zeros(len(users), bool))
        x, status, verdict, iters = _solve_margin(problem, cdn, solver, settings,
                                                  margin_tol, early_stop, deadline)
        info["iterations"] += iters
        info["n_solves"] += 1
        if verdict == "deadline":
            return infeasible(status, "screen")
        if verdict == "infeasible":
            info["nominal_margin"] = None if x is None else float(x[cdn.margin_index])
            return infeasible("nominal_" + status, "screen")
    t1 = time.perf_counter()
    if pipeline:
        cd = build_conic(problem, users, solver=solver, objective="none", tau=tau, field=field)
        info.update(r=cd.r, field=cd.field)
        def certify_f(z):
            return early_stop and feasibility_dual_bound(cd, z, problem) > 1e-12
        x, status, verdict, iters = _run_clarabel(
            cd, {**(settings or {}), "max_iter": FEASIBILITY_MAX_ITER}, certify_f,
            stop=_FeasibilityStop(), resolve=False, deadline=deadline)
        info["iterations"] += iters
        info["n_solves"] += 1
        if verdict == "deadline":
            return infeasible(status, "feasibility")
        if verdict == "feasible" and status == "Solved":
            info.update(stage="feasibility", solver_s=time.perf_counter() - t1)
            return _result_from_x(problem, users, cd, x, status, t0, info)
        if status == "DualCertificate":
            info.update(certified_infeasible=True, solver_s=time.perf_counter() - t1)
            return infeasible(status, "feasibility")
    cd = build_conic(problem, users, solver=solver, objective=objective, tau=tau, field=field)
    info.update(r=cd.r, field=cd.field)
    if cd.margin_index is not None:
        x, status, verdict, iters = _solve_margin(problem, cd, solver, settings,
                                                  margin_tol, early_stop, deadline)
        if verdict == "deadline":
            info["iterations"] += iters
            info["n_solves"] += 1
            return infeasible(status, objective)
        if x is not None and verdict != "failed":
            info["margin"] = float(x[cd.margin_index])
        if status == "DualCertificate":
            info["certified_infeasible"] = True
    else:
        x, status, verdict, iters = (_run_clarabel(cd, settings, deadline=deadline)
                                     if solver == "clarabel" else _run_scs(cd, settings))
        if verdict == "deadline":
            info["n_solves"] += 1
            return infeasible(status, objective)
        if verdict in ("unknown", "inaccurate"):
            verdict = "failed"
    info["iterations"] += iters
    info["n_solves"] += 1
    info.update(stage=objective, solver_s=time.perf_counter() - t1)
    if verdict != "feasible":
        return infeasible(status, objective, failed=verdict == "failed")
    return _result_from_x(problem, users, cd, x, status, t0, info)


def sdr_residuals(problem: SlotProblem, users, W_users: np.ndarray, W_e: np.ndarray) -> dict:
    """Relative residuals (<= 0 holds) of C1-C4 on SDR matrices, checked in numpy.

    Same conventions as :mod:`verify` (which checks beamformers): C1 power / p_max - 1;
    C2 1 - SINR_k / Gamma with traces h^H W h; C3 the worst-case leakage SINR over the
    full Nt-dimensional uncertainty ball (Dinkelbach on the exact trust-region maximum)
    / Gamma_e - 1; C4 Tr(C_hat) / MSE_max - 1 at the SNR a^H W_e a delivers.
    """
    from .verify import _trs_max, predicted_mse

    users = list(users)
    W_users = np.asarray(W_users)
    quad = lambda v, W: float(np.real(np.vdot(v, W @ v)))  # noqa: E731
    c1 = (sum(np.trace(W).real for W in W_users) + np.trace(W_e).real) / problem.p_max - 1.0
    c2 = []
    for a, k in enumerate(users):
        h = problem.h_users[k]
        interf = sum(quad(h, W_users[j]) for j in range(len(users)) if j != a)
        interf += quad(h, W_e) + problem.sigma_k2
        c2.append(1.0 - quad(h, W_users[a]) / (problem.gamma_min * interf))
    s = np.linalg.norm(problem.h_be_hat)
    u = problem.h_be_hat / s
    rho = float(np.sqrt(problem.sigma_h2)) / s
    f = s * s * problem.m_e / problem.sigma_e2
    Pe = f * W_e
    c3 = []
    for a in range(len(users)):
        Pk = f * W_users[a]
        g, z = 0.0, u
        for _ in range(100):                      # Dinkelbach: max N / (D + 1) on the ball
            val, z = _trs_max(Pk - g * Pe, u, rho)
            if val - g <= 1e-12 * max(g, 1e-300):
                break
            g = quad(z, Pk) / (quad(z, Pe) + 1.0)
        c3.append(g / problem.gamma_leak - 1.0)
    if np.isfinite(problem.mse_max):
        c4 = predicted_mse(problem, problem.snr_per_w * quad(problem.a_sense, W_e)) \
            / problem.mse_max - 1.0
    else:
        c4 = -np.inf
    psd = min([float(np.linalg.eigvalsh(W)[0]) for W in list(W_users) + [W_e]]) / problem.p_max
    return {"c1": c1, "c2": np.array(c2), "c3": np.array(c3), "c4": c4, "psd": -psd,
            "max": float(max([c1, c4, -psd] + c2 + c3))}
