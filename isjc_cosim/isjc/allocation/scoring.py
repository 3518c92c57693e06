"""Scoring one slot's allocation against the truth (docs/usage.md).

With the TRUE E-UAV channel h_be (true position from MAVLink, eq. (12) evaluated at the
truth, via ``channel.channel_vector``) the true rate (eq. 3) and the true leakage
(eq. 4) of every scheduled user are evaluated.  For the separate-sensing baseline both
are slot averages over the 1 - rho communication share (the same reading as its
constraints, see baseline.py); with ``allocation.baseline_leakage = "per_symbol"`` the
leakage is the rate while it transmits (``Allocation.leakage_share`` = 1).

``n_secure_true`` counts scheduled users with true rate >= R_min and true leakage
<= R_Leakage; ``n_leaking`` those whose true leakage exceeds R_Leakage, and
``secrecy_outage_rate_slot`` is their share of the scheduled users (0 when nobody is
scheduled).

Over a run, the secrecy outage and the insecure-service rate follow from these counts
(:mod:`isjc_cosim.evaluation.scoring`).
"""

from __future__ import annotations

import math

import numpy as np

from ..interfaces import Allocation
from ..physics.channel import leakage_rate, user_rate
from .problem import SlotProblem


def score(allocation: Allocation, problem: SlotProblem, h_be_true: np.ndarray,
          h_users_true: np.ndarray | None = None) -> dict:
    """True-channel figures of one slot.

    Parameters
    ----------
    allocation : the slot's :class:`Allocation`.
    problem : its :class:`SlotProblem` (constants; GU channels unless ``h_users_true``).
    h_be_true : (Nt,) true I-UAV -> E-UAV channel.

    Returns
    -------
    dict with n_secure_true, n_leaking, max_true_leakage, min_true_rate (bit/s/Hz; NaN
    when nobody is scheduled), secrecy_outage_rate_slot, and true_rates / true_leakage per scheduled user.
    """
    H = problem.h_users if h_users_true is None else h_users_true
    sched = list(allocation.scheduled)
    if not sched:
        return {"n_secure_true": 0, "n_leaking": 0, "max_true_leakage": math.nan, "min_true_rate": math.nan,
                "secrecy_outage_rate_slot": 0.0, "true_rates": [], "true_leakage": []}
    K = H.shape[0]
    u = np.zeros(K)
    u[sched] = 1.0
    f = 1.0 - float(allocation.rho)
    rates = f * user_rate(H, allocation.w_users, allocation.w_e, problem.sigma_k2, u)[sched]
    lf = f if allocation.leakage_share is None else float(allocation.leakage_share)
    leak = lf * leakage_rate(h_be_true, allocation.w_users, allocation.w_e, problem.m_e,
                            problem.sigma_e2, u)[sched]
    # tiny relative tolerance: a constraint met with equality must not count as an outage
    tol = 1e-9
    ok_rate = rates >= problem.r_min * (1 - tol)
    ok_leak = leak <= problem.r_leakage * (1 + tol)
    return {"n_secure_true": int(np.sum(ok_rate & ok_leak)), "n_leaking": int(np.sum(~ok_leak)),
            "max_true_leakage": float(leak.max()), "min_true_rate": float(rates.min()),
            "secrecy_outage_rate_slot": float(np.mean(~ok_leak)),
            "true_rates": rates.tolist(), "true_leakage": leak.tolist()}

