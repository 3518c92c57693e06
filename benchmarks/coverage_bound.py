"""The calibrated channel-uncertainty bound: its cost per slot, and the candidate screen.

    python3 benchmarks/coverage_bound.py cost [--slots 91] [--models cv,imm]
    python3 benchmarks/coverage_bound.py screen [--plans straight,paper_intercept,...]
        [--seeds 3] [--models cv,imm]

``cost``: on a library plan's recorded flight (``s_turns``), per slot, the bound's own work
-- :meth:`CalibratedBound.calibrate` (the ``mc`` bound of the inflated covariance) and
:meth:`CalibratedBound.observe` (the posterior's miss estimate, the conformal step, the
state innovation) -- as a ratio against the ``mc`` bound alone and against the tracker's
predict + update, all in the same process, and in ms on this machine.

``screen``: the candidates of docs/calibration.md ("Calibrated bound") on the fixed-beam
stand-in for the allocator (MRT AN beam of 0.8 W on the prediction, the AN power of a
typical allocated slot); the bound then does not move the beam, so one tracker run per
(plan, seed, model) feeds every candidate the same predictions and posteriors.  Prints,
per run and candidate, the share of slots whose true channel lay inside the ball and the
median sigma_h^2 against ``mc``'s, then the mean and the smallest run coverage per
model.  The seeds are those of ``isjc-cosim run`` (scenario seed 11 + replicate).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from isjc_cosim import cosim
from isjc_cosim.engine import flights, sources
from isjc_cosim.isjc.physics.channel import channel_vector, mrt_beam
from isjc_cosim.isjc.tracking.coverage import CalibratedBound
from isjc_cosim.isjc.interfaces import ChannelSide
from isjc_cosim.scenario import Scenario

#: the plans the calibration's rate and window were chosen on (the others held out)
TUNING_PLANS = ("straight", "paper_intercept", "racetrack", "s_turns")

#: candidate -> (method, tracker.calibration_rate, tracker.calibration_window)
CANDIDATES = {
    "innovation": ("innovation", 1.0, 1),
    "conformal": ("conformal", 1.0, 1),
    "both eta=0.5": ("innovation+conformal", 0.5, 1),
    "both eta=1": ("innovation+conformal", 1.0, 1),
    "both eta=2": ("innovation+conformal", 2.0, 1),
    "both eta=1 w=2": ("innovation+conformal", 1.0, 2),
    "both eta=1 w=5": ("innovation+conformal", 1.0, 5),
}
P_AN_W = 0.8


def _truth(plan: str, seed: int, cache: str, n_slots: int):
    sc = Scenario().replace(**{"eve.flightplan": plan, "seed": seed, "system.n_slots": n_slots})
    tlog = flights.cached_flight(sc, cache, duration_s=flights.flight_duration(sc, n_slots))
    return sc, sources.read_own_flight(tlog, sc)


def _stream(sc, track, n_slots):
    """(pred, post, truth) per slot >= 2 of the fixed-beam stand-in, and the run."""
    run = cosim._start(sc, realtime=False)
    out = []
    for n, t in enumerate(cosim.slot_times(track, sc.system.slot_s, n_slots), start=1):
        truth = track.at(float(t))
        if n == 1:
            cosim.init_slot(run, truth)
            continue
        pred = cosim.predict(run)
        beta, snr = cosim.measure_echo(run.sensor, truth, mrt_beam(pred.a_sense, P_AN_W), 1.0,
                                       run.rng_radar, prior=(pred.x, pred.c_pred))
        out.append((pred, run.tracker.update(beta, snr), truth))
    return run, out


def _calibrator(sc, consts, method, rate, window):
    s2 = sc.replace(**{"tracker.calibration_rate": rate, "tracker.calibration_window": window})
    side = ChannelSide(s2, consts, rng=cosim._rng(sc.seed, cosim._STREAM_TRACKER))
    return CalibratedBound(side, method=method)


def cost(n_slots: int, models, cache: str) -> None:
    base, track = _truth("s_turns", 11, cache, n_slots + 1)
    print(f"s_turns, {n_slots} slots, per slot (process CPU time, best of 3 passes):")
    for model in models:
        sc = base.replace(**{"tracker.model": model, "tracker.uncertainty_bound": "calibrated"})
        t_trk = []
        for _ in range(3):
            t0 = time.process_time()
            run, stream = _stream(sc, track, n_slots + 1)
            t_trk.append(time.process_time() - t0)
        cal = _calibrator(sc, run.side.consts, "innovation+conformal", sc.tracker.calibration_rate,
                          sc.tracker.calibration_window)
        side = run.side
        t_mc, t_cal = [], []
        for _ in range(3):
            t0 = time.process_time()
            for pred, _, _ in stream:
                side.uncertainty_at(pred.x, pred.c_pred, "mc")
            t_mc.append(time.process_time() - t0)
            t0 = time.process_time()
            for pred, post, _ in stream:
                cal.calibrate(pred)
                cal.observe(post)
            t_cal.append(time.process_time() - t0)
        n = len(stream)
        # the stream's time includes the mc bound of each prediction and the echo draw
        mc, calib, loop = min(t_mc) / n, min(t_cal) / n, min(t_trk) / n
        print(f"  {model:4s} calibrated bound {1e3 * calib:.3f} ms = {calib / mc:.2f} x the mc "
              f"bound ({1e3 * mc:.3f} ms) = {calib / loop:.2f} x the tracker slot with its "
              f"echo ({1e3 * loop:.3f} ms)")


def screen(plans, seeds, models, cache: str, n_slots: int) -> None:
    names = ["mc", *CANDIDATES]
    res = {}
    for plan in plans:
        for rep in seeds:
            base, track = _truth(plan, 11 + rep, cache, n_slots)
            for model in models:
                sc = base.replace(**{"tracker.model": model})
                run, stream = _stream(sc, track, n_slots)
                cals = {k: _calibrator(sc, run.side.consts, *v) for k, v in CANDIDATES.items()}
                inside = {k: [] for k in names}
                s2 = {k: [] for k in names}
                s = sc.system
                for pred, post, truth in stream:
                    err = float(np.sum(np.abs(channel_vector(run.q_b, truth.state[:3], s.beta0,
                                                             s.tx_array) - pred.h_be_hat) ** 2))
                    for k in names:
                        b = pred.sigma_h2 if k == "mc" else cals[k].calibrate(pred).sigma_h2
                        inside[k].append(err <= b)
                        s2[k].append(b)
                    for c in cals.values():
                        c.observe(post)
                res[plan, rep, model] = {k: (np.mean(inside[k]),
                                             np.median(s2[k]) / np.median(s2["mc"]))
                                         for k in names}
                print(f"{plan:16s} {rep} {model:4s} " + "  ".join(
                    f"{k}: {c:.3f}/{r:.2f}" for k, (c, r) in res[plan, rep, model].items()),
                    flush=True)
    print("coverage over runs: mean, smallest run")
    for model in models:
        for k in names:
            cov = [v[k][0] for key, v in res.items() if key[2] == model]
            print(f"  {model:4s} {k:16s} {np.mean(cov):.3f}  {np.min(cov):.3f}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("what", choices=("cost", "screen"))
    ap.add_argument("--slots", type=int, default=91)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--plans", default=",".join(TUNING_PLANS))
    ap.add_argument("--models", default="cv,imm")
    ap.add_argument("--cache", default="/tmp/isjc-flight-cache")
    a = ap.parse_args(argv)
    if a.what == "cost":
        cost(a.slots, a.models.split(","), a.cache)
    else:
        screen(a.plans.split(","), range(a.seeds), a.models.split(","), a.cache, a.slots + 1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
