"""Filter consistency: squared error, NEES, NIS and chi-square bands."""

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
