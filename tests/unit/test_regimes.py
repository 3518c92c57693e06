"""The regime analysis of the paper's claims: paired statistics and the interior-optimum
detector on constructed studies whose answer is known."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from isjc_cosim import regimes

MSE = (5.0, 14.0, 26.0)


def _runs(curves: dict, noise: float = 0.05, seeds: int = 4, separate_gap: float = 0.5,
          rng_seed: int = 0) -> pd.DataFrame:
    """A runs table of a 2-cell grid over ``paper_scale``: per cell an ISJC curve of served
    users against MSE_max, plus replicate noise; separate = ISJC - ``separate_gap``."""
    rng = np.random.default_rng(rng_seed)
    rows = []
    for scale, curve in curves.items():
        for rep in range(seeds):
            offset = rng.normal(0.0, 0.3)          # a replicate's flight: shared by its runs
            for m, y in zip(MSE, curve):
                yi = y + offset + rng.normal(0.0, noise)
                rows.append({"paper_scale": scale, "mse_max": m, "scheme": "isjc",
                             "replicate": rep, "avg_scheduled": yi})
                rows.append({"paper_scale": scale, "mse_max": m, "scheme": "separate",
                             "replicate": rep,
                             "avg_scheduled": yi - separate_gap + rng.normal(0.0, noise)})
    return pd.DataFrame(rows)


def test_interior_optimum_found_on_a_peaked_curve_and_not_on_a_rising_one():
    """Cell 1 peaks at MSE_max = 14 by 1 user, cell 2 rises monotonically: "yes" / "no",
    although the replicates' common offsets (sd 0.3) are larger than the noise."""
    runs = _runs({2e-6: (5.0, 6.0, 5.0), 2e-5: (5.0, 6.0, 7.0)})
    out = regimes.interior_optimum(runs, ["paper_scale"]).set_index("paper_scale")
    assert out.loc[2e-6, "verdict"] == "yes" and out.loc[2e-6, "peak"] == 14.0
    assert out.loc[2e-6, "lo"] > 0 and out.loc[2e-6, "mean"] == pytest.approx(1.0, abs=0.15)
    assert out.loc[2e-5, "verdict"] == "no" and out.loc[2e-5, "peak"] == 26.0


def test_interior_optimum_within_noise_is_not_significant():
    """A 0.05-user bump under 0.3-user replicate-independent noise: interior, not "yes"."""
    runs = _runs({2e-6: (5.0, 5.05, 5.0)}, noise=0.3, seeds=3, rng_seed=3)
    out = regimes.interior_optimum(runs, ["paper_scale"]).iloc[0]
    if out["peak"] == 14.0:
        assert out["verdict"] == "n.s." and out["lo"] < 0 < out["hi"]
    else:
        assert out["verdict"] == "no"


def test_paired_statistics_equal_scipys_paired_t_test():
    """The paired interval and p-value against scipy.stats.ttest_rel and the t quantile."""
    rng = np.random.default_rng(1)
    a = rng.normal(3.0, 1.0, 5)
    b = a - 0.4 + rng.normal(0.0, 0.3, 5)
    s = regimes.paired_stats(a - b)
    ref = stats.ttest_rel(a, b)
    assert s["p"] == pytest.approx(ref.pvalue, rel=1e-12)
    ci = ref.confidence_interval(0.95)
    assert (s["lo"], s["hi"]) == pytest.approx((ci.low, ci.high), rel=1e-12)
    assert s["n"] == 5


def test_paired_advantage_uses_the_pairs():
    """A constant 0.5-user gap under large replicate offsets is significant only paired."""
    runs = _runs({2e-6: (5.0, 6.0, 7.0)}, noise=0.01, seeds=3)
    adv = regimes.paired_advantage(runs, ["paper_scale"])
    per_m = adv[adv["mse_max"].notna()]
    assert (per_m["verdict"] == "yes").all()
    assert per_m["mean"].to_numpy() == pytest.approx([0.5] * 3, abs=0.05)
    # unpaired, the replicate offsets (sd 0.3) would swamp a gap this size at n = 3
    g = runs[runs["mse_max"] == 14.0]
    welch = stats.ttest_ind(g[g.scheme == "isjc"].avg_scheduled,
                            g[g.scheme == "separate"].avg_scheduled, equal_var=False)
    assert welch.pvalue > per_m[per_m["mse_max"] == 14.0]["p"].iloc[0]


def test_claims_table_names_the_regimes_where_a_claim_holds():
    """Two cells, the optimum in one only: "reproduced only in paper_scale = 2e-06"."""
    runs = _runs({2e-6: (5.0, 6.0, 5.0), 2e-5: (5.0, 6.0, 7.0)})
    slots = pd.DataFrame({
        "paper_scale": [2e-6, 2e-5], "scheme": "isjc", "n_scheduled": 1, "mse_max": 14.0,
        "pred_mse": [10.0, 20.0], "sq_err": 1.0, "run_id": [0, 1], "replicate": 0,
        "slot": 2, "post_mse": 1.0, "p_an_w": 0.5, "c4_binds": pd.array([True, False]),
        "true_x": 0.0, "true_y": 0.0, "true_vx": 0.0, "true_vy": 0.0, "t_s": 1.0})
    claims = regimes.claims_table(runs, slots, ["paper_scale"]).set_index("claim")
    v = claims["verdict"]
    assert v.filter(like="interior").iloc[0] == "reproduced only in paper_scale = 2e-06"
    assert v.filter(like="every MSE_max").iloc[0] == "reproduced"
    # a prediction above MSE_max (20 > 14) in one cell
    assert v.filter(like="predicted MSE").iloc[0] == "reproduced only in paper_scale = 2e-06"
    assert math.isnan(regimes.paired_stats([]).get("mean"))
