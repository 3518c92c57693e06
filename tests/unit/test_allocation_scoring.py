"""scoring.py: true rates and leakage of the scheduled users against eqs. (3)/(4)."""

from __future__ import annotations

import numpy as np

from tests.allocation_cases import make_slot_problems
from isjc_cosim.isjc.allocation.allocator import allocate
from isjc_cosim.isjc.interfaces import Allocation
from isjc_cosim.isjc.allocation.scoring import score


def _by_hand(p, a, h_be):
    """eqs. (3)/(4) written out with loops (independent of channel.py)."""
    rates, leaks = [], []
    for k in a.scheduled:
        h = p.h_users[k]
        sig = abs(np.sum(np.conj(h) * a.w_users[k])) ** 2
        interf = sum(abs(np.sum(np.conj(h) * a.w_users[j])) ** 2 for j in a.scheduled if j != k)
        interf += abs(np.sum(np.conj(h) * a.w_e)) ** 2 + p.sigma_k2
        rates.append((1 - a.rho) * np.log2(1 + sig / interf))
        e_sig = p.m_e * abs(np.sum(np.conj(h_be) * a.w_users[k])) ** 2
        e_an = p.m_e * abs(np.sum(np.conj(h_be) * a.w_e)) ** 2 + p.sigma_e2
        leaks.append((1 - a.rho) * np.log2(1 + e_sig / e_an))
    return np.array(rates), np.array(leaks)


def test_score_matches_equations_and_counts():
    p = make_slot_problems(1, 50)[0]
    a = allocate(p, rng=np.random.default_rng(0))
    assert a.scheduled
    s = score(a, p, p.meta["h_be_true"])
    rates, leaks = _by_hand(p, a, p.meta["h_be_true"])
    np.testing.assert_allclose(s["true_rates"], rates, rtol=1e-10)
    np.testing.assert_allclose(s["true_leakage"], leaks, rtol=1e-10)
    ok = (rates >= p.r_min * (1 - 1e-9)) & (leaks <= p.r_leakage * (1 + 1e-9))
    assert s["n_secure_true"] == int(ok.sum())
    assert np.isclose(s["max_true_leakage"], leaks.max(), rtol=1e-10)
    assert np.isclose(s["min_true_rate"], rates.min(), rtol=1e-10)
    assert s["secrecy_outage_rate_slot"] == np.mean(leaks > p.r_leakage * (1 + 1e-9))
    assert s["n_leaking"] == int(np.sum(leaks > p.r_leakage * (1 + 1e-9)))


def test_eavesdropper_on_a_user_beam_is_an_outage():
    p = make_slot_problems(1, 51)[0]
    a = allocate(p, rng=np.random.default_rng(0))
    k = a.scheduled[0]
    # the E-UAV truly sits where user k's beam points, with no AN reaching it
    h_true = a.w_users[k] / np.linalg.norm(a.w_users[k]) * np.linalg.norm(p.h_be_hat) * 50
    a2 = Allocation(**{**a.__dict__, "w_e": np.zeros_like(a.w_e)})
    s = score(a2, p, h_true)
    assert s["secrecy_outage_rate_slot"] > 0 and s["max_true_leakage"] > p.r_leakage
    assert s["n_leaking"] == round(s["secrecy_outage_rate_slot"] * len(a.scheduled)) >= 1
    assert s["n_secure_true"] < len(a.scheduled)


def test_nobody_scheduled():
    p = make_slot_problems(1, 52)[0]
    a = Allocation(scheduled=(), w_users=np.zeros_like(p.h_users), w_e=p.h_be_hat, status="an_only",
                   pred_mse=0.0, p_info_w=0.0, p_an_w=0.0)
    s = score(a, p, p.h_be_hat)
    assert s["n_secure_true"] == 0 and s["n_leaking"] == 0 and s["secrecy_outage_rate_slot"] == 0.0
