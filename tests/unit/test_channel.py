"""Channels, rates and leakage (eqs. 1-4), round trip, echo and MF SNR (eqs. 5-7).

The SINRs behind R_k and R_e^k are checked against SINRs estimated from simulated
symbols passed through the received-signal models, eqs. (1) and (2).
"""

import numpy as np
import pytest

from isjc_cosim.isjc.physics.array import angles, upa_steering
from isjc_cosim.isjc.physics.channel import (channel_vector, leakage_rate, reflection_coefficient,
                                     round_trip_channel, sinr_leakage, sinr_user, user_rate)
from isjc_cosim.scenario import Scenario
from tests.signal_model import echo, mf_snr, received_signal_eve, received_signal_user

SC = Scenario()
QB = np.array(SC.geometry.iuav_enu)


def _cn(rng, *shape):
    return (rng.standard_normal(shape) + 1j * rng.standard_normal(shape)) / np.sqrt(2)


def _setup(rng):
    s = SC.system
    q_users = np.column_stack([np.array(SC.geometry.users_en), np.zeros(s.n_users)])
    h = channel_vector(QB, q_users, s.beta0, s.tx_array)
    h_be = channel_vector(QB, np.array([60.0, 90.0, 120.0]), s.beta0, s.tx_array)
    # MRT-like beams with random perturbations: SINRs of order one
    w = 0.05 * (h / np.linalg.norm(h, axis=1, keepdims=True) + 0.3 * _cn(rng, s.n_users, 16))
    w_e = 0.01 * _cn(rng, 16)
    return h, h_be, w, w_e


def test_channel_vector_is_beta0_over_d_times_steering():
    s = SC.system
    q = np.array([120.0, 60.0, 0.0])
    th, ph, d = angles(QB, q)
    h = channel_vector(QB, q, s.beta0, s.tx_array)
    assert np.allclose(h, s.beta0 / d * upa_steering(th, ph, 4, 4))
    assert np.isclose(np.linalg.norm(h) ** 2, 16 * s.beta0 ** 2 / d ** 2)


def _estimated_sinr(y, s_k, known_interference=0.0):
    """SINR from symbols: project y on the wanted symbols, the rest is interference + noise."""
    y = y - known_interference
    c = np.vdot(s_k, y) / np.vdot(s_k, s_k)
    rest = y - c * s_k
    return abs(c) ** 2 * np.mean(np.abs(s_k) ** 2) / np.mean(np.abs(rest) ** 2)


def test_user_sinr_matches_simulated_symbols_eq1():
    rng = np.random.default_rng(3)
    h, _, w, w_e = _setup(rng)
    u = np.array([1, 1, 0, 1, 1, 1, 0, 1, 1, 1], float)
    T = 400_000
    s_sym = _cn(rng, 10, T)
    a_e = _cn(rng, T)
    sigma2 = SC.system.sigma_k2_w
    model = sinr_user(h, w, w_e, sigma2, u)
    for k in (0, 4, 9):
        v = np.sqrt(sigma2) * _cn(rng, T)
        y = received_signal_user(h[k], w, s_sym, w_e, a_e, v, u)
        est = _estimated_sinr(y, s_sym[k])
        assert abs(est / model[k] - 1) < 0.02, (k, est, model[k])
    assert np.allclose(user_rate(h, w, w_e, sigma2, u), np.log2(1 + model))
    assert model[2] == 0.0 and model[6] == 0.0


def test_leakage_sinr_matches_simulated_symbols_eq2():
    rng = np.random.default_rng(4)
    _, h_be, w, w_e = _setup(rng)
    s = SC.system
    w[[1, 5]] += 0.05 * h_be / np.linalg.norm(h_be)        # users 1 and 5 leak noticeably
    T = 400_000
    s_sym = _cn(rng, 10, T)
    a_e = _cn(rng, T)
    v = np.sqrt(s.sigma_e2_w) * _cn(rng, T)
    y = received_signal_eve(h_be, w, s_sym, w_e, a_e, v, s.m_e)
    model = sinr_leakage(h_be, w, w_e, s.m_e, s.sigma_e2_w)
    for k in (1, 5):
        # worst case of eq. (4): the E-UAV removes the other users' streams
        others = [j for j in range(10) if j != k]
        known = np.sqrt(s.m_e) * (np.conj(h_be) @ w[others].T) @ s_sym[others]
        est = _estimated_sinr(y, s_sym[k], known)
        assert abs(est / model[k] - 1) < 0.02, (k, est, model[k])
    assert np.allclose(leakage_rate(h_be, w, w_e, s.m_e, s.sigma_e2_w), np.log2(1 + model))


def test_round_trip_channel_eq6():
    s = SC.system
    q_e = np.array([80.0, -50.0, 130.0])
    H = round_trip_channel(QB, q_e, s.beta0, s.rcs_m2, s.tx_array, s.rx_array)
    _, _, d = angles(QB, q_e)
    sv = np.linalg.svd(H, compute_uv=False)
    assert sv[1] < 1e-12 * sv[0]                                # rank one
    eps = reflection_coefficient(d, s.rcs_m2)
    assert np.isclose(sv[0], eps * s.beta0 / (2 * d) * 16)      # ||A_r|| ||A_t|| = 4 * 4


def test_mf_snr_eq7_matches_simulated_echo_eq5():
    """Eq. (7) vs the MF output of simulated echoes (eq. 5) with G_MF = number of symbols."""
    rng = np.random.default_rng(5)
    s = SC.system
    q_e = np.array([40.0, 30.0, 110.0])
    th, ph, d = angles(QB, q_e)
    a = upa_steering(th, ph, 4, 4)
    w_e = a / 4 * np.sqrt(0.5)
    w = 0.1 * _cn(rng, 10, 16)
    H = round_trip_channel(QB, q_e, s.beta0, s.rcs_m2, s.tx_array, s.rx_array)
    T, nu = 256, 850.0
    t = np.arange(T) * 5e-8
    model = mf_snr(a, w_e, d, s.beta0, s.rcs_m2, T, 16, s.sigma_b2_w)

    def mf(r, a_sym):
        """A_rx^H r a_e^* e^{-j 2 pi nu t} summed over the symbols (the MF estimator before eq. 7, at the truth)."""
        combined = np.tensordot(np.conj(a), r, axes=([0], [-2]))
        return combined @ (np.conj(a_sym) * np.exp(-2j * np.pi * nu * t))

    a_sym = np.exp(2j * np.pi * rng.uniform(size=T))       # constant-modulus AN symbols
    sig = mf(echo(H, w, _cn(rng, 10, T), w_e, a_sym, nu, t, np.zeros((16, T))), a_sym)
    noise = []
    for _ in range(8):               # 8 x 500 noise-only echoes, batched through eq. (5)
        v = np.sqrt(s.sigma_b2_w) * _cn(rng, 500, 16, T)
        noise.append(mf(echo(H, w, np.zeros((10, T)), 0 * w_e, a_sym, nu, t, v), a_sym))
    est = abs(sig) ** 2 / np.mean(np.abs(np.concatenate(noise)) ** 2)
    assert abs(est / model - 1) < 0.05, (est, model)
    assert model == pytest.approx(s.rcs_m2 * s.beta0 ** 2 * T * 16 * 8.0
                                  / (16 * np.pi * s.sigma_b2_w * d ** 4))
