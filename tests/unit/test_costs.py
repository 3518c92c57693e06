"""Paired mismatch and sensing costs (isjc_cosim.evaluation.costs) on synthetic runs tables.

The pairing is checked by construction: each oracle run's metrics are its partner's plus
a known offset, and every other run of the table differs at random, so any wrong pairing
(across a grid column, a replicate or a plan) shows as a nonzero spread.  The interval is
checked against scipy's own one-sample t test on differences gathered by hand.
"""

from __future__ import annotations

import itertools

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from isjc_cosim.evaluation.costs import COST_METRICS, paired_costs

BASE = ("avg_scheduled", "avg_secure_true", "secrecy_outage_rate", "ball_coverage")


def _runs(rng, *, plans=("straight", "s_turns"), turbulence=("none", "light"), reps=5,
          models=("cv", "imm", "matched", "genie")) -> pd.DataFrame:
    """A study's runs table: every (plan, turbulence, replicate, model), metrics random,
    seeds differing between models (as a run seed hashes the tracker section)."""
    rows = []
    for i, (plan, turb, rep, model) in enumerate(itertools.product(plans, turbulence,
                                                                   range(reps), models)):
        rows.append({"run_id": f"{i:016x}", "replicate": rep,
                     "seed": int(rng.integers(0, 2 ** 31)), "flightplan": plan,
                     "scheme": "isjc", "mse_max": 14.0, "slots": 92,
                     "avg_scheduled": rng.uniform(2, 6), "avg_secure_true": rng.uniform(1, 5),
                     "secrecy_outage_rate": rng.uniform(0, 0.3), "pos_rmse_m": rng.uniform(1, 9),
                     "anees": rng.uniform(0.5, 12), "wall_s": rng.uniform(10, 20),
                     "ball_coverage": rng.uniform(0.4, 1.0), "tracker_model": model,
                     "turbulence": turb, "model": model})
    return pd.DataFrame(rows)


def _key(r):
    return (r.flightplan, r.turbulence, r.replicate)


def _offset(runs, model, partner_model, offset):
    """Set each ``model`` run's metrics to its partner's (same plan, turbulence and
    replicate, model ``partner_model``) plus ``offset``."""
    partners = {_key(r): r for r in runs[runs.model == partner_model].itertuples()}
    for r in runs[runs.model == model].itertuples():
        for m, off in offset.items():
            runs.loc[r.Index, m] = getattr(partners[_key(r)], m) + off


def test_pairs_only_runs_of_one_grid_point_and_replicate():
    """matched = cv + offset exactly on each (plan, turbulence, replicate): the paired
    mean is the offset and the interval has zero width; genie = matched + another."""
    rng = np.random.default_rng(1)
    runs = _runs(rng)
    offset = {"avg_scheduled": 0.5, "avg_secure_true": 0.25, "secrecy_outage_rate": -0.05,
              "ball_coverage": 0.1}
    genie_offset = {"avg_scheduled": 0.125, "avg_secure_true": 0.5,
                    "secrecy_outage_rate": -0.02, "ball_coverage": 0.05}
    _offset(runs, "matched", "cv", offset)
    _offset(runs, "genie", "matched", genie_offset)
    runs = runs.sample(frac=1.0, random_state=3).reset_index(drop=True)   # order-free

    out = paired_costs(runs, ["flightplan"], "cv")
    compared = runs[runs.model.isin(["cv", "matched"])]
    assert list(out.flightplan) == list(dict.fromkeys(compared.flightplan))
    assert (out.n_pairs == 2 * 5).all()
    for m in COST_METRICS:
        src = "ball_coverage" if m == "ball_exit_rate" else m
        sign = -1.0 if m == "ball_exit_rate" else 1.0
        for name, off in (("mismatch", offset), ("sensing", genie_offset)):
            np.testing.assert_allclose(out[f"{name}_{m}"], sign * off[src], atol=1e-12)
            np.testing.assert_allclose(out[f"{name}_{m}_hi"] - out[f"{name}_{m}_lo"], 0.0,
                                       atol=1e-9)


def test_interval_is_the_one_sample_student_t_of_the_differences():
    """Mean and 95 % CI against scipy.stats.ttest_1samp on differences gathered by a loop."""
    rng = np.random.default_rng(7)
    runs = _runs(rng, reps=6)
    runs = runs.drop(runs.index[(runs.model == "cv") & (runs.replicate == 2)
                                & (runs.flightplan == "s_turns")][:1])   # one unpaired run
    out = paired_costs(runs, ["flightplan", "turbulence"], "cv").set_index(
        ["flightplan", "turbulence"])
    for (plan, turb), row in out.iterrows():
        sub = runs[(runs.flightplan == plan) & (runs.turbulence == turb)]
        for name, (a, b) in (("mismatch", ("matched", "cv")), ("sensing", ("genie", "matched"))):
            d = {m: [] for m in COST_METRICS}
            for rep in range(6):
                ra = sub[(sub.model == a) & (sub.replicate == rep)]
                rb = sub[(sub.model == b) & (sub.replicate == rep)]
                if len(ra) == 1 and len(rb) == 1:
                    for m in COST_METRICS:
                        if m == "ball_exit_rate":
                            d[m].append(rb.ball_coverage.item() - ra.ball_coverage.item())
                        else:
                            d[m].append(ra[m].item() - rb[m].item())
            if name == "mismatch":
                assert row.n_pairs == len(d["avg_scheduled"])
            for m, values in d.items():
                res = stats.ttest_1samp(values, 0.0)
                ci = res.confidence_interval(0.95)
                assert row[f"{name}_{m}"] == pytest.approx(np.mean(values), abs=1e-12)
                assert row[f"{name}_{m}_lo"] == pytest.approx(ci.low, abs=1e-12)
                assert row[f"{name}_{m}_hi"] == pytest.approx(ci.high, abs=1e-12)
    assert out.loc[("s_turns", "none"), "n_pairs"] + out.loc[("s_turns", "light"), "n_pairs"] == 11


def test_no_genie_runs_leave_the_sensing_cost_nan_and_nan_metrics_drop_per_metric():
    rng = np.random.default_rng(2)
    runs = _runs(rng, plans=("straight",), turbulence=("none",), reps=4,
                 models=("imm", "matched"))
    runs.loc[(runs.model == "imm") & (runs.replicate == 0), "secrecy_outage_rate"] = np.nan
    out = paired_costs(runs, ["flightplan"], "imm")
    row = out.iloc[0]
    assert row.n_pairs == 4
    assert all(np.isnan(row[f"sensing_{m}{s}"]) for m in COST_METRICS for s in ("", "_lo", "_hi"))
    m, t = runs[runs.model == "matched"], runs[runs.model == "imm"]
    d = (m.set_index("replicate").secrecy_outage_rate
         - t.set_index("replicate").secrecy_outage_rate).dropna()
    assert len(d) == 3 and row.mismatch_secrecy_outage_rate == pytest.approx(d.mean())
    ci = stats.ttest_1samp(d, 0.0).confidence_interval(0.95)
    assert row.mismatch_secrecy_outage_rate_lo == pytest.approx(ci.low)


def test_refuses_an_ambiguous_or_impossible_pairing():
    rng = np.random.default_rng(4)
    runs = _runs(rng, plans=("straight",), turbulence=("none",), reps=3)
    with pytest.raises(ValueError, match="no unique pairing"):
        paired_costs(runs.drop(columns=["turbulence"]).assign(replicate=0), ["flightplan"], "cv")
    with pytest.raises(ValueError, match="not a grid column"):
        paired_costs(runs, ["anees"], "cv")
    with pytest.raises(ValueError, match="no runs of model 'ca'"):
        paired_costs(runs, ["flightplan"], "ca")
