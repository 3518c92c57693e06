"""The page of a worst-case search: ``DIR/index.md``, ``index.html`` and ``figures/``.

Drawn from the search folder's own files (``candidates.parquet``, ``best.json``,
``search.json``), with the results pages' blocks (:class:`isjc_cosim.app.report.Page`)
and figure writer (:func:`isjc_cosim.plots.save`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from .. import results
from ..flight import maneuvers
from .report import Page

_LABEL = {"outage": "secrecy outage rate", "leakage": "mean largest true leakage [bit/s/Hz]",
          "exits": "ball exits (1 - ball coverage)"}


def _figures(root: Path, table: pd.DataFrame, best: dict, settings: dict) -> None:
    from .. import plots
    from ..flight.mission import load_mission
    from ..scenario import scenario_from_dict
    plt = plots.plt
    fig, ax = plt.subplots(figsize=(6.5, 3.2))
    order = np.arange(len(table))
    ax.plot(order, table["score"], "o", ms=4, color="C0", label="candidate")
    ax.plot(order, np.maximum.accumulate(table["score"].to_numpy(float)), "-", color="C3",
            label="best so far")
    ax.set_xlabel("candidate (evaluation order)")
    ax.set_ylabel(_LABEL[settings["objective"]])
    ax.legend(fontsize=8)
    ax.set_title(f"worst-case search: {settings['family']}, tracker {settings['tracker']}")
    plots.save(fig, root / "figures", "search")

    sc = scenario_from_dict(settings["scenario"])
    mission = load_mission(root / "best.waypoints", sc.geometry.frame())
    pts = np.array([it.enu for it in mission.nav_items])
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    ax.plot(pts[:, 0], pts[:, 1], ".-", color="k", lw=1, ms=3, label="best plan's rows")
    q = sc.geometry.iuav_enu
    ax.plot(q[0], q[1], "^", color="C0", ms=9, label="I-UAV")
    users = np.array(sc.geometry.users_en)
    ax.plot(users[:, 0], users[:, 1], "o", color="C2", ms=5, label="ground users")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x east [m]")
    ax.set_ylabel("y north [m]")
    ax.legend(fontsize=8)
    ax.set_title(f"best plan: G = {best['intensity_g']:.3f} g")
    plots.save(fig, root / "figures", "best_plan")


def write_page(root: Path, table: pd.DataFrame, best: dict, check: dict, *, settings: dict,
               env, timing: dict, command: str) -> None:
    """Write the page of the search in ``root``; ``command`` is the search's command line."""
    _figures(root, table, best, settings)
    dims = settings["dimensions"]
    fam, obj = settings["family"], settings["objective"]
    rate = (timing["new_runs"] / timing["wall_s"] * 3600.0 if timing["new_runs"] else float("nan"))
    top = table.sort_values("score", ascending=False).head(10)
    cols = ["generation", "index", *dims, "mean_range_m", "avg_secure_true",
            "secrecy_outage_rate", "ball_coverage", "score"]
    fmts = {"generation": "{:d}", "index": "{:d}", "mean_range_m": "{:.0f}",
            "avg_secure_true": "{:.3f}", "secrecy_outage_rate": "{:.4f}",
            "ball_coverage": "{:.3f}", "score": "{:.4f}",
            **{d: "{:.3f}" for d in dims}}
    shape = ", ".join(f"{k} {best[k]:.4g}" for k in dims[1:])
    blocks = [
        ("h1", f"Worst-case {fam} maneuver against the {settings['tracker']} tracker"),
        ("p", f"Objective: {_LABEL[obj]} of one {settings['slots']}-slot run, seed "
              f"{settings['seed']}, maximised by CMA-ES over the {fam} family's intensity "
              f"(up to {settings['envelope_share']:g} of the envelope: {env.describe(fam)}) "
              f"and its shape ({', '.join(dims[1:])}; ranges "
              f"{', '.join(f'{k} {lo:g}..{hi:g}' for k, (lo, hi) in maneuvers.SHAPES[fam].items())})."),
        ("p", f"{len(table)} candidates evaluated. Best: `{best['plan']}` (copied to "
              f"`best.waypoints`), G = {best['intensity_g']:.3f} g, {shape}: {obj} "
              f"{best['score']:.4f}."),
        ("p", f"Flown again: {check['rows_in_run']} of its {check['rows']} rows reached within "
              f"the run (worst miss {check['worst_miss_m']:.1f} m), bank at most "
              f"{check['max_bank_deg']:.1f} deg (envelope {check['envelope_bank_deg']:.1f} deg), "
              f"load factor at most {check['max_load_factor']:.2f}, airspeed at least "
              f"{check['min_airspeed_mps']:.1f} m/s, stall margin at least "
              f"{check['min_stall_margin']:.2f}."),
        ("code", f"isjc-cosim run --flightplan best.waypoints --seed {settings['seed']} "
                 f"--slots {settings['slots']}"),
        ("p", "reproduces the best score (with the tracker of the search: `scenario.toml` when "
              "it is not the scenario's own)."),
        ("h2", "The ten worst candidates"),
        ("table", top[cols].reset_index(drop=True), fmts),
        ("figure", "search", "Objective of every candidate in evaluation order, and the best so far"),
        ("figure", "best_plan", "The best plan's rows, the I-UAV and the ground users"),
        ("h2", "How this page was made"),
        ("code", command),
        ("p", "Rerun in the same folder, it continues the search (a larger `--budget` searches "
              "on) and redraws this page."),
        ("p", f"This session: {timing['new_runs']} new runs in {timing['wall_s']:.0f} s "
              f"({rate:.0f} runs/hour)."),
    ]
    page = Page(blocks)
    with results._atomic_path(root / "index.md") as tmp:
        Path(tmp).write_text(page.markdown())
    with results._atomic_path(root / "index.html") as tmp:
        Path(tmp).write_text(page.html(root / "figures"))
