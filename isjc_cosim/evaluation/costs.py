"""Mismatch and sensing costs of a tracker, paired run by run with the two oracles.

On one flight and replicate a study runs a deployable tracker (``cv``, ``imm``, ...) and
the two references of ``tracker.model`` (docs/model.md):

- ``matched``: the default filter told the truth's mean acceleration over each slot, so
  its motion model is exactly right;
- ``genie``: told the true state, with the posterior Cramer-Rao bound as its covariance.

For a metric m of the runs table the costs are differences of paired runs,

    mismatch_m = m(matched) - m(tracker)     (what a wrong motion model costs)
    sensing_m  = m(genie) - m(matched)       (what estimating the state at all costs)

averaged over the pairs of a group, with the paired 95 % confidence interval
mean +/- t_{0.975, n-1} s / sqrt(n) (Student t on the n differences, s their sample
standard deviation).  Two runs pair when they agree on every grid column of the table
and on the replicate (the seed where the table has no replicate), and differ in the
``model`` column alone.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from .. import results
from .regimes import paired_stats

#: the runs-table metrics a cost is given for (``ball_exit_rate`` = 1 - ``ball_coverage``)
COST_METRICS = ("avg_scheduled", "avg_secure_true", "secrecy_outage_rate", "ball_exit_rate")

#: the two references of ``tracker.model``
MATCHED, GENIE = "matched", "genie"

#: two-sided confidence level of the intervals
CONFIDENCE = 0.95

#: columns that label or measure a run, never a point of the grid: the run's id, its
#: seed (a run's seed hashes its tracker section, so two trackers' runs of one
#: replicate need not share it), the tracker (what is compared) and the summary's
#: metrics; ``scheme`` and ``mse_max`` are summary keys that are grid points too
_NOT_GRID = ({"run_id", "seed", "replicate", "model", "tracker_model", results.ORACLE_KEY,
              "ball_exit_rate"}
             | (set(results.SUMMARY_KEYS) - {"scheme", "mse_max"}))


def _model_column(runs: pd.DataFrame) -> str:
    """``model`` (a grid over ``tracker.model``), else the summary's ``tracker_model``."""
    for c in ("model", "tracker_model"):
        if c in runs.columns:
            return c
    raise ValueError("the runs table has no 'model' or 'tracker_model' column: "
                     "not a study over tracker.model")


def pair_keys(runs: pd.DataFrame) -> list[str]:
    """The columns two runs must agree on to pair: the grid's and the replicate."""
    keys = [c for c in runs.columns if c not in _NOT_GRID]
    keys.append("replicate" if "replicate" in runs.columns else "seed")
    return keys


def _metric_table(runs: pd.DataFrame) -> pd.DataFrame:
    out = runs.copy()
    missing = [m for m in COST_METRICS if m != "ball_exit_rate" and m not in out.columns]
    if "ball_coverage" not in out.columns:
        missing.append("ball_coverage")
    if missing:
        raise ValueError(f"the runs table lacks the column(s) {', '.join(missing)}")
    out["ball_exit_rate"] = 1.0 - out["ball_coverage"].astype(float)
    return out


def _pairs(runs: pd.DataFrame, keys: list[str], col: str, a: str, b: str) -> pd.DataFrame:
    """One row per pair (run of model ``a``, run of model ``b``) agreeing on ``keys``,
    with ``<m>_a`` and ``<m>_b`` per metric."""
    cols = keys + list(COST_METRICS)
    left = runs.loc[runs[col] == a, cols]
    right = runs.loc[runs[col] == b, cols]
    for side, name in ((left, a), (right, b)):
        dup = side.duplicated(keys, keep=False)
        if dup.any():
            first = side.loc[dup, keys].iloc[0].to_dict()
            raise ValueError(f"{int(dup.sum())} runs of model {name!r} share their grid "
                             f"point and replicate (e.g. {first}): no unique pairing")
    return left.merge(right, on=keys, suffixes=("_a", "_b"), how="inner")


def paired_interval(d) -> tuple[float, float, float]:
    """Mean of the paired differences ``d`` (NaNs dropped) and its two-sided
    :data:`CONFIDENCE` Student-t interval (:func:`isjc_cosim.evaluation.regimes.paired_stats`); the
    interval is NaN below two differences."""
    s = paired_stats(d, alpha=1.0 - CONFIDENCE)
    return s["mean"], s["lo"], s["hi"]


def paired_costs(runs: pd.DataFrame, by: list[str], tracker: str) -> pd.DataFrame:
    """Mismatch cost (matched - ``tracker``) and sensing cost (genie - matched) per group.

    Parameters
    ----------
    runs : DataFrame
        A study's runs table (``runs.parquet``) with runs of ``tracker`` and of
        ``matched`` (and optionally ``genie``) in its ``model`` column.
    by : list of str
        Grid columns to group by, e.g. ``["flightplan"]`` or ``["family", "intensity_g"]``.
    tracker : str
        The deployable tracker whose costs are wanted (a value of ``model``).

    Returns
    -------
    DataFrame
        One row per group of ``by`` (in the order they first appear): the ``by``
        columns, ``n_pairs`` (matched-tracker pairs), and per metric m of
        :data:`COST_METRICS` ``mismatch_<m>``, ``mismatch_<m>_lo``, ``mismatch_<m>_hi``,
        ``sensing_<m>``, ``sensing_<m>_lo``, ``sensing_<m>_hi``: the mean over the
        group's pairs and the paired 95 % Student-t interval (:func:`paired_interval`;
        NaN where the group has fewer than two finite differences, and the sensing
        columns NaN where it has no genie runs).  A metric NaN in one run of a pair
        (``secrecy_outage_rate`` of a run serving nobody) leaves that pair out of that
        metric only.
    """
    by = list(by)
    col = _model_column(runs)
    runs = _metric_table(runs)
    keys = pair_keys(runs)
    unknown = [c for c in by if c not in keys]
    if unknown:
        raise ValueError(f"cannot group by {', '.join(map(repr, unknown))}: not a grid "
                         f"column of the runs table ({', '.join(keys)})")
    models = set(runs[col].astype(str))
    for name in (tracker, MATCHED):
        if name not in models:
            raise ValueError(f"no runs of model {name!r} in the runs table "
                             f"(models: {', '.join(sorted(models))})")
    mismatch = _pairs(runs, keys, col, MATCHED, tracker)
    sensing = _pairs(runs, keys, col, GENIE, MATCHED)
    groups = runs.loc[runs[col].isin([tracker, MATCHED]), by].drop_duplicates()
    rows = []
    for _, g in groups.iterrows():
        row = g.to_dict()
        sel = {name: _select(frame, g, by) for name, frame in
               (("mismatch", mismatch), ("sensing", sensing))}
        row["n_pairs"] = int(len(sel["mismatch"]))
        for m in COST_METRICS:
            for name, frame in sel.items():
                d = frame[f"{m}_a"].to_numpy(float) - frame[f"{m}_b"].to_numpy(float)
                row[f"{name}_{m}"], row[f"{name}_{m}_lo"], row[f"{name}_{m}_hi"] = \
                    paired_interval(d)
        rows.append(row)
    columns = by + ["n_pairs"] + [f"{name}_{m}{s}" for m in COST_METRICS
                                  for name in ("mismatch", "sensing")
                                  for s in ("", "_lo", "_hi")]
    return pd.DataFrame(rows, columns=columns).reset_index(drop=True)


def _select(frame: pd.DataFrame, group: pd.Series, by: list[str]) -> pd.DataFrame:
    """The rows of ``frame`` in ``group`` (NaN matching NaN, as in the pairing)."""
    mask = np.ones(len(frame), bool)
    for c in by:
        v = group[c]
        col = frame[c]
        mask &= (col.isna().to_numpy() if pd.isna(v) else (col == v).to_numpy())
    return frame[mask]


def mismatch_costs(runs: pd.DataFrame, by: list[str]) -> pd.DataFrame:
    """The mismatch cost of every deployable tracker of a study with ``matched`` runs
    (:func:`paired_costs` per tracker, column ``model``
    added); empty without ``matched`` runs."""
    if "model" not in runs or MATCHED not in set(runs["model"]):
        return pd.DataFrame()
    parts = []
    for m in sorted(set(runs["model"]) - {MATCHED, GENIE}):
        c = paired_costs(runs, by=by, tracker=m)
        if len(c):
            parts.append(c.assign(model=m))
    return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()
