"""A run's secrecy, from the per-slot counts of the true-channel scoring.

Each slot is scored against the truth by :func:`isjc_cosim.isjc.allocation.scoring.score`
(inside the slot loop): ``n_secure_true`` scheduled users with true rate >= R_min and
true leakage <= R_Leakage, ``n_leaking`` those whose true leakage exceeds R_Leakage.
Over a run (its slots table) two shares of the scheduled user-slots follow, defined here
once for the run summary, the assertions (:func:`isjc_cosim.testing.assert_secure`) and
the pages; they answer different questions:

* **secrecy outage** -- the E-UAV could decode: the true leakage exceeds R_Leakage.
  :func:`secrecy_outage_rate` = sum_n n_leaking[n] / sum_n n_scheduled[n], the
  summary's ``secrecy_outage_rate``.
* **insecure service** -- the user was not served securely: its true rate fell below
  R_min *or* its leakage exceeded R_Leakage.  :func:`insecure_service_rate` =
  1 - sum_n n_secure_true[n] / sum_n n_scheduled[n] = 1 - avg_secure_true /
  avg_scheduled.  It is never below the secrecy outage rate; the difference is the users
  the allocator promised R_min that the true channel did not give it.

Both are NaN when nobody was scheduled (the run says nothing of secrecy then).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

#: the slot columns each rate is computed from
OUTAGE_COLUMNS: tuple[str, ...] = ("n_scheduled", "n_leaking")
INSECURE_COLUMNS: tuple[str, ...] = ("n_scheduled", "n_secure_true")


def _share(count, n_scheduled) -> float:
    total = float(np.sum(np.asarray(n_scheduled, float)))
    return float(np.sum(np.asarray(count, float))) / total if total > 0 else float("nan")


def secrecy_outage_rate(slots: pd.DataFrame) -> float:
    """Share of the scheduled user-slots whose true leakage exceeded R_Leakage."""
    return _share(slots["n_leaking"], slots["n_scheduled"])


def insecure_service_rate(slots: pd.DataFrame) -> float:
    """Share of the scheduled user-slots not served securely (true rate < R_min or true
    leakage > R_Leakage)."""
    n = slots["n_scheduled"].to_numpy(float)
    return _share(n - slots["n_secure_true"].to_numpy(float), n)


def leaking_user_slots(runs: pd.DataFrame) -> np.ndarray:
    """Per run of a study's runs table: the scheduled user-slots whose true leakage
    exceeded R_Leakage (``secrecy_outage_rate`` times the scheduled user-slots)."""
    sched = (runs["avg_scheduled"] * runs["slots"]).to_numpy(float)
    rate = runs["secrecy_outage_rate"].to_numpy(float)
    return np.where(sched > 0, np.rint(np.nan_to_num(rate) * sched), 0.0)
