"""Beamformer recovery from the SDR solution of (17) (paper Sec. 4.2, SDR approach).

Each W_k (and the AN's W_e) is checked for rank one by the ratio of its second to its
first eigenvalue.  The principal eigenvectors sqrt(lambda_1) v_1 are tried first (the
relaxation is tight when every ratio is at most ``RANK_TOL``; ``rank_one`` records it).
When they fail the numpy verification, the directions are kept and the powers
re-optimised (:func:`power_scan`: AN power scanned, user powers the C2 minimum, C1/C3/C4
checked exactly); if that fails too, Gaussian randomisation draws candidate directions
xi ~ CN(0, W) (seeded ``numpy.random.Generator``) and each gets the same power scan.
The first candidate that passes :func:`verify.verify_allocation` is kept (else the one
with the smallest largest residual, which the caller then rejects).

The caller (:mod:`scheduling`) reads ``Recovered.report`` and does not use a result
whose report fails.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from ..sensing.information import required_snr
from .problem import SlotProblem
from .verify import VerifyReport, c3_excess, verify_allocation

#: lambda_2 / lambda_1 at or below which a W is taken as rank one
RANK_TOL = 1e-6


@dataclass
class Recovered:
    w_users: np.ndarray          # (m, Nt)
    w_e: np.ndarray              # (Nt,)
    rank_one: bool               # every W_k and W_e rank one (within RANK_TOL)
    eig_ratio: float             # max over the W_k of lambda_2 / lambda_1
    eig_ratio_e: float           # lambda_2 / lambda_1 of W_e
    method: str                  # "principal" or "randomisation"
    report: VerifyReport | None = None
    info: dict = field(default_factory=dict)


def _eig_desc(W: np.ndarray):
    lam, V = np.linalg.eigh(0.5 * (W + W.conj().T))
    return lam[::-1], V[:, ::-1]


def eig_ratio(W: np.ndarray) -> float:
    """lambda_2 / lambda_1 of a Hermitian PSD matrix (0 for rank one, 1 for a tie)."""
    lam, _ = _eig_desc(W)
    if lam[0] <= 0:
        return 0.0
    return float(max(lam[1], 0.0) / lam[0]) if lam.size > 1 else 0.0


def principal_vector(W: np.ndarray) -> np.ndarray:
    """sqrt(lambda_1) v_1, the best rank-one approximation's beamformer."""
    lam, V = _eig_desc(W)
    return np.sqrt(max(lam[0], 0.0)) * V[:, 0]


def _sqrt_psd(W: np.ndarray) -> np.ndarray:
    lam, V = np.linalg.eigh(0.5 * (W + W.conj().T))
    return V * np.sqrt(np.clip(lam, 0.0, None))


def min_power_c2(problem: SlotProblem, users, dirs: np.ndarray, w_e: np.ndarray) -> np.ndarray | None:
    """Smallest powers p (per unit-norm direction) meeting C2 with equality; None if none."""
    users = list(users)
    H = problem.h_users[users]
    G = np.abs(np.conj(H) @ dirs.T) ** 2                 # G[k, j] = |h_k^H x_j|^2
    g = problem.gamma_min
    A = -g * G
    np.fill_diagonal(A, np.diag(G))
    b = g * (np.abs(np.conj(H) @ w_e) ** 2 + problem.sigma_k2)
    try:
        p = np.linalg.solve(A, b)
    except np.linalg.LinAlgError:
        return None
    if not np.all(np.isfinite(p)) or np.any(p <= 0):
        return None
    return p


def power_scan(problem: SlotProblem, users, dirs: np.ndarray, v_e: np.ndarray, *,
               p_e_hint: float | None = None, n_grid: int = 24):
    """Powers for fixed unit directions meeting C1-C4, or None.

    The AN power p_e is scanned (geometric grid from the C4 minimum, at least 1e-6
    p_max, to p_max, plus ``p_e_hint``); for each p_e the user powers are the C2
    minimum (:func:`min_power_c2`, SINR target raised by 1e-7 relative), and C1 and C3
    (one exact trust-region solve per user, :func:`verify.c3_excess`) are checked.
    Returns (w_users, w_e) of the feasible point with the least total power.
    """
    users = list(users)
    ae = float(problem.snr_per_w * abs(np.vdot(problem.a_sense, v_e)) ** 2)
    if math.isfinite(problem.mse_max):
        s_min = required_snr(problem.c_pred, problem.fisher_per_snr, problem.mse_max)
        if not math.isfinite(s_min) or ae <= 0:
            return None
        pe_min = max(s_min / ae * (1 + 1e-7), 1e-6 * problem.p_max)
    else:
        pe_min = 1e-6 * problem.p_max
    if pe_min > problem.p_max:
        return None
    grid = list(np.geomspace(pe_min, problem.p_max, n_grid))
    if p_e_hint is not None and pe_min <= p_e_hint <= problem.p_max:
        grid.append(float(p_e_hint))
    best = None
    bump = dataclasses.replace(problem, r_min=math.log2(1 + problem.gamma_min * (1 + 1e-7)))
    for pe in sorted(grid):
        w_e = math.sqrt(pe) * v_e
        p = min_power_c2(bump, users, dirs, w_e) if users else np.zeros(0)
        if p is None:
            continue
        total = float(p.sum() + pe)
        if total > problem.p_max * (1 - 1e-9):
            continue
        w = dirs * np.sqrt(p)[:, None]
        if all(c3_excess(problem, w[j], w_e) <= 0.0 for j in range(len(users))):
            if best is None or total < best[0]:
                best = (total, w, w_e)
    return None if best is None else best[1:]


def recover_beamformers(problem: SlotProblem, users, W_users: np.ndarray, W_e: np.ndarray, *,
                        rng: np.random.Generator | None = None, n_random: int = 30) -> Recovered:
    """Beamformers w_k, w_e from the SDR solution (module docstring)."""
    users = list(users)
    rng = rng if rng is not None else np.random.default_rng(0)
    ratios = [eig_ratio(W) for W in W_users]
    ratio_e = eig_ratio(W_e)
    r_users = max(ratios) if ratios else 0.0
    rank_one = r_users <= RANK_TOL and ratio_e <= RANK_TOL
    w0 = np.array([principal_vector(W) for W in W_users]).reshape(len(users), problem.n_tx)
    we0 = principal_vector(W_e)
    rep0 = verify_allocation(problem, users, w0, we0)
    if rep0.ok:
        return Recovered(w0, we0, rank_one, r_users, ratio_e, "principal", rep0)
    nt = problem.n_tx
    pe_hint = float(np.real(np.trace(W_e)))

    def unit(x):
        n = np.linalg.norm(x, axis=-1, keepdims=True)
        return np.where(n > 0, x / np.where(n > 0, n, 1.0), x)

    # 1) principal directions with re-optimised powers
    tries = [(unit(w0), unit(we0))]
    # 2) Gaussian randomisation xi ~ CN(0, W) for the directions
    S_users = [_sqrt_psd(W) for W in W_users]
    S_e = _sqrt_psd(W_e)
    for _ in range(n_random):
        z = (rng.standard_normal((len(users) + 1, nt))
             + 1j * rng.standard_normal((len(users) + 1, nt))) / np.sqrt(2)
        dirs = np.array([S @ zz for S, zz in zip(S_users, z[:-1])]).reshape(len(users), nt)
        tries.append((unit(dirs), unit(S_e @ z[-1])))
    best = (rep0.max_residual, w0, we0, rep0, "principal")
    for i, (dirs, v_e) in enumerate(tries):
        found = power_scan(problem, users, dirs, v_e, p_e_hint=pe_hint)
        if found is None:
            continue
        w, w_e = found
        rep = verify_allocation(problem, users, w, w_e)
        if rep.max_residual < best[0]:
            best = (rep.max_residual, w, w_e, rep, "principal_power" if i == 0 else "randomisation")
        if rep.ok:
            break
    _, w, w_e, rep, method = best
    return Recovered(w, w_e, rank_one, r_users, ratio_e, method, rep,
                     info={"n_tried": len(tries)})
