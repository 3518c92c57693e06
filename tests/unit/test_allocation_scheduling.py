"""scheduling.py: correlation order, de-selection semantics, fallbacks, C4 in every slot."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from tests.allocation_cases import make_slot_problems
from isjc_cosim.isjc.allocation.problem import FeasibilityResult
from isjc_cosim.isjc.allocation.allocator import allocate
from isjc_cosim.isjc.allocation.scheduling import correlation_order, mrt_an
from isjc_cosim.isjc.allocation.verify import verify_allocation


@pytest.fixture(scope="module")
def problems():
    return make_slot_problems(4, 31)


def test_correlation_order_is_descending_and_uses_prediction(problems):
    p = problems[0]
    order = correlation_order(p)
    h = p.h_be_hat
    corr = [abs(np.vdot(h, p.h_users[k])) / np.linalg.norm(h) / np.linalg.norm(p.h_users[k])
            for k in order]
    assert sorted(order) == list(range(p.n_users))
    assert np.all(np.diff(corr) <= 0)
    # put the predicted E-UAV exactly on user 3's direction: user 3 comes first
    q = dataclasses.replace(p, h_be_hat=2.0 * p.h_users[3])
    assert correlation_order(q)[0] == 3
    # the order uses the prediction, never the truth in meta
    q2 = dataclasses.replace(p, meta={"h_be_true": p.h_users[5]})
    assert list(correlation_order(q2)) == list(order)


class FakeFeasibility:
    """Feasible iff the set has at most ``n_ok`` users; records the sets tried."""

    def __init__(self, n_ok, bad_sets=(), fail_at=None):
        self.n_ok, self.bad_sets, self.fail_at, self.calls = n_ok, set(bad_sets), fail_at, []

    def __call__(self, problem, users, *, solver="clarabel"):
        self.calls.append(tuple(users))
        if self.fail_at is not None and len(users) == self.fail_at:
            return FeasibilityResult(users=users, feasible=False, status="NumericalError",
                                     solver_failed=True)
        if len(users) > self.n_ok:
            return FeasibilityResult(users=users, feasible=False, status="infeasible")
        m = len(users)
        nt = problem.n_tx
        if tuple(users) in self.bad_sets:   # beamformers that violate C2
            return FeasibilityResult(users=users, feasible=True, w_users=np.zeros((m, nt)),
                                     w_e=mrt_an(problem), rank_one=True, eig_ratio=0.0)
        return self.inner(problem, users)

    inner = None


def _real_inner(problem, users):
    from isjc_cosim.isjc.allocation.fast import solve_feasibility_fast
    return solve_feasibility_fast(problem, users)


def test_linear_deselection_order_and_semantics(problems):
    p = problems[1]
    order = [int(k) for k in correlation_order(p)]
    fake = FakeFeasibility(n_ok=0)
    a = allocate(p, feasibility=fake, rng=np.random.default_rng(0))
    # all selected first, then de-select the highest correlation one at a time
    assert fake.calls == [tuple(sorted(order[j:])) for j in range(p.n_users)]
    assert a.status == "an_only" and a.scheduled == ()
    np.testing.assert_allclose(a.w_e, np.sqrt(p.p_max) * p.h_be_hat / np.linalg.norm(p.h_be_hat))
    assert np.all(a.w_users == 0) and a.n_solves == p.n_users


def test_first_feasible_set_is_kept_and_bisect_finds_the_same(problems):
    p = problems[2]
    order = [int(k) for k in correlation_order(p)]
    fake = FakeFeasibility(n_ok=4)
    fake.inner = staticmethod(_real_inner)
    a = allocate(p, feasibility=fake, rng=np.random.default_rng(0))
    fb = FakeFeasibility(n_ok=4)
    fb.inner = staticmethod(_real_inner)
    b = allocate(p, feasibility=fb, search="bisect", rng=np.random.default_rng(0))
    assert a.status == "optimal"
    j = p.n_users - len(a.scheduled)
    # every larger set was tried first, in de-selection order, and the first feasible kept
    assert fake.calls == [tuple(sorted(order[i:])) for i in range(j + 1)]
    assert a.scheduled == tuple(sorted(order[j:])) and len(a.scheduled) <= 4
    assert a.scheduled == b.scheduled
    assert len(fb.calls) < len(fake.calls)


def test_verification_failure_deselects_more(problems):
    p = problems[0]
    order = [int(k) for k in correlation_order(p)]
    first = tuple(sorted(order[p.n_users - 3:]))
    fake = FakeFeasibility(n_ok=3, bad_sets=[first])
    fake.inner = staticmethod(_real_inner)
    a = allocate(p, feasibility=fake, rng=np.random.default_rng(0))
    assert a.verify_failures and str(first) in a.verify_failures[0]
    assert len(a.scheduled) < 3


def test_solver_failure_falls_back_to_an_only(problems):
    p = problems[0]
    fake = FakeFeasibility(n_ok=10, fail_at=p.n_users)
    a = allocate(p, feasibility=fake)
    assert a.status == "solver_failed" and a.scheduled == ()
    np.testing.assert_allclose(np.linalg.norm(a.w_e) ** 2, p.p_max)


def test_exception_in_solver_is_caught_as_failure(problems, monkeypatch):
    import isjc_cosim.isjc.allocation.reference as ref
    p = make_slot_problems(1, 3, n_users=1, array=(2, 2))[0]

    def boom(*a, **k):
        raise ArithmeticError("synthetic")
    monkeypatch.setattr(ref, "_solve", boom)
    a = allocate(p, method="reference")
    assert a.status == "solver_failed"


@pytest.mark.parametrize("scheme", ["isjc", "separate"])
def test_every_scheduling_slot_meets_c4_and_verifies(problems, scheme):
    for p in problems[:3]:
        a = allocate(p, scheme=scheme, rng=np.random.default_rng(0))
        assert a.status in ("optimal", "an_only", "solver_failed")
        if a.scheduled:
            assert a.pred_mse <= p.mse_max + 1e-6
            if scheme == "isjc":
                rep = verify_allocation(p, a.scheduled, a.w_users[list(a.scheduled)], a.w_e)
                assert rep.ok, rep.failures()
            assert np.all(a.w_users[[k for k in range(p.n_users) if k not in a.scheduled]] == 0)
            assert a.p_info_w + a.p_an_w <= p.p_max * (1 + 1e-6)


def test_reference_method_small_slot():
    """allocate(method='reference') end to end on a small slot."""
    p = make_slot_problems(1, 23, n_users=2, array=(2, 2))[0]
    a = allocate(p, method="reference", rng=np.random.default_rng(0))
    assert a.status in ("optimal", "an_only")
    if a.scheduled:
        assert a.pred_mse <= p.mse_max + 1e-6


def test_bad_names_raise_input_error(problems):
    from isjc_cosim.errors import InputError
    from isjc_cosim.isjc.allocation.reference import solve_feasibility_reference
    p = problems[0]
    for kw in ({"scheme": "both"}, {"method": "magic"}, {"search": "random"}):
        with pytest.raises(InputError):
            allocate(p, **kw)
    with pytest.raises(InputError):
        solve_feasibility_reference(p, (0,), solver="mosek")


def test_recovery_power_scan_when_c4_is_slack(problems):
    """C4 met without sensing (s_min = 0): the power scan still works (regression)."""
    from isjc_cosim.isjc.allocation.fast import solve_feasibility_fast
    from isjc_cosim.isjc.allocation.recovery import power_scan
    p = dataclasses.replace(problems[0], mse_max=1e3)
    users = tuple(int(k) for k in correlation_order(p)[5:])
    res = solve_feasibility_fast(p, users, witness=False)
    assert res.feasible
    dirs = np.array([np.linalg.eigh(W)[1][:, -1] for W in res.W_users])
    v_e = np.linalg.eigh(res.W_e)[1][:, -1]
    found = power_scan(p, users, dirs, v_e)
    if found is not None:
        assert verify_allocation(p, users, *found).ok
    a = allocate(p, rng=np.random.default_rng(0))
    assert a.status == "optimal" and a.scheduled


class MemoFeasibility:
    """The real fast solver, each user set solved once (the searches below share it)."""

    def __init__(self):
        from isjc_cosim.isjc.allocation.fast import solve_feasibility_fast
        self.solve, self.cache, self.calls = solve_feasibility_fast, {}, []

    def __call__(self, problem, users, *, solver="clarabel"):
        users = tuple(users)
        self.calls.append(users)
        if users not in self.cache:
            self.cache[users] = self.solve(problem, users, solver=solver)
        return self.cache[users]


def test_warm_start_size_returns_the_plain_linear_answer():
    """start_size (warm scheduling) finds the same set as the search from all users,
    from every starting size, and needs at most 2 solves when the hint is right."""
    probs = (make_slot_problems(3, 41, array=(2, 2)) + make_slot_problems(3, 42, array=(3, 3))
             + make_slot_problems(2, 43, array=(3, 3), n_users=6))
    sizes = set()
    for p in probs:
        K = p.n_users
        memo = MemoFeasibility()
        plain = allocate(p, feasibility=memo, rng=np.random.default_rng(0))
        n = len(plain.scheduled)
        sizes.add(n)
        for hint in [None, -1] + list(range(K + 2)):
            memo.calls = []
            a = allocate(p, feasibility=memo, rng=np.random.default_rng(0), start_size=hint)
            assert a.scheduled == plain.scheduled, (hint, a.scheduled, plain.scheduled)
            assert a.status == plain.status
            if hint is not None and hint == n and 0 < n < K:
                assert len(memo.calls) == 2          # the answer and the next larger set
    assert len(sizes) >= 3                           # answers at several depths were tested
