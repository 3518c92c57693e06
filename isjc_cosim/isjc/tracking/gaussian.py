"""Gaussian moments the filters share: sigma points, their sample moments, and the
moment-matched mixture (the IMM's combination)."""

from __future__ import annotations

import numpy as np

from ..sensing.information import covariance_factor


def factor(C):
    """L L^T = C: Cholesky, or the eigendecomposition's factor where C is singular."""
    try:
        return np.linalg.cholesky(C)
    except np.linalg.LinAlgError:
        return covariance_factor(C)


def sigma_points(x, P, lam: float):
    """Symmetric sigma points x, x +/- columns of sqrt((n + lam) P), and their weights."""
    n = len(x)
    L = factor((n + lam) * 0.5 * (P + P.T))
    X = np.vstack([x, x + L.T, x - L.T])
    w = np.full(2 * n + 1, 0.5 / (n + lam))
    w[0] = lam / (n + lam)
    return X, w


def sample_moments(wm, wc, Y):
    """Mean (weights ``wm``) and covariance (weights ``wc``) of sigma points ``Y``."""
    m = wm @ Y
    d = Y - m
    P = (wc[:, None] * d).T @ d
    return m, 0.5 * (P + P.T)


def moment_match(weights, means, covs):
    """Mean and covariance of a Gaussian mixture (the IMM's combination)."""
    w = np.asarray(weights, float)
    m = np.asarray(means, float)
    x = w @ m
    d = m - x
    P = np.einsum("i,ijk->jk", w, np.asarray(covs, float)) + (w[:, None] * d).T @ d
    return x, 0.5 * (P + P.T)

