"""Tracker consistency on a synthetic CV truth that carries the filter's own process noise.

    python3 benchmarks/tracker_synthetic.py [--runs 40] [--slots 40] [--cov-beta B]
        [--set tracker.filter=sukf] [--set tracker.accel_psd=1e-5] ...

The flight's part taken out: the truth is eq. (10) itself (``cv_trajectory`` with the
scenario's q), an eastbound pass that starts 930 m out nearly on the line of sight and
closes to 250 m (the straight plan's geometry), tracked with the fixed-beam stand-in
(:func:`isjc_cosim.isjc.tracking.calibration.track_fixed_beam`, MRT AN beam of 1 W on the
prediction).  Whatever inconsistency remains is the filter's.  Prints the ANEES (mean
NEES / 6 over the runs) over slots 6.. and per 5-slot block, with the 95 % band of the
per-block mean, and the mean position bias along the true line of sight over the runs
in standard deviations (the far range's curved shell puts the mean inside it).
"""

from __future__ import annotations

import argparse

import numpy as np

from isjc_cosim.isjc.tracking import filters as tracker_module
from isjc_cosim.isjc.tracking.calibration import track_fixed_beam
from isjc_cosim.evaluation.consistency import chi2_band
from isjc_cosim.scenario import Scenario
from isjc_cosim.synthetic.trajectories import cv_trajectory
from tracker_consistency import _value

START = [-900.0, -250.0, 110.0, 23.0, 0.0, 0.0]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=40)
    ap.add_argument("--slots", type=int, default=40)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--cov-beta", type=float, default=None,
                    help="covariance-weight beta of the sigma-point filter")
    a = ap.parse_args(argv)
    over = dict((k, _value(v)) for k, v in (s.split("=", 1) for s in a.set))
    sc = Scenario().replace(**over)
    if a.cov_beta is not None:           # the tracker reads COV_BETA when it is built
        tracker_module.COV_BETA[sc.tracker.filter] = a.cov_beta
    q_b = np.asarray(sc.geometry.iuav_enu, float)
    nees, radial = [], []
    for run in range(a.runs):
        rng = np.random.default_rng(1000 + run)
        truths = cv_trajectory(START, a.slots, sc.system.slot_s, sc.tracker.accel_psd, rng)
        out = track_fixed_beam(sc, truths, rng, p_an_w=1.0, keep_cov=True)
        nees.append(out["nees"])
        u = out["x_true"][:, :3] - q_b
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        err = np.einsum("ij,ij->i", out["x"][:, :3] - out["x_true"][:, :3], u)
        var = np.einsum("ij,ijk,ik->i", u, out["P"][:, :3, :3], u)
        radial.append((err, var))
    nees = np.mean(nees, axis=0)[5:]
    bias = (np.mean([e for e, _ in radial], axis=0) / np.sqrt(np.mean([v for _, v in radial],
                                                                       axis=0)))[5:]
    n_blk = len(nees) // 5
    lo, hi = chi2_band(6, a.runs * 5)
    beta = "" if a.cov_beta is None else f", cov_beta {a.cov_beta:g}"
    print(f"synthetic CV truth (q = {sc.tracker.accel_psd:g}), {a.runs} runs, overrides "
          f"{over or 'none'}{beta}")
    print(f"ANEES slots 6-{a.slots}: {nees.mean() / 6:.3f}")
    print(f"per 5-slot block (band [{lo / 6:.2f}, {hi / 6:.2f}]): "
          + " ".join(f"{v:.2f}" for v in nees[:5 * n_blk].reshape(n_blk, 5).mean(1) / 6))
    print("radial position bias / std per block: "
          + " ".join(f"{v:+.2f}" for v in bias[:5 * n_blk].reshape(n_blk, 5).mean(1)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
