"""Allocation end to end on a run of slot problems: both schemes, scored against the truth."""

from __future__ import annotations

import numpy as np

from tests.allocation_cases import make_slot_problems
from isjc_cosim.isjc.allocation.allocator import allocate
from isjc_cosim.isjc.allocation.scoring import score
from isjc_cosim.isjc.allocation.verify import verify_allocation


def test_slot_sequence_both_schemes():
    problems = make_slot_problems(4, 60)
    rng = np.random.default_rng(7)
    rows = []
    for p in problems:
        for scheme in ("isjc", "separate"):
            a = allocate(p, scheme=scheme, rng=rng)
            s = score(a, p, p.meta["h_be_true"])
            rows.append((scheme, a, s))
            assert a.status in ("optimal", "an_only", "solver_failed")
            if a.scheduled:
                assert a.pred_mse <= p.mse_max + 1e-6                       # C4 every slot
                assert 0 <= s["n_secure_true"] <= a.n_scheduled
                assert np.isfinite(s["max_true_leakage"]) and np.isfinite(s["min_true_rate"])
            if scheme == "isjc" and a.scheduled:
                rep = verify_allocation(p, a.scheduled, a.w_users[list(a.scheduled)], a.w_e)
                assert rep.ok
                assert a.rho == 0.0 and a.sense_gain == 1.0
                assert np.array_equal(a.w_sense, a.w_e)
    # deterministic for a given seed
    p = problems[0]
    a1 = allocate(p, rng=np.random.default_rng(1))
    a2 = allocate(p, rng=np.random.default_rng(1))
    assert a1.scheduled == a2.scheduled and np.allclose(a1.w_e, a2.w_e)


def test_cut_screen_and_its_witnesses_keep_the_verdict_on_recorded_boundary_sets():
    """On the slot problems of a recorded run (the regime where the nominal screen misses
    near-boundary sets): a set the cutting-plane screen proves infeasible is infeasible for
    the margin form solved to the end (t* < 0), and a set it finds a witness for is
    feasible there (t* >= 0) -- each checked on the first three such sets."""

    from isjc_cosim import cosim
    from isjc_cosim.isjc.allocation import fast
    from isjc_cosim.isjc.allocation.allocator import SlotAllocator
    from isjc_cosim.isjc.allocation.scheduling import correlation_order
    from isjc_cosim.mavlink import read_truth
    from isjc_cosim.resources import RECORDED_DIR
    from isjc_cosim.scenario import Scenario, with_overrides

    sc = with_overrides(Scenario(), {"system.n_slots": (40, None)})
    track = read_truth(str(RECORDED_DIR / "paper_intercept.tlog"), sc.geometry.frame())
    inner = SlotAllocator.from_scenario(sc)
    problems = []

    class Capture:
        def allocate(self, problem, rng):
            problems.append(problem)
            return inner.allocate(problem, rng)
    cosim.simulate(sc, track, n_slots=sc.system.n_slots, flightplan="paper_intercept",
                   allocator=Capture())
    cut_infeasible, relaxed_witness = [], []
    for p in problems:
        order = [int(k) for k in correlation_order(p)]
        for j in range(len(order)):
            users = tuple(sorted(order[j:]))
            r = fast.solve_feasibility_fast(p, users, precheck=False)
            if r.info.get("stage") == "screen" and r.info.get("screen_rounds", 0) >= 1:
                cut_infeasible.append((p, users))
            elif r.info.get("stage") == "screen_witness":
                relaxed_witness.append((p, users))
                assert verify_allocation(p, users, r.w_users, r.w_e).ok
            if r.feasible:
                break                      # larger j only shrink a feasible set
        if len(cut_infeasible) >= 3 and len(relaxed_witness) >= 3:
            break
    assert len(cut_infeasible) >= 3 and len(relaxed_witness) >= 3
    for (p, users), want in ([(c, False) for c in cut_infeasible[:3]]
                             + [(c, True) for c in relaxed_witness[:3]]):
        full = fast.solve_feasibility_fast(p, users, objective="margin", screen=False,
                                           early_stop=False, precheck=False, witness=False)
        assert full.feasible is want, (users, full.info.get("margin"))
        assert (full.info["margin"] >= 0) is want
