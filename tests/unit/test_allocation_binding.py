"""C4 against C3 on the allocated AN beam (``allocation.binding``).

``an_jam_w`` is checked against an independent path: the exact worst-case leakage SINR
over the ball (``verify.worst_case_leakage_sinr``, Dinkelbach with the full-dimensional
trust region) holds C3 at the returned power and fails just below it; ``an_c4_w`` against
eq. (18): the echo of that power on the beam gives exactly C4's bound.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from isjc_cosim.isjc.allocation import binding
from isjc_cosim.isjc.allocation.scheduling import schedule
from isjc_cosim.isjc.allocation.verify import predicted_mse, worst_case_leakage_sinr
from isjc_cosim.synthetic.slot_problems import make_slot_problems


def _c3_holds(problem, alloc, w_e) -> bool:
    return all(worst_case_leakage_sinr(problem, alloc.w_users[k], w_e)[0]
               <= problem.gamma_leak for k in alloc.scheduled)


@pytest.fixture(scope="module")
def served():
    out = []
    for p in make_slot_problems(6, seed=11):
        a = schedule(p)
        if a.scheduled:
            out.append((p, a))
    assert len(out) >= 3
    return out


def test_jamming_power_is_the_smallest_that_meets_c3(served):
    for p, a in served:
        b = binding.c4_binding(p, a)
        p_an = float(np.sum(np.abs(a.w_e) ** 2))
        unit = a.w_e / math.sqrt(p_an)
        assert 0.0 <= b["an_jam_w"] <= p_an * (1 + 1e-6)   # the allocation meets C3
        if b["an_jam_w"] > 0:
            assert _c3_holds(p, a, math.sqrt(b["an_jam_w"]) * unit)
            assert not _c3_holds(p, a, math.sqrt(b["an_jam_w"] * (1 - 1e-4)) * unit)
        else:
            assert _c3_holds(p, a, 0.0 * unit)


def test_c4_power_puts_the_predicted_mse_on_the_bound(served):
    """eq. (18): the echo of an_c4_w on the allocated beam gives Tr(C_hat) = MSE_max, and
    the allocation itself (which meets C4) sends at least that much."""
    for p, a in served:
        b = binding.c4_binding(p, a)
        p_an = float(np.sum(np.abs(a.w_e) ** 2))
        if b["s_min"] == 0.0:
            continue
        w = math.sqrt(b["an_c4_w"] / p_an) * a.w_e
        snr = p.snr_per_w * abs(np.vdot(p.a_sense, w)) ** 2
        assert predicted_mse(p, snr) == pytest.approx(p.mse_max, rel=1e-6)
        assert b["an_c4_w"] <= p_an * (1 + 1e-6)


def test_undefined_without_users_or_for_the_baseline(served):
    p, a = served[0]
    assert binding.c4_binding(p, dataclasses.replace(a, scheduled=())) == binding.NONE
    assert binding.c4_binding(p, dataclasses.replace(a, scheme="separate")) == binding.NONE
