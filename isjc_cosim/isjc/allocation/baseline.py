"""The separate-sensing baseline the paper compares with (Sec. 5, "separate jamming and sensing").

Reading used (docs/model.md): each slot is split in time.

* A sensing sub-slot of share rho: all power p_max on a probing beam towards the
  predicted E-UAV, w_s = sqrt(p_max) a / ||a||; the matched filter integrates only
  rho of the slot, so its gain, and the eq. (7) SNR, are scaled by rho:
  SNR_s = rho snr_per_w p_max ||a||^2.  rho is the smallest share meeting C4:
  rho = s_min / (snr_per_w p_max ||a||^2), s_min = ``sensing.required_snr``.
* A communication sub-slot of share 1 - rho carrying information and jamming (C1-C3,
  no C4: that AN's echo is not used).  Rates and leakage are both slot averages, so the
  per-symbol targets are scaled: SINR target 2^(R_min/(1-rho)) - 1 and leakage bound
  2^(R_Leakage/(1-rho)) - 1 (the E-UAV hears the data only in 1 - rho of the slot).
  ``leakage="per_symbol"`` keeps the leakage bound 2^R_Leakage - 1 unscaled (what
  the E-UAV learns per symbol while the data flows; scored the same way), a reading
  that does not credit the baseline for its silent sensing share.

If C4 cannot be met even with rho = 1 (or rho = 1 exactly) the whole slot senses and
no user is served (status ``an_only``, rho = 1).  If the communication part schedules
nobody, its fallback is the MRT AN of :func:`scheduling.an_only`.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ...errors import InputError
from ..interfaces import Allocation
from ..physics.channel import mrt_beam
from ..sensing.information import required_snr
from .problem import SlotProblem
from .scheduling import an_only, schedule
from .verify import predicted_mse


def probe_beam(problem: SlotProblem) -> np.ndarray:
    """w_s = sqrt(p_max) a / ||a||: all power on the predicted E-UAV direction."""
    return mrt_beam(problem.a_sense, problem.p_max)


def probe_snr(problem: SlotProblem) -> float:
    """eq. (7) SNR of the probing beam over a whole slot: snr_per_w p_max ||a||^2."""
    return float(problem.snr_per_w * problem.p_max * np.real(np.vdot(problem.a_sense, problem.a_sense)))


def sensing_share(problem: SlotProblem) -> float:
    """rho, the smallest sensing share meeting C4 (inf when no share in [0, 1] does)."""
    s_min = required_snr(problem.c_pred, problem.fisher_per_snr, problem.mse_max)
    rho = s_min / probe_snr(problem)
    return float(rho) if rho <= 1.0 else math.inf


def max_single_user_rate(problem: SlotProblem) -> float:
    """Upper bound on any user's rate: log2(1 + p_max max_k ||h_k||^2 / sigma_k^2).

    No beamformer does better (Cauchy-Schwarz, no interference, no AN), so a
    time-scaled target R_min / (1 - rho) above it makes the sub-slot's problem
    infeasible without any SDP (and keeps 2^(R_min/(1-rho)) from overflowing).
    """
    g = float(np.max(np.sum(np.abs(problem.h_users) ** 2, axis=1)))
    return math.log2(1.0 + problem.p_max * g / problem.sigma_k2)


LEAKAGE_READINGS = ("time_scaled", "per_symbol")


def communication_problem(problem: SlotProblem, rho: float,
                          leakage: str = "time_scaled") -> SlotProblem:
    """The 1 - rho sub-slot's problem: the rate target time-scaled, the leakage bound
    too unless ``leakage="per_symbol"``, C4 dropped (mse_max = inf)."""
    f = 1.0 - rho
    r_leak = problem.r_leakage / f if leakage == "time_scaled" else problem.r_leakage
    return dataclasses.replace(problem, r_min=problem.r_min / f, r_leakage=r_leak,
                               mse_max=math.inf, meta=dict(problem.meta, rho=rho))


def allocate_separate(problem: SlotProblem, *, solver: str = "clarabel", method: str = "fast",
                      search: str = "linear", rng: np.random.Generator | None = None,
                      feasibility=None, start_size: int | None = None,
                      deadline=None, leakage: str = "time_scaled") -> Allocation:
    """Baseline allocation of one slot (module docstring); ``start_size`` and
    ``deadline`` as in :func:`scheduling.schedule`, for the communication sub-slot;
    ``leakage``: the reading of the leakage bound (:data:`LEAKAGE_READINGS`)."""
    if leakage not in LEAKAGE_READINGS:
        raise InputError(f"unknown leakage reading {leakage!r} (expected one of "
                         f"{LEAKAGE_READINGS})", key="allocation.baseline_leakage")
    rho = sensing_share(problem)
    w_s = probe_beam(problem)
    kappa = probe_snr(problem)
    if not math.isfinite(rho) or rho >= 1.0:
        a = an_only(problem)
        rho_used = 1.0
    elif problem.r_min / (1.0 - rho) > max_single_user_rate(problem):
        a = an_only(problem)  # the short data sub-slot cannot carry R_min for anyone
        rho_used = rho
    else:
        a = schedule(communication_problem(problem, rho, leakage), solver=solver, method=method,
                     search=search, rng=rng, feasibility=feasibility,
                     start_size=start_size, deadline=deadline)
        rho_used = rho
    snr = rho_used * kappa
    a.scheme = "separate"
    a.rho = rho_used
    a.leakage_share = None if leakage == "time_scaled" else 1.0
    a.w_sense = w_s
    a.sense_gain = rho_used
    a.sensing_snr = snr
    a.pred_mse = predicted_mse(problem, snr)
    return a
