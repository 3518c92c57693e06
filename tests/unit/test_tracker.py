"""EKF tracker (Sec. 3.3): the paper's equations, initialisation, channel prediction,
uncertainty bounds, and filter consistency on synthetic truths."""

import math

import numpy as np
import pytest

from isjc_cosim.isjc.array import angles
from isjc_cosim.isjc.channel import channel_vector
from isjc_cosim.isjc.calibration import default_gamma, track_fixed_beam
from isjc_cosim.isjc.consistency import chi2_band
from isjc_cosim.isjc.sensing import (MEASUREMENT_SCALE, RadarSensor, measurement_covariance,
                                     measurement_function, measurement_jacobian)
from isjc_cosim.isjc.tracker import EUAVTracker, channel_error_samples
from isjc_cosim.scenario import Scenario
from isjc_cosim.synthetic.trajectories import cv_trajectory, turn_trajectory

SC = Scenario()
QB = np.array(SC.geometry.iuav_enu)
FC = SC.sensing.fc_hz


def _paper_F_Q(delta, q):
    """F of eq. (10) and the white-acceleration Q_alpha, written out for state [q; qdot]."""
    F = np.eye(6)
    F[:3, 3:] = delta * np.eye(3)
    var = q / delta
    Q = np.zeros((6, 6))
    Q[:3, :3] = var * delta ** 4 / 4 * np.eye(3)
    Q[:3, 3:] = Q[3:, :3] = var * delta ** 3 / 2 * np.eye(3)
    Q[3:, 3:] = var * delta ** 2 * np.eye(3)
    return F, Q


def _tracked(sc, rng, n=6):
    trk = EUAVTracker(sc)
    sen = RadarSensor(sc)
    truths = cv_trajectory([110.0, -70.0, 120.0, 3.0, 21.0, 0.5], n, 1.0, sc.tracker.accel_psd, rng)
    w = np.full(16, math.sqrt(0.5 / 16))
    beta, snr = sen.measure(truths[0], w, rng)
    trk.initialise(beta, snr)
    return trk, sen, truths


def test_ekf_equals_numpy_implementation_of_eqs_11_to_16():
    sc = SC.replace(**{"tracker.filter": "ekf"})
    rng = np.random.default_rng(21)
    trk, sen, truths = _tracked(sc, rng)
    F, Q = _paper_F_Q(1.0, sc.tracker.accel_psd)
    S = np.diag(MEASUREMENT_SCALE)
    for ts in truths[1:]:
        # one slot at a time from the tracker's posterior (the non-symmetric form of
        # eq. (15) accumulates its own rounding over slots)
        x, C = trk.x.copy(), trk.P.copy()
        trk.predict()
        x_pred = F @ x                                         # prediction
        c_pred = F @ C @ F.T + Q                               # eq. (11)
        assert np.allclose(trk.x_pred, x_pred, rtol=1e-12)
        assert np.allclose(trk.c_pred, c_pred, rtol=1e-12)
        w = trk.predicted_steering() / 4 * math.sqrt(0.5)
        beta, snr = sen.measure(ts, w, rng)
        trk.update(beta, snr)
        G = S @ measurement_jacobian(x_pred, QB, FC)           # scaled units
        Qb = S @ measurement_covariance(x_pred, snr, trk.consts, QB) @ S
        Sinn = G @ c_pred @ G.T + Qb
        K = c_pred @ G.T @ np.linalg.pinv(Sinn, rcond=1e-12, hermitian=True)   # eq. (16), S^+
        x = x_pred + K @ (S @ beta - S @ measurement_function(x_pred, QB, FC))  # eq. (14)
        C = (np.eye(6) - K @ G) @ c_pred                       # eq. (15)
        assert np.allclose(trk.x, x, rtol=1e-9, atol=1e-9)
        assert np.allclose(trk.P, C, rtol=1e-9, atol=1e-9 * np.abs(C).max())


def test_predicted_posterior_covariance_eq18_equals_update_at_prediction():
    sc = SC.replace(**{"tracker.filter": "ekf"})
    rng = np.random.default_rng(22)
    trk, sen, truths = _tracked(sc, rng)
    trk.predict()
    snr = 0.02
    c_hat = trk.predicted_posterior_covariance(snr)
    trk.update(measurement_function(trk.x_pred, QB, FC), snr)
    assert np.allclose(c_hat, trk.P, rtol=1e-8, atol=1e-10 * np.abs(trk.P).max())
    assert np.allclose(trk.x, trk.x_pred, atol=1e-9)       # zero innovation


def test_initialisation_inverts_g():
    trk = EUAVTracker(SC.replace(**{"tracker.filter": "ekf"}))
    x = np.array([-80.0, 150.0, 70.0, 12.0, -5.0, 2.0])
    trk.initialise(measurement_function(x, QB, FC), snr=0.05)
    assert np.allclose(trk.x[:3], x[:3], atol=1e-6)
    u = (x[:3] - QB) / np.linalg.norm(x[:3] - QB)
    assert np.allclose(trk.x[3:], (x[3:] @ u) * u, atol=1e-6)          # radial part only
    P = trk.P
    assert u @ P[3:, 3:] @ u < 1.0 < SC.tracker.init_vel_std_mps ** 2 * 0.99
    perp = np.cross(u, [0, 0, 1.0])
    perp /= np.linalg.norm(perp)
    assert perp @ P[3:, 3:] @ perp == pytest.approx(SC.tracker.init_vel_std_mps ** 2)


def test_predicted_channel_eq12_and_uncertainty_bounds():
    rng = np.random.default_rng(23)
    trk, sen, truths = _tracked(SC, rng)
    trk.predict()
    h = trk.predicted_channel()
    assert np.allclose(h, channel_vector(QB, trk.x_pred[:3], SC.system.beta0, (4, 4)))
    _, _, d = angles(QB, trk.x_pred[:3])
    assert np.linalg.norm(h) ** 2 == pytest.approx(16 * SC.system.beta0 ** 2 / d ** 2)
    # the MC bound is the 95 % quantile: fresh draws fall under it ~95 % of the time
    s_mc = trk.channel_uncertainty("mc")
    fresh = channel_error_samples(trk.x_pred, trk.c_pred, QB, SC.system.beta0, (4, 4),
                                  rng.standard_normal((20000, 6)))
    assert 0.90 < np.mean(fresh <= s_mc) < 0.99
    g = np.array(SC.tracker.gamma)
    assert trk.channel_uncertainty("gamma") == pytest.approx(np.sum((g @ trk.c_pred) ** 2))
    assert trk.channel_uncertainty() == s_mc                 # default: tracker.uncertainty_bound


def test_default_gamma_is_regenerable_and_covers_95_percent():
    g, stats = default_gamma(SC)
    assert np.allclose(g, SC.tracker.gamma, rtol=1e-4)
    assert stats["coverage"] >= 0.94


def test_anees_on_constant_velocity_truth_inside_chi2_band():
    """Straight CV truth with the filter's own Q_alpha: the run-averaged NEES is consistent."""
    n_runs, n_slots = 60, 25
    nees, nis = [], []
    for seed in range(n_runs):
        rng = np.random.default_rng(1000 + seed)
        # an eastbound pass 110 m south of the I-UAV, 110-370 m range, 22 m/s
        truths = cv_trajectory([-250.0, -110.0, 110.0, 22.0, 0.0, 0.0], n_slots, 1.0,
                               SC.tracker.accel_psd, rng)
        out = track_fixed_beam(SC, truths, rng, p_an_w=0.5)
        nees.append(out["nees"])
        nis.append(out["nis"][1:])
    anees = np.mean(nees, axis=0)
    lo, hi = chi2_band(6, n_runs)
    assert lo < anees.mean() < hi, (anees.mean(), lo, hi)
    assert np.mean((anees > lo) & (anees < hi)) >= 0.8          # per-slot, nominally 95 %
    anis = np.mean(nis, axis=0)
    lo4, hi4 = chi2_band(4, n_runs)
    assert lo4 < anis.mean() < hi4, (anis.mean(), lo4, hi4)


def s_turns():
    """A synthetic S-turn flight at 22 m/s: 15 deg/s coordinated turns (0.59 g)."""
    return turn_trajectory([-110.0, -120.0, 110.0], 90.0, 22.0,
                           [(12, 0), (12, -15), (10, 0), (12, 15), (12, 0)], 1.0)


def test_turns_raise_squared_error_several_times():
    truths, turning = s_turns()
    se = np.mean([track_fixed_beam(SC, truths, np.random.default_rng(s))["sq_err"]
                  for s in range(10)], axis=0)
    idx = np.arange(len(truths))
    last_turn = np.maximum.accumulate(np.where(turning, idx, -100))
    settled = (~turning) & (idx >= 5) & (idx - last_turn > 5)
    ratio = se[turning].mean() / se[settled].mean()
    assert ratio > 3.0, ratio


def test_adaptive_fading_factor_rule_and_effect_in_turns():
    """lambda = clip(mean NIS of the window / 4, 1, adaptive_max) scales F C F^T; on
    S-turns (CV mismatch) it lowers the NEES in the turns."""
    sc = SC.replace(**{"tracker.adaptive": True, "tracker.adaptive_window": 3,
                       "tracker.adaptive_max": 5.0})
    trk, _, _ = _tracked(sc, np.random.default_rng(5))
    P0 = trk.Ps.copy()
    F, Q = _paper_F_Q(1.0, sc.tracker.accel_psd)
    for hist, lam in (([2.0, 3.0, 1.0], 1.0), ([8.0, 8.0, 8.0], 2.0), ([40.0, 1.0, 1.0], 3.5),
                      ([90.0, 90.0, 90.0], 5.0)):
        trk._nis_hist.clear()
        trk._nis_hist.extend(hist)
        trk.set_state(trk.xs, P0)
        trk.predict_state()
        assert trk.fading == pytest.approx(lam)
        # the filter is the UKF: F C F^T of a linear model, exactly
        assert np.allclose(trk.c_pred, lam * F @ P0 @ F.T + Q, rtol=1e-9)
    truths, turning = s_turns()
    nees = {}
    for adaptive in (False, True):
        s2 = SC.replace(**{"tracker.adaptive": adaptive})
        nees[adaptive] = np.mean([track_fixed_beam(s2, truths, np.random.default_rng(s))["nees"]
                                  for s in range(4)], axis=0)[turning].mean()
    assert nees[True] < nees[False], nees
