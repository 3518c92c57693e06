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
  power, so the root is bracketed and bisected);
* ``c4_binds`` = an_c4_w > an_jam_w.

Defined for ISJC slots that serve somebody; the separate baseline meets C4 with its own
probing sub-slot, and an AN-only slot jams nobody, so both report NaN / None.
"""

from __future__ import annotations

import math

import numpy as np

from ..sensing import required_snr
from .problem import SlotProblem
from .verify import worst_case_leakage_sinr

#: relative accuracy of the bisection on the jamming power
JAM_RTOL = 1e-4

NONE = {"s_min": math.nan, "an_c4_w": math.nan, "an_jam_w": math.nan, "c4_binds": None}


def _leak_ok(problem: SlotProblem, w_users, users, w_e) -> bool:
    g = problem.gamma_leak
    return all(worst_case_leakage_sinr(problem, w_users[k], w_e)[0] <= g for k in users)


def jamming_power(problem: SlotProblem, w_users, users, w_e) -> float:
    """Smallest t ||w_e||^2 (t >= 0) with C3 met on the beam w_e for every user in ``users``."""
    p = float(np.sum(np.abs(w_e) ** 2))
    if p <= 0.0:
        return math.inf
    if _leak_ok(problem, w_users, users, np.zeros_like(w_e)):
        return 0.0
    lo, hi = 0.0, 1.0
    while not _leak_ok(problem, w_users, users, math.sqrt(hi) * w_e):
        lo, hi = hi, 2.0 * hi
        if hi > 1e12:
            return math.inf
    while hi - lo > JAM_RTOL * hi:
        mid = 0.5 * (lo + hi)
        if _leak_ok(problem, w_users, users, math.sqrt(mid) * w_e):
            hi = mid
        else:
            lo = mid
    return hi * p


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
    return {"s_min": s_min, "an_c4_w": float(an_c4), "an_jam_w": float(an_jam),
            "c4_binds": bool(an_c4 > an_jam)}
