"""witness.py: the zero-forcing witness decides only sets that the SDR calls feasible.

The witness is a sufficient test: a found witness must be a point of (16) (the numpy check,
and the conic model's own verdict on the same set), its beams must zero-force, and the
scheduling search must end on the same user set with the witness as without it.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import pytest

from tests.allocation_cases import make_slot_problems
from isjc_cosim.isjc.allocation import witness as wit
from isjc_cosim.isjc.allocation.allocator import SlotAllocator, allocate
from isjc_cosim.isjc.allocation.fast import solve_feasibility_fast
from isjc_cosim.isjc.allocation.scheduling import correlation_order
from isjc_cosim.isjc.allocation.verify import (verify_allocation, worst_case_leakage_sinr)


@pytest.fixture(scope="module")
def problems():
    """K = 6 on a 3x3 array (seconds per SDR), at three SINR targets."""
    out = []
    for i, p in enumerate(make_slot_problems(6, 77, array=(3, 3), n_users=6)):
        out.append(dataclasses.replace(p, r_min=[2.0, 4.0, 6.0][i % 3]))
    return out


def _sets(p):
    """The de-selection suffixes of the correlation order (the sets the search tries)."""
    order = [int(k) for k in correlation_order(p)]
    return [tuple(sorted(order[j:])) for j in range(len(order))]


def test_a_witness_is_a_feasible_point_the_sdr_agrees_with(problems):
    """Every witness passes the numpy check of C1-C4 (C3 at its analytic worst case on the
    ball), zero-forces the other users and the predicted E-UAV channel, and the SDR alone
    calls its set feasible too."""
    found = 0
    for p in problems:
        for users in _sets(p):
            w = wit.zf_witness(p, users)
            if w is None:
                continue
            found += 1
            assert w.feasible and w.n_solves == 0 and w.info["stage"] == "witness"
            assert verify_allocation(p, users, w.w_users, w.w_e).ok
            H = p.h_users[list(users)]
            gains = np.abs(np.conj(H) @ w.w_users.T)         # |h_k^H w_j|
            off = gains[~np.eye(len(users), dtype=bool)]
            assert np.all(off <= 1e-9 * np.max(np.diag(gains)))
            assert np.all(np.abs(np.conj(w.w_users) @ p.h_be_hat)
                          <= 1e-9 * np.linalg.norm(p.h_be_hat) * np.linalg.norm(w.w_users, axis=1))
            sdr = solve_feasibility_fast(p, users, witness=False)
            assert sdr.feasible, users
    assert found >= 3


def test_the_lp_c3_row_bounds_the_worst_case_leakage(problems):
    """The LP's C3 row is conservative: at the LP's powers the exact worst case over the
    ball (trust-region maximum) stays below Gamma_e."""
    checked = 0
    for p in problems:
        for users in _sets(p):
            U = wit.zf_directions(p, users)
            u_e = wit.an_direction(p, users, 0.0)
            if U is None or u_e is None:
                continue
            pw = wit.power_lp(p, users, U, u_e, wit.c4_sensing_fraction(p, wit.MODEL_MARGIN))
            if pw is None:
                continue
            for k in range(len(users)):
                g, _ = worst_case_leakage_sinr(p, np.sqrt(pw[k]) * U[k], np.sqrt(pw[-1]) * u_e)
                assert g <= p.gamma_leak
            checked += 1
    assert checked >= 3


@pytest.mark.parametrize("scheme", ["isjc", "separate"])
def test_the_search_ends_on_the_same_set_with_and_without_the_witness(problems, scheme):
    """The witness only shortcuts feasible verdicts: the scheduled set is the SDR-only one."""
    sdr_only = functools.partial(solve_feasibility_fast, witness=False)
    used = 0
    for p in problems:
        a = allocate(p, scheme=scheme, rng=np.random.default_rng(0))
        b = allocate(p, scheme=scheme, rng=np.random.default_rng(0), feasibility=sdr_only)
        assert a.scheduled == b.scheduled and a.status == b.status
        used += a.n_solves < b.n_solves
    assert used >= 1


def test_allocation_witness_key_switches_it_off(problems):
    """``allocation.witness = "none"``: every set goes to the SDR (conic solves on each
    scheduled slot); an unknown value is refused naming the key."""
    from isjc_cosim.errors import InputError
    from isjc_cosim.scenario import Scenario, with_overrides
    sc = with_overrides(Scenario(), {"allocation.witness": ("none", None)})
    al = SlotAllocator.from_scenario(sc)
    assert al.witness == "none"
    p = problems[0]
    a = al.allocate(p, np.random.default_rng(0))
    assert a.n_solves >= 1
    with pytest.raises(InputError, match="allocation.witness"):
        with_overrides(Scenario(), {"allocation.witness": ("maybe", None)})


def test_cutting_plane_witnesses_are_feasible_points_too(problems, monkeypatch):
    """With the conservative C3 rows skipped, the cutting-plane rounds alone find
    witnesses; each passes the numpy check and the SDR calls its set feasible."""
    lp = wit.power_lp

    def cuts_only(problem, users, U, u_e, tau, margin=wit.MODEL_MARGIN, cuts=None):
        return None if cuts is None else lp(problem, users, U, u_e, tau, margin, cuts)
    monkeypatch.setattr(wit, "power_lp", cuts_only)
    rounds = []
    for p in problems:
        for users in _sets(p):
            w = wit.zf_witness(p, users)
            if w is None:
                continue
            rounds.append(w.info["cut_rounds"])
            assert verify_allocation(p, users, w.w_users, w.w_e).ok
            assert solve_feasibility_fast(p, users, witness=False).feasible, users
    assert len(rounds) >= 3 and min(rounds) >= 1
