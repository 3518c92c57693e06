"""Filter consistency: squared error, NEES, NIS, chi-square bands, and synthetic truths."""

from __future__ import annotations

import math

import numpy as np
from scipy.stats import chi2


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
    a = 0.5 * (1.0 - prob)
    n = int(n_runs)
    return float(chi2.ppf(a, dof * n) / n), float(chi2.ppf(1.0 - a, dof * n) / n)


# ------------------------------------------------------------------ synthetic truths
def cv_trajectory(x0, n: int, delta: float, accel_var: float, rng: np.random.Generator,
                  t0: float = 0.0):
    """A constant-velocity truth with the EKF's own process noise (eq. 10), as TruthStates.

    alpha[n] = F alpha[n-1] + v, v ~ N(0, Q_alpha) with Q_alpha from
    :func:`isjc_cosim.isjc.tracker.process_covariance` (``accel_var`` = q).
    """
    from ..truth import TruthState
    from .tracker import process_covariance, transition_matrix
    F = transition_matrix(delta)
    L = np.linalg.cholesky(process_covariance(delta, accel_var) + 1e-15 * np.eye(6))
    x = np.asarray(x0, float).copy()
    out = []
    for i in range(n):
        if i:
            x = F @ x + L @ rng.standard_normal(6)
        out.append(TruthState(t_s=t0 + i * delta, pos_enu=x[:3].copy(), vel_enu=x[3:].copy()))
    return out


def turn_trajectory(start, heading_deg: float, speed: float, legs, delta: float, z_rate=0.0):
    """A piecewise straight / coordinated-turn truth (exact kinematics) as TruthStates.

    ``legs`` is a list of (duration_s, turn_rate_dps): 0 is a straight leg, +/- a
    constant-rate turn (positive: clockwise seen from above).  Heading from north
    towards east.  Returns (states, turning) with ``turning`` a boolean per sample.
    """
    from ..truth import TruthState
    pos = np.asarray(start, float).copy()
    psi = math.radians(heading_deg)
    t, out, turning = 0.0, [], []
    sub = 20
    for dur, rate in legs:
        steps = int(round(dur / delta))
        w = math.radians(rate)
        for _ in range(steps):
            vel = np.array([speed * math.sin(psi), speed * math.cos(psi), z_rate])
            out.append(TruthState(t_s=t, pos_enu=pos.copy(), vel_enu=vel))
            turning.append(rate != 0.0)
            h = delta / sub
            for _ in range(sub):
                pos = pos + h * np.array([speed * math.sin(psi + 0.5 * w * h),
                                          speed * math.cos(psi + 0.5 * w * h), z_rate])
                psi += w * h
            t += delta
    return out, np.array(turning)
