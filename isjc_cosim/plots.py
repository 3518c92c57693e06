"""Figures of a run and of a study (matplotlib, Agg backend; each saved as PNG and SVG).

* :func:`scene_figure` -- the 3-D scene of the paper's Fig. 3: I-UAV, ground users,
  true and estimated E-UAV paths and the K projection points (for each GU, the slot of
  the true trajectory with the smallest 3-D distance to it).
* :func:`slot_figure` -- one run slot by slot: posterior tracking MSE, the predicted
  MSE of C4 and MSE_max; NEES with its chi-square band; scheduled and securely served
  users; sensing SNR.  Maneuver segments are shaded.
* :func:`fig4_figure` -- the paper's Fig. 4: upper half, posterior tracking MSE
  ||alpha_hat[n] - alpha[n]||^2 per slot for several MSE_max; lower half, average
  scheduled users against MSE_max for both schemes with 95 % confidence intervals over
  seeds.
* :func:`maneuver_figure` -- one column per flight plan: tracking error, NEES and
  securely served users per slot, for each scheme.

Maneuver segments are the slots of :func:`isjc_cosim.regimes.maneuver_mask`
(true horizontal acceleration above 2 m/s^2): where the EKF's constant-velocity model is
violated.
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterable

import matplotlib

matplotlib.use("Agg")
matplotlib.rcParams["svg.hashsalt"] = "isjc-cosim"
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from scipy import stats  # noqa: E402

from .regimes import MANEUVER_ACCEL_MPS2, maneuver_mask  # noqa: E402
from .isjc.consistency import chi2_band  # noqa: E402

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


# --------------------------------------------------------------------------- one run

def scene_figure(scenario, slots: pd.DataFrame, out_dir, name: str = "scene") -> list[Path]:
    """Fig. 3: the 3-D scene with true/estimated E-UAV paths and the projection points."""
    q_b = np.asarray(scenario.geometry.iuav_enu, float)
    users = np.array([[x, y, 0.0] for x, y in scenario.geometry.users_en])
    tru, est = true_positions(slots), est_positions(slots)
    proj = projection_points(users, tru)
    n = slots["slot"].to_numpy()

    fig = plt.figure(figsize=(7.5, 6.5))
    ax = fig.add_subplot(projection="3d")
    ax.plot(*tru.T, "-", color="k", lw=1.5, label="E-UAV true (MAVLink)")
    ax.plot(*est.T, "--", color="C1", lw=1.2, marker=".", ms=3, label="E-UAV estimated (EKF)")
    ax.scatter(*q_b, marker="^", s=90, color="C0", label="I-UAV")
    ax.scatter(*users.T, marker="o", s=30, color="C2", label="ground users")
    for k, u in enumerate(users):
        ax.text(u[0], u[1], u[2], f" {k + 1}", fontsize=7, color="C2")
    ax.scatter(*tru[proj].T, marker="x", s=45, color="C3", label="projection points")
    for k, i in enumerate(proj):
        ax.plot(*np.stack([users[k], tru[i]]).T, ":", color="C3", lw=0.6)
    for i in np.unique(proj):
        ks = ",".join(str(k + 1) for k in np.flatnonzero(proj == i))
        ax.text(*tru[i], f" n={n[i]} (GU {ks})", fontsize=7, color="C3")
    ax.scatter(*tru[0], marker="*", s=80, color="k")
    ax.set_xlabel("x east [m]")
    ax.set_ylabel("y north [m]")
    ax.set_zlabel("z up [m]")
    ax.set_title(f"Scene: {slots['flightplan'].iloc[0]}, {slots['scheme'].iloc[0]}, "
                 f"MSE_max = {slots['mse_max'].iloc[0]:g}")
    ax.legend(loc="upper left", fontsize=7)
    return save(fig, out_dir, name)


def slot_figure(slots: pd.DataFrame, out_dir, name: str = "slots") -> list[Path]:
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
    fig.suptitle(f"{slots['flightplan'].iloc[0]}, {slots['scheme'].iloc[0]}, seed "
                 f"{slots['seed'].iloc[0]}")
    fig.tight_layout()
    return save(fig, out_dir, name)


def run_figures(scenario, slots: pd.DataFrame, out_dir) -> list[Path]:
    """The figures ``isjc-cosim run`` writes: the scene and the slot-by-slot figure."""
    return scene_figure(scenario, slots, out_dir) + slot_figure(slots, out_dir)


# --------------------------------------------------------------------------- studies

def _pick(values: Iterable[float], k: int) -> list[float]:
    v = sorted(set(float(x) for x in values))
    if len(v) <= k:
        return v
    idx = np.unique(np.round(np.linspace(0, len(v) - 1, k)).astype(int))
    return [v[i] for i in idx]


def fig4_figure(runs: pd.DataFrame, slots: pd.DataFrame, out_dir, name: str = "fig4",
                scheme: str = "isjc", n_curves: int = 4) -> list[Path]:
    """The paper's Fig. 4 from a study over MSE_max and schemes.

    Upper: posterior tracking MSE per slot (mean over seeds) for up to ``n_curves``
    MSE_max values of ``scheme`` on the first flight plan, maneuvers shaded.  Lower:
    average scheduled users against MSE_max per scheme, mean over seeds +- 95 % CI.
    """
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7.5, 8))
    plan = sorted(runs["flightplan"].unique())[0]
    sub = slots[(slots["flightplan"] == plan)]
    sch = scheme if scheme in set(sub["scheme"]) else sorted(sub["scheme"].unique())[0]
    sub = sub[sub["scheme"] == sch]
    if len(sub):
        first = sub[sub["run_id"] == sub["run_id"].iloc[0]].sort_values("slot")
        shade_maneuvers(ax1, first)
    for j, m in enumerate(_pick(sub["mse_max"], n_curves)):
        s = sub[sub["mse_max"] == m].groupby("slot")["sq_err"].mean()
        ax1.semilogy(s.index, s.values, lw=1.2, color=f"C{j}", label=f"MSE_max = {m:g}")
    ax1.set_xlabel("slot n")
    ax1.set_ylabel("posterior tracking MSE ||α̂ − α||²")
    ax1.set_title(f"{plan}, {sch}: mean over {runs['replicate'].nunique()} seed(s)")
    ax1.legend(fontsize=7)

    for scheme_name, g in runs[runs["flightplan"] == plan].groupby("scheme"):
        rows = [(m, *mean_ci(gg["avg_scheduled"])) for m, gg in g.groupby("mse_max")]
        m, mu, hw = map(np.array, zip(*rows))
        style = dict(_SCHEME_STYLE.get(scheme_name, dict(label=scheme_name)))
        ax2.errorbar(m, mu, yerr=hw, capsize=3, lw=1.2, **style)
    ax2.set_xlabel("MSE_max")
    ax2.set_ylabel("average scheduled users")
    ax2.set_title("secrecy communications (error bars: 95 % CI over seeds)")
    ax2.grid(alpha=0.3)
    ax2.legend(fontsize=8)
    fig.tight_layout()
    return save(fig, out_dir, name)


def maneuver_figure(runs: pd.DataFrame, slots: pd.DataFrame, out_dir,
                    name: str = "maneuvers") -> list[Path]:
    """One column per flight plan: sq_err, NEES, securely served users per slot.

    Curves are means over seeds and every other grid value (e.g. turbulence), one per
    scheme, at the median MSE_max of the study; maneuvers of the first run shaded.
    """
    plans = sorted(slots["flightplan"].unique())
    ms = sorted(slots["mse_max"].unique())
    m_mid = ms[len(ms) // 2]
    fig, axs = plt.subplots(3, len(plans), figsize=(3.2 * len(plans), 7.5), sharex="col",
                            squeeze=False)
    lo, hi = chi2_band(6)
    for j, plan in enumerate(plans):
        sub = slots[(slots["flightplan"] == plan) & (slots["mse_max"] == m_mid)]
        first = sub[sub["run_id"] == sub["run_id"].iloc[0]].sort_values("slot")
        for i in range(3):
            shade_maneuvers(axs[i, j], first, label=(i == 0 and j == 0))
        axs[1, j].axhspan(lo, hi, color="C2", alpha=0.2)
        for scheme_name, g in sub.groupby("scheme"):
            st = _SCHEME_STYLE.get(scheme_name, {})
            mean = g.groupby("slot")[["sq_err", "nees", "n_secure_true"]].mean()
            kw = dict(color=st.get("color"), lw=1, label=st.get("label", scheme_name))
            axs[0, j].semilogy(mean.index, mean["sq_err"], **kw)
            axs[1, j].semilogy(mean.index, mean["nees"], **kw)
            axs[2, j].plot(mean.index, mean["n_secure_true"], **kw)
        axs[0, j].set_title(plan, fontsize=9)
        axs[2, j].set_xlabel("slot n")
    axs[0, 0].set_ylabel("||α̂ − α||²")
    axs[1, 0].set_ylabel("NEES (band: 95 % χ²(6))")
    axs[2, 0].set_ylabel("securely served users")
    axs[0, 0].legend(fontsize=6)
    fig.suptitle(f"Maneuvers at MSE_max = {m_mid:g} (mean over seeds and other grid values)")
    fig.tight_layout()
    return save(fig, out_dir, name)


def mismatch_figure(cost: pd.DataFrame, out_dir, name: str = "mismatch_cost") -> list[Path]:
    """Loss in securely served users per slot against ``straight``, per plan, with the
    95 % interval over paired runs (``app.report.mismatch_cost``)."""
    fig, ax = plt.subplots(figsize=(7.5, 3.8))
    x = np.arange(len(cost))
    ax.bar(x, cost["secure loss"], yerr=cost["95 % half-width"], capsize=4, color="C0")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xticks(x, cost["flightplan"], rotation=20, ha="right")
    ax.set_ylabel("securely served users lost per slot")
    ax.set_title("Mismatch cost against straight (error bars: 95 % CI over paired runs)")
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    return save(fig, out_dir, name)


def study_figures(study, runs: pd.DataFrame, slots: pd.DataFrame, out_dir) -> list[Path]:
    """The figures ``isjc-cosim sweep`` writes, chosen by ``study.figures``."""
    written: list[Path] = []
    if runs.empty:
        return written
    if "fig4" in study.figures:
        written += fig4_figure(runs, slots, out_dir)
    if "maneuvers" in study.figures:
        written += maneuver_figure(runs, slots, out_dir)
    if "regimes" in study.figures:
        written += regime_figure(runs, slots, out_dir, axes=getattr(study, "axes", None))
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
                  axes=None) -> list[Path]:
    """The regime map: per regime cell (the first two grid keys other than MSE_max and
    scheme), the interior-optimum verdict with its margin, the paired ISJC advantage
    (mean over MSE_max) with its verdict, and the share of ISJC slots where C4 binds at
    the middle MSE_max (:mod:`isjc_cosim.regimes`)."""
    from . import regimes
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
    return save(fig, out_dir, name)
