"""The tracker on recorded JSBSim flights (tests/data/*.tlog, read through MAVLink).

Sampled at the slot rate (delta = 1 s) from the recorded truth; a fixed MRT AN beam of
0.5 W on the predicted E-UAV stands in for the allocator.
"""

import math

import numpy as np

from isjc_cosim.isjc.tracking.calibration import c4_power_table, track_fixed_beam
from isjc_cosim.scenario import Scenario

SC = Scenario()
QB = np.array(SC.geometry.iuav_enu)


def _slots(track, max_range_m=None):
    t = np.arange(math.ceil(track.t0), track.t0 + track.duration, SC.system.slot_s)
    states = [track.at(float(x)) for x in t]
    if max_range_m is not None:
        states = [s for s in states if np.linalg.norm(s.pos_enu - QB) <= max_range_m]
    return states


def _slot_loop_anees(recorded_track, overrides, seeds, n_slots, burn_in=5):
    """ANEES of the real slot loop (allocator included) on the recorded straight flight."""
    from isjc_cosim.cosim import simulate
    track = recorded_track("straight")
    nees = []
    for s in seeds:
        sc = SC.replace(**{"seed": s, **overrides})
        slots, _ = simulate(sc, track, n_slots=n_slots, flightplan="straight")
        nees.append(slots["nees"].to_numpy()[burn_in:])
    return np.mean(nees) / 6


def test_default_tracker_consistent_on_straight_plan_far_range(recorded_track):
    """Default scenario and tracker settings, the real slot loop, the far-range slots
    (1070-440 m, echo SNR -54..-38 dB) where the paper's EKF is overconfident: ANEES in
    [0.5, 2] for the default; the paper's EKF is outside (the range sphere's curvature,
    docs/calibration.md).  The 50-seed per-slot check: benchmarks/tracker_consistency.py."""
    seeds, n = range(6), 28
    default = _slot_loop_anees(recorded_track, {}, seeds, n)
    ekf = _slot_loop_anees(recorded_track, {"tracker.filter": "ekf"}, seeds, n)
    print(f"far-range ANEES: default {default:.2f}, paper EKF {ekf:.2f}")
    assert 0.5 <= default <= 2.0, default
    assert ekf > 2.0, ekf


def test_imm_halves_position_error_in_turns_of_s_turns(recorded_track):
    """IMM (CV + CT) against CV on the recorded s_turns flight, fixed-beam stand-in:
    position RMSE over the turn slots (horizontal acceleration > 2 m/s^2) at least 2x
    lower, and the IMM's ANEES within [0.5, 2]."""
    truths = _slots(recorded_track("s_turns"))
    v = np.array([s.vel_enu for s in truths])
    acc = np.zeros(len(truths))
    acc[1:-1] = np.linalg.norm((v[2:] - v[:-2])[:, :2], axis=1) / 2.0
    turn = (acc > 2.0) & (np.arange(len(truths)) >= 5)
    res = {}
    for model in ("cv", "imm"):
        sc = SC.replace(**{"tracker.model": model})
        runs = [track_fixed_beam(sc, truths, np.random.default_rng(s), p_an_w=1.0)
                for s in range(4)]
        se = np.array([np.sum((r["x"][:, :3] - r["x_true"][:, :3]) ** 2, axis=1) for r in runs])
        res[model] = (math.sqrt(se[:, turn].mean()), np.mean([r["nees"][5:] for r in runs]) / 6)
    print(res)
    assert turn.sum() >= 10
    assert res["imm"][0] <= 0.5 * res["cv"][0], res
    assert 0.5 <= res["imm"][1] <= 2.0, res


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
