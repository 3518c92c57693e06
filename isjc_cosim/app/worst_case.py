"""``isjc-cosim worst-case``: search a maneuver family for the plan that hurts most.

The search itself (its space, CMA-ES, the runs on the sweep's executors) is
:mod:`isjc_cosim.engine.search`; this command parses, writes the page and prints.
The objective, maximised, is one run's

* ``outage``: ``secrecy_outage_rate`` (0 in a run that never scheduled anyone);
* ``leakage``: the mean over slots of ``max_true_leakage``, the largest true leakage
  rate of a scheduled user [bit/s/Hz] (0 in a slot without one);
* ``exits``: ``1 - ball_coverage``, the share of slots whose true channel left C3's ball.

The folder (``--out DIR``) holds ``search.json`` (the settings), ``plans/`` (every
candidate), ``flights/``, ``candidates.parquet`` (every evaluated plan: generation,
index, the scaled and physical parameters, the summary and the score, written after
each run), ``best.waypoints``, ``best.json`` (its check in flight) and the page
``index.md`` / ``index.html`` with ``figures/``.  Rerunning with the same settings
continues (a larger ``--budget`` searches on); other settings are refused.  CMA-ES runs on
its own random state seeded by ``--seed``, so a search is deterministic for a seed and a
resumed one replays the generations it holds.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from ..arguments import MAX_WORKERS, check_int
from ..errors import InputError
from ..flight import maneuvers
from ..scenario import MAX_SLOTS, Scenario, load_scenario, with_overrides
from ..engine import search as S
from ..engine import staging
from ..engine.executors import close_dask, connect_dask, quiet_dask
from .flags import WORST_CASE_FLAGS, add_flags, overrides


def add_parser(sub) -> None:
    """The ``worst-case`` sub-command's options."""
    p = sub.add_parser("worst-case", help="search a maneuver family for its worst plan (CMA-ES)",
                       description="Search a generated maneuver family (its intensity and "
                                   "shape, inside the envelope) for the plan that maximises "
                                   "an objective of one co-simulation run.")
    p.add_argument("--family", required=True, choices=maneuvers.FAMILIES,
                   help="the generated maneuver family searched (required)")
    add_flags(p, WORST_CASE_FLAGS[:1])
    p.add_argument("--objective", choices=S.OBJECTIVES, default="outage",
                   help="what the search maximises (default outage)")
    p.add_argument("--budget", type=int, required=True,
                   help=f"co-simulation runs in all, 1..{S.MAX_BUDGET:,} (required)")
    add_flags(p, WORST_CASE_FLAGS[1:])
    p.add_argument("--workers", type=int, default=None,
                   help=f"local worker processes, 1..{MAX_WORKERS} (default: one per CPU)")
    p.add_argument("--dask", default=None, metavar="ADDRESS",
                   help="Dask scheduler, tcp://HOST:PORT (default: none, local processes)")
    p.add_argument("--scenario", default=None, help="scenario TOML (default: the paper's)")
    p.add_argument("--out", required=True, help="search folder (rerun to continue; required)")
    p.add_argument("--no-progress", action="store_true",
                   help="no progress lines (default: one line per run on stderr)")


def search_command(args, sc: Scenario, budget: int) -> str:
    """The ``worst-case`` command line that (re)makes the search in ``args.out``, with the
    tracker, slots and seed it resolved to, so the page names every setting it ran with."""
    parts = ["isjc-cosim worst-case", f"--family {args.family}", f"--tracker {sc.tracker.model}",
             f"--objective {args.objective}", f"--budget {budget}",
             f"--slots {sc.system.n_slots}", f"--seed {sc.seed}"]
    if args.scenario:
        parts.append(f"--scenario {args.scenario}")
    if args.workers is not None:
        parts.append(f"--workers {args.workers}")
    parts.append(f"--out {args.out}")
    return " ".join(parts)


def _progress(args):
    """One line on stderr per new run."""
    def say(gen: int, i: int, g: float, shape: dict, value: float) -> None:
        print(f"  gen {gen} #{i}: G {g:.3f} {shape} -> {args.objective} {value:.4f}",
              file=sys.stderr, flush=True)
    return say


def run_search(args) -> dict:
    """Run (or continue) the search of ``args``; returns the best candidate's row."""
    budget = args.budget
    if isinstance(budget, bool) or not 1 <= budget <= S.MAX_BUDGET:
        raise InputError(f"expected 1..{S.MAX_BUDGET} runs, got {budget}", key="--budget")
    if args.slots is not None and not 2 <= args.slots <= MAX_SLOTS:
        raise InputError(f"expected 2..{MAX_SLOTS} slots (slot 1 initialises the tracker), "
                         f"got {args.slots}", key="--slots")
    check_int(args.workers, "--workers", lo=1, hi=MAX_WORKERS, optional=True)
    sc = load_scenario(args.scenario)
    over = overrides(args, WORST_CASE_FLAGS)
    if over:
        sc = with_overrides(sc, over, base_source=args.scenario and str(args.scenario))
    if sc.eve.family:
        raise InputError("the scenario flies a generated plan already (eve.family); the "
                         "search draws its own", source=args.scenario, key="eve.family")
    env = maneuvers.envelope(sc)
    settings = S.search_settings(args.family, args.objective, sc)
    client = None
    if args.dask is not None:
        with quiet_dask():
            client = connect_dask(args.dask)
    try:
        root = S.open_search(args.out, settings)
        with staging.out_lock(root, args.out, "--out"):
            found = S.search(root, sc, env, family=args.family, objective=args.objective,
                             budget=budget, workers=args.workers, client=client,
                             on_candidate=None if args.no_progress else _progress(args))
            best, check = found["best"], found["check"]
            from .worst_case_page import write_page
            write_page(root, found["table"], best, check,
                       settings=json.loads((root / S.SETTINGS).read_text()), env=env,
                       timing={"new_runs": found["new_runs"], "wall_s": found["wall_s"]},
                       command=search_command(args, sc, budget))
            staging.write_marker(root, {**staging.read_marker(root), "best": best["plan"]})
            return {**best, "check": check, "new_runs": found["new_runs"],
                    "wall_s": found["wall_s"]}
    finally:
        if client is not None:
            close_dask(client)


def worst_case_command(args) -> int:
    """``isjc-cosim worst-case ...``: print the best plan, its score and the runs/hour."""
    best = run_search(args)
    rate = best["new_runs"] / best["wall_s"] * 3600.0 if best["new_runs"] else float("nan")
    slots = f" --slots {int(best['slots'])}" if best.get("slots") else ""
    print(f"worst {args.family} plan: {args.out}/best.waypoints (G {best['intensity_g']:.3f}, "
          f"{args.objective} {best['score']:.4f}); {best['new_runs']} new runs in "
          f"{best['wall_s']:.0f} s ({rate:.0f} runs/hour); flown: "
          f"{best['check']['rows_in_run']} rows reached, bank <= "
          f"{best['check']['max_bank_deg']:.1f} deg")
    seed = int(json.loads((Path(args.out) / S.SETTINGS).read_text())["seed"])
    scen = (f" {args.scenario}" if args.scenario else
            f" {args.out}/scenario.toml" if (Path(args.out) / "scenario.toml").exists() else "")
    print(f"reproduce: isjc-cosim run{scen} --flightplan {args.out}/best.waypoints --seed {seed}"
          f"{slots}")
    return 0
