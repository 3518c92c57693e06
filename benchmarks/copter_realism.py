"""The quad against a real ArduCopter: speed, acceleration, jerk and hover spread.

Reads each track with the project's own reader (``read_truth``, the flying window from
takeoff to landing) and computes, on a common 2 Hz grid of the track's own samples
(interpolated, so a 4 Hz ground-station log and our 10 Hz recordings are differenced
alike):

* horizontal speed |v_h| and vertical speed v_z (the velocities the logs report);
* horizontal and vertical acceleration |a_h|, |a_z| (first differences of velocity);
* horizontal jerk |j_h| (second differences);
* hover spread: the horizontal position std in every window of >= 10 s where the
  horizontal speed stays below 0.5 m/s (the vehicle holds a point).

Each statistic as its median / 90th / 99th percentile.  The real log by default is
dronekit-python's ``examples/flight_replay/flight.tlog`` (Apache-2.0; a 3DR ArduCopter
quadrotor flown at Canberra: MAV_TYPE_QUADROTOR, ARDUPILOTMEGA, SiK radio status, 706 s
of GLOBAL_POSITION_INT at 4 Hz, modes STABILIZE / LOITER / RTL / AUTO); pass its path.

    python3 benchmarks/copter_realism.py REAL.tlog [OURS ...]

OURS default to the recordings of the multirotor plans (``isjc_cosim/data/recorded``).
"""

from __future__ import annotations

import argparse
import warnings

import numpy as np

from isjc_cosim.flight.aircraft import LIBRARY_AIRCRAFT
from isjc_cosim.mavlink import read_truth
from isjc_cosim.resources import resolve_recorded

DT = 0.5
HOVER_V_MPS, HOVER_MIN_S = 0.5, 10.0


def statistics(tracks) -> dict:
    """Pooled distributions over ``tracks`` (objects with .t, .pos, .vel)."""
    vh, vz, ah, az, jh, spread = [], [], [], [], [], []
    for tr in tracks:
        t = np.arange(tr.t[0], tr.t[-1], DT)
        P = np.column_stack([np.interp(t, tr.t, tr.pos[:, k]) for k in range(3)])
        V = np.column_stack([np.interp(t, tr.t, tr.vel[:, k]) for k in range(3)])
        A = np.diff(V, axis=0) / DT
        J = np.diff(A, axis=0) / DT
        vh.append(np.hypot(V[:, 0], V[:, 1]))
        vz.append(np.abs(V[:, 2]))
        ah.append(np.hypot(A[:, 0], A[:, 1]))
        az.append(np.abs(A[:, 2]))
        jh.append(np.hypot(J[:, 0], J[:, 1]))
        slow = np.hypot(V[:, 0], V[:, 1]) < HOVER_V_MPS
        k = 0
        while k < len(t):               # every maximal slow window of >= HOVER_MIN_S
            if not slow[k]:
                k += 1
                continue
            e = k
            while e < len(t) and slow[e]:
                e += 1
            if (e - k) * DT >= HOVER_MIN_S:
                spread.append(float(np.hypot(P[k:e, 0].std(), P[k:e, 1].std())))
            k = e
    cat = lambda xs: np.concatenate(xs) if xs else np.array([np.nan])  # noqa: E731
    return {"|v_h| m/s": cat(vh), "|v_z| m/s": cat(vz), "|a_h| m/s^2": cat(ah),
            "|a_z| m/s^2": cat(az), "|j_h| m/s^3": cat(jh),
            "hover std m": np.array(spread) if spread else np.array([np.nan])}


def _row(x: np.ndarray) -> str:
    q = np.nanpercentile(x, [50, 90, 99])
    return f"{q[0]:7.2f} {q[1]:7.2f} {q[2]:7.2f}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("real")
    ap.add_argument("ours", nargs="*")
    args = ap.parse_args(argv)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        real = read_truth(args.real, None, origin_from_first_fix=True)
    ours_src = args.ours or [str(resolve_recorded(p)) for p, a in LIBRARY_AIRCRAFT.items() if a == "quad"]
    ours = [read_truth(p, None) for p in ours_src]
    sr, so = statistics([real]), statistics(ours)
    print(f"real: {args.real}: {real.duration:.0f} s flying, {len(real)} fixes; "
          f"ours: {len(ours)} recordings, {sum(o.duration for o in ours):.0f} s")
    print(f"{'statistic':14s} {'real p50':>7s} {'p90':>7s} {'p99':>7s} | {'ours p50':>7s} {'p90':>7s} {'p99':>7s}")
    for k in sr:
        print(f"{k:14s} {_row(sr[k])} | {_row(so[k])}")
    print(f"hover windows (>= {HOVER_MIN_S:g} s below {HOVER_V_MPS:g} m/s): real {len(sr['hover std m'])}, "
          f"ours {len(so['hover std m'])}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
