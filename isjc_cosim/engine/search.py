"""The worst-case search: the maneuver of a family that maximises one run's objective.

The search space is the family's intensity G (up to :data:`ENVELOPE_SHARE` of the
aircraft's envelope, :func:`isjc_cosim.flight.maneuvers.envelope`) and its shape
parameters (:data:`isjc_cosim.flight.maneuvers.SHAPES`), all scaled to [0, 1]; the
geometry (centreline, altitude, centre) is the generated plans'.  CMA-ES (``cma``)
proposes a generation at a time; each candidate is written as a plan and run as a
co-simulation on the sweep's executors (a process pool or Dask), its flight cached.
The objectives (:data:`OBJECTIVES`, :func:`score`) and the folder are described in
:mod:`isjc_cosim.app.worst_case`, the command that runs it.  CMA-ES runs on its own
random state seeded by the scenario's seed, so a search is deterministic for a seed and
a resumed one replays the generations it holds.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from pathlib import Path

import numpy as np
import pandas as pd

from .. import results
from ..errors import InputError
from ..flight import maneuvers
from ..flight.mission import plan_text
from ..scenario import Scenario
from ..study import RunSpec
from . import staging
from .executors import execute

#: what a search may maximise (:func:`score`)
OBJECTIVES = ("outage", "leakage", "exits")
#: the intensity's range: up to this share of the envelope (the guided sizing reaches
#: the bank limit's plateau only within 2 % of it)
ENVELOPE_SHARE = 0.98
#: CMA-ES start: the middle of the box, step 0.3 of its width
SIGMA0 = 0.3
MAX_BUDGET = 10_000
SETTINGS = "search.json"


# --------------------------------------------------------------------------- space

def dimensions(family: str) -> list[str]:
    """The search coordinates: ``intensity_g`` then the family's shape parameters."""
    return ["intensity_g", *maneuvers.SHAPES[family]]


def decode(family: str, x, env: maneuvers.Envelope) -> tuple[float, dict]:
    """(G, shape) of a point of [0, 1]^n."""
    x = np.clip(np.asarray(x, dtype=float), 0.0, 1.0)
    g = float(x[0]) * ENVELOPE_SHARE * env.limit_g(family)
    shape = {}
    for xi, (k, (lo, hi)) in zip(x[1:], maneuvers.SHAPES[family].items()):
        shape[k] = float(lo + xi * (hi - lo))
    return round(g, 6), {k: round(v, 6) for k, v in shape.items()}


def score(objective: str, summary: dict, slots: pd.DataFrame) -> float:
    """The objective of one run (module docstring), to be maximised."""
    if objective == "outage":
        v = summary.get("secrecy_outage_rate")
        return float(v) if v is not None and np.isfinite(v) else 0.0
    if objective == "exits":
        v = summary.get("ball_coverage")
        return 1.0 - float(v) if v is not None and np.isfinite(v) else 0.0
    leak = pd.to_numeric(slots["max_true_leakage"], errors="coerce").to_numpy(float)
    return float(np.mean(np.where(np.isfinite(leak), leak, 0.0))) if leak.size else 0.0


# --------------------------------------------------------------------------- folder

def search_settings(family: str, objective: str, sc: Scenario) -> dict:
    """What a search folder's ``search.json`` records; a rerun must match it."""
    return {"family": family, "objective": objective,
            "tracker": sc.tracker.model, "slots": sc.system.n_slots, "seed": sc.seed,
            "scenario": sc.to_dict(), "sigma0": SIGMA0, "envelope_share": ENVELOPE_SHARE,
            "dimensions": dimensions(family), "shapes": maneuvers.SHAPES[family],
            "popsize": popsize(len(dimensions(family)))}


def open_search(out: str, settings: dict) -> Path:
    """Create the search folder, or accept one holding a search with these settings."""
    final = staging.check_target(out)
    if final.exists():
        if not final.is_dir():
            raise InputError("exists and is not a folder; choose another --out",
                             source=str(out), key="--out")
        if any(final.iterdir()):
            mark = staging.read_marker(final)
            if mark is None or mark["kind"] != "search":
                raise InputError("exists and is not a worst-case search folder; it is never "
                                 "replaced -- choose a new or empty folder", source=str(out),
                                 key="--out")
            try:
                old = json.loads((final / SETTINGS).read_text(encoding="utf-8"))
            except (OSError, ValueError):
                old = None
            if old != json.loads(json.dumps(settings)):
                diff = sorted(k for k in settings if not isinstance(old, dict)
                              or json.dumps(old.get(k), sort_keys=True)
                              != json.dumps(settings[k], sort_keys=True))
                raise InputError(f"holds a search with other settings ({', '.join(diff)}); "
                                 "rerun with its settings to continue it, or choose another "
                                 "--out", source=str(out), key="--out")
            return final
    final.mkdir(parents=True, exist_ok=True)
    staging.write_marker(final, staging.manifest("search", "worst-case"))
    results.write_json(final / SETTINGS, settings)
    if settings["tracker"] != "cv":      # run has no --tracker: a scenario file says it
        with results._atomic_path(final / "scenario.toml") as tmp:
            Path(tmp).write_text(f'[tracker]\nmodel = "{settings["tracker"]}"\n')
    return final


def _read_candidates(root: Path) -> pd.DataFrame:
    p = root / "candidates.parquet"
    return pd.read_parquet(p) if p.exists() else pd.DataFrame()


# --------------------------------------------------------------------------- search

class _Optimiser:
    """CMA-ES on [0, 1]^n with a random state of its own (deterministic for a seed, and
    independent of whatever else this process draws)."""

    def __init__(self, n: int, seed: int, popsize: int):
        import cma
        saved = np.random.get_state()
        np.random.seed(seed % (2**32 - 1))
        self.es = cma.CMAEvolutionStrategy(
            [0.5] * n, SIGMA0, {"bounds": [0.0, 1.0], "seed": seed % (2**32 - 1) + 1,
                                "popsize": popsize, "verbose": -9, "verb_log": 0,
                                "verb_disp": 0})
        self.state = np.random.get_state()
        np.random.set_state(saved)

    def ask(self) -> list:
        saved = np.random.get_state()
        np.random.set_state(self.state)
        try:
            xs = self.es.ask()
        finally:
            self.state = np.random.get_state()
            np.random.set_state(saved)
        return [np.asarray(x, dtype=float) for x in xs]

    def tell(self, xs, scores) -> None:
        saved = np.random.get_state()
        np.random.set_state(self.state)
        try:
            self.es.tell(xs, [-s for s in scores])
        finally:
            self.state = np.random.get_state()
            np.random.set_state(saved)


def popsize(n: int) -> int:
    """CMA-ES's default population, 4 + 3 ln n (at least 2); a budget that ends inside a
    generation evaluates its first candidates, so a larger budget continues it."""
    return max(2, 4 + int(3 * math.log(n)))


def _plan_file(root: Path, gen: int, i: int, text: str) -> Path:
    path = root / "plans" / f"g{gen:03d}-{i:02d}.waypoints"
    if not (path.exists() and path.read_text() == text):
        path.parent.mkdir(exist_ok=True)
        with results._atomic_path(path) as tmp:
            Path(tmp).write_text(text)
    return path


def search(root: Path, sc: Scenario, env, *, family: str, objective: str, budget: int,
           workers: int | None = None, client=None, on_candidate=None) -> dict:
    """Run (or continue) the search in the folder ``root`` (:func:`open_search`) for up
    to ``budget`` runs on the executors (``workers`` local processes, or the Dask
    ``client``), writing ``candidates.parquet`` after each run and ``best.waypoints`` /
    ``best.json``; ``on_candidate(gen, index, G, shape, score)`` is told each new run.
    Returns the candidates' ``table``, the ``best`` row, its ``check`` in flight,
    ``new_runs`` and the search's ``wall_s``."""
    from . import flights
    dims = dimensions(family)
    done = _read_candidates(root)
    rows = done.to_dict("records") if len(done) else []
    have = {(int(r["generation"]), int(r["index"])): r for r in rows}
    opt = _Optimiser(len(dims), sc.seed, popsize(len(dims)))
    n_pop = opt.es.popsize
    frame = sc.geometry.frame()
    wall0, new_runs = time.perf_counter(), 0
    gen = 0
    while gen * n_pop < budget:
        xs = opt.ask()
        take = min(n_pop, budget - gen * n_pop)
        todo, cands = [], []
        for i, x in enumerate(xs[:take]):
            g, shape = decode(family, x, env)
            key = (gen, i)
            if key in have:
                old = np.array([have[key][f"x_{d}"] for d in dims])
                if not np.allclose(old, x, atol=1e-9):
                    raise InputError(f"candidates.parquet does not replay (generation {gen}, "
                                     f"candidate {i}): it was written by another search",
                                     source=str(root / "candidates.parquet"))
                cands.append(have[key])
                continue
            try:
                d = maneuvers.design(sc, family, g, shape)
            except InputError as exc:      # a shape the guidance cannot size: scored 0
                row = _row(gen, i, x, dims, g, shape, None, {}, 0.0, str(exc.message))
                rows.append(row)
                have[key] = row
                cands.append(row)
                continue
            path = _plan_file(root, gen, i, plan_text(d.rows, frame))
            spec = RunSpec(run_id=hashlib.sha256(path.read_bytes()).hexdigest()[:16],
                           params={"gen": gen, "index": i}, replicate=0, seed=sc.seed,
                           scenario=sc.replace(**{"eve.flightplan": str(path.resolve())}).to_dict(),
                           cache_dir=str(root / "flights"))
            todo.append((spec, x, g, shape, path, d))

        def on_result(spec, slots, summary, _todo={t[0].run_id: t for t in todo}):
            nonlocal new_runs
            _, x, g, shape, path, d = _todo[spec.run_id]
            i = spec.params["index"]
            row = _row(gen, i, x, dims, g, shape, path.relative_to(root).as_posix(), summary,
                       score(objective, summary, slots), "", d)
            rows.append(row)
            have[(gen, i)] = row
            new_runs += 1
            results.write_parquet(root / "candidates.parquet", pd.DataFrame(rows))
            if on_candidate is not None:
                on_candidate(gen, i, g, shape, row["score"])

        if todo:
            (root / "flights").mkdir(exist_ok=True)
            execute([t[0] for t in todo], flights.run_spec, workers=workers,
                    on_result=on_result, dask_client=client)
        results.write_parquet(root / "candidates.parquet", pd.DataFrame(rows))
        if take == n_pop:
            gen_rows = sorted((have[(gen, i)] for i in range(n_pop)), key=lambda r: r["index"])
            opt.tell(xs, [float(r["score"]) for r in gen_rows])
        gen += 1
    wall = time.perf_counter() - wall0
    table = pd.DataFrame(rows).sort_values(["generation", "index"]).reset_index(drop=True)
    results.write_parquet(root / "candidates.parquet", table)
    best = table.loc[table["score"].idxmax()].to_dict()
    check = _check_best(root, sc, best)
    return {"table": table, "best": best, "check": check, "new_runs": new_runs, "wall_s": wall}


def _row(gen, i, x, dims, g, shape, plan, summary, value, error, d=None) -> dict:
    row = {"generation": gen, "index": i, "plan": plan, "intensity_g": g}
    row.update({f"x_{k}": float(v) for k, v in zip(dims, x)})
    row.update({k: shape.get(k, float("nan")) for k in dims[1:]})
    for k in results.SUMMARY_KEYS:
        v = summary.get(k)
        row[k] = v if isinstance(v, (int, float, str)) or v is None else str(v)
    row["mean_range_m"] = d.mean_range_m if d is not None else float("nan")
    row["score"] = float(value)
    row["error"] = error
    return row


def _check_best(root: Path, sc: Scenario, best: dict) -> dict:
    """Fly the best plan again: its rows reached (in the run's time), bank and load factor
    inside the envelope; writes ``best.waypoints`` and ``best.json``."""
    from ..flight.fly import Flight
    if not best.get("plan"):
        raise InputError("no candidate could be sized within the envelope; widen the budget",
                         key="--budget")
    src = root / best["plan"]
    text = src.read_text()
    with results._atomic_path(root / "best.waypoints") as tmp:
        Path(tmp).write_text(text)
    sc_best = sc.replace(**{"eve.flightplan": str(src.resolve())})
    fl = Flight(src, scenario=sc_best, duration_s=sc.system.n_slots * sc.system.slot_s)
    st = list(fl.states())
    passes = fl.executor.waypoint_passes()
    env = maneuvers.envelope(sc)
    bank = max(abs(s.roll_rad) for s in st)
    check = {"rows_in_run": len(fl.sequence) - len(fl.not_reached), "rows": len(fl.sequence),
             "worst_miss_m": max((p.miss_m for p in passes.values()), default=float("nan")),
             "max_bank_deg": math.degrees(bank),
             "max_load_factor": 1.0 / math.cos(bank),
             "envelope_bank_deg": env.bank_deg, "min_airspeed_mps": min(s.airspeed_mps for s in st),
             # V / (V_min sqrt(n)) at the slowest airspeed and the steepest bank together
             "min_stall_margin": _stall_margin(sc, st),
             "reached_all_in_run": all(i in passes for i in
                                       [it.index for it in fl.sequence[:len(fl.sequence) - len(fl.not_reached)]])}
    results.write_json(root / "best.json", {**{k: best[k] for k in ("plan", "score", "intensity_g")},
                                            "check": check})
    return check


def _stall_margin(sc: Scenario, states) -> float:
    from ..flight.aircraft import resolve_aircraft
    vmin = resolve_aircraft(sc.eve.aircraft).v_min_level_mps
    if vmin <= 0:
        return float("nan")
    return min(s.airspeed_mps * math.sqrt(max(math.cos(s.roll_rad), 1e-6)) / vmin for s in states)
