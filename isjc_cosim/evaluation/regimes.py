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
   (:func:`turn_peak`).  A run whose tracker diverged (:func:`diverged_runs`) cannot test
   it: its error measures the lost track, not the turns.
4. **bound**: the predicted MSE stays below MSE_max in every slot that serves somebody
   (:func:`bound_held`).

:func:`c4_binding_share` gives, per cell, the share of slots where C4 needs more AN
power than jamming alone (``c4_binds``, :mod:`isjc_cosim.isjc.allocation.binding`).

A slot is in a maneuver (:func:`maneuver_mask`) when the TRUE horizontal acceleration,
from the finite difference of the true velocities between slots, exceeds a threshold
(default :data:`MANEUVER_ACCEL_MPS2` = 2 m/s^2): where a constant-velocity model is
violated.  The turn-peak claim compares the tracking error inside those slots with the
rest; the figures shade them.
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



MANEUVER_ACCEL_MPS2 = 2.0


def horizontal_accel(slots: pd.DataFrame) -> np.ndarray:
    """True horizontal acceleration magnitude per slot [m/s^2] (backward difference;
    the first slot takes the second's value)."""
    v = slots[["true_vx", "true_vy"]].to_numpy(float)
    t = slots["t_s"].to_numpy(float)
    if len(t) < 2:
        return np.zeros(len(t))
    a = np.linalg.norm(np.diff(v, axis=0), axis=1) / np.diff(t)
    return np.concatenate([a[:1], a])


def maneuver_mask(slots: pd.DataFrame, threshold: float = MANEUVER_ACCEL_MPS2) -> np.ndarray:
    """Slots whose true horizontal acceleration exceeds ``threshold`` [m/s^2]."""
    return horizontal_accel(slots) > threshold

def paired_stats(d, alpha: float = ALPHA) -> dict:
    """Mean of paired differences, its 1 - alpha Student-t interval and the two-sided
    p-value of the paired t-test (H0: mean 0).  One pair: no interval, p NaN.  Identical
    differences (zero spread, e.g. served users on the 1/92 grid of a slot count) have no
    t statistic: the exact sign-flip p-value 2^(1-n) is used instead."""
    d = np.asarray(d, float)
    d = d[np.isfinite(d)]
    n = int(d.size)
    out = {"n": n, "mean": math.nan, "lo": math.nan, "hi": math.nan, "p": math.nan,
           "alpha": alpha}
    if n == 0:
        return out
    mu = float(d.mean())
    out["mean"] = mu
    if n == 1:
        return out
    se = float(d.std(ddof=1)) / math.sqrt(n)
    if se == 0.0:
        out.update(lo=mu, hi=mu, p=1.0 if mu == 0.0 else 2.0 ** (1 - n))
        return out
    half = float(stats.t.ppf(1 - alpha / 2, n - 1)) * se
    out.update(lo=mu - half, hi=mu + half, p=float(2 * stats.t.sf(abs(mu) / se, n - 1)))
    return out


def _verdict(s: dict) -> str:
    """"yes" (interval above 0 and p below alpha), "no" (mean <= 0), "n.s." (positive
    mean, not significant), "–" (nothing to test: fewer than two pairs)."""
    if not math.isfinite(s["mean"]) or s.get("n", 2) < 2:
        return "–"
    if s["mean"] <= 0:
        return "no"
    if math.isfinite(s["lo"]) and s["lo"] > 0 and s["p"] < s.get("alpha", ALPHA):
        return "yes"
    return "n.s."


def regime_keys(runs: pd.DataFrame, axes: list[str]) -> list[str]:
    """The grid columns that define a regime (all but scheme, MSE_max, flight plan)."""
    return [k for k in axes if k in runs.columns and k not in ("scheme", X_KEY)]


def _wide(g: pd.DataFrame, index, columns, values: str) -> pd.DataFrame:
    """``g`` pivoted; two runs in one cell (an axis the keys missed) are an error, not
    averaged into one pair."""
    if g.duplicated(subset=list(np.atleast_1d(index)) + [columns]).any():
        raise ValueError(f"several runs per ({index}, {columns}) cell: a grid axis is "
                         "missing from the regime keys")
    return g.pivot(index=index, columns=columns, values=values)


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
        wide = _wide(g, [PAIR_KEY, X_KEY], "scheme", metric)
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

    For every interior MSE_max x, each replicate's margin d_x = y(x) - max(y(first),
    y(last)) is tested (:func:`paired_stats`) at alpha / (number of interior x)
    (Bonferroni: the peak is not picked on the data).  "yes" when some d_x is
    significantly positive; the row reports that x (or, if none, the one with the largest
    mean margin, "no" when no margin is positive).  ``peak`` is the MSE_max of the largest
    mean over replicates.  Fewer than three MSE_max values: "–" (not testable).
    """
    rows = []
    for cell, g in _groups(runs[runs["scheme"] == scheme], keys):
        wide = _wide(g, PAIR_KEY, X_KEY, metric).sort_index(axis=1)
        xs = [float(x) for x in wide.columns]
        row = {**dict(zip(keys, cell)), "peak": math.nan, "at": math.nan,
               "n": int(len(wide)), "mean": math.nan, "lo": math.nan, "hi": math.nan,
               "p": math.nan, "verdict": "–"}
        if len(xs) >= 3:
            row["peak"] = float(wide.mean(axis=0).idxmax())
            ends = np.maximum(wide[xs[0]], wide[xs[-1]])
            alpha = ALPHA / (len(xs) - 2)
            tests = [(x, paired_stats(wide[x] - ends, alpha)) for x in xs[1:-1]]
            sig = [t for t in tests if _verdict(t[1]) == "yes"]
            x, st = max(sig or tests, key=lambda t: (t[1]["lo"] if sig else t[1]["mean"]))
            row.update(st)
            row["at"] = x
            row["verdict"] = _verdict(st)
            row.pop("alpha", None)
        rows.append(row)
    return pd.DataFrame(rows)


def _converged(run_slots: pd.DataFrame) -> pd.DataFrame:
    """The slots from the first whose posterior MSE meets the run's MSE_max on."""
    s = run_slots.sort_values("slot")
    ok = np.flatnonzero(s["post_mse"].to_numpy(float) <= s["mse_max"].to_numpy(float))
    return s.iloc[ok[0]:] if ok.size else s.iloc[0:0]


#: a run's tracker has diverged when its own position standard deviation exceeds the
#: E-UAV's range from the I-UAV in more than this share of the slots
DIVERGED_SHARE = 0.5


def diverged_runs(slots: pd.DataFrame, iuav=(0.0, 0.0, 100.0)) -> set:
    """Run ids whose tracker lost the E-UAV: sqrt(Tr C_e[n|n]) (``post_mse``) above the
    true I-UAV to E-UAV distance in more than ``DIVERGED_SHARE`` of the slots.  A position
    uncertainty larger than the range leaves no direction to point a beam at, whatever
    MSE_max the run was given."""
    q = np.asarray(iuav, float)
    rng = np.sqrt(((slots[["true_x", "true_y", "true_z"]].to_numpy(float) - q) ** 2).sum(1))
    lost = np.sqrt(slots["post_mse"].to_numpy(float)) > rng
    share = pd.Series(lost, index=slots.index).groupby(slots["run_id"]).mean()
    return set(share[share > DIVERGED_SHARE].index)


def turn_peak(slots: pd.DataFrame, keys: list[str], scheme: str = "isjc",
              iuav=(0.0, 0.0, 100.0)) -> pd.DataFrame:
    """Per regime: log10 of mean sq_err over turn slots over that of the other slots, per
    replicate (mean over its MSE_max runs), from the first converged slot of each run on
    (:func:`_converged`); turn slots as :func:`maneuver_mask`.  "yes"
    when the 95 % interval of the log ratio lies above 0; runs whose tracker diverged
    (:func:`diverged_runs`) are left out (``diverged``: their number), so a regime where
    every tracker diverged is untested ("–")."""
    rows = []
    for cell, g in _groups(slots[slots["scheme"] == scheme], keys):
        per_rep: dict = {}
        lost = diverged_runs(g, iuav)
        for rid, r in g.groupby("run_id"):
            if rid in lost:
                continue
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
        rows.append({**dict(zip(keys, cell)), **s, "verdict": _verdict(s),
                     "diverged": len(lost), "runs": int(g["run_id"].nunique())})
    return pd.DataFrame(rows)


def bound_held(slots: pd.DataFrame, keys: list[str], scheme: str = "isjc",
               rtol: float = 1e-6) -> pd.DataFrame:
    """Per regime: after each run's first converged slot (:func:`_converged`), the share of
    ALL slots whose predicted MSE exceeds MSE_max (1 + rtol).  In a slot that serves
    somebody C4 holds by construction; the claim can fail in the slots where C4 could not
    be met and the allocation fell back to AN only.  "yes" when no such slot exceeds the
    bound.  Beside it, ``true ratio``: per replicate the mean over those slots of the TRUE
    squared error over MSE_max (mean over its runs), with its 95 % interval: the bound is
    on the expected error, so one slot's error above it is no violation."""
    rows = []
    for cell, g in _groups(slots[slots["scheme"] == scheme], keys):
        conv = [_converged(r) for _, r in g.groupby("run_id")]
        conv = pd.concat(conv) if conv else g.iloc[0:0]
        pm = conv["pred_mse"].to_numpy(float)
        over = ~(pm <= conv["mse_max"].to_numpy(float) * (1 + rtol))   # NaN counts as over
        ratio = (conv["sq_err"] / conv["mse_max"]).groupby(conv["run_id"]).mean()
        rep = conv.groupby("run_id")[PAIR_KEY].first()
        st = paired_stats(ratio.groupby(rep).mean()) if len(conv) else paired_stats([])
        rows.append({**dict(zip(keys, cell)), "slots": int(len(conv)),
                     "pred over": float(over.mean()) if len(conv) else math.nan,
                     "true ratio": st["mean"], "true lo": st["lo"], "true hi": st["hi"],
                     "verdict": ("–" if not len(conv) else "yes" if not over.any() else "no")})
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
    return pd.DataFrame(rows, columns=keys + [X_KEY, "C4 binds", "AN power", "served"])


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


def _every(per_m: pd.DataFrame, grid: set) -> str:
    """"yes" when the paired advantage is significant at every MSE_max of the regime's
    grid (each with >= 2 pairs), "no" when it is <= 0 at one, "–" when one is untested."""
    if set(per_m[X_KEY].astype(float)) != grid or (per_m["n"] < 2).any():
        return "–"
    if (per_m["verdict"] == "yes").all():
        return "yes"
    return "no" if (per_m["mean"] <= 0).any() else "n.s."


def regime_table(runs: pd.DataFrame, slots: pd.DataFrame, keys: list[str],
                 iuav=(0.0, 0.0, 100.0)) -> pd.DataFrame:
    """One row per regime: the interior-optimum test, the paired advantage over MSE_max,
    the turn-peak ratio and the C4 binding share at the middle MSE_max."""
    opt = interior_optimum(runs, keys)
    adv = paired_advantage(runs, keys)
    adv_all = adv[adv[X_KEY].isna()]
    turn = turn_peak(slots, keys, iuav=iuav)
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
        grid = set(_at(runs, keys, cell)[X_KEY].astype(float))
        rows.append({**{k: r[k] for k in keys},
                     "optimum": o["verdict"], "peak": o["peak"], "margin at": o["at"],
                     "margin": o["mean"], "margin p": o["p"],
                     "advantage": r["mean"], "adv lo": r["lo"], "adv hi": r["hi"],
                     "adv p": r["p"],
                     "adv at every MSE_max": _every(per_m, grid),
                     "turn log10 ratio": float(t["mean"].iloc[0]) if len(t) else math.nan,
                     "turn": t["verdict"].iloc[0] if len(t) else "–",
                     "diverged": (f"{int(t['diverged'].iloc[0])} of {int(t['runs'].iloc[0])}"
                                  if len(t) else "–"),
                     f"C4 binds @{mid:g}": float(b["C4 binds"].iloc[0]) if len(b) else math.nan,
                     f"AN power @{mid:g}": float(b["AN power"].iloc[0]) if len(b) else math.nan})
    return pd.DataFrame(rows)


def claims_table(runs: pd.DataFrame, slots: pd.DataFrame, keys: list[str],
                 reg: pd.DataFrame | None = None, iuav=(0.0, 0.0, 100.0)) -> pd.DataFrame:
    """The verdict on each of the paper's four claims across the study's testable regimes:
    reproduced (every one), reproduced except in / only in the regimes named (whichever
    list is shorter), not reproduced, or not testable.  ``reg``: the
    :func:`regime_table` when the caller has it already."""
    reg = regime_table(runs, slots, keys, iuav=iuav) if reg is None else reg
    bound = bound_held(slots, keys)

    def verdict(col_verdicts, names) -> tuple[str, str]:
        testable = [(nm, v) for nm, v in zip(names, col_verdicts) if v != "–"]
        yes = [nm for nm, v in testable if v == "yes"]
        count = f"{len(yes)} of {len(testable)} testable regimes"
        if not testable:
            return "not testable", count
        if len(yes) == len(testable):
            return "reproduced", count
        if 2 * len(yes) > len(testable):
            return ("reproduced except in "
                    + "; ".join(nm for nm, v in testable if v != "yes")), count
        if yes:
            return "reproduced only in " + "; ".join(yes), count
        return "not reproduced", count

    names = [_name(keys, r) for r in reg.to_dict("records")]

    def rng(df, col, fmt="{:+.2f}"):
        v = df[col].to_numpy(float) if len(df) else np.array([])
        v = v[np.isfinite(v)]
        return (fmt.format(v.min()) + " to " + fmt.format(v.max())) if v.size else "–"

    adv_v, adv_n = verdict(reg["adv at every MSE_max"], names)
    opt_v, opt_n = verdict(reg["optimum"], names)
    turn_v, turn_n = verdict(reg["turn"], names)
    b_v, b_n = verdict(bound["verdict"], [_name(keys, r) for r in bound.to_dict("records")])
    isjc = slots[slots["scheme"] == "isjc"]
    n_lost, n_isjc = len(diverged_runs(isjc, iuav)), int(isjc["run_id"].nunique())
    n_ns = int((reg["adv at every MSE_max"] == "n.s.").sum())
    opt_ns = int((reg["optimum"] == "n.s.").sum())
    rows = [
        {"claim": "ISJC serves more users than separate sensing at every MSE_max",
         "verdict": adv_v,
         "numbers": f"paired advantage (mean over MSE_max) {rng(reg, 'advantage')} users "
                    f"per slot; significant at every MSE_max in {adv_n}; positive but not "
                    f"significant at some MSE_max in {n_ns}"},
        {"claim": "served users vs MSE_max has an interior optimum",
         "verdict": opt_v,
         "numbers": f"best interior margin over both ends {rng(reg, 'margin')} users per "
                    f"slot; significant in {opt_n}; positive but not significant in {opt_ns}"},
        {"claim": "the tracking MSE peaks where the E-UAV turns",
         "verdict": turn_v,
         "numbers": f"log10 of turn-slot over other-slot MSE {rng(reg, 'turn log10 ratio')}; "
                    f"significant in {turn_n}" + (
                        f"; the tracker diverged (its position standard deviation above the "
                        f"E-UAV's range) in {n_lost} of {n_isjc} ISJC runs, which cannot test "
                        f"it" if n_lost else "")},
        {"claim": "the predicted MSE stays below MSE_max",
         "verdict": b_v,
         "numbers": f"share of converged slots predicting more than MSE_max "
                    f"{rng(bound, 'pred over', '{:.3f}')} (held in {b_n}); TRUE mean "
                    f"squared error over MSE_max {rng(bound, 'true ratio', '{:.2f}')}"},
    ]
    return pd.DataFrame(rows)
