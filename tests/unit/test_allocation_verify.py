"""verify.py: the exact worst case of C3 on the uncertainty ball, and the C1-C4 checks."""

from __future__ import annotations

import numpy as np
import pytest

from tests.allocation_cases import make_slot_problems
from isjc_cosim.isjc.allocation.verify import (_trs_max, _trs_max_batch, c3_excess, leakage_sinr,
                                               predicted_mse, verify_allocation,
                                               worst_case_leakage_sinr, worst_case_leakage_sinrs)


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


def test_trust_region_stack_matches_a_dense_sweep_of_the_circle():
    """Each problem of a stack of 2-D real trust-region problems with a positive
    eigenvalue (maximum on the circle ||z - c|| = rho) against 2e5 points of that circle."""
    rng = np.random.default_rng(4)
    m = 12
    a, b = rng.standard_normal((m, 2)), rng.standard_normal((m, 2))
    B = a[:, :, None] * a[:, None, :] - rng.uniform(0, 4, (m, 1, 1)) * b[:, :, None] * b[:, None, :]
    c = rng.standard_normal((m, 2))
    rho = 0.7
    val, z = _trs_max_batch(B, c, rho)
    th = np.linspace(0.0, 2 * np.pi, 200_000, endpoint=False)
    circle = np.stack([np.cos(th), np.sin(th)], axis=1) * rho
    for i in range(m):
        pts = c[i] + circle
        best = np.max(np.einsum("ni,ij,nj->n", pts, B[i], pts))
        assert np.linalg.norm(z[i] - c[i]) <= rho * (1 + 1e-12)
        assert val[i] == pytest.approx(z[i] @ B[i] @ z[i], rel=1e-12)
        assert best <= val[i] * (1 + 1e-12) + 1e-12      # nothing on the circle beats it
        assert val[i] - best <= 1e-8 * max(abs(val[i]), 1.0)   # the sweep gets within 1e-8


def test_trust_region_stack_agrees_with_the_one_at_a_time_solver():
    """Newton on the stack and Brent's method one problem at a time (two implementations
    of the same maximum) agree on random Hermitian problems of dimension 1-4, rank-two
    leakage forms included."""
    rng = np.random.default_rng(6)
    for d in (1, 2, 3, 4):
        m = 40
        X = rng.standard_normal((m, d, d)) + 1j * rng.standard_normal((m, d, d))
        B = X + np.conj(np.swapaxes(X, 1, 2))
        a = rng.standard_normal((m, d)) + 1j * rng.standard_normal((m, d))
        b = rng.standard_normal((m, d)) + 1j * rng.standard_normal((m, d))
        B[::2] = (a[::2, :, None] * a[::2, None, :].conj()
                  - rng.uniform(0, 5, (m // 2, 1, 1)) * b[::2, :, None] * b[::2, None, :].conj())
        c = rng.standard_normal((m, d)) + 1j * rng.standard_normal((m, d))
        rho = float(rng.uniform(0.05, 2.0))
        val, z = _trs_max_batch(B, c, rho)
        for i in range(m):
            v1, z1 = _trs_max(B[i], c[i], rho)
            assert val[i] == pytest.approx(v1, rel=1e-9, abs=1e-12)
            assert np.linalg.norm(z[i] - c[i]) <= rho * (1 + 1e-12)


def test_users_at_once_equal_users_one_by_one():
    """The worst case of several users solved together is each user's own, whatever the
    others in the stack (users whose spans have different dimensions included)."""
    rng = np.random.default_rng(5)
    p = make_slot_problems(1, 3, n_users=4, rel_err=(0.1, 0.3))[0]
    W = 0.05 * (rng.standard_normal((4, p.n_tx)) + 1j * rng.standard_normal((4, p.n_tx)))
    w_e = 0.2 * p.h_be_hat / np.linalg.norm(p.h_be_hat) + 0.02 * rng.standard_normal(p.n_tx)
    W[2] = 0.03 * p.h_be_hat                    # in span{h_be_hat}: a 2-dimensional span
    g, H = worst_case_leakage_sinrs(p, W, w_e)
    for k in range(4):
        gk, hk = worst_case_leakage_sinr(p, W[k], w_e)
        assert g[k] == pytest.approx(gk, rel=1e-12)
        assert np.allclose(H[k], hk, rtol=0, atol=1e-12 * np.linalg.norm(hk))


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
