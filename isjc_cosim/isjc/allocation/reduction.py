"""Exact reductions of the fixed-user-set problem (17) before any conic programme.

Steps 1, 2 and 4 of :mod:`.fast` (the proofs are in its module docstring):

- **C4 as a scalar** (:func:`c4_sensing_fraction`): Tr((C_pred^-1 + s J)^-1) decreases in
  s, so C4 is a^H W_e a >= tau ||a||^2 p_max, one linear inequality.
- **Span reduction** (:func:`span_basis`): an orthonormal basis of the span of the K+1
  channels {h_be_hat, a_sense, h_k (k in S)}, h_be_hat first; W = B X B^H loses nothing.
- **Real coordinates** (:func:`_realify`, :func:`_exchange_unitary`): UPA steering
  vectors are conjugate-centro-symmetric, so a fixed unitary makes every channel real
  and X may be taken real symmetric.
"""

from __future__ import annotations

import numpy as np

from ..sensing.information import required_snr
from .problem import SlotProblem


def c4_sensing_fraction(problem: SlotProblem, margin: float = 0.0) -> float:
    """tau = s_min / (snr_per_w ||a||^2 p_max): the share of the MRT sensing SNR C4 needs.

    C4 (Tr C_hat <= MSE_max (1 - margin)) holds iff a^H W_e a >= tau ||a||^2 p_max;
    tau > 1 means C4 cannot be met at all.  MSE_max = inf gives tau = 0.
    """
    if not np.isfinite(problem.mse_max):
        return 0.0
    s_min = float(required_snr(problem.c_pred, problem.fisher_per_snr,
                               problem.mse_max * (1.0 - margin)))
    a2 = float(np.vdot(problem.a_sense, problem.a_sense).real)
    return s_min / (problem.snr_per_w * a2 * problem.p_max)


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
