"""Line-of-sight channels, rates, leakage, echo and matched-filter SNR (paper Sec. 2-3.1).

All quantities are physical: powers in W, channel gains as amplitudes, positions in
ENU metres.  Beamformers are rows of complex arrays: ``w_users`` is (K, Nt) (a row of
zeros, or ``u_k = 0``, for an unscheduled user), ``w_e`` is (Nt,).
"""

from __future__ import annotations

import numpy as np

from .array import angles, upa_steering


def channel_vector(q_b, q, beta0: float, tx_array) -> np.ndarray:
    """h = beta0 / d * A_{M^tx,M^ty}(theta, phi): h_{b,k} and h_be of Sec. 2.

    Parameters
    ----------
    q_b : (3,) I-UAV position.  q : (..., 3) receiver position(s) (GU or E-UAV).
    beta0 : channel amplitude gain at 1 m.  tx_array : (M^tx, M^ty).

    Returns
    -------
    (..., Nt) complex
    """
    theta, phi, d = angles(q_b, q)
    return (beta0 / d)[..., None] * upa_steering(theta, phi, *tx_array)


def _inner(h, w):
    """h^H w for channels (..., Nt) and beamformers (Nt,) or (K, Nt) -> (..., [K])."""
    return np.conj(h) @ np.asarray(w).T


def sinr_user(h_users, w_users, w_e, sigma_k2: float, u=None) -> np.ndarray:
    """SINR of every GU behind R_k, eq. (3).

    SINR_k = u_k |h_k^H w_k|^2 / (sum_{k' != k} u_k' |h_k^H w_k'|^2 + |h_k^H w_e|^2 + sigma_k^2).

    Parameters
    ----------
    h_users : (K, Nt) h_{b,k}.  w_users : (K, Nt).  w_e : (Nt,).  sigma_k2 : noise [W].
    u : (K,) 0/1 scheduling; default all ones.

    Returns
    -------
    (K,) float
    """
    h_users = np.atleast_2d(h_users)
    k = h_users.shape[0]
    u = np.ones(k) if u is None else np.asarray(u, dtype=float)
    g = np.abs(_inner(h_users, w_users)) ** 2 * u[None, :]     # g[k, k'] = u_k' |h_k^H w_k'|^2
    sig = np.diag(g).copy()
    interf = g.sum(axis=1) - sig
    an = np.abs(_inner(h_users, w_e)) ** 2
    return sig / (interf + an + sigma_k2)


def user_rate(h_users, w_users, w_e, sigma_k2: float, u=None) -> np.ndarray:
    """R_k = log2(1 + SINR_k), eq. (3) [bit/s/Hz], (K,)."""
    return np.log2(1.0 + sinr_user(h_users, w_users, w_e, sigma_k2, u))


def sinr_leakage(h_be, w_users, w_e, m_e: float, sigma_e2: float, u=None) -> np.ndarray:
    """SINR at the E-UAV behind R_e^k, eq. (4): inter-user interference removed (worst case).

    SINR_e^k = u_k M_e |h_be^H w_k|^2 / (M_e |h_be^H w_e|^2 + sigma_e^2), M_e the MRC gain.

    Returns
    -------
    (K,) float
    """
    w_users = np.atleast_2d(w_users)
    u = np.ones(w_users.shape[0]) if u is None else np.asarray(u, dtype=float)
    sig = u * m_e * np.abs(_inner(h_be, w_users)) ** 2
    an = m_e * np.abs(_inner(h_be, w_e)) ** 2
    return sig / (an + sigma_e2)


def leakage_rate(h_be, w_users, w_e, m_e: float, sigma_e2: float, u=None) -> np.ndarray:
    """R_e^k = log2(1 + SINR_e^k), eq. (4) [bit/s/Hz], (K,)."""
    return np.log2(1.0 + sinr_leakage(h_be, w_users, w_e, m_e, sigma_e2, u))


def reflection_coefficient(d, rcs: float):
    """epsilon_e = sqrt(vartheta_e / (4 pi d^2)), Sec. 2 (after eq. 6)."""
    return np.sqrt(rcs / (4.0 * np.pi * np.asarray(d, dtype=float) ** 2))


def round_trip_channel(q_b, q_e, beta0: float, rcs: float, tx_array, rx_array) -> np.ndarray:
    """H^r_be = epsilon_e beta0 / (2 d_e) A_rx(theta_e, phi_e) A_tx^H(theta_e, phi_e), eq. (6).

    Returns
    -------
    (Nr, Nt) complex
    """
    theta, phi, d = angles(q_b, q_e)
    a_r = upa_steering(theta, phi, *rx_array)
    a_t = upa_steering(theta, phi, *tx_array)
    return reflection_coefficient(d, rcs) * beta0 / (2.0 * d) * np.outer(a_r, np.conj(a_t))


def mf_snr_per_w(d, beta0: float, rcs: float, g_mf: float, m_r: int, sigma_b2: float):
    """The factor kappa of eq. (7) with SNR = kappa |A_tx^H w_e|^2 [1/W].

    kappa = vartheta_e beta0^2 G_MF M_b^r / (16 pi sigma_b^2 d_e^4).
    """
    d = np.asarray(d, dtype=float)
    return rcs * beta0 ** 2 * g_mf * m_r / (16.0 * np.pi * sigma_b2 * d ** 4)


def mrt_beam(a, p_w: float) -> np.ndarray:
    """Maximum-ratio beam sqrt(p) a / ||a|| of power ``p_w`` [W] along ``a`` (Sec. 4.2).

    The AN-only fallback on the predicted channel, the separate baseline's probing beam on
    the sensing direction, and the initialisation slot's AN beam on an external cue.
    """
    return np.sqrt(p_w) * a / np.linalg.norm(a)
