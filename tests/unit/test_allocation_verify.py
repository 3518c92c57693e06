"""verify.py: the exact worst case of C3 on the uncertainty ball, and the C1-C4 checks."""

from __future__ import annotations

import numpy as np
import pytest

from allocation_cases import make_slot_problems
from isjc_cosim.isjc.allocation.verify import (c3_excess, leakage_sinr, predicted_mse,
                                               verify_allocation, worst_case_leakage_sinr)


def _ball_samples(p, rng, n, surface=True):
    nt = p.n_tx
    d = rng.standard_normal((n, nt)) + 1j * rng.standard_normal((n, nt))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    r = np.sqrt(p.sigma_h2) * (np.ones(n) if surface else rng.uniform(0, 1, n) ** (1 / (2 * nt)))
    return p.h_be_hat + d * r[:, None]


def _leak_many(p, H, w_k, w_e):
    return (p.m_e * np.abs(np.conj(H) @ w_k) ** 2
            / (p.m_e * np.abs(np.conj(H) @ w_e) ** 2 + p.sigma_e2))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_worst_case_dominates_samples_and_local_ascent(seed):
    rng = np.random.default_rng(seed)
    p = make_slot_problems(1, seed, n_users=2, rel_err=(0.1, 0.3))[0]
    w_k = 0.05 * (rng.standard_normal(p.n_tx) + 1j * rng.standard_normal(p.n_tx))
    w_e = 0.2 * p.h_be_hat / np.linalg.norm(p.h_be_hat) + 0.02 * rng.standard_normal(p.n_tx)
    g, h = worst_case_leakage_sinr(p, w_k, w_e)
    # the maximiser is on the ball and attains the value
    assert np.linalg.norm(h - p.h_be_hat) ** 2 <= p.sigma_h2 * (1 + 1e-9)
    assert g == pytest.approx(leakage_sinr(p, h, w_k, w_e), rel=1e-12)
    # 10^4 samples on the ball (surface and inside) never exceed it
    H = np.vstack([_ball_samples(p, rng, 5000), _ball_samples(p, rng, 5000, surface=False)])
    vals = _leak_many(p, H, w_k, w_e)
    assert vals.max() <= g * (1 + 1e-9)
    # projected gradient ascent from the best samples converges to no higher value
    for h0 in H[np.argsort(vals)[-5:]]:
        x = h0.copy()
        for _ in range(300):
            eps = 1e-6 * np.linalg.norm(x)
            grad = np.zeros(p.n_tx, complex)
            f0 = _leak_many(p, x[None], w_k, w_e)[0]
            for i in range(p.n_tx):
                for unit in (1.0, 1j):
                    e = np.zeros(p.n_tx, complex)
                    e[i] = unit * eps
                    grad[i] += unit * (_leak_many(p, (x + e)[None], w_k, w_e)[0] - f0) / eps
            x = x + 0.1 * p.sigma_h2 / max(abs(f0), 1e-300) * grad
            d = x - p.h_be_hat
            n = np.linalg.norm(d)
            if n > np.sqrt(p.sigma_h2):
                x = p.h_be_hat + d * np.sqrt(p.sigma_h2) / n
        assert _leak_many(p, x[None], w_k, w_e)[0] <= g * (1 + 1e-7)


def test_c3_excess_sign_matches_worst_ratio():
    rng = np.random.default_rng(5)
    p = make_slot_problems(1, 5, n_users=1)[0]
    for scale in np.geomspace(1e-5, 1e-1, 9):
        w_k = scale * (rng.standard_normal(p.n_tx) + 1j * rng.standard_normal(p.n_tx))
        w_e = 0.5 * p.h_be_hat / np.linalg.norm(p.h_be_hat)
        g, _ = worst_case_leakage_sinr(p, w_k, w_e)
        assert (c3_excess(p, w_k, w_e) <= 0) == (g <= p.gamma_leak)


def test_predicted_mse_decreases_with_snr():
    p = make_slot_problems(1, 3)[0]
    vals = [predicted_mse(p, s) for s in np.geomspace(1e-6, 10, 20)]
    assert np.all(np.diff(vals) < 0)
    assert predicted_mse(p, 0.0) == pytest.approx(np.trace(p.c_pred))


def test_verify_flags_each_constraint():
    p = make_slot_problems(1, 4, n_users=2)[0]
    u = p.h_be_hat / np.linalg.norm(p.h_be_hat)
    big = np.sqrt(p.p_max) * 2 * u
    rep = verify_allocation(p, [0, 1], np.zeros((2, p.n_tx)), big)
    assert rep.c1 > 0 and np.all(rep.c2 > 0) and not rep.ok
    # a user beam straight at the E-UAV with no AN leaks
    rep = verify_allocation(p, [0], 0.1 * u[None, :], np.zeros(p.n_tx))
    assert rep.c3[0] > 0
