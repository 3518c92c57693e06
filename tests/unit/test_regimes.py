"""The regime analysis of the paper's claims: paired statistics and the interior-optimum
detector on constructed studies whose answer is known."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from isjc_cosim.evaluation import regimes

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
    assert out["peak"] == 14.0 and out["mean"] > 0
    assert out["verdict"] == "n.s." and out["lo"] < 0 < out["hi"]


def test_interior_optimum_tests_every_interior_point_with_bonferroni():
    """Five MSE_max values, a peak at the second: found at its own x, tested at alpha / 3;
    a curve falling from the first value is "no" with a negative margin."""
    rng = np.random.default_rng(4)
    rows = []
    xs = (5.0, 10.0, 14.0, 20.0, 26.0)
    for cell, curve in ((1, (5.0, 6.0, 5.5, 5.2, 5.0)), (2, (6.0, 5.8, 5.5, 5.2, 5.0))):
        for rep in range(4):
            off = rng.normal(0, 0.3)
            rows += [{"cell": cell, "mse_max": x, "scheme": "isjc", "replicate": rep,
                      "avg_scheduled": y + off + rng.normal(0, 0.05)} for x, y in zip(xs, curve)]
    out = regimes.interior_optimum(pd.DataFrame(rows), ["cell"]).set_index("cell")
    assert out.loc[1, "verdict"] == "yes" and out.loc[1, "at"] == 10.0
    assert out.loc[2, "verdict"] == "no" and out.loc[2, "mean"] < 0 and out.loc[2, "peak"] == 5.0


def test_identical_differences_are_not_significant_with_three_pairs():
    """Zero spread has no t statistic: the exact sign-flip p = 2^(1-n) = 0.25 at n = 3."""
    s = regimes.paired_stats([1 / 92] * 3)
    assert s["p"] == pytest.approx(0.25) and regimes._verdict(s) == "n.s."
    assert regimes._verdict(regimes.paired_stats([0.5])) == "–"


def test_untestable_claims_and_duplicate_runs_are_reported_not_guessed():
    """Two MSE_max values cannot show an interior optimum; two runs in one cell (an axis
    the regime keys miss) raise instead of being averaged into one pair."""
    runs = _runs({2e-6: (5.0, 6.0, 5.0)})
    two = runs[runs["mse_max"] != 14.0]
    assert regimes.interior_optimum(two, ["paper_scale"]).iloc[0]["verdict"] == "–"
    with pytest.raises(ValueError, match="several runs"):
        regimes.paired_advantage(pd.concat([runs, runs]), ["paper_scale"])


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


def _slots(scale, err_turn, err_straight, pred_over_slot=None, reps=3):
    """A slot table: per replicate one 30-slot ISJC run at MSE_max = 14 with a 90-degree
    turn in slots 11-20 (about 3 m/s^2), ``err_*`` the squared errors, everyone served except
    ``pred_over_slot``, which is AN only with its prediction above MSE_max."""
    rows = []
    for rep in range(reps):
        for n in range(1, 31):
            turn = 11 <= n <= 20
            phi = (n - 10) * math.pi / 20 if turn else (0.0 if n < 11 else math.pi / 2)
            v = 20.0 * np.array([math.cos(phi), math.sin(phi)])
            over = n == pred_over_slot
            rows.append({"paper_scale": scale, "scheme": "isjc", "mse_max": 14.0,
                         "run_id": f"{scale}-{rep}", "replicate": rep, "slot": n,
                         "t_s": float(n), "true_vx": v[0], "true_vy": v[1],
                         "true_x": 0.0, "true_y": 0.0, "true_z": 0.0,
                         "sq_err": (err_turn if turn else err_straight) * (1 + 0.1 * rep),
                         "post_mse": 1.0 if n > 1 else 100.0,
                         "pred_mse": 20.0 if over else 10.0, "n_scheduled": 0 if over else 5,
                         "p_an_w": 0.5, "c4_binds": pd.NA if over else True})
    return pd.DataFrame(rows)


def test_turn_peak_and_bound_on_constructed_slots():
    """Errors 10x larger in the turn: log10 ratio 1, "yes"; equal errors: "no".  One AN-only
    slot predicting 20 > 14 breaks the bound claim in its regime only."""
    slots = pd.concat([_slots(2e-6, 10.0, 1.0), _slots(2e-5, 1.0, 1.0, pred_over_slot=25)])
    tp = regimes.turn_peak(slots, ["paper_scale"]).set_index("paper_scale")
    assert tp.loc[2e-6, "verdict"] == "yes"
    assert tp.loc[2e-6, "mean"] == pytest.approx(1.0, abs=0.1)
    assert tp.loc[2e-5, "verdict"] == "no"
    b = regimes.bound_held(slots, ["paper_scale"]).set_index("paper_scale")
    assert b.loc[2e-6, "verdict"] == "yes" and b.loc[2e-5, "verdict"] == "no"
    assert b.loc[2e-5, "pred over"] == pytest.approx(1 / 29)


def test_a_diverged_tracker_leaves_the_turn_claim_untested():
    """The same 10x turn errors, but the tracker's own position standard deviation (1 km)
    above the E-UAV's 100 m range from the I-UAV: its error measures the lost track, so the
    turn claim is "not testable" there, not reproduced; a tracker 1 m sure is kept."""
    lost = _slots(2e-6, 10.0, 1.0)
    lost["post_mse"] = 1e6
    kept = _slots(2e-5, 10.0, 1.0)
    slots = pd.concat([lost, kept])
    assert regimes.diverged_runs(slots) == set(lost["run_id"])
    tp = regimes.turn_peak(slots, ["paper_scale"]).set_index("paper_scale")
    assert tp.loc[2e-6, "verdict"] == "–" and tp.loc[2e-6, "diverged"] == 3
    assert tp.loc[2e-5, "verdict"] == "yes" and tp.loc[2e-5, "diverged"] == 0
    alone = regimes.turn_peak(lost, ["paper_scale"])
    assert list(alone["verdict"]) == ["–"]
    runs = pd.DataFrame([{"paper_scale": 2e-6, "scheme": sch, "mse_max": m, "replicate": r,
                          "run_id": f"{sch}{m}{r}", "avg_scheduled": 0.0}
                         for sch in ("isjc", "separate") for m in (5.0, 14.0, 26.0)
                         for r in range(3)])
    claims = regimes.claims_table(runs, lost, []).set_index("claim")
    turn = claims.loc["the tracking MSE peaks where the E-UAV turns"]
    assert turn["verdict"] == "not testable"
    assert "diverged" in turn["numbers"] and "3 of 3" in turn["numbers"]


def test_claims_table_names_the_regimes_where_a_claim_holds():
    """Two cells, the optimum and the turn peak in one only."""
    runs = _runs({2e-6: (5.0, 6.0, 5.0), 2e-5: (5.0, 6.0, 7.0)})
    slots = pd.concat([_slots(2e-6, 10.0, 1.0), _slots(2e-5, 1.0, 1.0, pred_over_slot=25)])
    claims = regimes.claims_table(runs, slots, ["paper_scale"]).set_index("claim")
    v = claims["verdict"]
    assert v.filter(like="interior").iloc[0] == "reproduced only in paper_scale = 2e-06"
    assert v.filter(like="every MSE_max").iloc[0] == "reproduced"
    assert v.filter(like="turns").iloc[0] == "reproduced only in paper_scale = 2e-06"
    assert v.filter(like="predicted MSE").iloc[0] == "reproduced only in paper_scale = 2e-06"
