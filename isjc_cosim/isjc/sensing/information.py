"""C4's information maths (eq. 18): the Fisher term J of the predicted posterior
C_hat^-1 = C_pred^-1 + SNR J, the posterior covariance and its trace Tr(C_hat) (C4's
left side), and the smallest sensing SNR meeting C4.

J = G^T Q0^+ G with Q0 = SNR Q_beta (:mod:`~isjc_cosim.isjc.sensing.measurement`): the
pseudo-inverse of the rank-deficient noise covariance, in closed form.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq

from .measurement import SensingConstants, angle_terms, measurement_jacobian


def whitened_rows(alpha, q_b, consts: SensingConstants, fc: float) -> np.ndarray:
    """(4, 6) rows H with H^T H = G^T (SNR Q_beta)^+ G: tau, nu, theta, phi per unit SNR."""
    G = measurement_jacobian(alpha, q_b, fc)
    s, c, cphi = angle_terms(alpha, q_b)
    return np.vstack([G[0] / math.sqrt(consts.c_tau),
                      G[1] / math.sqrt(consts.c_nu),
                      (c * G[2] - s * G[3]) / math.sqrt(consts.c_theta),
                      G[4] / (cphi * math.sqrt(consts.c_phi))])


def fisher_per_snr(alpha, q_b, consts: SensingConstants, fc: float) -> np.ndarray:
    """J (6, 6) with C_hat^-1 = C_pred^-1 + SNR J, eq. (18) with Q_hat = Q0 / SNR.

    J = G^T Q0^+ G (pseudo-inverse of the rank-deficient Q0 = SNR Q_beta, evaluated at
    the predicted state), computed in closed form from :func:`whitened_rows`.
    """
    H = whitened_rows(alpha, q_b, consts, fc)
    return H.T @ H


def covariance_factor(c):
    """L with L L^T = C from the symmetric eigendecomposition (robust to near-singular C)."""
    C = 0.5 * (np.asarray(c, float) + np.asarray(c, float).T)
    lam, V = np.linalg.eigh(C)
    return V * np.sqrt(np.clip(lam, 0.0, None))[None, :]


def _mse_terms(c_pred, J):
    """w, mu with Tr((C^-1 + s J)^-1) = sum_i w_i / (1 + s mu_i)."""
    L = covariance_factor(c_pred)
    M = L.T @ (0.5 * (J + J.T)) @ L
    mu, U = np.linalg.eigh(M)
    mu = np.clip(mu, 0.0, None)
    mu[mu <= 1e-12 * max(mu.max(), 1e-300)] = 0.0
    w = np.sum((L @ U) ** 2, axis=0)
    return w, mu


def posterior_mse(c_pred, J, snr) -> float:
    """Tr(C_hat) = Tr((C_pred^-1 + SNR J)^-1), eq. (18) (C4's left side)."""
    w, mu = _mse_terms(c_pred, J)
    return float(np.sum(w / (1.0 + snr * mu)))


def posterior_covariance(c_pred, J, snr) -> np.ndarray:
    """C_hat = (C_pred^-1 + SNR J)^-1, eq. (18), as L (I + SNR L^T J L)^-1 L^T with L L^T = C_pred."""
    L = covariance_factor(c_pred)
    mu, U = np.linalg.eigh(L.T @ (0.5 * (J + J.T)) @ L)
    B = L @ U                                   # in the eigenbasis: robust for huge SNR
    return (B / (1.0 + snr * np.clip(mu, 0.0, None))[None, :]) @ B.T


def required_snr(c_pred, J, mse_max: float) -> float:
    """Smallest SNR s with Tr((C_pred^-1 + s J)^-1) <= MSE_max (C4 of eq. 17 via eq. 18).

    Only the SNR depends on the AN beamformer, and the trace is decreasing in s, so
    C4 <=> s >= s_min.  Returns 0 when C4 holds without sensing and ``inf`` when even
    s -> inf cannot meet it (the unobserved directions of C_pred alone exceed MSE_max).
    Root found by Brent's method on log s between exact brackets.
    """
    w, mu = _mse_terms(c_pred, J)
    total = float(w.sum())
    if total <= mse_max:
        return 0.0
    pos = mu > 0
    floor = float(w[~pos].sum())
    if floor >= mse_max:
        return math.inf
    lo = (total - mse_max) / float(np.sum(w * mu))          # f(lo) >= mse_max
    hi = float(np.sum(w[pos] / mu[pos])) / (mse_max - floor)  # f(hi) <= mse_max
    if hi <= lo:
        return hi

    def f(x):
        s = math.exp(x)
        return float(np.sum(w / (1.0 + s * mu))) - mse_max

    x = brentq(f, math.log(lo), math.log(hi), xtol=1e-13, rtol=1e-12)
    return math.exp(x)
