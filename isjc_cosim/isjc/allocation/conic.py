"""Conic data of the span-reduced, scaled problem (17), and its weak-duality bounds.

Steps 3, 5 and 6 of :mod:`.fast`: powers in units of p_max, C3 as the S-procedure LMI on
the unit ball (h_be_hat the first basis vector, so each LMI is sparse), the margin form
(maximise t with every scaled C2 row >= t), and the data in the solvers' scaled triangle
format (Clarabel: upper triangle by columns; SCS: lower triangle by columns; off-diagonals
times sqrt 2).  :func:`margin_dual_bound` and :func:`feasibility_dual_bound` turn any dual
iterate into a certified bound (exact, no solver tolerance).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import scipy.sparse as sp

from .problem import SlotProblem
from .reduction import c4_sensing_fraction, span_basis
from .verify import MODEL_MARGIN

SQRT2 = np.sqrt(2.0)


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

    Q E_p Q^H is rho^2 E_p in its top-left block, rho times E_p's first column and row
    on the border and (E_p)_00 in the corner, so GB = rho^2 G2 + rho G1 + G0 with the
    three parts fixed for (r, solver, field) (:func:`_lmi_parts`): the same numbers as
    the product, without rebuilding it for every slot's rho.
    """
    G2, G1, G0, gl, gc = _lmi_parts(r, solver, field)
    return _sparse((rho * rho) * G2 + rho * G1 + G0), gl, gc


@lru_cache(maxsize=64)
def _lmi_parts(r: int, solver: str, field: str):
    """(G2, G1, G0, Glam, gc) of :func:`_lmi_blocks`: svec of E_p placed in the top-left
    block, on the border and in the corner of an (r + 1) x (r + 1) matrix (disjoint)."""
    E = _sym_basis(r, field)
    parts = []
    for where in ("block", "border", "corner"):
        M = np.zeros((E.shape[0], r + 1, r + 1), complex)
        if where == "block":
            M[:, :r, :r] = E
        elif where == "border":
            M[:, :r, r] = E[:, :, 0]
            M[:, r, :r] = E[:, 0, :]
        else:
            M[:, r, r] = E[:, 0, 0]
        parts.append(_svec(M, solver, field).T)
    D = np.eye(r + 1, dtype=complex)
    D[r, r] = -1.0
    Ec = np.zeros((r + 1, r + 1), complex)
    Ec[r, r] = 1.0
    return (*parts, _svec(D, solver, field), _svec(Ec, solver, field))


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
    the screen of :func:`.fast.solve_feasibility_fast`.
    """
    users = tuple(users)
    m = len(users)
    robust = np.ones(m, bool) if robust is None else np.asarray(robust, bool)
    if robust.shape != (m,):
        raise ValueError(f"robust has shape {robust.shape}, expected ({m},)")
    Bas, coords, field = span_basis(problem, users, field=field)
    r = Bas.shape[1]
    lay = _Layout(m=m, npar=_sym_basis(r, field).shape[0], n_lam=int(np.count_nonzero(robust)),
                  margin=objective == "margin")
    mg = float(model_margin)                              # same tightening as reference.py
    if tau is None:
        tau = c4_sensing_fraction(problem, mg)
    hb2 = float(np.vdot(problem.h_be_hat, problem.h_be_hat).real)
    rho = float(np.sqrt(problem.sigma_h2 / hb2))
    c3 = problem.gamma_leak * (1.0 - mg) * problem.sigma_e2 / (problem.p_max * hb2 * problem.m_e)
    sc = {"rho": rho, "c3": c3, "tau": tau, "gamma_e": problem.gamma_leak * (1.0 - mg)}
    trc = _coeffs(np.eye(r), field)
    L, rhs = _linear_rows(problem, users, coords, robust, lay, trc, field, mg, sc)
    A, b, n_lin, psd_dims = _assemble(L, rhs, lay, np.flatnonzero(robust), r, solver, field, sc)
    q = np.zeros(lay.nx)
    if objective == "power":
        q[:lay.il] = np.tile(trc, m + 1)
    elif lay.margin:
        q[lay.it] = -1.0
    return ConicData(A=A, b=b, q=q, n_lin=n_lin, psd_dims=psd_dims, r=r, m=m, B=Bas,
                     field=field, scale=sc, margin_index=lay.it if lay.margin else None,
                     robust=robust)


@dataclass(frozen=True)
class _Layout:
    """Variable layout x = [X_k params (k in users) ..., X_e params, lambda_k ..., t]."""

    m: int              # users
    npar: int           # parameters of one r x r matrix
    n_lam: int          # S-procedure multipliers (robust users)
    margin: bool        # the margin variable t is the last entry

    @property
    def ie(self) -> int:          # first parameter of X_e
        return self.m * self.npar

    @property
    def il(self) -> int:          # first lambda
        return (self.m + 1) * self.npar

    @property
    def it(self) -> int:          # the margin t
        return self.il + self.n_lam

    @property
    def nx(self) -> int:
        return self.it + (1 if self.margin else 0)


def _linear_rows(problem: SlotProblem, users, coords, robust, lay: _Layout, trc, field: str,
                 mg: float, sc: dict):
    """Rows of the linear inequalities row . x <= rhs: C1, C2 (one per user, minus t in the
    margin form), C4 (when tau > 0), t <= 1, and the nominal C3 of the non-robust users."""
    m, npar, nx, il, ie, it = lay.m, lay.npar, lay.nx, lay.il, lay.ie, lay.it
    gam = problem.gamma_min * (1.0 + mg)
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
        if lay.margin:
            row[it] = -1.0                                # C2_k - rhs_k >= t
        rows.append(-row)
        rhs.append(-gam * problem.sigma_k2 / (problem.p_max * h2))
    if sc["tau"] > 0.0:                                   # C4: a^H X_e a >= tau (scaled)
        ga = coords[1]
        row = np.zeros(nx)
        row[ie:ie + npar] = _coeffs(np.outer(ga, ga.conj()), field)
        rows.append(-row)
        rhs.append(-sc["tau"])
    if lay.margin:                                        # t <= 1 keeps it bounded
        row = np.zeros(nx)
        row[it] = 1.0
        rows.append(row)
        rhs.append(1.0)
    for a in np.flatnonzero(~robust):                     # nominal C3: (X_k - G_e X_e)_00 <= c3
        row = np.zeros(nx)
        row[a * npar] = 1.0                               # parameter 0 is X_00 (_sym_basis)
        row[ie] = -sc["gamma_e"]
        rows.append(row)
        rhs.append(sc["c3"])
    return np.array(rows), rhs


def _assemble(L, rhs, lay: _Layout, lmi_pos, r: int, solver: str, field: str, sc: dict):
    """(A, b, n_lin, psd_dims): the linear rows, lambda >= 0, the PSD cones of X_k and X_e,
    and one C3 LMI per robust user, in the solver's scaled triangle format."""
    npar, n_lam, il, ie = lay.npar, lay.n_lam, lay.il, lay.ie
    gam_e, c3 = sc["gamma_e"], sc["c3"]
    # assembled once from (row, col, value) triplets: stacking ~2m scipy blocks cost more
    # than the rest of the build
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
    for j in range(lay.m + 1):
        ri.append(o + G.row)
        ci.append(j * npar + G.col)
        vals.append(-G.data)
        o += G.shape[0]
        b_parts.append(np.zeros(G.shape[0]))
        psd_dims.append(dim)
    GB, Glam, gc = _lmi_blocks(r, solver, field, round(sc["rho"], 15))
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
                      shape=(o, lay.nx))
    return A, np.concatenate(b_parts), n_lin, psd_dims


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


# --------------------------------------------------------------------------- C3 cuts

def c3_cut_points(cd: ConicData, x: np.ndarray, *, rel_tol: float = 1e-9) -> list:
    """Ball points where the solution ``x`` of a (relaxed) model breaks C3: for each user
    position a, the maximiser z of z^H B_a z over ||z - e_0|| <= rho (B_a = X_a - Gamma_e
    X_e, the unit-ball form of the S-procedure constraint; exact trust-region solve), kept
    when z^H B_a z > c3 (1 + rel_tol).  Returns [(a, z), ...]; z is pulled just inside the
    ball, so each row of :func:`with_c3_cuts` is implied by C3 (a valid relaxation)."""
    from .verify import _trs_max_batch
    m, r, field = cd.m, cd.r, cd.field
    npar = _sym_basis(r, field).shape[0]
    X = matrix_from_params(x[:(m + 1) * npar].reshape(m + 1, npar), r, field)
    if field == "real":
        X = X.real
    rho, c3, ge = cd.scale["rho"], cd.scale["c3"], cd.scale["gamma_e"]
    e0 = np.zeros(r, X.dtype)
    e0[0] = 1.0
    out = []
    vals, zs = _trs_max_batch(X[:m] - ge * X[m], np.broadcast_to(e0, (m, r)), rho)
    for a, (val, z) in enumerate(zip(vals, zs)):
        if val > c3 * (1.0 + rel_tol):
            d = z - e0
            nd = float(np.linalg.norm(d))
            if nd > rho:
                z = e0 + d * (rho / nd)
            z = e0 + (z - e0) * (1.0 - 1e-12)
            out.append((a, z.real if field == "real" else z))
    return out


def with_c3_cuts(cd: ConicData, cuts: list) -> ConicData:
    """``cd`` with one linear row z^H (X_a - Gamma_e X_e) z <= c3 per cut (a, z) added to
    its linear block (C3 at the ball point e_0 + rho u: a relaxation of the LMI)."""
    if not cuts:
        return cd
    import dataclasses
    npar = _sym_basis(cd.r, cd.field).shape[0]
    ie, ge = cd.m * npar, cd.scale["gamma_e"]
    rows = np.zeros((len(cuts), cd.A.shape[1]))
    for i, (a, z) in enumerate(cuts):
        cv = _coeffs(np.outer(z, np.conj(z)), cd.field)
        rows[i, a * npar:(a + 1) * npar] = cv
        rows[i, ie:ie + npar] = -ge * cv
    A = cd.A.tocsr()
    A2 = sp.vstack([A[:cd.n_lin], _sparse(rows), A[cd.n_lin:]]).tocsc()
    b2 = np.r_[cd.b[:cd.n_lin], np.full(len(cuts), cd.scale["c3"]), cd.b[cd.n_lin:]]
    return dataclasses.replace(cd, A=A2, b=b2, n_lin=cd.n_lin + len(cuts))
