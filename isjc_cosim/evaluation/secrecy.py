"""The secrecy outage of a run, defined once for the summary, the assertions and the pages.

Every scheduled user of a slot is scored under the TRUE E-UAV channel
(:func:`isjc_cosim.isjc.allocation.scoring.score`): its true rate (eq. 3) against R_min
and its true leakage rate (eq. 4) against R_Leakage.  Two shares of the scheduled
user-slots follow, and they answer different questions:

* **secrecy outage** -- the E-UAV could decode: the true leakage exceeds R_Leakage
  (``n_leaking``).  :func:`secrecy_outage_rate` = sum_n n_leaking[n] / sum_n
  n_scheduled[n]; the summary's ``secrecy_outage_rate``.
* **insecure service** -- the user was not served securely: its true rate fell below
  R_min *or* its leakage exceeded R_Leakage (``n_scheduled - n_secure_true``).
  :func:`insecure_service_rate` = 1 - sum_n n_secure_true[n] / sum_n n_scheduled[n]
  = 1 - avg_secure_true / avg_scheduled.  It is never below the secrecy outage rate; the
  difference is the users the allocator promised R_min and the true channel did not
  give it.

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
