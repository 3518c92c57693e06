"""Tracker consistency in the real slot loop: NEES over seeds on a library plan.

    python3 benchmarks/tracker_consistency.py --plan straight --seeds 50 \
        [--set tracker.filter=ekf] [--slots 92] [--out nees.parquet] [--cov-beta B]

Each seed is the default scenario with ``seed`` = that seed (the flight flown by JSBSim
and cached under --cache, as ``isjc-cosim run --flightplan PLAN --seed S`` flies it),
run through :func:`isjc_cosim.cosim.simulate` with the allocator.  ``--cov-beta`` gives a
single-model sigma-point tracker other covariance weights (``build_filter(cov_beta=)``, the
centre's weight + B; not a scenario key), for A/B of the weights apart from the filter's
coordinates.  Prints

* the share of slots after a 5-slot burn-in whose NEES averaged over the seeds lies in
  the two-sided 95 % band of chi2(6 n)/n (n seeds);
* ANEES (mean NEES / 6) over all those slots, and the band of that mean;
* ANEES per range band (the range from the I-UAV to the true E-UAV).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd


from isjc_cosim import cosim  # noqa: E402
from isjc_cosim.engine import flights, sources  # noqa: E402
from isjc_cosim.evaluation.consistency import chi2_band  # noqa: E402
from isjc_cosim.isjc.tracking.filters import build_filter  # noqa: E402
from isjc_cosim.scenario import Scenario  # noqa: E402

BANDS = ((900, 1100), (700, 900), (500, 700), (300, 500), (0, 300))


def _value(text: str):
    for conv in (int, float):
        try:
            return conv(text)
        except ValueError:
            pass
    return {"true": True, "false": False}.get(text, text)


def run(plan: str, seeds, n_slots: int | None, overrides: dict, cache: str,
        cov_beta: float | None = None) -> pd.DataFrame:
    frames = []
    for s in seeds:
        sc = Scenario().replace(**{"eve.flightplan": plan, "seed": int(s), **overrides})
        n = n_slots or sc.system.n_slots
        track = sources.read_source(flights.cached_flight(sc, cache, duration_s=flights.flight_duration(sc, n)), sc)
        kw = {}
        if cov_beta is not None:      # the slot loop's own tracker, its weights changed
            kw["tracker"] = build_filter(sc, rng=cosim._rng(sc.seed, cosim._STREAM_TRACKER),
                                         cov_beta=cov_beta)
        slots, _ = cosim.simulate(sc, track, n_slots=n, flightplan=plan, **kw)
        frames.append(slots)
        print(f"seed {s}: ANEES {slots['nees'].mean() / 6:.2f}", file=sys.stderr, flush=True)
    return pd.concat(frames, ignore_index=True)


def report(df: pd.DataFrame, q_b, burn_in: int = 5) -> dict:
    n_seeds = df["seed"].nunique()
    mean = df.groupby("slot")["nees"].mean()
    mean = mean[mean.index > burn_in]
    lo, hi = chi2_band(6, n_seeds)
    share = float(np.mean((mean > lo) & (mean < hi)))
    n_all = int(len(mean)) * n_seeds
    alo, ahi = chi2_band(6, n_all)
    r = np.linalg.norm(df[["true_x", "true_y", "true_z"]].to_numpy() - q_b, axis=1)
    df = df.assign(range_m=r)
    after = df[df["slot"] > burn_in]
    print(f"seeds {n_seeds}, slots {int(mean.index.min())}-{int(mean.index.max())}: "
          f"per-slot mean NEES inside [{lo:.2f}, {hi:.2f}] at {share * 100:.1f} % of slots")
    print(f"ANEES over those slots {after['nees'].mean() / 6:.3f} "
          f"(band [{alo / 6:.3f}, {ahi / 6:.3f}]); mean NIS {after['nis'].mean():.2f} (4 dof)")
    print("range band [m]   slots   ANEES")
    rows = []
    for a, b in BANDS:
        m = (after["range_m"] >= a) & (after["range_m"] < b)
        if m.any():
            v = after.loc[m, "nees"].mean() / 6
            rows.append((a, b, int(m.sum()), v))
            print(f"{a:5d}-{b:<5d}     {int(m.sum()):5d}   {v:6.2f}")
    if "inside_bound" in df:
        ib = df["inside_bound"].dropna().astype(bool)
        print(f"true channel inside the sigma_h^2 ball: {ib.mean() * 100:.1f} % of slots")
    return {"share": share, "anees": after["nees"].mean() / 6, "bands": rows}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--plan", default="straight")
    ap.add_argument("--seeds", type=int, default=50)
    ap.add_argument("--slots", type=int, default=None)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--cache", default="/tmp/isjc-flight-cache")
    ap.add_argument("--out", default=None, help="write the per-seed slots here (parquet)")
    ap.add_argument("--read", default=None, help="report on a parquet written by --out")
    ap.add_argument("--cov-beta", type=float, default=None,
                    help="covariance-weight beta of a single-model sigma-point tracker")
    a = ap.parse_args(argv)
    over = dict((k, _value(v)) for k, v in (s.split("=", 1) for s in a.set))
    t = time.perf_counter()
    if a.read:
        df = pd.read_parquet(a.read)
    else:
        df = run(a.plan, range(a.seeds), a.slots, over, a.cache, a.cov_beta)
        if a.out:
            df.to_parquet(a.out)
    beta = "" if a.cov_beta is None else f", cov_beta {a.cov_beta:g}"
    print(f"plan {a.plan}, overrides {over or 'none (defaults)'}{beta}")
    report(df, np.asarray(Scenario().geometry.iuav_enu, float))
    print(f"({time.perf_counter() - t:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
