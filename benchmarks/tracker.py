"""Tracker benchmarks: cost per slot against the CV EKF, and IMM against CV on the plans.

    python3 benchmarks/tracker.py cost [--slots 200]
    python3 benchmarks/tracker.py plans [--seeds 10] [--plans s_turns,evasive_jinks,...]
        [--models cv,imm] [--set tracker.filter=ekf]

``cost``: predict + update per slot of every built-in tracker (default filter) on a
recorded flight, as a ratio against the paper's CV EKF run in the same process, and in
ms on this machine.

``plans``: each library plan flown once by JSBSim (default scenario, cached under
--cache); each seed draws fresh radar noise.  Tracking study with the fixed-beam stand-in
for the allocator (:func:`isjc_cosim.isjc.tracking.calibration.track_fixed_beam`, MRT AN beam of
p_max on the prediction).  Per plan and model: position RMSE over the turn slots (true
horizontal acceleration > 2 m/s^2, after a 5-slot burn-in) and over all slots after the
burn-in, ANEES (mean NEES / 6) after the burn-in, and the share of slots with the true
channel inside the allocator's sigma_h^2 ball.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np


from isjc_cosim import cosim  # noqa: E402
from isjc_cosim.engine import flights, sources  # noqa: E402
from isjc_cosim.isjc.physics.array import upa_steering, angles  # noqa: E402
from isjc_cosim.isjc.tracking.calibration import track_fixed_beam  # noqa: E402
from isjc_cosim.isjc.physics.channel import channel_vector, mrt_beam  # noqa: E402
from isjc_cosim.isjc.sensing.radar import RadarSensor  # noqa: E402
from isjc_cosim.isjc.tracking.factory import build_tracker  # noqa: E402
from isjc_cosim.scenario import Scenario  # noqa: E402
from tracker_consistency import _value  # noqa: E402  (a sibling script: one --set parser)

LIBRARY = ("straight", "s_turns", "evasive_jinks", "figure8", "paper_intercept", "racetrack",
           "climbing_spiral", "speed_change")
BURN_IN = 5
TURN_ACCEL = 2.0




def plan_truth(plan: str, cache: str, n_slots: int | None = None):
    """Slot-rate truth states of a library plan and each slot's horizontal acceleration."""
    sc = Scenario().replace(**{"eve.flightplan": plan})
    n = n_slots or sc.system.n_slots
    track = sources.read_source(flights.cached_flight(sc, cache, duration_s=flights.flight_duration(sc, n)), sc)
    times = cosim.slot_times(track, sc.system.slot_s, None)[:n]
    truths = [track.at(float(t)) for t in times]
    h = 0.25
    acc = []
    for t in times:
        a, b = max(track.t0, t - h), min(track.t0 + track.duration, t + h)
        acc.append(np.linalg.norm((track.at(float(b)).vel_enu - track.at(float(a)).vel_enu)[:2])
                   / (b - a))
    return truths, np.array(acc)


def study(plans, models, seeds, overrides, cache):
    p_max = Scenario().system.p_max_w
    print(f"fixed-beam stand-in (MRT AN beam {p_max:g} W on the prediction), {len(seeds)} seeds,"
          f" overrides {overrides or 'none'}; turn slots: horizontal acceleration > "
          f"{TURN_ACCEL:g} m/s^2 after a {BURN_IN}-slot burn-in")
    print(f"{'plan':16s} {'model':6s} {'turn slots':>10s} {'RMSE turns [m]':>15s} "
          f"{'RMSE all [m]':>13s} {'ANEES':>7s} {'inside':>7s}")
    out = {}
    for plan in plans:
        truths, acc = plan_truth(plan, cache)
        idx = np.arange(len(truths))
        turn = (acc > TURN_ACCEL) & (idx >= BURN_IN)
        after = idx >= BURN_IN
        for model in models:
            sc = Scenario().replace(**{"tracker.model": model, **overrides})
            q_b = np.asarray(sc.geometry.iuav_enu, float)
            se, ne, ins = [], [], []
            for s in seeds:
                r = track_fixed_beam(sc, truths, np.random.default_rng(s), p_an_w=p_max,
                                     keep_cov=True)
                pe = np.sum((r["x"][:, :3] - r["x_true"][:, :3]) ** 2, axis=1)
                se.append(pe)
                ne.append(r["nees"])
                trk = build_tracker(sc)            # sigma_h^2 of the recorded predictions
                b = []
                for xp, cp, xt in zip(r["x_pred"], r["c_pred"], r["x_true"][1:]):
                    trk_err = np.sum(np.abs(channel_vector(q_b, xt[:3], sc.system.beta0,
                                                           sc.system.tx_array)
                                            - channel_vector(q_b, xp[:3], sc.system.beta0,
                                                             sc.system.tx_array)) ** 2)
                    b.append(trk_err <= _sigma_h2(trk, xp, cp))
                ins.append(np.mean(b))
            se, ne = np.array(se), np.array(ne)
            rt = float(np.sqrt(se[:, turn].mean())) if turn.any() else float("nan")
            ra = float(np.sqrt(se[:, after].mean()))
            an = float(ne[:, after].mean() / 6)
            out[(plan, model)] = (int(turn.sum()), rt, ra, an, float(np.mean(ins)))
            print(f"{plan:16s} {model:6s} {int(turn.sum()):10d} {rt:15.2f} {ra:13.2f} "
                  f"{an:7.2f} {np.mean(ins) * 100:6.1f}%", flush=True)
    return out


def _sigma_h2(trk, xp, cp):
    from isjc_cosim.isjc.interfaces import channel_error_samples
    e = channel_error_samples(xp, cp, trk.q_b, trk.beta0, trk.tx_array, trk._z_mc)
    return float(np.quantile(e, trk.params.mc_quantile))


def cost(n_slots: int, cache: str):
    truths, _ = plan_truth("s_turns", cache)
    truths = (truths * (n_slots // len(truths) + 1))[:n_slots]
    sensor = RadarSensor(Scenario())
    rng = np.random.default_rng(0)
    w = mrt_beam(upa_steering(*angles(sensor.q_b, truths[0].pos_enu)[:2], *sensor.tx_array), 1.0)
    echoes = [sensor.measure(ts, w, rng) for ts in truths]
    cases = [("cv", "ekf")] + [(m, "ukf") for m in ("cv", "ct", "ca", "imm")] + \
            [("imm", "ekf")]
    cases += [(m, "sukf") for m in ("cv", "imm")]
    cases = [(m, f, {}) for m, f in cases] + [("imm", "ukf", {"tracker.imm_models": "cv,ct,ca"})]
    times = {}
    for model, filt, extra in cases:
        sc = Scenario().replace(**{"tracker.model": model, "tracker.filter": filt, **extra})
        if extra:
            model = f"{model}({sc.tracker.imm_models})"
        best = np.inf
        for _ in range(3):
            trk = build_tracker(sc)
            trk.initialise(*echoes[0])
            t = time.process_time()
            for beta, snr in echoes[1:]:
                trk.predict()
                trk.update(beta, snr)
            best = min(best, (time.process_time() - t) / (len(echoes) - 1))
        times[(model, filt)] = best
    ref = times[("cv", "ekf")]
    # CPU time of this process (the machine is shared: wall time would count the others)
    print(f"tracker CPU time per slot (predict incl. the Prediction, + update), best of 3, "
          f"{n_slots} slots; reference: the paper's CV EKF = {ref * 1e3:.2f} ms")
    for (model, filt), t in times.items():
        print(f"  {model:14s} {filt:5s} {t * 1e3:7.2f} ms   {t / ref:5.2f} x")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("what", choices=("cost", "plans"))
    ap.add_argument("--slots", type=int, default=200)
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--plans", default=",".join(LIBRARY))
    ap.add_argument("--models", default="cv,imm")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--cache", default="/tmp/isjc-flight-cache")
    a = ap.parse_args(argv)
    over = dict((k, _value(v)) for k, v in (s.split("=", 1) for s in a.set))
    if a.what == "cost":
        cost(a.slots, a.cache)
    else:
        study(a.plans.split(","), a.models.split(","), range(a.seeds), over, a.cache)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
