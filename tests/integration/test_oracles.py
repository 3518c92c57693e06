"""The two references of ``tracker.model``: ``matched`` (the truth's mean acceleration a
known input) and ``genie`` (the true state, the posterior Cramer-Rao bound).

Through the public API on truths built here: a constant-velocity leg (nothing for the
known input to add: matched must be the cv filter) and the same leg bending under a
constant 8 m/s^2 (a_bar exact: matched's motion model is right), and a few slots of the
JSBSim ``straight`` plan.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

import isjc_cosim
from isjc_cosim.isjc.tracking.motion import process_covariance, transition_matrix
from isjc_cosim.isjc.tracking.oracles import MatchedTracker, mean_acceleration
from isjc_cosim.isjc.sensing.information import fisher_per_snr
from isjc_cosim.isjc.sensing.measurement import SensingConstants
from isjc_cosim.mavlink import TruthTrack
from isjc_cosim.scenario import Scenario

EST = ["est_x", "est_y", "est_z", "est_vx", "est_vy", "est_vz"]
TRUE = ["true_x", "true_y", "true_z", "true_vx", "true_vy", "true_vz"]


def _track(accel_from=None, n=8, t0=3.0, a_north=8.0):
    """A 23 m/s leg 250 m out at 120 m; from ``accel_from`` s on, a constant
    ``a_north`` m/s^2 to the north (positions and velocities exact)."""
    t = t0 + np.arange(0.0, n + 0.01, 0.1)
    v = np.array([16.8, -15.7, 0.0])
    pos = np.array([-200.0, 160.0, 120.0]) + np.outer(t - t0, v)
    vel = np.tile(v, (len(t), 1))
    if accel_from is not None:
        dt = np.clip(t - t0 - accel_from, 0.0, None)
        pos[:, 1] += 0.5 * a_north * dt ** 2
        vel[:, 1] += a_north * dt
    return TruthTrack(t, pos, vel, Scenario().geometry.frame(), source="synthetic")


def test_matched_is_the_cv_filter_when_the_truth_does_not_accelerate():
    """No acceleration, so a_bar = 0: matched is cv run at matched's Q, slot for slot."""
    sc = Scenario()
    q = sc.tracker.matched_accel_psd
    cv = isjc_cosim.simulate(sc.replace(**{"tracker.accel_psd": q}), _track(), n_slots=5)
    m = isjc_cosim.simulate(sc.replace(**{"tracker.model": "matched"}), _track(), n_slots=5)
    assert "oracle" not in cv.summary and m.summary["oracle"] == "matched"
    assert (m.slots["tracker_model"] == "matched").all()
    drop = ["tracker_model", "solve_s"]
    pd.testing.assert_frame_equal(cv.slots.drop(columns=drop), m.slots.drop(columns=drop),
                                  rtol=1e-9, atol=1e-9)


def test_matched_agrees_with_cv_on_the_straight_flight(recorded_track):
    """JSBSim's straight flight accelerates by millimetres per second per slot: matched
    and cv at the same Q decide the same slots, and their estimates differ by under 1 %
    of their own error (the noise)."""
    sc = Scenario().replace(**{"eve.flightplan": "straight"})
    track = recorded_track("straight")
    q = sc.tracker.matched_accel_psd
    cv = isjc_cosim.simulate(sc.replace(**{"tracker.accel_psd": q}), track, n_slots=6)
    m = isjc_cosim.simulate(sc.replace(**{"tracker.model": "matched"}), track, n_slots=6)
    a, b = cv.slots, m.slots
    for col in ("scheduled", "n_secure_true", "status", "inside_bound"):
        assert a[col].tolist() == b[col].tolist(), col
    diff = np.abs(a[EST].to_numpy() - b[EST].to_numpy())
    err = np.abs(a[EST].to_numpy() - a[TRUE].to_numpy())
    assert 0 < diff.max() < 0.01 * np.sqrt(np.mean(err ** 2))
    assert m.summary["anees"] == pytest.approx(cv.summary["anees"], rel=0.05)


def test_matched_predicts_a_constant_acceleration_exactly():
    """Told a_bar from the true velocities, the prediction of the true state [q; qdot] at
    t_{n-1} is the true state at t_n (eq. 10 plus B a_bar is exact for constant a)."""
    sc = Scenario()
    trk = MatchedTracker(sc)
    tr = _track(accel_from=0.0, n=4)
    x = [tr.at(3.0 + k).state for k in range(4)]
    for prev, now in zip(x, x[1:]):
        trk.reveal(prev, now)
        np.testing.assert_allclose(mean_acceleration(prev, now, 1.0), [0.0, 8.0, 0.0],
                                   atol=1e-9)
        np.testing.assert_allclose(trk.motion.f(prev), now, atol=1e-9)
    np.testing.assert_allclose(trk.motion.Q, process_covariance(1.0, sc.tracker.matched_accel_psd))


def test_matched_stays_consistent_where_cv_does_not():
    """Under a constant 8 m/s^2 from slot 2 on, the cv filter (at matched's Q) leaves the
    ball and its NEES explodes; matched keeps the true channel inside it and its NEES at
    the 6-dof level."""
    sc = Scenario()
    q = sc.tracker.matched_accel_psd
    track = _track(accel_from=1.0)
    cv = isjc_cosim.simulate(sc.replace(**{"tracker.accel_psd": q}), track, n_slots=6)
    m = isjc_cosim.simulate(sc.replace(**{"tracker.model": "matched"}), track, n_slots=6)
    assert m.slots["inside_bound"].iloc[1:].all()
    assert m.summary["anees"] < 2.0 < 5.0 < cv.summary["anees"]
    assert not cv.slots["inside_bound"].iloc[1:].all()


def test_genie_is_the_truth_with_the_posterior_crb():
    """The genie's estimate is the true state, its ball holds the true channel, C4's
    planned trace is what its echo gives (planned SNR = realised at the true state),
    and its covariance is the information-form recursion of the bound, recomputed here
    from the echoes' SNRs: I[1] = P0^-1 + SNR_1 J, I[n] = (F I^-1 F^T + Q)^-1 + SNR_n J."""
    sc = Scenario().replace(**{"tracker.model": "genie"})
    track = _track(accel_from=1.5)
    res = isjc_cosim.simulate(sc, track, n_slots=5)
    s = res.slots
    assert res.summary["oracle"] == "genie" and res.summary["tracker_model"] == "genie"
    np.testing.assert_allclose(s[EST].to_numpy(), s[TRUE].to_numpy(), atol=1e-12)
    assert (s["sq_err"] == 0).all() and s["inside_bound"].iloc[1:].all()
    served = s[s["n_scheduled"] > 0]
    assert len(served) >= 3
    np.testing.assert_allclose(served["post_mse"], served["pred_mse"], rtol=1e-6)
    assert (served["post_mse"] <= sc.allocation.mse_max * (1 + 1e-6)).all()     # C4
    tp, consts = sc.tracker, SensingConstants.from_scenario(sc)
    q_b = np.asarray(sc.geometry.iuav_enu, float)
    F = transition_matrix(sc.system.slot_s)
    Q = process_covariance(sc.system.slot_s, tp.matched_accel_psd)
    info = np.diag([tp.init_pos_std_m ** -2] * 3 + [tp.init_vel_std_mps ** -2] * 3)
    for k, row in enumerate(s.itertuples()):
        x = np.array([getattr(row, c) for c in TRUE])
        if k:
            info = np.linalg.inv(F @ np.linalg.inv(info) @ F.T + Q)
        info = info + 10 ** (row.sensing_snr_db / 10) * fisher_per_snr(x, q_b, consts,
                                                                       sc.sensing.fc_hz)
        assert row.post_mse == pytest.approx(np.trace(np.linalg.inv(info)), rel=1e-6)
