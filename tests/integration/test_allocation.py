"""Allocation end to end on a run of slot problems: both schemes, scored against the truth."""

from __future__ import annotations

import numpy as np

from allocation_cases import make_slot_problems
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
