"""The suite's tolerance policy: what must be bit-exact, and what may move across machines.

- **One machine, bit-exact.**  Every seeded run: the same command twice, in two processes,
  gives the same bytes in every column but the wall-clock ones.
- **Across machines, at a measured tolerance.**  Another CPU makes OpenBLAS pick another
  kernel and numpy another SIMD level; each rounds floating sums in its own order, and the
  closed loop (beam -> echo -> tracker -> next beam) carries those last bits forward.
  ``python3 benchmarks/reproducibility.py`` reruns a seeded run under such changes and
  prints the spread per output; ``docs/calibration.md`` ("Reproducibility across
  machines") quotes it.  Each constant below is that spread times a margin of about five
  to ten, never widened to make a test pass.
- **Decisions** (schedules, statuses, integer columns) are exact unless a constant below
  allows flips; a near-tie can flip a schedule, and a test that compares long runs says how
  many it allows.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

#: The 16-slot reference run (``tests/data/reference_slots.parquet``) off the machine that
#: recorded it.  Measured: every float column within 1.9e-5 of its RMS and 1.7e-5 of its
#: value (the largest, an allocation column, under the Sandybridge BLAS kernel; 5.8e-6
#: between this machine's defaults and an earlier recording machine's), no schedule or
#: status changed.
REFERENCE_RTOL = 1e-4
#: schedule or status changes allowed in the 16-slot reference run off its machine
#: (measured: none under any of four arithmetic configurations)
REFERENCE_FLIPS = 0

#: Two equivalent problems (sigma_b^2 + 10 dB against paper_scale / 10), one machine: the
#: allocation's powers come from a robust *feasibility* solve, which fixes no power, so
#: they sit where the interior-point path stops, which the problem's scaling moves.
#: Measured over the first 20 slots of paper_intercept: largest relative difference in a
#: power or leakage 1.1e-3 (``p_info_w``, this machine's default kernel; 1.1e-4 and 1.6e-4
#: under the Sandybridge and Nehalem kernels).
AXES_POWER_RTOL = 1e-2
#: ... and of the tracker's floats, fed by the echo of those beams: at most 5.0e-5
#: (``est_vy``), 3.4e-5 (``nees``); C4's required SNR, 9.3e-6.
AXES_TRACK_RTOL = 3e-4


def scaled_close(a, b, rtol: float) -> bool:
    """``|a - b| <= rtol * (|b| + rms(b))``, NaN equal to NaN: relative, with the column's
    own size as the floor so that a value crossing zero is not read as a large change."""
    x, y = np.asarray(a, float), np.asarray(b, float)
    both = np.isfinite(x) & np.isfinite(y)
    if not np.array_equal(np.isnan(x), np.isnan(y)) or not np.array_equal(
            x[~np.isnan(x) & ~both], y[~np.isnan(y) & ~both]):
        return False
    if not both.any():
        return True
    rms = float(np.sqrt(np.mean(y[both] ** 2)))
    return bool(np.all(np.abs(x[both] - y[both]) <= rtol * (np.abs(y[both]) + rms)))


def decision_flips(a: pd.DataFrame, b: pd.DataFrame, columns) -> int:
    """Rows where any of the decision ``columns`` differ (NA equal to NA)."""
    diff = np.zeros(len(a), bool)
    for c in columns:
        x, y = a[c].reset_index(drop=True), b[c].reset_index(drop=True)
        same = (x == y).fillna(False).to_numpy(bool) | (x.isna() & y.isna()).to_numpy(bool)
        diff |= ~same
    return int(diff.sum())
