"""The paper's four claims, tested per calibration regime of a study.

A *regime* is one cell of a study's grid without ``mse_max``, ``scheme`` and the
replicate (for example one ``paper_scale`` x ``sigma_e_dbm`` pair).  Runs that differ only
in scheme or MSE_max share their replicate's flight and noise (common random numbers), so
every comparison here is *paired* by replicate: per-replicate differences, a Student-t
interval over the replicates and a paired t-test (n - 1 degrees of freedom, n the
replicates; nothing pools the MSE_max values of one replicate as if they were
independent).

The claims (Wei, Liu, Ng, Schober, ICASSP 2022, Sec. 5):

1. **advantage**: ISJC serves more users than separate sensing at every MSE_max;
   per MSE_max the paired difference of ``avg_scheduled`` (:func:`paired_advantage`).
2. **interior optimum**: served users against MSE_max has an interior maximum
   (:func:`interior_optimum`).
3. **turn peak**: the tracking MSE peaks where the E-UAV turns: the mean squared error
   over turn slots against the other slots once the tracker has converged
   (:func:`turn_peak`).
4. **bound**: the predicted MSE stays below MSE_max in every slot that serves somebody
   (:func:`bound_held`).

:func:`c4_binding_share` gives, per cell, the share of slots where C4 needs more AN
power than jamming alone (``c4_binds``, :mod:`isjc_cosim.isjc.allocation.binding`).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
from scipy import stats

#: significance level of every interval and test here
ALPHA = 0.05
PAIR_KEY = "replicate"
X_KEY = "mse_max"


def paired_stats(d) -> dict:
    """Mean of paired differences, its 95 % Student-t interval and the two-sided p-value
    of the paired t-test (H0: mean 0).  One pair: no interval, p NaN."""
    d = np.asarray(d, float)
    d = d[np.isfinite(d)]
    n = int(d.size)
    if n == 0:
        return {"n": 0, "mean": math.nan, "lo": math.nan, "hi": math.nan, "p": math.nan}
    mu = float(d.mean())
    if n == 1:
        return {"n": 1, "mean": mu, "lo": math.nan, "hi": math.nan, "p": math.nan}
    se = float(d.std(ddof=1)) / math.sqrt(n)
    if se == 0.0:
        p = 1.0 if mu == 0.0 else 0.0
        return {"n": n, "mean": mu, "lo": mu, "hi": mu, "p": p}
    half = float(stats.t.ppf(1 - ALPHA / 2, n - 1)) * se
    p = float(2 * stats.t.sf(abs(mu) / se, n - 1))
    return {"n": n, "mean": mu, "lo": mu - half, "hi": mu + half, "p": p}


def _verdict(s: dict) -> str:
    """"yes" (interval above 0), "no" (interval below 0 or mean <= 0 with no interval
    above), "n.s." (positive mean, interval across 0)."""
    if not math.isfinite(s["mean"]):
        return "–"
    if math.isfinite(s["lo"]) and s["lo"] > 0:
        return "yes"
    if s["mean"] <= 0 or (math.isfinite(s["hi"]) and s["hi"] < 0):
        return "no"
    return "n.s."


def regime_keys(runs: pd.DataFrame, axes: list[str]) -> list[str]:
    """The grid columns that define a regime (all but scheme, MSE_max, flight plan)."""
    return [k for k in axes if k in runs.columns and k not in ("scheme", X_KEY, "flightplan")]


def _groups(df: pd.DataFrame, keys: list[str]):
    if keys:
        for cell, g in df.groupby(keys, sort=True):
            yield (cell if isinstance(cell, tuple) else (cell,)), g
    else:
        yield (), df


def paired_advantage(runs: pd.DataFrame, keys: list[str], metric: str = "avg_scheduled",
                     a: str = "isjc", b: str = "separate") -> pd.DataFrame:
    """Per regime and MSE_max: ``metric`` of scheme ``a`` minus ``b``, paired by
    replicate (:func:`paired_stats`), and per regime the same for the mean over MSE_max
    of each replicate's differences (row ``mse_max`` NaN)."""
    rows = []
    for cell, g in _groups(runs, keys):
        wide = g.pivot_table(index=[PAIR_KEY, X_KEY], columns="scheme", values=metric)
        if a not in wide or b not in wide:
            continue
        d = (wide[a] - wide[b]).dropna()
        for m, dm in d.groupby(level=X_KEY):
            rows.append({**dict(zip(keys, cell)), X_KEY: float(m), **paired_stats(dm)})
        per_rep = d.groupby(level=PAIR_KEY).mean()
        rows.append({**dict(zip(keys, cell)), X_KEY: math.nan, **paired_stats(per_rep)})
    out = pd.DataFrame(rows)
    if len(out):
        out["verdict"] = [_verdict(r) for r in out.to_dict("records")]
    return out


def interior_optimum(runs: pd.DataFrame, keys: list[str], metric: str = "avg_scheduled",
                     scheme: str = "isjc") -> pd.DataFrame:
    """Per regime: does ``metric`` against MSE_max have an interior maximum?

    The peak is the MSE_max of the largest mean over replicates.  If it is interior, each
    replicate's margin d = y(peak) - max(y(first MSE_max), y(last MSE_max)) is tested
    (:func:`paired_stats`): "yes" when its 95 % interval lies above 0.  A peak at an end
    of the range is "no".  With more than one interior MSE_max the peak is picked on the
    same data, which favours "yes"; with three it is the middle one, fixed in advance.
    """
    rows = []
    for cell, g in _groups(runs[runs["scheme"] == scheme], keys):
        wide = g.pivot_table(index=PAIR_KEY, columns=X_KEY, values=metric).sort_index(axis=1)
        xs = [float(x) for x in wide.columns]
        row = {**dict(zip(keys, cell)), "peak": math.nan, "n": int(len(wide)),
               "mean": math.nan, "lo": math.nan, "hi": math.nan, "p": math.nan,
               "verdict": "–"}
        if len(xs) >= 3:
            means = wide.mean(axis=0)
            peak = float(means.idxmax())
            row["peak"] = peak
            if xs[0] < peak < xs[-1]:
                d = wide[peak] - np.maximum(wide[xs[0]], wide[xs[-1]])
                row.update(paired_stats(d))
                row["verdict"] = _verdict(row)
            else:
                row.update(paired_stats(wide[peak] - wide[peak]))
                row["verdict"] = "no"
        rows.append(row)
    return pd.DataFrame(rows)


def _converged(run_slots: pd.DataFrame) -> pd.DataFrame:
    """The slots from the first whose posterior MSE meets the run's MSE_max on."""
    s = run_slots.sort_values("slot")
    ok = np.flatnonzero(s["post_mse"].to_numpy(float) <= s["mse_max"].to_numpy(float))
    return s.iloc[ok[0]:] if ok.size else s.iloc[0:0]


def turn_peak(slots: pd.DataFrame, keys: list[str], scheme: str = "isjc") -> pd.DataFrame:
    """Per regime: log10 of mean sq_err over turn slots over that of the other slots, per
    replicate (mean over its MSE_max runs), from the first converged slot of each run on
    (:func:`_converged`); turn slots as :func:`isjc_cosim.plots.maneuver_mask`.  "yes"
    when the 95 % interval of the log ratio lies above 0."""
    from .plots import maneuver_mask
    rows = []
    for cell, g in _groups(slots[slots["scheme"] == scheme], keys):
        per_rep: dict = {}
        for _, r in g.groupby("run_id"):
            c = _converged(r)
            if len(c) < 3:
                continue
            turn = maneuver_mask(c)
            if not turn.any() or turn.all():
                continue
            e = c["sq_err"].to_numpy(float)
            ratio = math.log10(float(np.mean(e[turn])) / float(np.mean(e[~turn])))
            per_rep.setdefault(int(r[PAIR_KEY].iloc[0]), []).append(ratio)
        d = [float(np.mean(v)) for v in per_rep.values()]
        s = paired_stats(d)
        rows.append({**dict(zip(keys, cell)), **s, "verdict": _verdict(s)})
    return pd.DataFrame(rows)


def bound_held(slots: pd.DataFrame, keys: list[str], scheme: str = "isjc",
               rtol: float = 1e-6) -> pd.DataFrame:
    """Per regime: the share of slots serving somebody whose predicted MSE exceeds
    MSE_max (1 + rtol), and the share of those slots whose TRUE squared error does.
    "yes" when no slot's prediction exceeds the bound."""
    rows = []
    for cell, g in _groups(slots[(slots["scheme"] == scheme) & (slots["n_scheduled"] > 0)], keys):
        over = g["pred_mse"].to_numpy(float) > g["mse_max"].to_numpy(float) * (1 + rtol)
        true_over = g["sq_err"].to_numpy(float) > g["mse_max"].to_numpy(float)
        rows.append({**dict(zip(keys, cell)), "slots": int(len(g)),
                     "pred over": float(over.mean()) if len(g) else math.nan,
                     "true over": float(true_over.mean()) if len(g) else math.nan,
                     "verdict": ("–" if not len(g) else "yes" if not over.any() else "no")})
    return pd.DataFrame(rows)


def c4_binding_share(slots: pd.DataFrame, keys: list[str], scheme: str = "isjc") -> pd.DataFrame:
    """Per regime and MSE_max: share of slots with ``c4_binds`` (of those defining it),
    mean AN power [W] and mean served users per slot."""
    s = slots[slots["scheme"] == scheme]
    rows = []
    for cell, g in _groups(s, keys + [X_KEY]):
        b = g["c4_binds"].dropna().astype(bool) if "c4_binds" in g else pd.Series([], dtype=bool)
        rows.append({**dict(zip(keys + [X_KEY], cell)),
                     "C4 binds": float(b.mean()) if len(b) else math.nan,
                     "AN power": float(g["p_an_w"].mean()),
                     "served": float(g["n_scheduled"].mean())})
    return pd.DataFrame(rows)


def _name(keys: list[str], row: dict) -> str:
    return ", ".join(f"{k} = {row[k]:g}" if isinstance(row[k], (int, float)) else
                     f"{k} = {row[k]}" for k in keys) or "all runs"


def _at(df: pd.DataFrame, keys: list[str], cell: tuple) -> pd.DataFrame:
    """The rows of ``df`` in regime ``cell``."""
    if not len(df):
        return df
    mask = np.ones(len(df), bool)
    for k, v in zip(keys, cell):
        mask &= (df[k] == v).to_numpy()
    return df[mask]


def regime_table(runs: pd.DataFrame, slots: pd.DataFrame, keys: list[str]) -> pd.DataFrame:
    """One row per regime: the interior-optimum test, the paired advantage over MSE_max,
    the turn-peak ratio and the C4 binding share at the middle MSE_max."""
    opt = interior_optimum(runs, keys)
    adv = paired_advantage(runs, keys)
    adv_all = adv[adv[X_KEY].isna()]
    turn = turn_peak(slots, keys)
    ms = sorted(runs[X_KEY].unique())
    mid = ms[len(ms) // 2]
    bind = c4_binding_share(slots, keys)
    bind = bind[bind[X_KEY] == mid]
    rows = []
    for r in adv_all.to_dict("records"):
        cell = tuple(r[k] for k in keys)
        o = _at(opt, keys, cell).iloc[0]
        t = _at(turn, keys, cell)
        b = _at(bind, keys, cell)
        per_m = _at(adv, keys, cell)
        per_m = per_m[per_m[X_KEY].notna()]
        rows.append({**{k: r[k] for k in keys},
                     "optimum": o["verdict"], "peak": o["peak"], "margin": o["mean"],
                     "margin p": o["p"],
                     "advantage": r["mean"], "adv lo": r["lo"], "adv hi": r["hi"],
                     "adv p": r["p"],
                     "adv at every MSE_max": ("yes" if len(per_m) and
                                              (per_m["verdict"] == "yes").all() else
                                              "no" if (per_m["mean"] <= 0).any() else "n.s."),
                     "turn log10 ratio": float(t["mean"].iloc[0]) if len(t) else math.nan,
                     "turn": t["verdict"].iloc[0] if len(t) else "–",
                     f"C4 binds @{mid:g}": float(b["C4 binds"].iloc[0]) if len(b) else math.nan,
                     f"AN power @{mid:g}": float(b["AN power"].iloc[0]) if len(b) else math.nan})
    return pd.DataFrame(rows)


def claims_table(runs: pd.DataFrame, slots: pd.DataFrame, keys: list[str]) -> pd.DataFrame:
    """The verdict on each of the paper's four claims across the study's regimes:
    reproduced (every regime), reproduced only in the regimes named, or not reproduced."""
    reg = regime_table(runs, slots, keys)
    bound = bound_held(slots, keys)

    def verdict(yes: list[str], n: int) -> str:
        if n and len(yes) == n:
            return "reproduced"
        if yes:
            return "reproduced only in " + "; ".join(yes)
        return "not reproduced"

    names = [_name(keys, r) for r in reg.to_dict("records")]
    n = len(reg)
    adv_yes = [nm for nm, r in zip(names, reg.to_dict("records"))
               if r["adv at every MSE_max"] == "yes"]
    opt_yes = [nm for nm, r in zip(names, reg.to_dict("records")) if r["optimum"] == "yes"]
    turn_yes = [nm for nm, r in zip(names, reg.to_dict("records")) if r["turn"] == "yes"]
    b_names = [_name(keys, r) for r in bound.to_dict("records")]
    bound_yes = [nm for nm, r in zip(b_names, bound.to_dict("records")) if r["verdict"] == "yes"]

    def rng(col):
        v = reg[col].to_numpy(float)
        v = v[np.isfinite(v)]
        return f"{v.min():+.2f} to {v.max():+.2f}" if v.size else "–"

    n_ns = int((reg["adv at every MSE_max"] == "n.s.").sum())
    opt_ns = int((reg["optimum"] == "n.s.").sum())
    rows = [
        {"claim": "ISJC serves more users than separate sensing at every MSE_max",
         "verdict": verdict(adv_yes, n),
         "numbers": f"paired advantage (mean over MSE_max) {rng('advantage')} users per "
                    f"slot; significant at every MSE_max in {len(adv_yes)} of {n} regimes, "
                    f"positive but not significant at some MSE_max in {n_ns}"},
        {"claim": "served users vs MSE_max has an interior optimum",
         "verdict": verdict(opt_yes, n),
         "numbers": f"margin of the peak over both ends {rng('margin')} users per slot; "
                    f"interior and significant in {len(opt_yes)} of {n} regimes, interior "
                    f"but not significant in {opt_ns}"},
        {"claim": "the tracking MSE peaks where the E-UAV turns",
         "verdict": verdict(turn_yes, n),
         "numbers": f"log10 of turn-slot over other-slot MSE {rng('turn log10 ratio')}; "
                    f"significant in {len(turn_yes)} of {n} regimes"},
        {"claim": "the predicted MSE stays below MSE_max",
         "verdict": verdict(bound_yes, len(bound)),
         "numbers": "share of serving slots with predicted MSE above MSE_max "
                    + (f"{bound['pred over'].min():.3f} to {bound['pred over'].max():.3f}; "
                       f"TRUE squared error above MSE_max in {bound['true over'].min():.2f} "
                       f"to {bound['true over'].max():.2f}" if len(bound) else "–")},
    ]
    return pd.DataFrame(rows)
