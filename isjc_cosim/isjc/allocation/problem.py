"""The data of one slot's allocation problem (16)/(17), shared by every solver.

Everything here is known to the I-UAV at the start of slot n: the ground users'
channels, the predicted E-UAV channel and its uncertainty radius, and what the
tracking constraint C4 needs (prediction covariance and the Fisher information per
unit of sensing SNR).  No truth enters a :class:`SlotProblem`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class SlotProblem:
    """Inputs of the per-slot problem, physical units.

    Attributes
    ----------
    h_users : (K, Nt) complex
        h_{b,k}, I-UAV -> GU k channels (paper Sec. 2).
    h_be_hat : (Nt,) complex
        Predicted I-UAV -> E-UAV channel h_be[n|n-1], eq. (12).
    sigma_h2 : float
        Uncertainty radius: ||Delta h_be||^2 <= sigma_h^2 (Sec. 3.3).
    a_sense : (Nt,) complex
        Predicted transmit steering vector A_tx(theta_hat, phi_hat) in eq. (7).
    snr_per_w : float
        Predicted MF output SNR per unit |a^H w_e|^2, i.e. SNR = snr_per_w |a^H w_e|^2
        (eq. 7 evaluated at the predicted distance).
    c_pred : (6, 6)
        C_e[n|n-1], eq. (11).
    fisher_per_snr : (6, 6)
        J with C_hat^-1 = C_e[n|n-1]^-1 + SNR * J, eq. (14); J = G^T (SNR Q_beta)^+ G.
    p_max, r_min, r_leakage, sigma_k2, sigma_e2, m_e, mse_max
        Paper constants (W, bit/s/Hz, W, MRC gain, C4 bound).
        ``mse_max = inf`` drops C4/C5 (the separate-sensing baseline's
        communication sub-slot, see baseline.py).
    """

    h_users: np.ndarray
    h_be_hat: np.ndarray
    sigma_h2: float
    a_sense: np.ndarray
    snr_per_w: float
    c_pred: np.ndarray
    fisher_per_snr: np.ndarray
    p_max: float
    r_min: float
    r_leakage: float
    sigma_k2: float
    sigma_e2: float
    m_e: float
    mse_max: float
    meta: dict = field(default_factory=dict)

    @property
    def n_users(self) -> int:
        return self.h_users.shape[0]

    @property
    def n_tx(self) -> int:
        return self.h_users.shape[1]

    @property
    def gamma_min(self) -> float:
        """SINR target of C2: 2^R_min - 1."""
        return 2.0 ** self.r_min - 1.0

    @property
    def gamma_leak(self) -> float:
        """Leakage SINR bound of C3: 2^R_Leakage - 1."""
        return 2.0 ** self.r_leakage - 1.0


@dataclass
class FeasibilityResult:
    """Outcome of the fixed-user-set feasibility problem (17) for one user set."""

    users: tuple[int, ...]
    feasible: bool
    w_users: np.ndarray | None = None       # (len(users), Nt) recovered beamformers
    w_e: np.ndarray | None = None           # (Nt,) recovered AN beamformer
    W_users: np.ndarray | None = None       # (len(users), Nt, Nt) SDR solution
    W_e: np.ndarray | None = None           # (Nt, Nt)
    rank_one: bool | None = None
    eig_ratio: float | None = None          # max over users of lambda_2 / lambda_1
    status: str = ""                        # solver's own status text
    solve_s: float = 0.0
    n_solves: int = 1                       # conic programmes solved (0: a precheck decided)
    info: dict = field(default_factory=dict)
    # True when the solver raised or ended with a status
    # other than optimal/infeasible (e.g. optimal_inaccurate); the scheduler then falls
    # back to AN only for the whole slot (status "solver_failed").  When ``w_users`` /
    # ``w_e`` are None on a feasible result the scheduler recovers them from W_users /
    # W_e with recovery.recover_beamformers.
    solver_failed: bool = False
    # True when an allocation deadline cut the solve: the set is undecided, not infeasible
    deadline_hit: bool = False
