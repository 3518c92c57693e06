"""The figures a results page opens with draw the axis their study compares, and the
per-run figures name the tracker that ran.

Synthetic runs tables (a tracker study with the ``matched`` and ``genie`` references,
known paired differences) and the committed study tables, read only.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from isjc_cosim import plots
from isjc_cosim.app import report
from isjc_cosim.scenario import Scenario

ROOT = Path(__file__).resolve().parents[2]
STUDIES = ROOT / "docs" / "results" / "studies"
#: what a wrong model costs each tracker in securely served users per slot, per g
PENALTY = {"cv": 1.0, "imm": 0.4, "matched": 0.0, "genie": -0.3}


def _tracker_runs(seed: int = 1) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    rows = []
    for fam in ("weave", "turn", "speed"):
        for g in (0.0, 1.0, 2.0):
            for rep in range(3):
                for model, pen in PENALTY.items():
                    secure = 8.0 - pen * g + rng.normal(0, 0.1)
                    rows.append(dict(
                        run_id=f"{fam}-{g}-{rep}-{model}", family=fam, intensity_g=g,
                        flightplan=f"{fam}_plan", model=model, tracker_model=model,
                        replicate=rep, seed=100 + rep, scheme="isjc", mse_max=14.0,
                        slots=20, avg_scheduled=secure + 0.1, avg_secure_true=secure,
                        secrecy_outage_rate=max(0.0, 0.01 * pen * g),
                        ball_coverage=min(1.0, 0.97 - 0.1 * pen * g),
                        pos_rmse_m=2 + pen * g, anees=1 + (pen * g) ** 2))
    return pd.DataFrame(rows)


@pytest.fixture
def captured(monkeypatch):
    """The figures the drawing functions would save, kept open for inspection."""
    figs = {}

    def keep(fig, out_dir, name):
        figs[name] = fig
        return [Path(out_dir) / f"{name}.png"]
    monkeypatch.setattr(plots, "save", keep)
    yield figs
    for f in figs.values():
        plots.plt.close(f)


def test_mismatch_cost_is_matched_minus_the_tracker_paired_by_replicate():
    runs = _tracker_runs()
    one = runs[runs["intensity_g"] == 2.0]
    table = report._mismatch_table(plots.mismatch_costs(one, ["flightplan"]))
    assert set(table["model"]) == {"cv", "imm"}        # the oracles have no mismatch cost
    for r in table.to_dict("records"):
        a = one[(one["model"] == "matched") & (one["flightplan"] == r["flightplan"])]
        b = one[(one["model"] == r["model"]) & (one["flightplan"] == r["flightplan"])]
        d = (a.set_index("replicate")["avg_secure_true"]
             - b.set_index("replicate")["avg_secure_true"])
        assert r["pairs"] == 3
        assert r["secure"] == pytest.approx(d.mean(), abs=1e-12)
        assert r["secure lo"] < r["secure"] < r["secure hi"]
        # the penalty built in, within the noise of three pairs
        assert r["secure"] == pytest.approx(2.0 * PENALTY[r["model"]], abs=0.3)


def test_tracker_bars_put_every_model_side_by_side(captured):
    runs = _tracker_runs()
    runs = runs[runs["intensity_g"] == 1.0]
    notes = {}
    plots.plan_bars_figure(runs, None, "unused", name="trackers",
                           axes=["eve.flightplan", "tracker.model"], notes=notes)
    fig = captured["trackers"]
    first = fig.axes[0]
    labels = [c.get_label() for c in first.containers if not c.get_label().startswith("_")]
    assert labels == ["cv", "imm", "genie", "matched"]      # no average over the models
    assert [t.get_text() for t in first.get_yticklabels()] == sorted(set(runs["flightplan"]))
    assert "mismatch cost" in fig.axes[3].get_xlabel()
    assert "one bar per `model`" in notes["trackers"] and "all 3" in notes["trackers"]
    assert all(len(ax.get_yticklabels()) == 3 for ax in fig.axes)


def test_dose_response_has_a_row_per_family_and_a_curve_per_model(captured):
    runs = _tracker_runs()
    notes = {}
    plots.dose_figure(runs, None, "unused", axes=["eve.family", "eve.intensity_g",
                                                  "tracker.model"], notes=notes)
    fig = captured["dose"]
    assert len(fig.axes) == 3 * 4                  # families x (exits, outage, cost, ANEES)
    titles = [ax.get_title() for ax in fig.axes]
    assert titles[:4] == ["speed: ball exits", "speed: outage", "speed: mismatch cost",
                          "speed: ANEES"]
    assert fig.axes[3].get_yscale() == "log"
    x = sorted(runs["intensity_g"].unique())
    exits = fig.axes[0]
    curves = {c.get_label(): c.lines[0] for c in exits.containers}
    assert set(curves) == set(PENALTY)
    cv = runs[(runs["family"] == "speed") & (runs["model"] == "cv")]
    want = [100 * (1 - cv[cv["intensity_g"] == g]["ball_coverage"]).mean() for g in x]
    assert list(curves["cv"].get_xdata()) == x
    assert np.allclose(curves["cv"].get_ydata(), want)
    assert "one row per family (all 3)" in notes["dose"]


@pytest.mark.parametrize("name, log", [("regimes_crb", True), ("paper_fig4", False)])
def test_fig4_draws_log_spaced_mse_max_on_a_log_axis(captured, name, log):
    runs = pd.read_parquet(STUDIES / name / "runs.parquet")
    slots = pd.read_parquet(STUDIES / name / "slots.parquet")
    notes = {}
    plots.fig4_figure(runs, slots, "unused", axes=["allocation.mse_max",
                                                   "allocation.scheme"], notes=notes)
    lower = captured["fig4"].axes[1]
    assert (lower.get_xscale() == "log") is log
    assert ("log axis" in notes["fig4"]) is log


def test_fig4_draws_every_regime_and_says_so(captured):
    runs = pd.read_parquet(STUDIES / "regimes_readings" / "runs.parquet")
    slots = pd.read_parquet(STUDIES / "regimes_readings" / "slots.parquet")
    notes = {}
    axes = ["tracker.uncertainty_bound", "allocation.baseline_leakage",
            "allocation.mse_max", "allocation.scheme"]
    plots.fig4_figure(runs, slots, "unused", axes=axes, notes=notes)
    visible = [ax for ax in captured["fig4"].axes if ax.get_visible()]
    assert len(visible) == 2 * 4
    assert "all 4" in notes["fig4"]
    titles = " ".join(ax.get_title() for ax in visible)
    for bound in ("mc", "gamma"):
        for reading in ("time_scaled", "per_symbol"):
            assert (f"uncertainty_bound = {bound}, baseline_leakage = {reading}" in titles)


def test_scene_names_the_tracker_and_every_marker(captured):
    slots = pd.read_parquet(ROOT / "tests" / "data" / "reference_slots.parquet")
    sc = Scenario()
    plots.scene_figure(sc, slots, "unused")
    ax = captured["scene"].axes[0]
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert f"E-UAV estimated ({sc.tracker.filter.upper()}, CV)" in labels
    assert any("start" in t for t in labels) and any("end" in t for t in labels)
    # every artist with a marker is in the legend
    handles = ax.get_legend_handles_labels()[1]
    assert len(handles) == len(labels)
    # the projection points are listed beside the axes, one line per user, not in 3-D
    assert not any(t.get_text().startswith(" n=") for t in ax.texts)
    listing = "\n".join(t.get_text() for t in captured["scene"].texts)
    assert listing.count("GU ") == len(sc.geometry.users_en)
