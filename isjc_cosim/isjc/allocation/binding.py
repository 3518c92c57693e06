"""Which constraint sets the AN power of a slot: C4 (sensing) or C3 (jamming).

The paper's mechanism for an interior optimum in MSE_max needs C4 to *bind*: the echo
that tracking asks for must cost more AN than jamming alone would send.  For one slot's
allocation, both powers are measured along the AN beam the allocator chose, w_e / ||w_e||:

* ``an_c4_w`` = ||w_e||^2 s_min / s(w_e), the AN power on that beam whose eq. (7) SNR
  s = snr_per_w |a^H w_e|^2 is the s_min of C4 (``sensing.required_snr``; the SNR is
  linear in the power along a fixed beam);
* ``an_jam_w``, the smallest AN power on that beam for which every scheduled user's
  worst-case leakage SINR over the uncertainty ball (C3,
  ``verify.worst_case_leakage_sinr``) is at most 2^R_Leakage - 1, with the users'
  beams as allocated (0 when C3 holds without AN; the leakage SINR decreases in the AN
  power, so each user's root is bracketed and found by Brent's method);
* ``c4_binds`` = an_c4_w > an_jam_w.

Defined for ISJC slots that serve somebody; the separate baseline meets C4 with its own
probing sub-slot, and an AN-only slot jams nobody, so both report NaN / None.  When the
allocated AN is below ``P_AN_FLOOR`` p_max its direction means nothing, and when no AN
power on that direction meets C3 (``an_jam_w`` = inf) there is nothing to compare:
``c4_binds`` is then None too.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq

from ..sensing.information import required_snr
from .problem import SlotProblem
from .verify import _span, _trs_max

#: relative accuracy of the root of each user's jamming power
JAM_RTOL = 1e-6

#: AN power below this share of p_max has no meaningful direction
P_AN_FLOOR = 1e-9

NONE = {"s_min": math.nan, "an_c4_w": math.nan, "an_jam_w": math.nan, "c4_binds": None}


def _c3_excess_on_beam(problem: SlotProblem, w_k, w_e):
    """t -> C3's excess (``verify.c3_excess``) for user beam w_k and AN sqrt(t) w_e.

    The trust-region maximum of h^H (w_k w_k^H - Gamma t w_e w_e^H) h over the ball is
    attained in h_hat + span{h_hat, w_k, w_e} (a step outside it spends radius for
    nothing), so each evaluation is a <= 3-dimensional problem."""
    s = np.linalg.norm(problem.h_be_hat)
    u = problem.h_be_hat / s
    rho = math.sqrt(max(problem.sigma_h2, 0.0)) / s
    f = s * math.sqrt(problem.m_e / problem.sigma_e2)
    # unit vectors: the span's rank cut is relative to the largest singular value
    V = _span(u, *(w / np.linalg.norm(w) for w in (w_k, w_e) if np.linalg.norm(w) > 0))
    c, wk, we = V.conj().T @ u, V.conj().T @ (w_k * f), V.conj().T @ (w_e * f)
    Pk, Pe = np.outer(wk, wk.conj()), np.outer(we, we.conj())
    g = problem.gamma_leak
    return lambda t: _trs_max(Pk - g * t * Pe, c, rho)[0] / g - 1.0


def jamming_power(problem: SlotProblem, w_users, users, w_e) -> float:
    """Smallest t ||w_e||^2 (t >= 0) with C3 met on the beam w_e for every user in ``users``.

    C3's excess for one user is a maximum of functions affine in t, decreasing: each
    user's root t_k is bracketed by doubling and found by Brent's method; t = max_k t_k."""
    p = float(np.sum(np.abs(w_e) ** 2))
    if p <= 0.0:
        return math.inf
    t = 0.0
    for k in users:
        excess = _c3_excess_on_beam(problem, w_users[k], w_e)
        if excess(t) <= 0.0:          # no AN, or an earlier user's t, already jams this one
            continue
        hi = max(2.0 * t, 1.0)
        while excess(hi) > 0.0:
            hi *= 2.0
            if hi > 1e12:
                return math.inf
        t = brentq(excess, t, hi, xtol=1e-300, rtol=JAM_RTOL)
        t = t * (1.0 + JAM_RTOL)      # the root's upper side: C3 met
    return t * p


def c4_binding(problem: SlotProblem, allocation) -> dict:
    """``s_min``, ``an_c4_w``, ``an_jam_w`` and ``c4_binds`` of one slot (module docstring)."""
    if getattr(allocation, "scheme", None) != "isjc" or not allocation.scheduled \
            or not math.isfinite(problem.mse_max):
        return dict(NONE)
    s_min = float(required_snr(problem.c_pred, problem.fisher_per_snr, problem.mse_max))
    w_e = np.asarray(allocation.w_e)
    p_an = float(np.sum(np.abs(w_e) ** 2))
    s = float(problem.snr_per_w * abs(np.vdot(problem.a_sense, w_e)) ** 2)
    if s_min == 0.0:
        an_c4 = 0.0
    elif s > 0.0:
        an_c4 = p_an * s_min / s
    else:
        an_c4 = math.inf
    an_jam = jamming_power(problem, np.asarray(allocation.w_users),
                           [int(k) for k in allocation.scheduled], w_e)
    decided = math.isfinite(an_jam) and p_an >= P_AN_FLOOR * problem.p_max
    return {"s_min": s_min, "an_c4_w": float(an_c4), "an_jam_w": float(an_jam),
            "c4_binds": bool(an_c4 > an_jam) if decided else None}
