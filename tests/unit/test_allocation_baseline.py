"""baseline.py: the separate-sensing baseline's sensing share and sub-slot targets."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.allocation_cases import make_slot_problems
from isjc_cosim.isjc.allocation.baseline import (allocate_separate, communication_problem,
                                                 probe_beam, probe_snr, sensing_share)
from isjc_cosim.isjc.allocation.scoring import score
from isjc_cosim.isjc.allocation.verify import predicted_mse, sensing_snr


@pytest.mark.parametrize("seed", range(5))
def test_rho_meets_c4_exactly_at_its_bound(seed):
    p = make_slot_problems(1, 40 + seed)[0]
    rho = sensing_share(p)
    assert 0 < rho < 1
    kappa = probe_snr(p)
    assert predicted_mse(p, rho * kappa) == pytest.approx(p.mse_max, rel=1e-9)
    assert predicted_mse(p, rho * (1 - 1e-6) * kappa) > p.mse_max       # smallest share
    # the probe is the best beam: eq. (7) with all power on a
    assert sensing_snr(p, probe_beam(p)) == pytest.approx(kappa, rel=1e-12)
    assert np.linalg.norm(probe_beam(p)) ** 2 == pytest.approx(p.p_max)


def test_unreachable_c4_gives_whole_slot_sensing():
    p = make_slot_problems(1, 41, sense_fraction=(1.5, 1.6))[0]
    assert math.isinf(sensing_share(p))
    a = allocate_separate(p)
    assert a.rho == 1.0 and a.scheduled == () and a.status == "an_only"


def test_communication_subslot_targets_are_time_scaled():
    p = make_slot_problems(1, 42)[0]
    rho = 0.3
    q = communication_problem(p, rho)
    assert q.gamma_min == pytest.approx(2 ** (p.r_min / (1 - rho)) - 1)
    assert q.gamma_leak == pytest.approx(2 ** (p.r_leakage / (1 - rho)) - 1)
    assert math.isinf(q.mse_max)
    assert p.mse_max == 14.0          # the original is untouched


def test_separate_allocation_meets_slot_average_targets():
    for p in make_slot_problems(2, 43):
        a = allocate_separate(p, rng=np.random.default_rng(0))
        assert a.scheme == "separate" and 0 < a.rho < 1
        assert a.pred_mse == pytest.approx(p.mse_max, rel=1e-9)
        assert a.sense_gain == a.rho and a.sensing_snr == pytest.approx(a.rho * probe_snr(p))
        if a.scheduled:
            # with the predicted channel as the truth the slot-average targets hold
            s = score(a, p, p.h_be_hat)
            assert s["min_true_rate"] >= p.r_min * (1 - 1e-6)
            assert s["max_true_leakage"] <= p.r_leakage * (1 + 1e-6)


def test_data_subslot_too_short_for_any_user_is_an_only_without_sdp():
    """rho just below 1: R_min/(1-rho) exceeds every user's single-user capacity."""
    from isjc_cosim.isjc.allocation.baseline import max_single_user_rate
    p = make_slot_problems(1, 43, sense_fraction=(0.999999, 0.9999995))[0]
    rho = sensing_share(p)
    assert 0 < rho < 1
    assert p.r_min / (1 - rho) > max_single_user_rate(p)

    def no_sdp(*args, **kwargs):  # the bound must decide before any solve
        raise AssertionError("an SDP was solved for a hopeless sub-slot")

    a = allocate_separate(p, feasibility=no_sdp)
    assert a.scheduled == () and a.rho == pytest.approx(rho)
    assert predicted_mse(p, a.sensing_snr) <= p.mse_max * (1 + 1e-9)
