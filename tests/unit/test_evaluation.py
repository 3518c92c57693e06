"""The evaluation quantities against their definitions: the chi-square time-average test
on draws of known law, and the two secrecy shares of a run against the counts."""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy.stats import binom, chi2

from isjc_cosim.evaluation.consistency import anees, time_average_test
from isjc_cosim.evaluation.scoring import (insecure_service_rate, leaking_user_slots,
                                           secrecy_outage_rate)


def test_the_time_average_test_sees_the_law_of_its_draws():
    """chi2(6) draws are inside the band in about 95 % of seeds, and each run's share of
    values inside the per-slot band is binomial(n, 0.95); draws 3x too large read
    "above" (overconfident), 3x too small "below"."""
    n, seeds = 200, 60
    inside = 0
    for seed in range(seeds):
        v = np.random.default_rng(seed).chisquare(6, size=n)
        t = time_average_test(v, dof=6)
        inside += t["verdict"] == "inside"
        assert t["n"] == n and t["band"][0] < 6 < t["band"][1]
        lo, hi = binom.ppf([5e-6, 1 - 5e-6], n, 0.95) / n     # 1e-5 per seed: 6e-4 in all
        assert lo <= t["inside"] <= hi
        assert time_average_test(3 * v, dof=6)["verdict"] == "above"
        assert time_average_test(v / 3, dof=6)["verdict"] == "below"
    assert binom.ppf(0.0005, seeds, 0.95) <= inside      # 95 % coverage, 99.9 % bound
    assert time_average_test([np.nan, np.inf], dof=6)["verdict"] is None


def test_the_band_is_the_chi2_quantile_of_the_mean():
    v = np.random.default_rng(1).chisquare(4, size=50)
    t = time_average_test(np.r_[v, np.nan], dof=4, prob=0.9)
    lo, hi = chi2.ppf([0.05, 0.95], 4 * 50) / 50
    assert t["n"] == 50 and np.allclose(t["band"], (lo, hi), rtol=0, atol=1e-12)
    assert anees(np.r_[v, np.nan], 4) == v.mean() / 4


def test_the_outage_never_exceeds_the_insecure_service_and_both_come_from_the_counts():
    """A leaking user is not served securely, so the secrecy outage (leaking share) is at
    most the insecure-service share; both are the pooled ratios of the counts, and the
    study's leaking user-slots give back the count from a run's rate."""
    rng = np.random.default_rng(7)
    for _ in range(50):
        n = int(rng.integers(2, 30))
        sched = rng.integers(0, 11, n)
        leaking = rng.binomial(sched, 0.2)
        short = rng.binomial(sched - leaking, 0.3)          # served, but below R_min
        slots = pd.DataFrame({"n_scheduled": sched, "n_leaking": leaking,
                              "n_secure_true": sched - leaking - short})
        out, insecure = secrecy_outage_rate(slots), insecure_service_rate(slots)
        if sched.sum() == 0:
            assert np.isnan(out) and np.isnan(insecure)
            continue
        assert out == leaking.sum() / sched.sum()
        assert out <= insecure and np.isclose(insecure, (leaking + short).sum() / sched.sum())
        run = pd.DataFrame({"avg_scheduled": [sched.mean()], "slots": [n],
                            "secrecy_outage_rate": [out]})
        assert leaking_user_slots(run)[0] == leaking.sum()
