"""How far a seeded run moves when only the machine's arithmetic changes.

A seeded run is bit-exact on one machine.  Another machine may pick another BLAS kernel
(OpenBLAS selects one per CPU: Haswell, Sandybridge, Nehalem, ...), another thread count,
or another build of a solver; each rounds a floating sum in its own order.  This benchmark
reruns the same seeded ``isjc-cosim run`` in fresh processes under such changes, each a
stand-in for another machine, and prints, per output, the largest deviation from the run
under this machine's defaults (the reference, in the same invocation):

- the tracker's and the sensing's floats, and the allocation's, as the largest change
  relative to the column's RMS over the run, before the first slot whose schedule differs
  and over the whole run;
- the decisions: slots whose schedule or status differs, and the first such slot;
- the run's summary figures (served users, outage, largest leakage, ball exits).

    python3 benchmarks/reproducibility.py [--slots N] [--plan NAME ...] [--seed S ...]
        [--scheme isjc|separate ...] [--config NAME ...]

Repeating ``--plan``, ``--seed`` or ``--scheme`` runs every combination and ends with the
totals: runs and slots whose decisions moved, and the largest change of each summary
figure.

Each configuration is an environment a fresh process starts with (the BLAS kernel is chosen
when numpy loads, so it cannot change inside one process).  ``docs/calibration.md``
("Reproducibility across machines") quotes what it printed and the tolerance policy built
on it.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

#: the environments a run is repeated under: each changes one thing another machine could
CONFIGS = {
    "default": {},
    "blas-sandybridge": {"OPENBLAS_CORETYPE": "Sandybridge"},
    "blas-nehalem": {"OPENBLAS_CORETYPE": "Nehalem"},
    "blas-1-thread": {"OPENBLAS_NUM_THREADS": "1"},
    "blas-2-threads": {"OPENBLAS_NUM_THREADS": "2"},
    # numpy's own SIMD loops (exp, sin, sums) as a CPU without AVX2/FMA3 dispatch runs them
    "numpy-x86-v2": {"NPY_DISABLE_CPU_FEATURES": "X86_V3"},
}
#: float columns of the tracker and the sensing (fed back through the echo of the beams)
TRACK = ["est_x", "est_y", "est_z", "est_vx", "est_vy", "est_vz", "pred_mse", "post_mse",
         "nees", "sensing_snr_db", "sigma_h2"]
#: float columns of the allocation and its scoring
ALLOC = ["p_info_w", "p_an_w", "max_true_leakage", "min_true_rate", "s_min", "an_c4_w",
         "an_jam_w"]
#: the run's summary figures a results page aggregates
SUMMARY = ["avg_scheduled", "avg_secure_true", "secrecy_outage_rate", "pos_rmse_m", "anees"]
#: computed from the slots table
EXTRA = ["max_true_leakage", "ball_exit_rate"]


def run_once(env_extra: dict, args, out: Path) -> tuple[pd.DataFrame, dict, float]:
    env = {k: v for k, v in os.environ.items()
           if k not in ("OPENBLAS_CORETYPE", "OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")}
    env.update(env_extra)
    cmd = [sys.executable, "-m", "isjc_cosim.cli", "run", "--slots", str(args.slots),
           "--seed", str(args.seed), "--no-progress", "--out", str(out)]
    if args.plan:
        cmd += ["--flightplan", args.plan]
    if args.scheme:
        cmd += ["--scheme", args.scheme]
    t0 = time.perf_counter()
    subprocess.run(cmd, env=env, check=True, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    summary = json.loads((out / "summary.json").read_text())
    slots = pd.read_parquet(out / "slots.parquet")
    summary["max_true_leakage"] = float(slots["max_true_leakage"].max())
    summary["ball_exit_rate"] = float((slots["inside_bound"] == False).mean())  # noqa: E712
    return slots, summary, wall


def max_rel(a: pd.Series, b: pd.Series) -> float:
    """Largest |a - b| relative to the column's own size (its RMS over the run), so that a
    value passing through zero (a velocity, a leakage) does not read as a large change."""
    x, y = a.to_numpy(float), b.to_numpy(float)
    ok = np.isfinite(x) & np.isfinite(y)
    if not ok.any():
        return 0.0
    scale = max(float(np.sqrt(np.mean(y[ok] ** 2))), 1e-300)
    return float(np.max(np.abs(x[ok] - y[ok])) / scale)


def compare(ref: pd.DataFrame, got: pd.DataFrame) -> dict:
    flips = (ref["scheduled"] != got["scheduled"]) | (ref["status"] != got["status"])
    first = int(ref["slot"][flips].min()) if flips.any() else None
    before = ref["slot"] < first if first is not None else pd.Series(True, index=ref.index)
    out = {"flipped_slots": int(flips.sum()), "first_flip": first}
    out["track_rel_before_flip"] = max(max_rel(got[c][before], ref[c][before]) for c in TRACK)
    out["alloc_rel_before_flip"] = max(max_rel(got[c][before], ref[c][before]) for c in ALLOC)
    out["track_rel_all"] = max(max_rel(got[c], ref[c]) for c in TRACK)
    out["alloc_rel_all"] = max(max_rel(got[c], ref[c]) for c in ALLOC)
    out["bitwise"] = bool(all(
        np.array_equal(got[c].to_numpy(float), ref[c].to_numpy(float), equal_nan=True)
        for c in TRACK + ALLOC))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--slots", type=int, default=40)
    ap.add_argument("--plan", action="append", default=None,
                    help="library plan or file, repeatable (default: the scenario's)")
    ap.add_argument("--seed", type=int, action="append", default=None,
                    help="run seed, repeatable (default 0)")
    ap.add_argument("--scheme", choices=("isjc", "separate"), action="append", default=None)
    ap.add_argument("--config", action="append", choices=sorted(CONFIGS),
                    help="configurations to compare with the default (default: all)")
    args = ap.parse_args(argv)
    names = args.config or [n for n in CONFIGS if n != "default"]
    cases = [(p, s, m) for p in (args.plan or [None]) for s in (args.seed or [0])
             for m in (args.scheme or [None])]
    totals = {n: {"runs": 0, "runs_flipped": 0, "slots": 0, "flipped": 0,
                  "summary": {}} for n in names}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for i, (plan, seed, scheme) in enumerate(cases):
            one = argparse.Namespace(slots=args.slots, plan=plan, seed=seed, scheme=scheme)
            ref, ref_sum, wall = run_once(CONFIGS["default"], one, tmp / f"{i}-default")
            print(f"plan {plan or 'scenario default'}, scheme {scheme or 'default'}, "
                  f"{args.slots} slots, seed {seed}; reference: this machine's defaults "
                  f"({wall:.1f} s a run)")
            if i == 0:
                again, _, _ = run_once(CONFIGS["default"], one, tmp / f"{i}-again")
                same = compare(ref, again)
                print(f"  default again       bitwise={same['bitwise']} flipped_slots="
                      f"{same['flipped_slots']}")
            for name in names:
                got, summ, _ = run_once(CONFIGS[name], one, tmp / f"{i}-{name}")
                c = compare(ref, got)
                t = totals[name]
                t["runs"] += 1
                t["runs_flipped"] += c["flipped_slots"] > 0
                t["slots"] += len(ref)
                t["flipped"] += c["flipped_slots"]
                deltas = {k: summ[k] - ref_sum[k] for k in SUMMARY + EXTRA
                          if isinstance(ref_sum.get(k), (int, float))}
                for k, d in deltas.items():
                    if np.isfinite(d):
                        t["summary"][k] = max(t["summary"].get(k, 0.0), abs(d))
                figs = " ".join(f"{k}={d:+.4g}" for k, d in deltas.items())
                print(f"  {name:19s} bitwise={c['bitwise']} flipped_slots={c['flipped_slots']} "
                      f"first_flip={c['first_flip']} "
                      f"track_rel_before_flip={c['track_rel_before_flip']:.2g} "
                      f"alloc_rel_before_flip={c['alloc_rel_before_flip']:.2g} "
                      f"track_rel_all={c['track_rel_all']:.2g} "
                      f"alloc_rel_all={c['alloc_rel_all']:.2g}")
                print(f"  {'':19s} summary minus reference: {figs}")
    if len(cases) > 1:
        print(f"over {len(cases)} runs of {args.slots} slots:")
        for name, t in totals.items():
            worst = " ".join(f"{k}={v:.3g}" for k, v in t["summary"].items())
            print(f"  {name:19s} runs_with_a_flip={t['runs_flipped']}/{t['runs']} "
                  f"flipped_slots={t['flipped']}/{t['slots']} largest |summary change|: {worst}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
