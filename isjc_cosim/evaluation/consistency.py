"""Filter consistency: squared error, NEES, NIS, ANEES and chi-square bands and tests."""

from __future__ import annotations

import numpy as np


def squared_error(x, x_true) -> float:
    """||alpha_hat - alpha||^2, the paper's posterior tracking MSE of one slot (Sec. 5)."""
    e = np.asarray(x, float) - np.asarray(x_true, float)
    return float(e @ e)


def nees(x, P, x_true) -> float:
    """Normalised estimation error squared e^T P^-1 e; chi-square with dim(x) dof if consistent."""
    e = np.asarray(x, float) - np.asarray(x_true, float)
    return float(e @ np.linalg.solve(P, e))


def nis(y, S) -> float:
    """Normalised innovation squared y^T S^-1 y; chi-square with dim(y) dof if consistent."""
    y = np.asarray(y, float)
    return float(y @ np.linalg.solve(S, y))


def chi2_band(dof: int, n_runs: int = 1, prob: float = 0.95) -> tuple[float, float]:
    """Two-sided ``prob`` band of the average of ``n_runs`` independent chi2(dof) values.

    n_runs * mean ~ chi2(n_runs * dof), so the band is chi2.ppf([a, 1-a], n dof) / n.
    """
    from scipy.stats import chi2   # imported here: scipy.stats costs ~0.7 s of start-up

    a = 0.5 * (1.0 - prob)
    n = int(n_runs)
    return float(chi2.ppf(a, dof * n) / n), float(chi2.ppf(1.0 - a, dof * n) / n)


def anees(nees_values, dof: int) -> float:
    """Average NEES normalised by the state dimension, mean(finite NEES) / dof (Li &
    Bar-Shalom's normalisation: 1 for a consistent filter); NaN with no finite value."""
    v = np.asarray(nees_values, dtype=float)
    v = v[np.isfinite(v)]
    return (float(v.mean()) if v.size else float("nan")) / dof


def time_average_test(values, dof: int, prob: float = 0.95) -> dict:
    """Bar-Shalom's single-run time-average test of n per-slot NEES (or NIS) values.

    n values of a consistent filter with independent slots sum to chi2(dof n), so their
    mean is compared with :func:`chi2_band` (dof, n, prob).  Returns ``n`` (finite
    values), ``mean``, ``band`` (of the mean), ``slot_band`` (of one value, chi2(dof)),
    ``inside`` (share of the values inside ``slot_band``) and ``verdict``: "inside",
    "above" (overconfident: errors larger than the covariance says) or "below"
    (pessimistic); ``n`` 0 gives NaNs and verdict None.
    """
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    n = int(v.size)
    if n == 0:
        nan = float("nan")
        return {"n": 0, "mean": nan, "band": (nan, nan), "slot_band": (nan, nan),
                "inside": nan, "verdict": None}
    mean = float(v.mean())
    lo, hi = chi2_band(dof, n, prob)
    plo, phi = chi2_band(dof, 1, prob)
    return {"n": n, "mean": mean, "band": (lo, hi), "slot_band": (plo, phi),
            "inside": float(np.mean((v >= plo) & (v <= phi))),
            "verdict": "inside" if lo <= mean <= hi else "above" if mean > hi else "below"}
