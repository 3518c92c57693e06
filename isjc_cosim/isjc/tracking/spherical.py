"""The echo's own coordinates for the spherical filter (``tracker.filter = "sukf"``): the
position as range, azimuth and elevation about the I-UAV, the velocity in the
line-of-sight frame, the maps to and from ENU, and the ENU moments of a Gaussian given
in them (Gauss-Hermite over the two angles)."""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from .gaussian import factor


def los_frame(theta, phi):
    """(..., 3, 3): columns u (line of sight), e_theta, e_phi at azimuth theta (from
    north, atan2(E, N)) and elevation phi; orthonormal (left-handed: the two maps use it
    and its transpose only)."""
    st, ct, sp, cp = np.sin(theta), np.cos(theta), np.sin(phi), np.cos(phi)
    # filled in place: four np.stack calls cost ~14 % of the CV sukf's time per slot
    F = np.zeros(np.broadcast(st, sp).shape + (3, 3), dtype=np.result_type(st, sp))
    F[..., 0, 0], F[..., 1, 0], F[..., 2, 0] = cp * st, cp * ct, sp
    F[..., 0, 1], F[..., 1, 1] = ct, -st
    F[..., 0, 2], F[..., 1, 2], F[..., 2, 2] = -sp * st, -sp * ct, cp
    return F


def to_spherical(X, q_b):
    """[q; qdot; rest] -> [d, theta, phi; v_r, v_theta, v_phi; rest]: the position as range,
    azimuth and elevation about ``q_b``, the velocity in the line-of-sight frame
    (:func:`los_frame`; v_r is what the Doppler measures).  Inverse of
    :func:`from_spherical`."""
    X = np.asarray(X, float)
    r = X[..., :3] - q_b
    d = np.linalg.norm(r, axis=-1)
    out = X.copy()
    out[..., 0] = d
    out[..., 1] = th = np.arctan2(r[..., 0], r[..., 1])
    out[..., 2] = ph = np.arcsin(np.clip(r[..., 2] / d, -1.0, 1.0))
    out[..., 3:6] = np.einsum("...ji,...j->...i", los_frame(th, ph), X[..., 3:6])
    return out


def from_spherical(Y, q_b):
    """[d, theta, phi; v_r, v_theta, v_phi; rest] -> [q; qdot; rest] with
    q = q_b + d u(theta, phi) (the line of sight of
    :func:`~isjc_cosim.isjc.sensing.measurement.invert_measurement`)."""
    Y = np.asarray(Y, float)
    F = los_frame(Y[..., 1], Y[..., 2])
    out = Y.copy()
    out[..., :3] = q_b + Y[..., :1] * F[..., :, 0]
    out[..., 3:6] = np.einsum("...ij,...j->...i", F, Y[..., 3:6])
    return out


#: Gauss-Hermite nodes per angle of :func:`spherical_moments` (exact for polynomials of
#: degree 13 in each angle)
SPHERICAL_NODES = 7


@lru_cache(maxsize=4)
def _hermite_grid(nodes: int):
    """Nodes (k, 2) and weights (k,) of the tensor Gauss-Hermite rule for N(0, I_2)."""
    xi, wi = np.polynomial.hermite_e.hermegauss(nodes)
    wi = wi / wi.sum()
    Z = np.stack(np.meshgrid(xi, xi, indexing="ij"), -1).reshape(-1, 2)
    return Z, np.outer(wi, wi).ravel()


def spherical_moments(y, Py, q_b, nodes: int = SPHERICAL_NODES):
    """ENU mean and covariance of the spherical Gaussian N(y, Py) mapped by
    :func:`from_spherical`, the angles integrated by Gauss-Hermite quadrature.

    Given the angles a = (theta, phi) the map is linear in the rest b (range,
    line-of-sight velocity, extra states), X = c + M(a) b, and b | a is Gaussian with
    mean mu_b + P_ba P_aa^-1 (a - mu_a) and covariance P_bb - P_ba P_aa^-1 P_ab, so
    E[X] = E_a[c + M(a) mu(a)] and Cov X = E_a[M Sigma M^T + (E[X|a] - E[X])(...)^T]
    with only a two-dimensional integral left.  Unlike sigma points at sqrt(n + lam)
    standard deviations, this gets the curved range shell's fourth moments right at the
    angular spreads of a far, faint echo (0.1-0.5 rad, the detection limit
    ``sensing.max_angle_std_rad``): covariance to ~1e-5 of its scale there; at 1 rad the
    7-node rule is off by ~1e-2, at 2 rad by ~20 %.
    """
    y, Py = np.asarray(y, float), np.asarray(Py, float)
    n = len(y)
    ia, ib = [1, 2], [0] + list(range(3, n))
    Pr = Py[ia + ib][:, ia + ib]                       # angles first
    Paa, Pab, Pbb = Pr[:2, :2], Pr[:2, 2:], Pr[2:, 2:]
    try:
        G = np.linalg.solve(Paa, Pab).T                # P_ba P_aa^-1
    except np.linalg.LinAlgError:                      # an angle known exactly
        G = Pab.T @ np.linalg.pinv(Paa, hermitian=True)
    Sc = Pbb - G @ Pab
    Z, W = _hermite_grid(int(nodes))
    A = y[ia] + Z @ factor(Paa).T                     # angle nodes
    Mb = y[ib] + (A - y[ia]) @ G.T                     # conditional means of b
    F = los_frame(A[:, 0], A[:, 1])                   # (k, 3, 3)
    M = np.zeros((len(A), n, n - 2))
    M[:, :3, 0] = F[:, :, 0]
    M[:, 3:6, 1:4] = F
    M[:, 6:, 4:] = np.eye(n - 6)
    Xc = np.einsum("kij,kj->ki", M, Mb)
    Xc[:, :3] += q_b
    m = W @ Xc
    d = Xc - m
    B = np.sqrt(W)[:, None, None] * (M @ factor(Sc))  # sum_k B_k B_k^T
    B = B.transpose(1, 0, 2).reshape(n, -1)
    P = B @ B.T + (W[:, None] * d).T @ d
    return m, 0.5 * (P + P.T)


def spherical_jacobian(x, q_b, eps: float = 1e-6) -> np.ndarray:
    """d to_spherical / d x at ``x`` (central differences, steps relative to the range)."""
    x = np.asarray(x, float)
    n = len(x)
    h = eps * max(float(np.linalg.norm(x[:3] - q_b)), 1.0)
    E = np.eye(n) * h
    Ym = to_spherical(x - E, q_b)
    Yp = wrap_azimuth(to_spherical(x + E, q_b), Ym[:, 1])
    return ((Yp - Ym) / (2.0 * h)).T


def wrap_azimuth(Y, ref):
    """Azimuths of sigma points unwrapped next to ``ref`` (a value, or one per point), so
    their mean and differences are meaningful."""
    Y = np.array(Y, float)
    Y[..., 1] = ref + (Y[..., 1] - ref + math.pi) % (2.0 * math.pi) - math.pi
    return Y

