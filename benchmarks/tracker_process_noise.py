"""Is the default tracker's conservatism on the straight flight the process noise?

    python3 benchmarks/tracker_process_noise.py [--seeds 20]

Fixed-beam stand-in (MRT beam of p_max on the prediction), 90 slots along the straight
plan's recorded geometry, default tracker.  ANEES (mean NEES / 6) per segment of slots
6-20, 21-35, 36-55, 56-75, 76-90 for

* a synthetic CV truth from the flight's first state carrying the filter's own Q_alpha
  (``cv_trajectory`` with q = ``tracker.accel_psd``), and the same line without noise;
* the recorded JSBSim flight at the default q and at smaller q.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np


from isjc_cosim.synthetic.trajectories import cv_trajectory  # noqa: E402
from isjc_cosim.isjc.tracking.calibration import track_fixed_beam  # noqa: E402
from isjc_cosim.scenario import Scenario  # noqa: E402
from tracker_suspects import recorded_straight, seeds_arg  # noqa: E402

SEGMENTS = ((5, 20), (20, 35), (35, 55), (55, 75), (75, 90))


def _segments(sc, make_truths, seeds):
    p = sc.system.p_max_w
    nees = []
    for s in seeds:
        rng = np.random.default_rng(s)
        nees.append(track_fixed_beam(sc, make_truths(rng), rng, p_an_w=p)["nees"])
    n = np.mean(nees, axis=0)
    return [n[a:b].mean() / 6 for a, b in SEGMENTS]


def main(argv=None):
    n_seeds = seeds_arg(argv)
    sc = Scenario()
    rec = recorded_straight(sc, 90)
    x0 = rec[0].state
    q = sc.tracker.accel_psd
    seeds = range(n_seeds)
    print(f"ANEES per segment {[f'{x + 1}-{y}' for x, y in SEGMENTS]}, {n_seeds} seeds")
    rows = [(f"synthetic CV, truth noise q = {q:g}", sc,
             lambda rng: cv_trajectory(x0, 90, 1.0, q, rng)),
            ("synthetic CV, no truth noise", sc, lambda rng: cv_trajectory(x0, 90, 1.0, 1e-9, rng))]
    for qq in (q, 0.5, 0.05):
        rows.append((f"recorded flight, filter q = {qq:g}",
                     sc.replace(**{"tracker.accel_psd": qq}), lambda rng: rec))
    for name, s, mk in rows:
        print(f"  {name:36s} " + " ".join(f"{v:5.2f}" for v in _segments(s, mk, seeds)),
              flush=True)


if __name__ == "__main__":
    main()
