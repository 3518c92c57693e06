"""The tables of a finished study, computed from its runs and slots tables.

A study folder (``isjc-cosim sweep --out``) holds ``runs.parquet`` (one row per run, the
run summaries) and ``slots.parquet`` (one row per slot of every run);
:func:`read_study_tables` reads them with ``study.json``.  From them, per configuration
(one value of the grid keys):

* :func:`config_table` -- ``served`` / ``secure``: mean over the group's runs of
  ``avg_scheduled`` / ``avg_secure_true``; ``outage``: mean over runs of
  ``secrecy_outage_rate`` (runs that never scheduled anybody have none and are left
  out); ``pos RMSE turn`` / ``straight`` [m] and the velocity pair [m/s]: sqrt of the mean
  squared posterior error over the group's *turn* slots (true horizontal acceleration
  above ``regimes.MANEUVER_ACCEL_MPS2``, :func:`.regimes.maneuver_mask`) and over the
  others; ``ANEES``: mean over runs of ``anees``; ``outside ball``: the share of slots with
  a prediction whose TRUE channel error ||h_be - h_be_hat||^2 exceeded the allocator's
  sigma_h^2 (``inside_bound`` false); ``AN power`` [W] and ``sensing SNR`` [dB]: means over
  slots; ``max leakage`` [bit/s/Hz]: the largest true leakage rate of a scheduled user.
* :func:`against_reference` -- each plan's paired loss against ``straight`` (same other
  grid values and replicate, 95 % Student-t interval over the pairs); it mixes the
  plans' ranges from the I-UAV with their maneuvers.
* :func:`coverage_table`, :func:`coverage_pairs` -- for a grid over
  ``tracker.uncertainty_bound``: the ball's coverage pooled over slots and its smallest
  run value, the true secrecy outage pooled over scheduled user-slots, the median
  sigma_h^2; per plan and model, ``calibrated`` against ``mc``.
* :func:`claims_of` -- the regime analysis (:mod:`.regimes`), computed once.

The mismatch cost is :func:`.costs.paired_costs` (per tracker: :func:`.costs.mismatch_costs`).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats

from ..errors import InputError
from . import regimes
from .regimes import maneuver_mask
from .scoring import leaking_user_slots

#: the constant-velocity reference plan the others are paired against
REFERENCE_PLAN = "straight"
#: the allowance below the coverage target that a configuration may fall
COVERAGE_SLACK = 0.03
#: the largest true secrecy outage (of scheduled user-slots) a calibrated run may show
OUTAGE_LIMIT = 0.002


def mean_ci(values, p: float = 0.95) -> tuple[float, float]:
    """Mean and the half-width of its Student-t confidence interval (0 for one value)."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return float("nan"), float("nan")
    if v.size == 1:
        return float(v[0]), 0.0
    half = stats.t.ppf((1 + p) / 2, v.size - 1) * v.std(ddof=1) / np.sqrt(v.size)
    return float(v.mean()), float(half)


def run_metrics(runs: pd.DataFrame) -> pd.DataFrame:
    """Per run, the quantities the summary figures draw: true secrecy outage [%], ball
    exits [% of slots] (1 - ``ball_coverage``), securely served users per slot, position
    RMSE [m] and ANEES."""
    out = pd.DataFrame(index=runs.index)
    out["outage"] = 100 * runs["secrecy_outage_rate"].astype(float)
    out["ball exits"] = (100 * (1 - runs["ball_coverage"].astype(float))
                         if "ball_coverage" in runs else np.nan)
    out["secure"] = runs["avg_secure_true"].astype(float)
    out["pos RMSE"] = runs["pos_rmse_m"].astype(float)
    out["ANEES"] = runs["anees"].astype(float)
    return out


def _rmse(err2: np.ndarray) -> float:
    err2 = err2[np.isfinite(err2)]
    return math.sqrt(float(err2.mean())) if err2.size else float("nan")


def slot_errors(slots: pd.DataFrame) -> pd.DataFrame:
    """Per slot: squared position / velocity error and the turn flag (per run, by slot)."""
    parts = []
    for _, g in slots.groupby("run_id", sort=False):
        g = g.sort_values("slot")
        d = pd.DataFrame(index=g.index)
        d["pos_err2"] = ((g[["est_x", "est_y", "est_z"]].to_numpy(float)
                          - g[["true_x", "true_y", "true_z"]].to_numpy(float)) ** 2).sum(1)
        d["vel_err2"] = ((g[["est_vx", "est_vy", "est_vz"]].to_numpy(float)
                          - g[["true_vx", "true_vy", "true_vz"]].to_numpy(float)) ** 2).sum(1)
        d["turn"] = maneuver_mask(g)
        parts.append(d)
    return pd.concat(parts).loc[slots.index] if parts else pd.DataFrame(
        columns=["pos_err2", "vel_err2", "turn"])


def finite_mean(x) -> float:
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    return float(x.mean()) if x.size else float("nan")


def config_table(runs: pd.DataFrame, slots: pd.DataFrame, keys: list[str]) -> pd.DataFrame:
    """The per-configuration table (module docstring), one row per value of ``keys``."""
    err = slot_errors(slots)
    s = slots.join(err)
    rows = []
    for vals, g in runs.groupby(keys, sort=True):
        vals = vals if isinstance(vals, tuple) else (vals,)
        gs = s[s["run_id"].isin(g["run_id"])]
        turn = gs["turn"].to_numpy(bool)
        inside = gs["inside_bound"].dropna().astype(bool).to_numpy()
        leak = gs["max_true_leakage"].to_numpy(float)
        leak = leak[np.isfinite(leak)]
        rows.append({**dict(zip(keys, vals)),
                     "runs": int(len(g)),
                     "served": float(g["avg_scheduled"].mean()),
                     "secure": float(g["avg_secure_true"].mean()),
                     "outage": finite_mean(g["secrecy_outage_rate"]),
                     "pos RMSE turn": _rmse(gs["pos_err2"].to_numpy(float)[turn]),
                     "pos RMSE straight": _rmse(gs["pos_err2"].to_numpy(float)[~turn]),
                     "vel RMSE turn": _rmse(gs["vel_err2"].to_numpy(float)[turn]),
                     "vel RMSE straight": _rmse(gs["vel_err2"].to_numpy(float)[~turn]),
                     "ANEES": finite_mean(g["anees"]),
                     "outside ball": (float(1.0 - inside.mean()) if inside.size
                                      else float("nan")),
                     "AN power": finite_mean(gs["p_an_w"]),
                     "sensing SNR": finite_mean(gs["sensing_snr_db"]),
                     "max leakage": float(leak.max()) if leak.size else float("nan")})
    return pd.DataFrame(rows)


def against_reference(runs: pd.DataFrame, keys: list[str]) -> pd.DataFrame:
    """Per flight plan: the paired loss against ``straight`` (module docstring)."""
    if "flightplan" not in keys or REFERENCE_PLAN not in set(runs["flightplan"]):
        return pd.DataFrame()
    pair = [k for k in keys if k != "flightplan"] + ["replicate"]
    ref = runs[runs["flightplan"] == REFERENCE_PLAN].set_index(pair)
    rows = []
    for plan, g in runs[runs["flightplan"] != REFERENCE_PLAN].groupby("flightplan", sort=True):
        g = g.set_index(pair)
        common = g.index.intersection(ref.index)
        d_sec = (ref.loc[common, "avg_secure_true"] - g.loc[common, "avg_secure_true"]).to_numpy()
        d_srv = (ref.loc[common, "avg_scheduled"] - g.loc[common, "avg_scheduled"]).to_numpy()
        mu, hw = mean_ci(d_sec)
        ratio = (g.loc[common, "pos_rmse_m"] / ref.loc[common, "pos_rmse_m"]).to_numpy(float)
        rows.append({"flightplan": plan, "pairs": int(len(common)), "secure loss": mu,
                     "95 % half-width": hw, "served loss": finite_mean(d_srv),
                     "pos RMSE ratio": finite_mean(ratio)})
    return pd.DataFrame(rows)


def coverage_table(runs: pd.DataFrame, slots: pd.DataFrame, keys: list[str]) -> pd.DataFrame:
    """Per configuration: coverage pooled over slots and its smallest run value, the
    pooled true secrecy outage, served / secure users and the median sigma_h^2 (and the
    calibrated bound's median inflation)."""
    rows = []
    for vals, g in runs.groupby(keys, sort=True):
        vals = vals if isinstance(vals, tuple) else (vals,)
        gs = slots[slots["run_id"].isin(g["run_id"])]
        inside = gs["inside_bound"].dropna().astype(bool)
        per_run = gs.dropna(subset=["inside_bound"]).groupby("run_id")["inside_bound"] \
            .apply(lambda x: x.astype(bool).mean())
        sched = float((g["avg_scheduled"] * g["slots"]).sum())
        leak = float(leaking_user_slots(g).sum())
        infl = gs["bound_inflation"].to_numpy(float) if "bound_inflation" in gs else np.array([])
        infl = infl[np.isfinite(infl)]
        rows.append({**dict(zip(keys, vals)), "runs": int(len(g)),
                     "coverage": float(inside.mean()) if len(inside) else float("nan"),
                     "min run coverage": float(per_run.min()) if len(per_run) else float("nan"),
                     "outage": leak / sched if sched > 0 else float("nan"),
                     "leaking user-slots": int(leak),
                     "served": float(g["avg_scheduled"].mean()),
                     "secure": float(g["avg_secure_true"].mean()),
                     "median sigma_h2": float(np.nanmedian(gs["sigma_h2"].to_numpy(float))),
                     "median inflation": float(np.median(infl)) if infl.size else float("nan")})
    return pd.DataFrame(rows)


def coverage_pairs(table: pd.DataFrame, keys: list[str]) -> pd.DataFrame:
    """Per value of the other keys: ``calibrated`` against ``mc`` from
    :func:`coverage_table` (ratios calibrated / mc)."""
    other = [k for k in keys if k != "uncertainty_bound"]
    rows = []
    for vals, g in table.groupby(other, sort=True):
        vals = vals if isinstance(vals, tuple) else (vals,)
        b = g.set_index("uncertainty_bound")
        if not {"mc", "calibrated"} <= set(b.index):
            continue
        mc, cal = b.loc["mc"], b.loc["calibrated"]
        rows.append({**dict(zip(other, vals)),
                     "coverage mc": mc["coverage"], "coverage calibrated": cal["coverage"],
                     "served ratio": cal["served"] / mc["served"] if mc["served"] > 0
                     else float("nan"),
                     "secure ratio": cal["secure"] / mc["secure"] if mc["secure"] > 0
                     else float("nan"),
                     "sigma_h2 ratio": cal["median sigma_h2"] / mc["median sigma_h2"],
                     "outage calibrated": cal["outage"]})
    return pd.DataFrame(rows)


def scheme_curves(runs: pd.DataFrame, by=()) -> pd.DataFrame:
    """Securely served users per slot, mean over runs, per (``by``..., MSE_max) and scheme
    (one column per scheme): the paper's Fig. 4 curves."""
    return (runs.groupby([*by, "mse_max", "scheme"])["avg_secure_true"].mean()
            .unstack("scheme"))


def ball_exits(slots: pd.DataFrame) -> dict | None:
    """How often the true channel error left the allocator's ball: ``outside``, the share
    of the slots with a bound whose ``inside_bound`` is false; ``per_plan`` that share per
    flight plan (None for one plan); ``ratio_max`` / ``ratio_median`` of
    ||h_be - h_be_hat||^2 / sigma_h^2 over the slots.  None without a bound."""
    ratio = (slots["true_channel_err2"] / slots["sigma_h2"]).to_numpy(float)
    ratio = ratio[np.isfinite(ratio)]
    s = slots[slots["inside_bound"].notna()]
    if not ratio.size or s.empty:
        return None
    per = None
    if "flightplan" in s and s["flightplan"].nunique() > 1:
        per = 1.0 - s.groupby("flightplan")["inside_bound"].apply(lambda x: x.astype(bool).mean())
    return {"outside": 1.0 - s["inside_bound"].astype(bool).mean(), "per_plan": per,
            "ratio_max": ratio.max(), "ratio_median": np.median(ratio)}


def leak_check(runs: pd.DataFrame, slots: pd.DataFrame, r_leak: float,
               keys: list[str] | None = None) -> tuple[list[dict], bool]:
    """Whether any scheduled user's true leakage exceeded R_Leakage, per scheme (or
    tracker model, whichever varies): per group its ``name``, the ``largest`` true
    leakage of a scheduled user (None: nobody scheduled), the smallest ``margin`` below
    the bound where none exceeded it, the ``n_slots`` / ``n_runs`` where one did, and
    then the configuration (values of the varying ``keys``) with the highest true secrecy
    outage rate, mean over its seeds (``worst_config``, ``worst_outage``).  A grid over
    ``system.r_leakage`` compares each slot with its own run's bound (``varying``, the
    second value returned)."""
    varying = "r_leakage" in slots and slots["r_leakage"].nunique() > 1
    by = next((c for c in ("scheme", "model") if c in slots and slots[c].nunique() > 1),
              "scheme" if "scheme" in slots else None)
    groups = slots.groupby(by) if by else [("all", slots)]
    cfg_keys = [k for k in (keys or ["flightplan"]) if k in runs and k != by
                and runs[k].nunique() > 1]
    out = []
    for name, g in groups:
        leak = g["max_true_leakage"].to_numpy(float)
        bound = g["r_leakage"].to_numpy(float) if varying else np.full(len(g), r_leak)
        ok = np.isfinite(leak)
        row = {"name": name, "largest": None, "margin": None, "n_slots": 0, "n_runs": 0,
               "worst_outage": None, "worst_config": None}
        out.append(row)
        if not ok.any():
            continue
        row["largest"] = leak[ok].max()
        over = g[ok & (leak > bound)]
        if over.empty:
            row["margin"] = float(np.min(bound[ok] - leak[ok]))
            continue
        row["n_slots"], row["n_runs"] = len(over), over["run_id"].nunique()
        r = runs[runs[by] == name] if by in runs else runs
        if cfg_keys:
            rates = r.groupby(cfg_keys)["secrecy_outage_rate"].mean()
            k = rates.idxmax()
            k = k if isinstance(k, tuple) else (k,)
            row["worst_outage"], row["worst_config"] = rates.max(), dict(zip(cfg_keys, k))
    return out, varying


def median_ranges(slots: pd.DataFrame, iuav) -> pd.Series:
    """Median true I-UAV to E-UAV distance per flight plan [m]."""
    d = np.sqrt((slots["true_x"] - iuav[0]) ** 2 + (slots["true_y"] - iuav[1]) ** 2
                + (slots["true_z"] - iuav[2]) ** 2)
    return d.groupby(slots["flightplan"]).median()


def claims_of(runs: pd.DataFrame, slots: pd.DataFrame, keys: list[str],
              iuav=(0.0, 0.0, 100.0)) -> dict:
    """The regime analysis of a study, computed once: its regime keys, the per-regime
    table, the claims and the per-MSE_max paired advantage (:mod:`.regimes`)."""
    rk = regimes.regime_keys(runs, keys)
    table = regimes.regime_table(runs, slots, rk, iuav=iuav)
    adv = regimes.paired_advantage(runs, rk)
    return {"keys": rk, "table": table,
            "claims": regimes.claims_table(runs, slots, rk, reg=table, iuav=iuav),
            "advantage": adv[adv["mse_max"].notna()].drop(columns=["alpha"], errors="ignore")}


#: columns of runs.parquet (and slots.parquet) a page is computed from
RUN_COLUMNS = ("run_id", "scheme", "mse_max", "seed", "flightplan", "avg_scheduled",
                "avg_secure_true", "secrecy_outage_rate", "pos_rmse_m", "anees")
SLOT_COLUMNS = ("run_id", "scheme", "mse_max", "slot", "sq_err")


def read_json_object(path: Path) -> dict:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeError, ValueError) as exc:
        raise InputError(f"unreadable ({type(exc).__name__}: {' '.join(str(exc).split())})",
                         source=str(path)) from None
    if not isinstance(data, dict):
        raise InputError("expected a JSON object", source=str(path))
    return data


def read_study_tables(study_dir: Path) -> tuple[pd.DataFrame, pd.DataFrame, dict]:
    """The runs and slots tables and the definition of a finished study folder; a
    corrupted or empty table is one InputError naming the file."""
    out = []
    for name, cols in (("runs.parquet", RUN_COLUMNS), ("slots.parquet", SLOT_COLUMNS)):
        p = study_dir / name
        try:
            df = pd.read_parquet(p)
        except Exception as exc:  # noqa: BLE001 - pyarrow raises many kinds on a bad file
            raise InputError(f"unreadable table ({type(exc).__name__}); rebuild it with "
                             "`isjc-cosim sweep STUDY --out DIR --resume`",
                             source=str(p)) from None
        if df.empty:
            raise InputError("holds no finished run (every run of the study failed?); "
                             "--resume the sweep first", source=str(p))
        missing = [c for c in cols if c not in df.columns]
        if missing:
            raise InputError(f"lacks the column(s) {', '.join(missing)}: not a table "
                             "isjc-cosim sweep wrote", source=str(p))
        out.append(df)
    definition = read_json_object(study_dir / "study.json")
    for key in ("axes", "base"):
        if not isinstance(definition.get(key, {}), dict):
            raise InputError("expected a JSON object", source=str(study_dir / "study.json"),
                             key=key)
    return out[0], out[1], definition
