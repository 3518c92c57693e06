"""The tracker on recorded JSBSim flights (tests/data/*.tlog, read through MAVLink).

Sampled at the slot rate (delta = 1 s) from the recorded truth; a fixed MRT AN beam of
0.5 W on the predicted E-UAV stands in for the allocator.
"""

import math

import numpy as np

from isjc_cosim.isjc.consistency import chi2_band
from isjc_cosim.isjc.tracker import c4_power_table, track_fixed_beam
from isjc_cosim.scenario import Scenario

SC = Scenario()
QB = np.array(SC.geometry.iuav_enu)


def _slots(track, max_range_m=None):
    t = np.arange(math.ceil(track.t0), track.t0 + track.duration, SC.system.slot_s)
    states = [track.at(float(x)) for x in t]
    if max_range_m is not None:
        states = [s for s in states if np.linalg.norm(s.pos_enu - QB) <= max_range_m]
    return states


def _anees(sc, truths, seeds):
    return np.mean([track_fixed_beam(sc, truths, np.random.default_rng(s))["nees"]
                    for s in seeds], axis=0)


def test_straight_plan_anees_inside_band_with_tuned_q(recorded_track):
    """Tune q on 20 seeds (bisection on log q for ANEES = 6), then check 50 fresh seeds."""
    truths = _slots(recorded_track("straight"), max_range_m=400.0)
    assert len(truths) >= 25
    lo_q, hi_q = -8.0, 1.0                       # log10 q; ANEES decreases with q
    for _ in range(7):
        mid = 0.5 * (lo_q + hi_q)
        a = _anees(SC.replace(**{"tracker.accel_psd": 10 ** mid}), truths, range(20)).mean()
        lo_q, hi_q = (mid, hi_q) if a > 6.0 else (lo_q, mid)
    sc = SC.replace(**{"tracker.accel_psd": 10 ** (0.5 * (lo_q + hi_q))})
    anees = _anees(sc, truths, range(100, 150))
    lo, hi = chi2_band(6, 50)
    assert lo < anees.mean() < hi, (anees.mean(), lo, hi, sc.tracker.accel_psd)


def test_s_turns_plan_squared_error_larger_at_turns_than_straight(recorded_track):
    track = recorded_track("s_turns")
    truths = _slots(track)
    # horizontal acceleration from the recorded velocities
    v = np.array([s.vel_enu for s in truths])
    acc = np.zeros(len(truths))
    acc[1:-1] = np.linalg.norm((v[2:] - v[:-2])[:, :2], axis=1) / 2.0
    # the recorded plan turns almost all the time: compare hard turns (> 6 m/s^2,
    # ~0.6 g) with the near-straight slots (< 2 m/s^2), after a 5-slot burn-in
    idx = np.arange(len(truths))
    turning = (acc > 6.0) & (idx >= 5)
    straight = (acc < 2.0) & (idx >= 5)
    se = np.mean([track_fixed_beam(SC, truths, np.random.default_rng(s))["sq_err"]
                  for s in range(10)], axis=0)
    assert turning.sum() >= 10 and straight.sum() >= 5
    ratio = se[turning].mean() / se[straight].mean()
    # The recorded plan has no settled straight legs (its near-straight slots follow
    # 1.2 g turns at 250-340 m range), so only the direction of the CV-model mismatch is
    # asserted here: the mean error over 10 seeds is larger in the turns.  "Several times" (> 3, fixed before measuring)
    # is asserted on synthetic S-turns with settled legs in
    # tests/unit/test_tracker.py::test_turns_raise_squared_error_several_times.
    # The figure for the note: python3 -m pytest -q <this test> -rA prints it.
    print(f"s_turns turning/straight squared-error ratio: {ratio:.2f}")
    assert ratio > 1.0, ratio


def test_paper_set_c4_binds_along_paper_intercept(recorded_track):
    truths = _slots(recorded_track("paper_intercept"))
    rows = c4_power_table(SC, truths, (5, 14, 26))
    p = [r["p_median_w"] for r in rows]
    assert 0 < p[2] < p[1] < p[0] < SC.system.p_max_w        # binding, attainable, frees power
    assert all(r["binding_share"] >= 0.5 for r in rows)
