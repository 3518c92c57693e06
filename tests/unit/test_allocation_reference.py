"""reference.py: the full-dimension cvxpy model of (17) for a fixed user set.

Small instances (2x2 arrays, K = 1 or 2 users; the properties checked do not depend on
the array size).  One module-scoped fixture solves 7 slot problems with Clarabel and
with SCS (the slow test: 20).
"""

from __future__ import annotations

import numpy as np
import pytest

from tests.allocation_cases import make_slot_problems
from isjc_cosim.isjc.allocation.recovery import recover_beamformers
from isjc_cosim.isjc.allocation.reference import solve_feasibility_reference
from isjc_cosim.isjc.allocation.verify import (_trs_max, predicted_mse,
                                               worst_case_leakage_sinr)

def _users(p):
    return tuple(range(p.n_users))


def _solve_both(problems):
    out = []
    for p in problems:
        a = solve_feasibility_reference(p, _users(p), solver="clarabel")
        b = solve_feasibility_reference(p, _users(p), solver="scs")
        out.append((p, a, b))
    return out


@pytest.fixture(scope="module")
def solved():
    """The default suite's 7 problems: the first of each set below (both verdicts occur,
    6 feasible); the slow test solves all 20."""
    return _solve_both(make_slot_problems(6, 21, n_users=1, array=(2, 2))
                       + make_slot_problems(1, 22, n_users=2, array=(2, 2)))


def test_clarabel_and_scs_agree_on_feasibility(solved):
    _check_solvers_agree(solved)


@pytest.mark.slow
def test_clarabel_and_scs_agree_on_20_problems():
    _check_solvers_agree(_solve_both(make_slot_problems(14, 21, n_users=1, array=(2, 2))
                                     + make_slot_problems(6, 22, n_users=2, array=(2, 2))))


def _check_solvers_agree(solved):
    verdicts = [(a.feasible, b.feasible) for _, a, b in solved]
    assert not any(a.solver_failed or b.solver_failed for _, a, b in solved)
    assert all(x == y for x, y in verdicts)
    # the set is a real test: both verdicts occur
    assert 0 < sum(x for x, _ in verdicts) < len(verdicts)


def _sdr_residuals(p, users, W, We):
    """Independent numpy check of C1-C5 on the SDR matrices (physical units)."""
    tol = 1e-6
    for M in list(W) + [We]:
        lam = np.linalg.eigvalsh(0.5 * (M + M.conj().T))
        assert lam.min() >= -1e-7 * max(lam.max(), 1e-300)                    # PSD
    total = sum(np.trace(M).real for M in W) + np.trace(We).real
    assert total <= p.p_max * (1 + tol)                                          # C1
    q = lambda h, M: float(np.real(np.conj(h) @ M @ h))
    for j, k in enumerate(users):                                                # C2
        h = p.h_users[k]
        interf = q(h, We) + sum(q(h, W[i]) for i in range(len(users)) if i != j) + p.sigma_k2
        assert q(h, W[j]) >= p.gamma_min * interf * (1 - tol)
    s = np.linalg.norm(p.h_be_hat)
    rho = np.sqrt(p.sigma_h2) / s
    bound = p.gamma_leak * p.sigma_e2 / p.m_e
    for j in range(len(users)):                                                  # C3
        B = (W[j] - p.gamma_leak * We) * s ** 2
        worst, _ = _trs_max(B, p.h_be_hat / s, rho)
        # relative to the jamming term the constraint balances
        scale = bound + p.gamma_leak * q(p.h_be_hat, We)
        assert worst - bound <= tol * scale
    snr = p.snr_per_w * q(p.a_sense, We)                                         # C4/C5
    assert predicted_mse(p, snr) <= p.mse_max * (1 + tol)


def test_feasible_solutions_satisfy_c1_c5_in_numpy(solved):
    n = 0
    for p, a, _ in solved:
        if a.feasible:
            _sdr_residuals(p, _users(p), a.W_users, a.W_e)
            n += 1
    assert n >= 5


def test_recovered_beamformers_keep_leakage_within_bound(solved):
    rng = np.random.default_rng(0)
    n_rank_one = n = 0
    for p, a, _ in solved:
        if not a.feasible:
            continue
        rec = recover_beamformers(p, _users(p), a.W_users, a.W_e, rng=np.random.default_rng(1))
        assert rec.report.ok, rec.report.failures()
        n += 1
        n_rank_one += rec.rank_one
        assert p.snr_per_w * abs(np.vdot(p.a_sense, rec.w_e)) ** 2 > 0
        assert rec.report.pred_mse <= p.mse_max + 1e-6                           # C4
        # 10^4 sampled channel errors on the ball, and the analytic worst case
        d = rng.standard_normal((10_000, p.n_tx)) + 1j * rng.standard_normal((10_000, p.n_tx))
        d *= np.sqrt(p.sigma_h2) / np.linalg.norm(d, axis=1, keepdims=True)
        d *= rng.uniform(0, 1, (10_000, 1)) ** (1 / (2 * p.n_tx))
        H = p.h_be_hat + d
        for j in range(p.n_users):
            wk = rec.w_users[j]
            sinr = (p.m_e * np.abs(np.conj(H) @ wk) ** 2
                    / (p.m_e * np.abs(np.conj(H) @ rec.w_e) ** 2 + p.sigma_e2))
            assert np.log2(1 + sinr).max() <= p.r_leakage * (1 + 1e-6)
            g, _ = worst_case_leakage_sinr(p, wk, rec.w_e)
            assert np.log2(1 + g) <= p.r_leakage * (1 + 1e-6)
            assert sinr.max() <= g * (1 + 1e-9)
    assert n >= 5
    print(f"rank one: {n_rank_one}/{n}")


def test_reference_agrees_with_fast_path(solved):
    fast = pytest.importorskip("isjc_cosim.isjc.allocation.fast")
    agree = [fast.solve_feasibility_fast(p, _users(p)).feasible == a.feasible for p, a, _ in solved]
    assert np.mean(agree) >= 0.95


def test_margin_form_matches_the_fast_margin():
    """The full-space max-margin model (the benchmark's reference) reaches the same optimal
    margin t* as the span-reduced real model of fast.py: an independent implementation of
    (17) (complex 4x4, cvxpy) against the reduced one (real r x r, direct Clarabel data)."""
    import dataclasses

    from isjc_cosim.isjc.allocation import fast

    signs = set()
    for i, p in enumerate(make_slot_problems(4, 23, n_users=2, array=(2, 2))):
        p = dataclasses.replace(p, r_min=[2.0, 9.0][i % 2])
        ref = solve_feasibility_reference(p, _users(p), objective="margin")
        fm = fast.solve_feasibility_fast(p, _users(p), objective="margin", screen=False,
                                         early_stop=False, precheck=False)
        assert ref.info["margin_status"] == "optimal"
        assert ref.info["margin"] == pytest.approx(fm.info["margin"], rel=1e-3, abs=1e-5)
        assert ref.feasible == fm.feasible
        signs.add(ref.feasible)
    assert signs == {True, False}
