"""deadline.py / allocator.py: the anytime cut of the scheduling search.

A slot cut by its deadline must end with a user set that was verified feasible (the
numpy check of C1-C4 on the beamformers it returns) or with AN only -- never with a set
whose solve the deadline interrupted.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

from tests.allocation_cases import make_slot_problems
from isjc_cosim.isjc.allocation.allocator import SlotAllocator, deadline_seconds
from isjc_cosim.isjc.allocation.deadline import Deadline
from isjc_cosim.isjc.allocation.fast import solve_feasibility_fast
from isjc_cosim.isjc.allocation.allocator import allocate
from isjc_cosim.isjc.allocation.scheduling import correlation_order
from isjc_cosim.isjc.allocation.verify import verify_allocation
from isjc_cosim.isjc.interfaces import Allocator


@pytest.fixture(scope="module")
def cases():
    """Problems whose plain search ends at different depths (3x3 array: seconds)."""
    out = []
    for p in make_slot_problems(6, 51, array=(3, 3), n_users=6):
        full = allocate(p, rng=np.random.default_rng(0))
        if 0 < full.n_scheduled < p.n_users:       # a boundary inside the search
            out.append((p, full))
    assert len(out) >= 2
    return out[:2]


def _check_cut(p, a, full):
    """A cut slot holds a verified suffix of the correlation order, or AN only."""
    order = [int(k) for k in correlation_order(p)]
    if a.status == "deadline" and not a.scheduled:
        assert np.allclose(a.w_users, 0.0) and a.p_info_w == 0.0
        return "an_only"
    users = tuple(a.scheduled)
    assert set(users) == set(order[len(order) - len(users):])      # a de-selection suffix
    rep = verify_allocation(p, users, a.w_users[list(users)], a.w_e)
    assert rep.ok, rep.failures()
    # feasibility is monotone along the order: a verified set is never larger than the
    # largest feasible one
    assert len(users) <= full.n_scheduled
    if a.status != "deadline":
        assert a.status == full.status and users == full.scheduled
    return "verified" if a.status == "deadline" else "complete"


@pytest.mark.parametrize("witness", [True, False], ids=["witness", "sdr-only"])
def test_tiny_deadline_stops_with_a_verified_set_or_an_only(cases, witness):
    """Sweep a deterministic work budget from almost nothing to enough: every cut slot
    keeps a verified set or AN only, and enough budget gives the uncut answer -- with the
    zero-forcing witness deciding feasible sets (no work) and with the SDR deciding all."""
    feas = functools.partial(solve_feasibility_fast, witness=witness)
    seen = set()
    for p, full in cases:
        for work in [0.2, 0.5, 1, 1.5, 2, 5, 8, 12, 18, 26, 40]:
            a = allocate(p, rng=np.random.default_rng(0), start_size=full.n_scheduled,
                         deadline=Deadline(work=work), feasibility=feas)
            seen.add(_check_cut(p, a, full))
        big = allocate(p, rng=np.random.default_rng(0), start_size=full.n_scheduled,
                       deadline=Deadline(work=1e6), feasibility=feas)
        assert big.status == full.status and big.scheduled == full.scheduled
    # the sweep met all three outcomes: AN only at the deadline, a verified set kept at
    # the deadline (cut while checking the next larger set), and the complete search
    assert seen == {"an_only", "verified", "complete"}, seen


def test_wall_deadline_cuts_inside_the_solve(cases):
    """Live mode: a deadline shorter than the verification reserve starts no solve; a
    short one stops the solver (Clarabel's time limit) and still keeps the rule."""
    p, full = cases[0]
    a = allocate(p, rng=np.random.default_rng(0), deadline=Deadline(wall_s=0.05))
    assert a.status == "deadline" and a.scheduled == () and a.n_solves == 0
    for wall in (0.11, 0.13, 0.2):
        dl = Deadline(wall_s=wall)
        a = allocate(p, rng=np.random.default_rng(0), deadline=dl)
        _check_cut(p, a, full)
        assert a.status != "deadline" or dl.hit


def test_live_allocator_returns_by_its_deadline(cases):
    """Live SlotAllocator: the call returns by the deadline (worker thread abandoned at
    the deadline), with a verified set or AN only; a generous deadline changes nothing."""
    import time

    p, full = cases[0]
    for wall in (0.12, 0.2, 0.35):
        al = SlotAllocator(deadline_s=wall, realtime=True, warm=False)
        t0 = time.perf_counter()
        a = al.allocate(p, np.random.default_rng(0))
        elapsed = time.perf_counter() - t0
        assert elapsed <= wall + 0.1, (wall, elapsed)      # thread wake-up, not solving
        _check_cut(p, a, full)
    al = SlotAllocator(deadline_s=120.0, realtime=True)
    a = al.allocate(p, np.random.default_rng(0))
    assert a.status == full.status and a.scheduled == full.scheduled


def test_lockstep_budget_is_deterministic(cases):
    p, full = cases[-1]
    runs = [allocate(p, rng=np.random.default_rng(3), start_size=full.n_scheduled,
                     deadline=Deadline(work=9)) for _ in range(2)]
    assert runs[0].status == runs[1].status and runs[0].scheduled == runs[1].scheduled
    assert np.array_equal(runs[0].w_e, runs[1].w_e)


def test_slot_allocator_is_an_allocator_and_reads_the_scenario():
    from isjc_cosim.scenario import Scenario

    sc = Scenario()
    al = SlotAllocator.from_scenario(sc)
    assert isinstance(al, Allocator)
    assert al.deadline_s == pytest.approx(sc.system.slot_s - sc.allocation.deadline_margin_s)
    assert deadline_seconds(1.0, 0.5, 0.2) == 0.5
    dl = al.new_deadline()
    assert dl.wall_s is None and dl.work == pytest.approx(al.deadline_s / al.lockstep_iter_s)
    live = SlotAllocator.from_scenario(sc, realtime=True).new_deadline()
    assert live.work is None and live.wall_s == pytest.approx(al.deadline_s)
    # the warm start hands the previous slot's count to the next slot's search
    p = make_slot_problems(1, 52, array=(3, 3), n_users=5)[0]
    a1 = al.allocate(p, np.random.default_rng(0))
    assert al.previous == a1.n_scheduled
    a2 = al.allocate(p, np.random.default_rng(0))
    assert a2.scheduled == a1.scheduled


def test_simulate_takes_an_allocator_and_counts_deadline_slots(recorded_track):
    """The loop calls the given Allocator once per slot from slot 2 and counts its
    ``deadline`` slots in ``deadline_misses`` (status column and summary agree)."""
    from isjc_cosim import cosim, results
    from isjc_cosim.isjc.allocation.scheduling import an_only
    from isjc_cosim.scenario import Scenario

    class Cut:
        calls = 0

        def allocate(self, problem, rng):
            Cut.calls += 1
            return an_only(problem, status="deadline" if Cut.calls % 2 else "an_only")

    slots, summary = cosim.simulate(Scenario(), recorded_track("paper_intercept"),
                                    n_slots=5, allocator=Cut())
    assert Cut.calls == 4
    assert list(slots["status"]) == ["an_only", "deadline", "an_only", "deadline", "an_only"]
    assert summary["deadline_misses"] == 2 and tuple(summary) == results.SUMMARY_KEYS
