"""Where the default tracker's conservatism on the straight plan lives: NEES split.

    python3 benchmarks/tracker_nees_split.py [--seeds 10] [--slots 40] [--set KEY=VALUE]

The real slot loop (:func:`isjc_cosim.cosim.simulate`, allocator included) on one JSBSim
flight, the tracker's posterior covariance recorded each slot.  Per range band (slots after
a 5-slot burn-in) prints the position-only and velocity-only ANEES (NEES / 3), and per
position and velocity component in the line-of-sight frame at the truth (radial, horizontal
cross-range, third axis ~ vertical) the mean squared error over the mean variance
(< 1: the filter claims more uncertainty than it has) and the squared mean error over
the mean variance (the deterministic part of the error, shared by every seed; noise alone
leaves 1 / n_seeds of the mean squared error there), and the mean radial position error
(negative: nearer the I-UAV than the truth).  Also the true flight's velocity changes per
slot, the white-acceleration PSD they correspond to, its speed across the line of sight
in the first slots, and the per-slot mean NEES.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np


from isjc_cosim import cosim  # noqa: E402
from isjc_cosim.engine import flights, sources  # noqa: E402
from isjc_cosim.isjc.tracking.factory import build_tracker  # noqa: E402
from isjc_cosim.scenario import Scenario  # noqa: E402
from tracker_consistency import BANDS, _value  # noqa: E402


class _Recording:
    """A tracker that records each posterior (delegates everything else)."""

    def __init__(self, inner):
        self._inner, self.posts = inner, []

    def __getattr__(self, name):
        return getattr(self._inner, name)

    def initialise(self, *a, **k):
        p = self._inner.initialise(*a, **k)
        self.posts.append(p)
        return p

    def update(self, *a, **k):
        p = self._inner.update(*a, **k)
        self.posts.append(p)
        return p


def _flight(sc, n_slots, cache):
    duration = flights.flight_duration(sc, n_slots)
    return sources.read_source(flights.cached_flight(sc, cache, duration_s=duration), sc)


def los_frame(q_b, q):
    """Rows: radial unit vector, horizontal cross-range, their cross product."""
    u = (q - q_b) / np.linalg.norm(q - q_b)
    h = np.array([-u[1], u[0], 0.0])
    h /= np.linalg.norm(h)
    return np.vstack([u, h, np.cross(u, h)])


def collect(plan, seeds, n_slots, over, cache="/tmp/isjc-flight-cache"):
    out = []   # one dict per seed and slot: errors and covariances, also in the LOS frame
    for s in seeds:
        sc = Scenario().replace(**{"eve.flightplan": plan, "seed": int(s), **over})
        track = _flight(sc, n_slots, cache)
        rec = _Recording(build_tracker(sc, rng=cosim._rng(sc.seed, cosim._STREAM_TRACKER)))
        slots, _ = cosim.simulate(sc, track, n_slots=n_slots, flightplan=plan, tracker=rec)
        q_b = np.asarray(sc.geometry.iuav_enu, float)
        for (_, r), post in zip(slots.iterrows(), rec.posts):
            xt = r[["true_x", "true_y", "true_z", "true_vx", "true_vy", "true_vz"]].to_numpy(float)
            e = np.asarray(post.x) - xt
            R = los_frame(q_b, xt[:3])
            out.append(dict(seed=s, slot=int(r["slot"]), rng=float(np.linalg.norm(xt[:3] - q_b)),
                            ep=e[:3], Pp=post.cov[:3, :3], ev=R @ e[3:], epl=R @ e[:3],
                            Ppl=R @ post.cov[:3, :3] @ R.T,
                            Pv=R @ post.cov[3:, 3:] @ R.T, nees=float(r["nees"])))
        print(f"seed {s}: ANEES {slots['nees'].mean() / 6:.2f}", file=sys.stderr, flush=True)
    return out


def flight_acceleration(plan, n_slots, cache="/tmp/isjc-flight-cache"):
    """Per axis: rms velocity change per slot and q_hat = mean(dv^2) / delta, the PSD of a
    white acceleration that would give the flight's velocity changes."""
    sc = Scenario().replace(**{"eve.flightplan": plan})
    track = _flight(sc, n_slots, cache)
    dt = sc.system.slot_s
    X = np.array([track.at(float(t)).state for t in cosim.slot_times(track, dt, n_slots)])
    dv2 = (np.diff(X[:, 3:], axis=0) ** 2).mean(axis=0)
    q_b = np.asarray(sc.geometry.iuav_enu, float)
    u = (X[:, :3] - q_b) / np.linalg.norm(X[:, :3] - q_b, axis=1, keepdims=True)
    cross = np.linalg.norm(X[:, 3:] - np.einsum("ij,ij->i", X[:, 3:], u)[:, None] * u, axis=1)
    print("true flight: speed across the line of sight, slots 1-16 "
          + " ".join(f"{v:.1f}" for v in cross[:16]) + " m/s")
    print("true flight: rms velocity change per slot (E, N, U) "
          + " ".join(f"{v:.2e}" for v in np.sqrt(dv2)) + " m/s; q_hat = mean dv^2 / delta "
          + " ".join(f"{v:.1e}" for v in dv2 / dt) + " m^2/s^3")


def report(rows, burn_in=5):
    slot = np.array([r["slot"] for r in rows])
    nees = np.array([r["nees"] for r in rows])
    print("per-slot NEES averaged over the seeds, slots 1.. (6 = consistent):")
    print(" ".join(f"{nees[slot == k].mean():.1f}" for k in np.unique(slot)))
    rows = [r for r in rows if r["slot"] > burn_in]
    _table(rows, "p")
    _table(rows, "v")


def _table(rows, which):
    e_key, p_key = ("epl", "Ppl") if which == "p" else ("ev", "Pv")
    print(f"{'position' if which == 'p' else 'velocity'} components (LOS frame)")
    print("range band   n   ANEES  pos/3  vel/3 | E[e^2]/E[var] radial cross-h third"
          " | (mean e)^2/E[var] radial cross-h third | rms err radial cross-h third  std")
    for a, b in BANDS + ((0, 10000),):
        sel = [r for r in rows if a <= r["rng"] < b]
        if not sel:
            continue
        npos = np.mean([r["ep"] @ np.linalg.solve(r["Pp"], r["ep"]) for r in sel]) / 3
        nvel = np.mean([r["ev"] @ np.linalg.solve(r["Pv"], r["ev"]) for r in sel]) / 3
        ev = np.array([r[e_key] for r in sel])
        var = np.array([np.diag(r[p_key]) for r in sel])
        slots = np.array([r["slot"] for r in sel])
        # deterministic part: the mean error per slot over seeds
        mean_e = np.array([ev[slots == k].mean(axis=0) for k in slots])
        ratio = (ev ** 2).mean(axis=0) / var.mean(axis=0)
        det = (mean_e ** 2).mean(axis=0) / var.mean(axis=0)
        rms = np.sqrt((ev ** 2).mean(axis=0))
        bias = f"  mean radial err {ev[:, 0].mean():+6.2f}" if which == "p" else ""
        std = np.sqrt(var.mean(axis=0))
        print(f"{a:4d}-{b:<5d} {len(sel):4d} {np.mean([r['nees'] for r in sel]) / 6:6.3f} "
              f"{npos:6.3f} {nvel:6.3f} | " + " ".join(f"{v:6.3f}" for v in ratio)
              + " | " + " ".join(f"{v:6.3f}" for v in det)
              + " | " + " ".join(f"{v:6.2f}" for v in rms)
              + "  " + " ".join(f"{v:6.2f}" for v in std) + bias)


def main(argv=None):
    import argparse
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--plan", default="straight")
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--slots", type=int, default=40)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    a = ap.parse_args(argv)
    over = dict((k, _value(v)) for k, v in (s.split("=", 1) for s in a.set))
    print(f"plan {a.plan}, {a.seeds} seeds, {a.slots} slots, overrides {over or 'none'}")
    flight_acceleration(a.plan, a.slots)
    report(collect(a.plan, range(a.seeds), a.slots, over))


if __name__ == "__main__":
    main()
