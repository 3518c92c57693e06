"""Which suspect makes the paper's EKF overconfident at far range (docs/calibration.md).

    python3 benchmarks/tracker_suspects.py [--seeds 20]

Fixed-beam stand-in (MRT AN beam of p_max on the prediction, what the slot loop sends
while nobody can be served) on the straight plan's recorded truth, slots 6-25
(1070-440 m, echo SNR -54..-38 dB).  ANEES (mean NEES / 6) of the CV model under:

* ``ekf``: the paper's EKF with its linearised single-echo initialiser;
* ``ekf, Q_beta at the true angles``: the same with the measurement covariance
  evaluated at the true state instead of the prediction (an oracle);
* ``ekf, unscented initialiser``: the paper's update after the UKF's initialiser;
* ``iekf``: iterated (Gauss-Newton) update, 3 steps;
* ``ukf``: sigma-point update and initialiser (the default).

The Monte-Carlo draws of sigma_h^2 do not enter: at these ranges nobody is served and
the beam is MRT on the prediction whatever sigma_h^2 is.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np


from isjc_cosim.evaluation.consistency import nees  # noqa: E402
from isjc_cosim.isjc.tracking.filters import EKF, IEKF, UKF  # noqa: E402
from isjc_cosim.isjc.physics.channel import mrt_beam  # noqa: E402
from isjc_cosim.isjc.sensing.radar import RadarSensor  # noqa: E402
from isjc_cosim.mavlink import read_truth  # noqa: E402
from isjc_cosim.resources import RECORDED_DIR  # noqa: E402
from isjc_cosim.scenario import Scenario  # noqa: E402


class _TrueAngles(EKF):
    """Q_beta at the truth (set before each update by the driver)."""
    truth = None

    def reduced_measurement(self, alpha, snr):
        return super().reduced_measurement(self.truth if self.truth is not None else alpha, snr)


class _UnscentedInit(EKF):
    """The EKF started from the UKF's unscented echo prior."""
    _echo_variances = UKF._echo_variances
    _echo_prior = UKF._echo_prior


def _run(cls, sc, truths, seeds, p_w):
    from isjc_cosim.isjc.physics.array import angles, upa_steering
    sensor = RadarSensor(sc)
    per_seed = []
    for s in seeds:
        rng = np.random.default_rng(s)
        trk = cls(sc, sensor.consts)
        out = []
        for i, ts in enumerate(truths):
            if i == 0:
                th, ph, _ = angles(trk.q_b, ts.pos_enu)
                trk.initialise(*sensor.measure(ts, mrt_beam(upa_steering(th, ph, *trk.tx_array), p_w), rng))
            else:
                trk.predict_state()
                beta, snr = sensor.measure(ts, mrt_beam(trk.predicted_steering(), p_w), rng)
                trk.truth = ts.state
                trk.update(beta, snr)
            out.append(nees(trk.x, trk.P, ts.state))
        per_seed.append(out)
    return np.mean(np.array(per_seed)[:, 5:]) / 6


def recorded_straight(sc, n: int) -> list:
    """The first ``n`` slot-rate truth states of the recorded straight.tlog."""
    tr = read_truth(RECORDED_DIR / "straight.tlog", sc.geometry.frame())
    return [tr.at(float(t)) for t in tr.t0 + np.arange(n)]


def seeds_arg(argv) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=20)
    return ap.parse_args(argv).seeds


def main(argv=None):
    n_seeds = seeds_arg(argv)
    sc = Scenario()
    truths = recorded_straight(sc, 26)
    seeds = range(n_seeds)
    ekf = sc.replace(**{"tracker.filter": "ekf"})
    rows = [("ekf (the paper's)", EKF, ekf),
            ("ekf, Q_beta at the true angles", _TrueAngles, ekf),
            ("ekf, unscented initialiser", _UnscentedInit, ekf),
            ("iekf (3 steps)", IEKF, sc.replace(**{"tracker.filter": "iekf"})),
            ("ukf (default)", UKF, sc)]
    print(f"straight plan, slots 6-25 (1070-440 m), {n_seeds} seeds, fixed MRT beam "
          f"{sc.system.p_max_w:g} W: ANEES")
    for name, cls, s in rows:
        print(f"  {name:32s} {_run(cls, s, truths, seeds, sc.system.p_max_w):6.2f}", flush=True)


if __name__ == "__main__":
    main()
