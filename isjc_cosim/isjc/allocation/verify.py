"""Independent numpy checks of C1-C4 on recovered beamformers (paper eq. (16)/(17)),
and on the SDR matrices of a conic solution (:func:`sdr_residuals`).

Nothing here uses a conic solver: the rates are evaluated from eqs. (3)/(4), the
worst-case leakage over the uncertainty ball ||Delta h_be||^2 <= sigma_h^2 is found
by solving the trust-region subproblem exactly (secular equation), and C4 from the
closed form C_hat = (C_e[n|n-1]^-1 + SNR J)^-1 of eq. (14).

Residual convention: every residual is *relative* and <= 0 when the constraint holds;
a recovered allocation passes when every residual is <= ``VERIFY_TOL`` (1e-6).

* C1: (sum ||w_k||^2 + ||w_e||^2) / p_max - 1
* C2: 1 - SINR_k / Gamma, per scheduled user (Gamma = 2^R_min - 1)
* C3: max_{ball} SINR_e^k / Gamma_e - 1, per scheduled user (Gamma_e = 2^R_Leakage - 1),
  the maximum over the ball found exactly (trust-region subproblem + Dinkelbach)
* C4: Tr(C_hat) / MSE_max - 1 (only when MSE_max is finite)

The models (reference and fast) tighten their constraints by ``MODEL_MARGIN`` so that
solver tolerance and rank-one truncation do not push a recovered solution past
``VERIFY_TOL``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import brentq

from ..physics.channel import sinr_leakage, sinr_user
from .problem import SlotProblem

#: relative tolerance of the numpy verification ("no constraint violated beyond 1e-6")
VERIFY_TOL = 1e-6
#: relative tightening of C1-C4 inside the conic models (reference and fast paths share it)
MODEL_MARGIN = 1e-5


# ------------------------------------------------------------------ C4 (eq. 14)

def predicted_mse(problem: SlotProblem, snr: float) -> float:
    """Tr(C_hat_e[n]) with C_hat^-1 = C_e[n|n-1]^-1 + SNR J (eq. 14), C4's left side."""
    from ..sensing.information import posterior_mse
    return float(posterior_mse(problem.c_pred, problem.fisher_per_snr, float(snr)))


def sensing_snr(problem: SlotProblem, w_e: np.ndarray) -> float:
    """Predicted MF output SNR of eq. (7) delivered by the AN beamformer w_e."""
    return float(problem.snr_per_w * abs(np.vdot(problem.a_sense, w_e)) ** 2)


# ------------------------------------------------------------------ rates (eqs. 3, 4)

def user_sinrs(problem: SlotProblem, users, w_users: np.ndarray, w_e: np.ndarray,
               h_users: np.ndarray | None = None) -> np.ndarray:
    """SINR of each user in ``users`` (eq. 3); ``w_users`` rows align with ``users``."""
    H = problem.h_users if h_users is None else h_users
    users = list(users)
    if not users:
        return np.zeros(0)
    return sinr_user(H[users], w_users, w_e, problem.sigma_k2)


def leakage_sinr(problem: SlotProblem, h_be: np.ndarray, w_k: np.ndarray, w_e: np.ndarray) -> float:
    """SINR inside eq. (4): M_e |h^H w_k|^2 / (M_e |h^H w_e|^2 + sigma_e^2)."""
    return float(sinr_leakage(h_be, w_k[None, :], w_e, problem.m_e, problem.sigma_e2)[0])


def _trs_max(B: np.ndarray, c: np.ndarray, rho: float) -> tuple[float, np.ndarray]:
    """max z^H B z over ||z - c|| <= rho (B Hermitian); returns (value, maximiser).

    One problem at a time, in plain floats (Brent's method on the secular equation):
    cheaper per call than :func:`_trs_max_batch` for the callers that solve one problem
    after another (the C4-binding root search, the SDR residuals); a unit test checks
    that the two agree.

    In B's eigenbasis (B = Q diag(mu) Q^H, z = Q y) the KKT point is
    y_i = eta c_i / (eta - mu_i) with eta >= max(mu_max, 0) solving the secular equation
    sum |c_i|^2 mu_i^2 / (eta - mu_i)^2 = rho^2; the hard case (top eigenvector
    orthogonal to c) fills the radius along that eigenvector.
    """
    mu, Q = np.linalg.eigh(0.5 * (B + B.conj().T))
    cy = Q.conj().T @ c
    mu_max = mu[-1]
    lo = max(mu_max, 0.0)
    w2 = np.abs(cy) ** 2 * mu ** 2

    terms = [(float(a), float(m)) for a, m in zip(w2, mu) if a > 0]

    def phi(eta):
        # plain floats: called ~10 times per root on <= 3 terms (worst_case_leakage_sinr)
        return sum(a / (eta - m) ** 2 if eta != m else math.inf for a, m in terms)

    scale = max(abs(mu).max(), 1e-300)
    if rho <= 0:
        y = cy
    else:
        eps = 1e-13 * scale
        if phi(lo + eps) <= rho ** 2:
            # interior (mu_max <= 0) or hard case: eta = lo
            eta = lo
            with np.errstate(divide="ignore", invalid="ignore"):
                y = np.where(np.abs(eta - mu) > eps, eta * cy / (eta - mu), cy)
            if mu_max > 0:
                rest = rho ** 2 - float(np.sum(np.abs(y - cy) ** 2))
                if rest > 0:
                    top = int(np.argmax(mu))
                    y = y.copy()
                    # add along the top eigenvector, same phase as its current entry
                    ph = y[top] / abs(y[top]) if abs(y[top]) > 0 else 1.0
                    y[top] = y[top] + ph * math.sqrt(rest)
        else:
            a, b = lo + eps, lo + math.sqrt(float(w2.sum())) / rho + scale + eps
            while phi(b) > rho ** 2:
                b = lo + 2 * (b - lo)
            # phi is convex decreasing on (lo, inf): solve 1/sqrt(phi) = 1/rho (nearly linear)
            eta = brentq(lambda e: 1.0 / math.sqrt(phi(e)) - 1.0 / rho, a, b,
                         xtol=1e-15 * b, rtol=1e-15, maxiter=200)
            y = eta * cy / (eta - mu)
    z = Q @ y
    return float(np.real(np.vdot(z, B @ z))), z


def _trs_max_batch(B: np.ndarray, c: np.ndarray, rho: float) -> tuple[np.ndarray, np.ndarray]:
    """max z^H B_i z over ||z - c_i|| <= rho for a stack B (m, d, d) Hermitian, c (m, d);
    returns (values (m,), maximisers (m, d)).

    In B's eigenbasis (B = Q diag(mu) Q^H, z = Q y) the KKT point is
    y_i = eta c_i / (eta - mu_i) with eta >= max(mu_max, 0) solving the secular equation
    phi(eta) = sum |c_i|^2 mu_i^2 / (eta - mu_i)^2 = rho^2; the hard case (top
    eigenvector orthogonal to c) fills the radius along that eigenvector.  The root is
    found for the whole stack at once by Newton's method on 1/sqrt(phi(eta)) = 1/rho,
    a concave increasing function of eta (Moré and Sorensen, 1983), started left of the
    root (at the largest root of a single term), so the iterates rise monotonically to
    it; stopped at a step of 1e-15 eta.
    """
    B = np.asarray(B)
    c = np.asarray(c)
    mu, Q = np.linalg.eigh(0.5 * (B + np.conj(np.swapaxes(B, -1, -2))))
    cy = np.einsum("mji,mj->mi", Q.conj(), c)                  # Q^H c
    mu_max = mu[:, -1]
    lo = np.maximum(mu_max, 0.0)
    w2 = np.abs(cy) ** 2 * mu ** 2
    scale = np.maximum(np.abs(mu).max(axis=1), 1e-300)
    eps = 1e-13 * scale
    y = cy.copy()
    if rho > 0:
        a = lo + eps
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(w2 > 0, w2 / (a[:, None] - mu) ** 2, 0.0)
        sec = ~(t.sum(axis=1) <= rho ** 2)      # the secular root lies right of lo
        for i in np.flatnonzero(~sec):          # interior (mu_max <= 0) or hard case: eta = lo
            eta = lo[i]
            with np.errstate(divide="ignore", invalid="ignore"):
                yi = np.where(np.abs(eta - mu[i]) > eps[i], eta * cy[i] / (eta - mu[i]), cy[i])
            if mu_max[i] > 0:
                rest = rho ** 2 - float(np.sum(np.abs(yi - cy[i]) ** 2))
                if rest > 0:
                    top = int(np.argmax(mu[i]))
                    # add along the top eigenvector, same phase as its current entry
                    ph = yi[top] / abs(yi[top]) if abs(yi[top]) > 0 else 1.0
                    yi[top] = yi[top] + ph * math.sqrt(rest)
            y[i] = yi
        if sec.any():
            # rows of the secular case only: there eta > mu_max, so every eta - mu_i > 0
            # and phi > 0 (no masks needed inside the loop)
            W2, MU, cs = w2[sec], mu[sec], cy[sec]
            # start at the largest one-term root mu_i + |c_i mu_i| / rho: each term alone
            # is at most rho^2 at the root, so it lies left of the root
            eta = np.maximum(a[sec], (MU + np.sqrt(W2) / rho).max(axis=1))
            for _ in range(100):
                d = eta[:, None] - MU
                tt = W2 / (d * d)
                phi = tt.sum(axis=1)
                # Newton on phi^-1/2 = 1/rho: (1/rho - phi^-1/2) / (phi^-3/2 sum tt/d)
                step = np.maximum((1.0 / rho - phi ** -0.5) * phi ** 1.5 / (tt / d).sum(axis=1),
                                  0.0)
                eta = eta + step
                if (step <= 1e-15 * eta).all():
                    break
            y[sec] = eta[:, None] * cs / (eta[:, None] - MU)
    z = np.einsum("mij,mj->mi", Q, y)
    val = np.einsum("mi,mij,mj->m", z.conj(), B, z).real
    return val, z


def worst_case_leakage_sinr(problem: SlotProblem, w_k: np.ndarray, w_e: np.ndarray,
                            h_be_hat: np.ndarray | None = None, sigma_h2: float | None = None,
                            ) -> tuple[float, np.ndarray]:
    """max over ||h - h_be_hat||^2 <= sigma_h^2 of the leakage SINR of eq. (4), and the
    maximiser (one user of :func:`worst_case_leakage_sinrs`)."""
    g, h = worst_case_leakage_sinrs(problem, np.asarray(w_k)[None], w_e, h_be_hat, sigma_h2)
    return float(g[0]), h[0]


def worst_case_leakage_sinrs(problem: SlotProblem, w_users: np.ndarray, w_e: np.ndarray,
                             h_be_hat: np.ndarray | None = None,
                             sigma_h2: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """For each row w_k of ``w_users``: the maximum over ||h - h_be_hat||^2 <= sigma_h^2
    of the leakage SINR of eq. (4), and the maximiser h (rows).

    The ratio's maximum Gamma* is the smallest Gamma with
    max_ball h^H (w_k w_k^H - Gamma w_e w_e^H) h <= Gamma sigma_e^2 / M_e
    (the C3 constraint family); found by Dinkelbach's iteration with the exact
    trust-region maximum (:func:`_trs_max_batch`) at each step, all users at once.
    """
    h0 = problem.h_be_hat if h_be_hat is None else h_be_hat
    s2 = problem.sigma_h2 if sigma_h2 is None else sigma_h2
    W = np.asarray(w_users, complex)
    m, n = W.shape
    s = np.linalg.norm(h0)
    rho = math.sqrt(max(s2, 0.0)) / s
    # unit-free: h = s z, ||z - u|| <= rho; SINR = |z^H wk|^2 / (|z^H we|^2 + 1).  Only the
    # part of z in span{u, w_k, w_e} changes the ratio, and a step outside it spends radius
    # for nothing, so the maximiser lies in u + that span: solved in its (<= 3-dim) basis V.
    f = s * math.sqrt(problem.m_e / problem.sigma_e2)
    u0 = h0 / s
    Us, sv, _ = np.linalg.svd(np.stack([np.broadcast_to(u0, (m, n)), W,
                                        np.broadcast_to(w_e, (m, n))], axis=-1),
                              full_matrices=False)
    # the rank cut of :func:`_span`, user by user; users of one rank are solved together
    rank = np.where(sv[:, 0] > 0, np.sum(sv > 1e-12 * sv[:, :1], axis=1), 1)
    g_out = np.empty(m)
    h_out = np.empty((m, n), complex)
    for d in np.unique(rank):
        sel = np.flatnonzero(rank == d)
        V = Us[sel, :, :d]
        Vh = np.conj(np.swapaxes(V, -1, -2))
        u = Vh @ u0
        wk = np.einsum("mij,mj->mi", Vh, W[sel] * f)
        we = Vh @ (w_e * f)
        Pk = wk[:, :, None] * wk[:, None, :].conj()
        Pe = we[:, :, None] * we[:, None, :].conj()

        # Dinkelbach: g <- N(z*)/D(z*) with z* the exact maximiser of N - g D on the ball;
        # g increases monotonically to the global maximum of the ratio.
        z = u.copy()
        g = ratio_rows(z, wk, we)
        live = np.ones(len(sel), bool)
        for _ in range(100):
            val, z_new = _trs_max_batch(Pk - g[:, None, None] * Pe, u, rho)
            g_new = ratio_rows(z_new, wk, we)
            live &= ~(val - g <= 1e-13 * np.maximum(g, 1e-300)) & (g_new > g)
            if not live.any():
                break
            z = np.where(live[:, None], z_new, z)
            g = np.where(live, g_new, g)
        h = s * np.einsum("mij,mj->mi", V, z)
        h_out[sel] = h
        g_out[sel] = [leakage_sinr(problem, h[j], W[sel[j]], w_e) for j in range(len(sel))]
    return g_out, h_out


def ratio_rows(z: np.ndarray, wk: np.ndarray, we: np.ndarray) -> np.ndarray:
    """|z^H w_k|^2 / (|z^H w_e|^2 + 1) row by row (the unit-free leakage SINR)."""
    return (np.abs(np.einsum("mi,mi->m", z.conj(), wk)) ** 2
            / (np.abs(np.einsum("mi,mi->m", z.conj(), we)) ** 2 + 1.0))


def _span(*vecs: np.ndarray) -> np.ndarray:
    """Orthonormal basis (columns) of span{vecs}, numerically rank-revealing (SVD)."""
    U, sv, _ = np.linalg.svd(np.column_stack(vecs), full_matrices=False)
    return U[:, sv > 1e-12 * sv[0]] if sv[0] > 0 else U[:, :1]


def c3_excess(problem: SlotProblem, w_k: np.ndarray, w_e: np.ndarray) -> float:
    """max_ball h^H (w_k w_k^H - Gamma_e w_e w_e^H) h - Gamma_e sigma_e^2 / M_e, relative.

    Returned in units of Gamma_e sigma_e^2 / M_e (<= 0 iff C3 holds); one exact
    trust-region solve, no bisection (used to screen candidates in recovery).
    """
    s = np.linalg.norm(problem.h_be_hat)
    u = problem.h_be_hat / s
    rho = math.sqrt(max(problem.sigma_h2, 0.0)) / s
    f = s * math.sqrt(problem.m_e / problem.sigma_e2)
    wk, we = w_k * f, w_e * f
    B = np.outer(wk, wk.conj()) - problem.gamma_leak * np.outer(we, we.conj())
    val, _ = _trs_max(B, u, rho)
    return val / problem.gamma_leak - 1.0


# ------------------------------------------------------------------ the whole check

@dataclass
class VerifyReport:
    """Relative residuals (<= 0 holds) of C1-C4 on recovered beamformers."""

    c1: float
    c2: np.ndarray
    c3: np.ndarray
    c4: float
    worst_leakage_rate: np.ndarray          # bit/s/Hz at the worst case on the ball
    rates: np.ndarray                       # bit/s/Hz, eq. (3)
    pred_mse: float
    tol: float = VERIFY_TOL
    worst_h: list = field(default_factory=list)

    @property
    def max_residual(self) -> float:
        vals = [self.c1, self.c4] + list(self.c2) + list(self.c3)
        vals = [v for v in vals if np.isfinite(v)]
        return float(max(vals)) if vals else -math.inf

    @property
    def ok(self) -> bool:
        return self.max_residual <= self.tol

    def failures(self) -> list[str]:
        out = []
        if self.c1 > self.tol:
            out.append(f"C1 {self.c1:.2e}")
        out += [f"C2[{j}] {v:.2e}" for j, v in enumerate(self.c2) if v > self.tol]
        out += [f"C3[{j}] {v:.2e}" for j, v in enumerate(self.c3) if v > self.tol]
        if self.c4 > self.tol:
            out.append(f"C4 {self.c4:.2e}")
        return out


def verify_allocation(problem: SlotProblem, users, w_users: np.ndarray, w_e: np.ndarray,
                      *, tol: float = VERIFY_TOL) -> VerifyReport:
    """Check C1-C4 of (16) for beamformers ``w_users`` (rows align with ``users``) and ``w_e``.

    C3 is checked at the analytic worst case on the uncertainty ball
    (:func:`worst_case_leakage_sinr`); C4 uses the SNR actually delivered by ``w_e``.
    """
    users = list(users)
    w_users = np.asarray(w_users, complex).reshape(len(users), problem.n_tx)
    w_e = np.asarray(w_e, complex)
    p = float(np.sum(np.abs(w_users) ** 2) + np.sum(np.abs(w_e) ** 2))
    c1 = p / problem.p_max - 1.0
    sinr = user_sinrs(problem, users, w_users, w_e)
    c2 = 1.0 - sinr / problem.gamma_min
    if users:
        g, H = worst_case_leakage_sinrs(problem, w_users, w_e)
    else:
        g, H = np.zeros(0), np.zeros((0, problem.n_tx), complex)
    c3 = g / problem.gamma_leak - 1.0
    leak = np.log2(1.0 + g)
    hs = list(H)
    mse = predicted_mse(problem, sensing_snr(problem, w_e))
    c4 = mse / problem.mse_max - 1.0 if math.isfinite(problem.mse_max) else -math.inf
    return VerifyReport(c1=c1, c2=c2, c3=c3, c4=c4, worst_leakage_rate=leak,
                        rates=np.log2(1.0 + sinr), pred_mse=mse, tol=tol, worst_h=hs)


# ------------------------------------------------------------------ SDR matrices

def sdr_residuals(problem: SlotProblem, users, W_users: np.ndarray, W_e: np.ndarray) -> dict:
    """Relative residuals (<= 0 holds) of C1-C4 on SDR matrices, checked in numpy.

    The conventions of the beamformer checks above: C1 power / p_max - 1;
    C2 1 - SINR_k / Gamma with traces h^H W h; C3 the worst-case leakage SINR over the
    full Nt-dimensional uncertainty ball (Dinkelbach on the exact trust-region maximum)
    / Gamma_e - 1; C4 Tr(C_hat) / MSE_max - 1 at the SNR a^H W_e a delivers.
    """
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
