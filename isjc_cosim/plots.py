"""Figures of a run and of a study (matplotlib, Agg backend; each saved as PNG and SVG).

* :func:`scene_figure` -- the 3-D scene of the paper's Fig. 3: I-UAV, ground users,
  true and estimated E-UAV paths and the K projection points (for each GU, the slot of
  the true trajectory with the smallest 3-D distance to it).
* :func:`slot_figure` -- one run slot by slot: posterior tracking MSE, the predicted
  MSE of C4 and MSE_max; NEES with its chi-square band; scheduled and securely served
  users; sensing SNR.  Maneuver segments are shaded.
* :func:`fig4_figure` -- the paper's Fig. 4 per regime: upper, posterior tracking MSE
  ||alpha_hat[n] - alpha[n]||^2 per slot for several MSE_max; lower, average scheduled
  users against MSE_max for both schemes with 95 % confidence intervals over seeds (log
  axis for a log-spaced grid).
* :func:`maneuver_figure` -- per flight plan, four a row: tracking error, NEES and
  securely served users per slot, one curve per compared configuration.
* :func:`plan_bars_figure` -- per plan, the compared configurations (tracker models
  first) side by side: true outage, ball exits, securely served users, mismatch cost.
* :func:`dose_figure` -- per maneuver family against ``intensity_g``: ball exits, true
  outage, mismatch cost and ANEES, one curve per tracker model.
* :func:`regime_figure` -- the regime map of :mod:`isjc_cosim.evaluation.regimes`.

Curves and bars never average over a compared grid key (:func:`split_keys`); the keys
they do average over are named in the title and the caption (``notes``).  Maneuver
segments are the slots of :func:`isjc_cosim.evaluation.regimes.maneuver_mask` (true horizontal
acceleration above 2 m/s^2): where a constant-velocity model is violated.
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterable

import matplotlib
import matplotlib.ticker

matplotlib.use("Agg")
matplotlib.rcParams["svg.hashsalt"] = "isjc-cosim"
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from .evaluation.regimes import MANEUVER_ACCEL_MPS2, maneuver_mask  # noqa: E402
from .evaluation.consistency import chi2_band  # noqa: E402
from .evaluation.costs import mismatch_costs  # noqa: E402,F401 - the page draws them
from .evaluation.tables import mean_ci, run_metrics  # noqa: E402,F401

FORMATS = ("png", "svg")
_SCHEME_STYLE = {"isjc": dict(color="C0", marker="o", label="proposed ISJC"),
                 "separate": dict(color="C3", marker="s", label="separate sensing (baseline)")}


def save(fig, out_dir: str | Path, name: str) -> list[Path]:
    """Save ``fig`` as ``out_dir/name.png`` and ``.svg``; close it; return the paths."""
    from .errors import InputError
    from .results import _atomic_path
    out_dir = Path(out_dir)
    try:
        for p in (out_dir, *(out_dir / f"{name}.{ext}" for ext in FORMATS)):
            if p.is_symlink():   # a figure is written beside a link, never through it
                raise InputError("is a symbolic link; figures are never written through "
                                 "one -- replace it with a folder or file of its own",
                                 source=str(p))
        out_dir.mkdir(parents=True, exist_ok=True)
        paths = []
        for ext in FORMATS:
            p = out_dir / f"{name}.{ext}"
            with _atomic_path(p) as tmp:
                # no date and a fixed id salt: the same figure gives the same bytes
                fig.savefig(tmp, format=ext, dpi=150 if ext == "png" else None,
                            bbox_inches="tight",
                            metadata={"Date": None} if ext == "svg" else None)
            paths.append(p)
    finally:
        plt.close(fig)
    return paths


# --------------------------------------------------------------------------- helpers

def true_positions(slots: pd.DataFrame) -> np.ndarray:
    return slots[["true_x", "true_y", "true_z"]].to_numpy(float)


def est_positions(slots: pd.DataFrame) -> np.ndarray:
    return slots[["est_x", "est_y", "est_z"]].to_numpy(float)


def projection_points(users_xyz, track_xyz) -> np.ndarray:
    """Index into ``track_xyz`` of the point nearest (3-D) to each user (paper Sec. 5)."""
    u = np.asarray(users_xyz, float)[:, None, :]
    t = np.asarray(track_xyz, float)[None, :, :]
    return np.argmin(np.linalg.norm(u - t, axis=2), axis=1)


def _segments(mask: np.ndarray) -> list[tuple[int, int]]:
    out, start = [], None
    for i, m in enumerate(np.append(mask, False)):
        if m and start is None:
            start = i
        elif not m and start is not None:
            out.append((start, i - 1))
            start = None
    return out


def shade_maneuvers(ax, slots: pd.DataFrame, threshold: float = MANEUVER_ACCEL_MPS2,
                    label: bool = True) -> None:
    """Shade the maneuver segments on an axis whose x is the slot number."""
    n = slots["slot"].to_numpy()
    for j, (a, b) in enumerate(_segments(maneuver_mask(slots, threshold))):
        ax.axvspan(n[a] - 0.5, n[b] + 0.5, color="0.85", zorder=0,
                   label=(f"maneuver (|a_h| > {threshold:g} m/s²)" if label and j == 0 else None))


# --------------------------------------------------------------------------- one run

def tracker_label(scenario, slots: pd.DataFrame) -> str:
    """The tracker a run actually used, as its figures name it: the scenario's filter and
    motion model (the IMM with its modes), or a user tracker's own ``model``."""
    model = (str(slots["tracker_model"].iloc[0]) if "tracker_model" in slots and len(slots)
             else getattr(getattr(scenario, "tracker", None), "model", "tracker"))
    tr = getattr(scenario, "tracker", None)
    if tr is None or model != tr.model:
        return model                  # a tracker passed to simulate(): its own name
    motion = f"IMM {tr.imm_models.replace(',', '/')}" if model == "imm" else model.upper()
    return f"{tr.filter.upper()}, {motion}"


def scene_figure(scenario, slots: pd.DataFrame, out_dir, name: str = "scene") -> list[Path]:
    """Fig. 3: the 3-D scene with true/estimated E-UAV paths and the projection points.

    The projection points are marked on the path and listed beside the axes (user and
    slot), so that their labels never overlap however close the points lie."""
    q_b = np.asarray(scenario.geometry.iuav_enu, float)
    users = np.array([[x, y, 0.0] for x, y in scenario.geometry.users_en])
    tru, est = true_positions(slots), est_positions(slots)
    proj = projection_points(users, tru)
    n = slots["slot"].to_numpy()

    fig = plt.figure(figsize=(9.5, 6.5))
    ax = fig.add_axes((0.0, 0.0, 0.72, 1.0), projection="3d")
    ax.plot(*tru.T, "-", color="k", lw=1.5, label="E-UAV true (MAVLink)")
    ax.plot(*est.T, "--", color="C1", lw=1.2, marker=".", ms=3,
            label=f"E-UAV estimated ({tracker_label(scenario, slots)})")
    ax.scatter(*tru[0], marker="*", s=110, color="k", label=f"E-UAV at slot {n[0]} (start)")
    ax.scatter(*tru[-1], marker="s", s=40, facecolor="none", edgecolor="k",
               label=f"E-UAV at slot {n[-1]} (end)")
    ax.scatter(*q_b, marker="^", s=90, color="C0", label="I-UAV")
    ax.scatter(*users.T, marker="o", s=30, color="C2", label="ground users (GU k)")
    for k, u in enumerate(users):
        ax.text(u[0], u[1], u[2], f" {k + 1}", fontsize=7, color="C2")
    ax.scatter(*tru[proj].T, marker="x", s=45, color="C3",
               label="projection points (nearest slot per GU)")
    for k, i in enumerate(proj):
        ax.plot(*np.stack([users[k], tru[i]]).T, ":", color="C3", lw=0.6)
    ax.set_xlabel("x east [m]")
    ax.set_ylabel("y north [m]")
    ax.set_zlabel("z up [m]")
    ax.set_title(f"Scene: {slots['flightplan'].iloc[0]}, {slots['scheme'].iloc[0]}, "
                 f"MSE_max = {slots['mse_max'].iloc[0]:g}", fontsize=10)
    ax.legend(loc="upper left", fontsize=7)
    rows = [f"GU {k + 1:>2}: slot {n[i]}" for k, i in enumerate(proj)]
    fig.text(0.74, 0.5, "projection points\n" + "\n".join(rows), fontsize=8, va="center",
             family="monospace", color="C3")
    return save(fig, out_dir, name)


def slot_figure(slots: pd.DataFrame, out_dir, name: str = "slots",
                scenario=None) -> list[Path]:
    """One run slot by slot: MSE, NEES, users, sensing SNR (maneuvers shaded)."""
    n = slots["slot"].to_numpy()
    mse_max = float(slots["mse_max"].iloc[0])
    fig, axs = plt.subplots(4, 1, figsize=(8, 9), sharex=True)
    ax = axs[0]
    shade_maneuvers(ax, slots)
    ax.semilogy(n, slots["sq_err"], "-", color="k", lw=1.2, label="posterior ||α̂ − α||² (true)")
    ax.semilogy(n, slots["pred_mse"], "-", color="C0", lw=1, label="Tr Ĉ_e (C4, predicted)")
    ax.semilogy(n, slots["post_mse"], "--", color="C1", lw=1, label="Tr C_e (posterior)")
    ax.axhline(mse_max, color="C3", ls=":", label=f"MSE_max = {mse_max:g}")
    ax.set_ylabel("MSE")
    ax.legend(fontsize=7, ncol=2)
    ax = axs[1]
    shade_maneuvers(ax, slots, label=False)
    lo, hi = chi2_band(6)
    ax.semilogy(n, slots["nees"], "-", color="k", lw=1, label="NEES")
    ax.axhspan(lo, hi, color="C2", alpha=0.2, label="95 % χ²(6) band")
    ax.set_ylabel("NEES")
    ax.legend(fontsize=7)
    ax = axs[2]
    shade_maneuvers(ax, slots, label=False)
    ax.step(n, slots["n_scheduled"], where="mid", color="C0", label="scheduled")
    ax.step(n, slots["n_secure_true"], where="mid", color="C2", ls="--",
            label="securely served (true channel)")
    ax.set_ylabel("users")
    ax.legend(fontsize=7)
    ax = axs[3]
    shade_maneuvers(ax, slots, label=False)
    snr_db = slots["sensing_snr_db"].to_numpy(float)
    ax.plot(n, np.where(np.isfinite(snr_db), snr_db, np.nan), color="C4")
    ax.set_ylabel("sensing SNR [dB]")
    ax.set_xlabel("slot n")
    fig.suptitle(f"{slots['flightplan'].iloc[0]}, {slots['scheme'].iloc[0]}, "
                 f"{tracker_label(scenario, slots)}, seed {slots['seed'].iloc[0]}")
    fig.tight_layout()
    return save(fig, out_dir, name)


def run_figures(scenario, slots: pd.DataFrame, out_dir) -> list[Path]:
    """The figures ``isjc-cosim run`` writes: the scene and the slot-by-slot figure."""
    return scene_figure(scenario, slots, out_dir) + slot_figure(slots, out_dir,
                                                              scenario=scenario)


# --------------------------------------------------------------------------- studies

def _pick(values: Iterable[float], k: int) -> list[float]:
    v = sorted(set(float(x) for x in values))
    if len(v) <= k:
        return v
    idx = np.unique(np.round(np.linspace(0, len(v) - 1, k)).astype(int))
    return [v[i] for i in idx]



#: grid keys that name what a study compares, in the order their curves are split
COMPARED_ORDER = ("model", "uncertainty_bound", "scheme", "baseline_leakage", "filter",
                  "turbulence", "aircraft")
#: the most curves one panel carries; further compared keys are averaged (and said so)
MAX_CURVES = 6
#: small multiples per row of a figure
PER_ROW = 4
#: trackers that know the truth (analysis oracles, drawn dashed)
ORACLES = ("matched", "genie")


def grid_keys(runs: pd.DataFrame, axes) -> list[str]:
    """The table columns of a study's grid axes (last part of each dotted key) that vary."""
    keys = [k.rsplit(".", 1)[-1] for k in (axes or [])]
    return [k for k in keys if k in runs.columns and runs[k].nunique() > 1]


def split_keys(runs: pd.DataFrame, axes, skip=()) -> tuple[list[str], list[str]]:
    """(keys drawn as separate curves, keys averaged over): the varying grid keys other
    than ``skip``, the compared ones first, as long as their combinations stay within
    ``MAX_CURVES``."""
    keys = [k for k in grid_keys(runs, axes) if k not in skip]
    keys.sort(key=lambda k: COMPARED_ORDER.index(k) if k in COMPARED_ORDER
              else len(COMPARED_ORDER))
    drawn, n = [], 1
    for k in keys:
        m = runs[k].nunique()
        if n * m <= MAX_CURVES:
            drawn.append(k)
            n *= m
    return drawn, [k for k in keys if k not in drawn]


def _combos(df: pd.DataFrame, keys: list[str]) -> list[tuple]:
    """The value combinations of ``keys`` in ``df``, sorted; deployable trackers before
    the oracles."""
    if not keys:
        return [()]
    out = [c if isinstance(c, tuple) else (c,) for c, _ in df.groupby(keys, sort=True)]
    if "model" in keys:
        i = keys.index("model")
        out.sort(key=lambda c: c[i] in ORACLES)
    return out


def _select(df: pd.DataFrame, keys: list[str], combo: tuple) -> pd.DataFrame:
    mask = np.ones(len(df), bool)
    for k, v in zip(keys, combo):
        mask &= (df[k] == v).to_numpy()
    return df[mask]


def combo_label(keys: list[str], combo: tuple) -> str:
    """A configuration's values (``scheme``'s by their long names), comma-separated; the
    keys go in the legend's title (:func:`keys_title`)."""
    if not keys:
        return "all runs"
    return ", ".join(_SCHEME_STYLE[v]["label"] if k == "scheme" and v in _SCHEME_STYLE
                     else _label(v) for k, v in zip(keys, combo))


def cell_label(keys: list[str], cell: tuple) -> str:
    """A regime cell as ``key = value`` pairs."""
    return ", ".join(f"{k} = {_label(v)}" for k, v in zip(keys, cell))


def keys_title(keys: list[str]) -> str | None:
    """The legend title naming what :func:`combo_label` lists."""
    return ", ".join(keys) if keys and keys != ["scheme"] else None


def _curve_style(keys: list[str], combo: tuple, j: int) -> dict:
    if keys == ["scheme"] and combo[0] in _SCHEME_STYLE:
        st = _SCHEME_STYLE[combo[0]]
        return dict(color=st["color"], marker=st["marker"], label=st["label"])
    oracle = "model" in keys and combo[keys.index("model")] in ORACLES
    return dict(color=f"C{j}", marker="os^vDP"[j % 6], ls="--" if oracle else "-",
                label=combo_label(keys, combo))


def log_spaced(values) -> bool:
    """Whether a grid axis is laid out on a log scale: positive, at least three values,
    spanning at least a factor 30."""
    v = np.unique(np.asarray([x for x in values if x is not None], float))
    return v.size >= 3 and bool(np.all(v > 0)) and v.max() / v.min() >= 30


def _averaged_text(averaged: list[str], runs: pd.DataFrame) -> str:
    return "".join(f", {k} ({', '.join(_label(v) for v in sorted(runs[k].unique()))})"
                   for k in averaged)


def _plans_text(plans: list) -> str:
    return f"On `{plans[0]}`" if len(plans) == 1 else f"Per plan (all {len(plans)})"


def _grid(n: int, width: float, height: float, per_row: int = PER_ROW):
    cols = min(per_row, max(n, 1))
    rows = max(1, -(-n // cols))
    fig, axs = plt.subplots(rows, cols, figsize=(width * cols, height * rows), squeeze=False)
    for ax in axs.flat[n:]:
        ax.set_visible(False)
    return fig, axs


def regimes_of(runs: pd.DataFrame, axes) -> tuple[list[str], list[tuple]]:
    """The keys and cells of the Fig. 4 regimes: every varying grid key other than MSE_max
    and the scheme (a plan, a calibration, a bound ...)."""
    keys = [k for k in grid_keys(runs, axes) if k not in ("mse_max", "scheme")]
    return keys, _combos(runs, keys)


#: the most regimes one Fig. 4 draws (its caption names those it leaves out)
MAX_FIG4_REGIMES = 8


def fig4_figure(runs: pd.DataFrame, slots: pd.DataFrame, out_dir, name: str = "fig4",
                scheme: str = "isjc", n_curves: int = 4, axes=None,
                notes: dict | None = None) -> list[Path]:
    """The paper's Fig. 4 per regime (each varying grid key other than MSE_max and the
    scheme; at most ``MAX_FIG4_REGIMES``, the first in sorted order), one column each, at
    most ``PER_ROW`` a row.

    Upper panel: posterior tracking MSE per slot (mean over seeds) for up to ``n_curves``
    MSE_max values of ``scheme``, maneuvers of the first run shaded.  Lower panel: average
    scheduled users against MSE_max per scheme, mean over seeds +- 95 % CI; a log axis
    where the MSE_max grid is log-spaced.
    """
    axes = axes if axes is not None else [k for k in ("flightplan", "mse_max", "scheme")
                                          if k in runs]
    keys, cells = regimes_of(runs, axes)
    drawn = cells[:MAX_FIG4_REGIMES]
    cols = min(PER_ROW, len(drawn))
    rows = -(-len(drawn) // cols)
    fig, axs = plt.subplots(2 * rows, cols, figsize=(4.2 * cols if cols > 1 else 7.5,
                                                     (3.6 if cols > 1 else 4.0) * 2 * rows),
                            squeeze=False)
    for ax in axs.flat:
        ax.set_visible(False)
    log_x = log_spaced(runs["mse_max"])
    sch_used = scheme if scheme in set(slots["scheme"]) else sorted(slots["scheme"].unique())[0]
    n_seeds = runs["replicate"].nunique()
    for idx, cell in enumerate(drawn):
        ax1 = axs[2 * (idx // cols), idx % cols]
        ax2 = axs[2 * (idx // cols) + 1, idx % cols]
        ax1.set_visible(True)
        ax2.set_visible(True)
        sub = _select(slots, keys, cell)
        sub = sub[sub["scheme"] == sch_used]
        if len(sub):
            first = sub[sub["run_id"] == sub["run_id"].iloc[0]].sort_values("slot")
            shade_maneuvers(ax1, first, label=(idx == 0))
        for j, m in enumerate(_pick(sub["mse_max"], n_curves)):
            s = sub[sub["mse_max"] == m].groupby("slot")["sq_err"].mean()
            ax1.semilogy(s.index, s.values, lw=1.1, color=f"C{j}", label=f"MSE_max = {m:g}")
        title = cell_label(keys, cell) if keys else str(runs["flightplan"].iloc[0])
        ax1.set_title(f"{title}\n{sch_used}: tracking MSE, mean over {n_seeds} seed(s)",
                      fontsize=9)
        ax1.set_xlabel("slot n", fontsize=8)
        ax1.set_ylabel("posterior ||α̂ − α||²", fontsize=8)
        ax1.legend(fontsize=7)
        for scheme_name, g in _select(runs, keys, cell).groupby("scheme"):
            rows_ = [(m, *mean_ci(gg["avg_scheduled"])) for m, gg in g.groupby("mse_max")]
            m, mu, hw = map(np.array, zip(*rows_))
            style = dict(_SCHEME_STYLE.get(scheme_name, dict(label=scheme_name)))
            ax2.errorbar(m, mu, yerr=hw, capsize=3, lw=1.2, **style)
        if log_x:
            ax2.set_xscale("log")
        ax2.set_xlabel("MSE_max" + (" (log scale)" if log_x else ""), fontsize=8)
        ax2.set_ylabel("average scheduled users", fontsize=8)
        ax2.set_title("error bars: 95 % CI over seeds", fontsize=8)
        ax2.grid(alpha=0.3)
        ax2.legend(fontsize=7)
    fig.tight_layout()
    if notes is not None:
        which = ("" if not keys else
                 f" One column per regime ({', '.join(f'`{k}`' for k in keys)}): "
                 + ("all " + str(len(cells)) if len(drawn) == len(cells) else
                    f"the first {len(drawn)} of {len(cells)} in sorted order "
                    f"({'; '.join(cell_label(keys, c) for c in drawn)})") + ".")
        notes[name] = (f"The paper's Fig. 4.{which} Upper: posterior tracking MSE per slot of "
                       f"`{sch_used}`, mean over {n_seeds} seed(s), for "
                       f"{min(n_curves, runs['mse_max'].nunique())} MSE_max values; lower: "
                       "average scheduled users against MSE_max per scheme, mean over seeds "
                       "with 95 % Student-t intervals"
                       + (", MSE_max on a log axis." if log_x else "."))
    return save(fig, out_dir, name)


def maneuver_figure(runs: pd.DataFrame, slots: pd.DataFrame, out_dir,
                    name: str = "maneuvers", axes=None,
                    notes: dict | None = None) -> list[Path]:
    """Per flight plan (``PER_ROW`` plans a row, three panels each): tracking error, NEES
    and securely served users per slot, at the median MSE_max of the study.

    One curve per combination of the compared grid keys (:func:`split_keys`: tracker
    model, bound, scheme, ...), each the mean over seeds and the keys left averaged (named
    in the title); maneuvers of each plan's first run shaded.
    """
    axes = axes if axes is not None else [k for k in ("flightplan", "scheme") if k in runs]
    plans = sorted(slots["flightplan"].unique())
    ms = sorted(slots["mse_max"].unique())
    m_mid = ms[len(ms) // 2]
    drawn, averaged = split_keys(runs, axes, skip=("flightplan", "mse_max", "family",
                                                   "intensity_g"))
    combos = _combos(slots, drawn)
    cols = min(PER_ROW, len(plans))
    blocks = -(-len(plans) // cols)
    fig, axs = plt.subplots(3 * blocks, cols, figsize=(3.3 * cols if cols > 1 else 5.0,
                                                       2.3 * 3 * blocks), squeeze=False)
    for ax in axs.flat:
        ax.set_visible(False)
    lo, hi = chi2_band(6)
    for p, plan in enumerate(plans):
        col, b = p % cols, p // cols
        panel = [axs[3 * b + i, col] for i in range(3)]
        sub = slots[(slots["flightplan"] == plan) & (slots["mse_max"] == m_mid)]
        first = sub[sub["run_id"] == sub["run_id"].iloc[0]].sort_values("slot")
        for i, ax in enumerate(panel):
            ax.set_visible(True)
            shade_maneuvers(ax, first, label=(i == 0 and p == 0))
            ax.tick_params(labelsize=7)
        panel[1].axhspan(lo, hi, color="C2", alpha=0.2)
        for j, combo in enumerate(combos):
            g = _select(sub, drawn, combo)
            if g.empty:
                continue
            st = _curve_style(drawn, combo, j)
            mean = g.groupby("slot")[["sq_err", "nees", "n_secure_true"]].mean()
            kw = dict(color=st["color"], ls=st.get("ls", "-"), lw=1, label=st["label"])
            panel[0].semilogy(mean.index, mean["sq_err"], **kw)
            panel[1].semilogy(mean.index, mean["nees"], **kw)
            panel[2].plot(mean.index, mean["n_secure_true"], **kw)
        panel[0].set_title(plan, fontsize=9)
        panel[2].set_xlabel("slot n", fontsize=8)
        if col == 0:
            panel[0].set_ylabel("||α̂ − α||²", fontsize=8)
            panel[1].set_ylabel("NEES (band: 95 % χ²(6))", fontsize=8)
            panel[2].set_ylabel("securely served users", fontsize=8)
    axs[0, 0].legend(fontsize=7, title=keys_title(drawn), title_fontsize=7)
    avg = _averaged_text(averaged, runs)
    fig.suptitle(f"MSE_max = {m_mid:g}; mean over seeds{avg}", fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.98))
    if notes is not None:
        curves = (f"one curve per {' x '.join(f'`{k}`' for k in drawn)}" if drawn
                  else "one curve")
        notes[name] = (f"{_plans_text(plans)}: tracking error, NEES and securely served "
                       f"users per slot at MSE_max = {m_mid:g}, {curves}; each curve the mean "
                       f"over seeds" + (f" and over {avg[2:]}" if avg else "")
                       + ". Grey: the slots where the plan's first run maneuvers.")
    return save(fig, out_dir, name)


METRIC_LABELS = {"outage": "true secrecy outage [% of scheduled user-slots]",
                 "ball exits": "ball exits [% of slots]",
                 "secure": "securely served users per slot",
                 "pos RMSE": "position RMSE [m]", "ANEES": "ANEES",
                 "mismatch": "mismatch cost: securely served users\nlost per slot (matched − tracker)"}


DOSE_UNITS = {"ball exits": "% of slots", "outage": "% of scheduled user-slots",
              "mismatch": "securely served users per slot", "ANEES": "ANEES"}


def plan_bars_figure(runs: pd.DataFrame, slots: pd.DataFrame, out_dir, name: str = "plans",
                     axes=None, notes: dict | None = None) -> list[Path]:
    """Per flight plan, side by side for each compared configuration (:func:`split_keys`:
    tracker model first): true secrecy outage, ball exits, securely served users and,
    where the study has ``matched`` runs, the mismatch cost (else the position RMSE);
    bars are means over runs with 95 % Student-t intervals."""
    axes = axes if axes is not None else ["flightplan"]
    drawn, averaged = split_keys(runs, axes, skip=("flightplan", "family", "intensity_g"))
    plans = sorted(runs["flightplan"].unique())
    combos = _combos(runs, drawn)
    met = run_metrics(runs).join(runs[["flightplan", *drawn]])
    cost = mismatch_costs(runs, ["flightplan"])
    panels = ["outage", "ball exits", "secure", "mismatch" if len(cost) else "pos RMSE"]
    fig, axs = _grid(len(panels), 5.6, 0.3 * len(plans) * max(1, len(combos)) ** 0.5 + 1.2,
                     per_row=2)
    y = np.arange(len(plans))
    for ax, metric in zip(axs.flat, panels):
        if metric == "mismatch":
            trackers = sorted(cost["model"].unique())
            h = 0.8 / len(trackers)
            for j, m in enumerate(trackers):
                c = cost[cost["model"] == m].set_index("flightplan").reindex(plans)
                mu = c["mismatch_avg_secure_true"].to_numpy(float)
                err = np.vstack([mu - c["mismatch_avg_secure_true_lo"].to_numpy(float),
                                 c["mismatch_avg_secure_true_hi"].to_numpy(float) - mu])
                j_all = combos.index((m,)) if drawn == ["model"] and (m,) in combos else j
                ax.barh(y - 0.4 + h * (j + 0.5), mu, height=h, xerr=err,
                        capsize=2, color=f"C{j_all}", label=m)
            ax.axvline(0, color="k", lw=0.8)
        else:
            h = 0.8 / len(combos)
            for j, combo in enumerate(combos):
                g = _select(met, drawn, combo)
                st = _curve_style(drawn, combo, j)
                mu, hw = map(np.array, zip(*(mean_ci(g.loc[g["flightplan"] == p, metric])
                                             for p in plans)))
                # shares and errors are not negative: the interval is cut at 0
                err = np.vstack([np.minimum(hw, np.maximum(mu, 0)), hw])
                ax.barh(y - 0.4 + h * (j + 0.5), mu, height=h, xerr=err, capsize=2,
                        color=st["color"], hatch="//" if st.get("ls") == "--" else None,
                        label=st["label"])
            if metric == "pos RMSE":
                ax.set_xscale("log")
            else:             # shares and counts: from 0, also where every bar is 0
                ax.set_xlim(left=0, right=max(ax.get_xlim()[1], 1e-3))
        ax.set_yticks(y, plans, fontsize=8)
        ax.invert_yaxis()
        ax.set_xlabel(METRIC_LABELS[metric], fontsize=8)
        ax.grid(axis="x", alpha=0.3)
        ax.tick_params(axis="x", labelsize=7)
    axs.flat[0].legend(fontsize=7, loc="lower right", title=keys_title(drawn),
                       title_fontsize=7)
    avg = _averaged_text(averaged + [k for k in ("mse_max",) if k in grid_keys(runs, axes)
                                     and k not in drawn and k not in averaged], runs)
    fig.suptitle("Per plan, mean over runs with 95 % CI" + (f"; averaged over{avg[1:]}"
                                                           if avg else ""), fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    if notes is not None:
        side = (f"one bar per {' x '.join(f'`{k}`' for k in drawn)}" if drawn else "one bar")
        notes[name] = (f"{_plans_text(plans)}, {side} side by side: true secrecy outage "
                       "(share of scheduled user-slots leaking above R_Leakage), ball exits "
                       "(share of slots whose true E-UAV channel left the allocator's "
                       "uncertainty ball, 1 − `ball_coverage`), securely served users per slot"
                       + (" and the mismatch cost (securely served users per slot of `matched` "
                          "minus the tracker's, paired by seed and the other grid values)"
                          if len(cost) else " and position RMSE (log axis)")
                       + "; means over seeds" + (f" and over{avg[1:]}" if avg else "")
                       + ", with 95 % Student-t intervals.")
    return save(fig, out_dir, name)


def dose_figure(runs: pd.DataFrame, slots: pd.DataFrame, out_dir, name: str = "dose",
                axes=None, notes: dict | None = None) -> list[Path]:
    """Dose-response per maneuver family (one row each) against ``intensity_g``: ball
    exits, true secrecy outage, mismatch cost (matched − tracker, securely served users,
    where the study has ``matched`` runs) and ANEES, one curve per tracker model (oracles
    dashed); means over runs with 95 % Student-t intervals."""
    axes = axes if axes is not None else ["family", "intensity_g"]
    drawn, averaged = split_keys(runs, axes, skip=("family", "intensity_g", "flightplan"))
    families = sorted(runs["family"].unique())
    combos = _combos(runs, drawn)
    met = run_metrics(runs).join(runs[["family", "intensity_g", *drawn]])
    cost = mismatch_costs(runs, ["family", "intensity_g"])
    panels = ["ball exits", "outage"] + (["mismatch"] if len(cost) else []) + ["ANEES"]
    fig, axs = plt.subplots(len(families), len(panels),
                            figsize=(3.4 * len(panels), 2.7 * len(families)), squeeze=False)
    for i, fam in enumerate(families):
        for ax, metric in zip(axs[i], panels):
            if metric == "mismatch":
                for j, m in enumerate(sorted(cost["model"].unique())):
                    c = cost[(cost["model"] == m) & (cost["family"] == fam)]
                    c = c.sort_values("intensity_g")
                    j_all = combos.index((m,)) if drawn == ["model"] and (m,) in combos else j
                    ax.plot(c["intensity_g"], c["mismatch_avg_secure_true"], marker="o",
                            ms=3, color=f"C{j_all}", label=m)
                    ax.fill_between(c["intensity_g"], c["mismatch_avg_secure_true_lo"],
                                    c["mismatch_avg_secure_true_hi"], color=f"C{j_all}",
                                    alpha=0.2, lw=0)
                ax.axhline(0, color="k", lw=0.8)
            else:
                for j, combo in enumerate(combos):
                    g = _select(met[met["family"] == fam], drawn, combo)
                    st = _curve_style(drawn, combo, j)
                    rows = [(x, *mean_ci(gg[metric])) for x, gg in g.groupby("intensity_g")]
                    if not rows:
                        continue
                    x, mu, hw = map(np.array, zip(*rows))
                    ax.errorbar(x, mu, yerr=hw, capsize=2, lw=1, ms=3, **st)
                if metric == "ANEES":
                    ax.set_yscale("log")
                    ax.yaxis.set_major_formatter(matplotlib.ticker.ScalarFormatter())
                    ax.yaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
                    ax.axhline(1.0, color="0.4", lw=0.8, ls=":")
            ax.set_title(f"{fam}: {metric if metric != 'mismatch' else 'mismatch cost'}",
                         fontsize=9)
            ax.set_ylabel(DOSE_UNITS[metric], fontsize=8)
            ax.set_xlabel("intensity [g]", fontsize=8)
            ax.tick_params(labelsize=7)
            ax.grid(alpha=0.3)
    axs[0, 0].legend(fontsize=7, title=keys_title(drawn), title_fontsize=7)
    if "mismatch" in panels:
        axs[0, panels.index("mismatch")].legend(fontsize=7)
    avg = _averaged_text(averaged, runs)
    fig.suptitle("Dose-response per family; mean over seeds" + avg, fontsize=10)
    fig.tight_layout()
    if notes is not None:
        notes[name] = (f"Dose-response: one row per family (all {len(families)}), against the "
                       "peak acceleration `intensity_g`: ball exits [% of slots], true secrecy "
                       "outage [% of scheduled user-slots]"
                       + (", mismatch cost (securely served users per slot of `matched` minus "
                          "the tracker's, paired, 95 % band)" if len(cost) else "")
                       + " and ANEES (log axis; 1 = consistent), one curve per "
                       + (" x ".join(f"`{k}`" for k in drawn) or "study") + " (oracles dashed);"
                       " means over seeds" + (f" and over{avg[1:]}" if avg else "")
                       + ", with 95 % Student-t intervals.")
    return save(fig, out_dir, name)


#: the figure names a study may list (``figures``), with their drawing function
STUDY_FIGURES = {"dose": dose_figure, "trackers": plan_bars_figure, "plans": plan_bars_figure,
                 "fig4": fig4_figure, "maneuvers": maneuver_figure}


def study_figures(study, runs: pd.DataFrame, slots: pd.DataFrame, out_dir,
                  notes: dict | None = None) -> list[Path]:
    """The figures ``isjc-cosim sweep`` writes, chosen by ``study.figures``, in that
    order (``notes``: filled with each figure's caption, by name)."""
    written: list[Path] = []
    if runs.empty:
        return written
    from .study import axis_keys
    axes = getattr(study, "axes", None)
    axes = axis_keys(axes) if isinstance(axes, dict) else list(axes) if axes is not None else None
    for fig_name in study.figures:
        if fig_name == "regimes":
            written += regime_figure(runs, slots, out_dir, axes=axes, notes=notes)
        elif fig_name in STUDY_FIGURES:
            written += STUDY_FIGURES[fig_name](runs, slots, out_dir, name=fig_name,
                                               axes=axes, notes=notes)
    return written


def _label(v) -> str:
    if v is None:
        return ""
    return f"{v:g}" if isinstance(v, (int, float, np.floating, np.integer)) else str(v)


_VERDICT_COLOR = {"yes": "#4daf4a", "n.s.": "#ffd92f", "no": "#e41a1c", "–": "#dddddd"}


def _cell_grid(df: pd.DataFrame, keys: list[str], value: str):
    """(values of keys[0], values of keys[1] or [None], 2-D array of ``value``, rows)."""
    xs = sorted(df[keys[0]].unique())
    ys = sorted(df[keys[1]].unique()) if len(keys) > 1 else [None]
    z = np.full((len(ys), len(xs)), np.nan)
    rows = {}
    for r in df.to_dict("records"):
        i = ys.index(r[keys[1]]) if len(keys) > 1 else 0
        j = xs.index(r[keys[0]])
        z[i, j] = r[value]
        rows[(i, j)] = r
    return xs, ys, z, rows


def regime_figure(runs: pd.DataFrame, slots: pd.DataFrame, out_dir, name: str = "regimes",
                  axes=None, notes: dict | None = None) -> list[Path]:
    """The regime map: per regime cell (the first two grid keys other than MSE_max and
    scheme), the interior-optimum verdict with its margin, the paired ISJC advantage
    (mean over MSE_max) with its verdict, and the share of ISJC slots where C4 binds at
    the middle MSE_max (:mod:`isjc_cosim.evaluation.regimes`)."""
    from .evaluation import regimes
    keys = regimes.regime_keys(runs, [k.rsplit(".", 1)[-1] for k in (axes or [])])[:2]
    if not keys or "mse_max" not in runs or runs["scheme"].nunique() < 1:
        return []
    opt = regimes.interior_optimum(runs, keys)
    adv = regimes.paired_advantage(runs, keys)
    adv = adv[adv["mse_max"].isna()] if len(adv) else adv
    ms = sorted(runs["mse_max"].unique())
    mid = ms[len(ms) // 2]
    bind = regimes.c4_binding_share(slots, keys)
    bind = bind[bind["mse_max"] == mid] if len(bind) else bind
    panels = [("interior optimum of served users vs MSE_max\n(margin, users per slot)",
               opt, "mean", "verdict"),
              ("ISJC − separate, served users per slot\n(paired, mean over MSE_max)",
               adv, "mean", "verdict"),
              (f"share of ISJC slots where C4 binds\n(MSE_max = {mid:g})", bind,
               "C4 binds", None)]
    # a study run before the C4 columns existed has no binding shares: no empty panel
    panels = [p for p in panels if len(p[1]) and p[1][p[2]].notna().any()]
    fig, axs = plt.subplots(1, len(panels), figsize=(4.6 * len(panels), 3.8), squeeze=False)
    for ax, (title, df, value, verdict) in zip(axs[0], panels):
        xs, ys, z, rows = _cell_grid(df, keys, value)
        if verdict:
            for (i, j), r in rows.items():
                ax.add_patch(plt.Rectangle((j - 0.5, i - 0.5), 1, 1,
                                           color=_VERDICT_COLOR.get(r[verdict], "#ddd")))
                num = f"{r[value]:+.2f}" if np.isfinite(r[value]) else "–"
                ax.text(j, i, f"{r[verdict]}\n{num}", ha="center", va="center", fontsize=7)
        else:
            im = ax.imshow(z, origin="lower", cmap="viridis", vmin=0, vmax=1, aspect="auto")
            fig.colorbar(im, ax=ax, fraction=0.046)
            for (i, j), r in rows.items():
                ax.text(j, i, f"{r[value]:.2f}", ha="center", va="center", fontsize=7,
                        color="w" if r[value] < 0.6 else "k")
        ax.set_xlim(-0.5, len(xs) - 0.5)
        ax.set_ylim(-0.5, len(ys) - 0.5)
        ax.set_xticks(range(len(xs)), [_label(x) for x in xs], rotation=30, fontsize=7)
        ax.set_yticks(range(len(ys)), [_label(y) for y in ys], fontsize=7)
        ax.set_xlabel(keys[0])
        if len(keys) > 1:
            ax.set_ylabel(keys[1])
        ax.set_title(title, fontsize=8)
    fig.tight_layout()
    if notes is not None:
        notes[name] = (f"Regime map over {' x '.join(f'`{k}`' for k in keys)}: "
                       + "; ".join(t.split("\n")[0] for t, *_ in panels)
                       + f". Verdict cells: 'yes' where the 95 % interval over "
                       f"{runs['replicate'].nunique()} paired replicates lies above 0.")
    return save(fig, out_dir, name)
