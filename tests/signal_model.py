"""Signal-level models of the paper that the simulation does not run (test references).

The simulation works with their closed forms: the SINRs of eqs. (3)-(4)
(:mod:`isjc_cosim.isjc.physics.channel`) and the matched-filter SNR of eq. (7) through its factor
``mf_snr_per_w``.  These symbol-level models, eqs. (1), (2), (5), and eq. (7) written out,
are the independent implementations the tests check the closed forms and the echo
simulator (:mod:`isjc_cosim.isjc.physics.echo`) against.
"""

from __future__ import annotations

import numpy as np

from isjc_cosim.isjc.physics.channel import _inner, mf_snr_per_w


def received_signal_user(h_k, w_users, s, w_e, a_e, v_k, u=None) -> np.ndarray:
    """y_k(n, t) of eq. (1) for symbol sequences.

    Parameters
    ----------
    h_k : (Nt,) channel of GU k.  w_users : (K, Nt).  s : (K, T) information symbols.
    w_e : (Nt,).  a_e : (T,) AN symbols.  v_k : (T,) noise samples.  u : (K,) scheduling.

    Returns
    -------
    (T,) complex
    """
    w_users = np.atleast_2d(w_users)
    u = np.ones(w_users.shape[0]) if u is None else np.asarray(u, dtype=float)
    coef = _inner(h_k, w_users) * u                  # (K,)
    return coef @ s + _inner(h_k, w_e) * a_e + v_k


def received_signal_eve(h_be, w_users, s, w_e, a_e, v_e, m_e: float, u=None) -> np.ndarray:
    """y_e(n, t) of eq. (2) after MRC at the E-UAV: sqrt(M_e) h_be^H (...) + v_e."""
    w_users = np.atleast_2d(w_users)
    u = np.ones(w_users.shape[0]) if u is None else np.asarray(u, dtype=float)
    coef = np.sqrt(m_e) * _inner(h_be, w_users) * u
    return coef @ s + np.sqrt(m_e) * _inner(h_be, w_e) * a_e + v_e


def echo(h_round, w_users, s_delayed, w_e, a_delayed, nu: float, t, v_b, u=None) -> np.ndarray:
    """r_b(n, t) of eq. (5) at sample times ``t``.

    Parameters
    ----------
    h_round : (Nr, Nt) H^r_be, eq. (6).
    s_delayed : (K, T) s_k(n, t - tau_e).  a_delayed : (T,) a_e(n, t - tau_e).
    nu : Doppler shift [Hz].  t : (T,) times [s].  v_b : (Nr, T) noise + residual SI.

    Returns
    -------
    (Nr, T) complex
    """
    w_users = np.atleast_2d(w_users)
    u = np.ones(w_users.shape[0]) if u is None else np.asarray(u, dtype=float)
    tx = (w_users * u[:, None]).T @ s_delayed + np.outer(w_e, a_delayed)   # (Nt, T)
    return np.exp(2j * np.pi * nu * np.asarray(t))[None, :] * (h_round @ tx) + v_b


def mf_snr(a_tx, w_e, d, beta0: float, rcs: float, g_mf: float, m_r: int, sigma_b2: float):
    """Matched-filter output SNR, eq. (7).

    SNR = vartheta_e beta0^2 G_MF M_b^r |A_tx^H(theta_e, phi_e) w_e|^2 / (16 pi sigma_b^2 d_e^4).

    Parameters
    ----------
    a_tx : (Nt,) A_{M^tx,M^ty}(theta_e, phi_e).  w_e : (Nt,) AN beamformer [sqrt(W)].
    d : distance [m].  m_r : number of receive antennas M_b^r.  sigma_b2 : [W].
    """
    gain = np.abs(np.vdot(a_tx, w_e)) ** 2
    return mf_snr_per_w(d, beta0, rcs, g_mf, m_r, sigma_b2) * gain


