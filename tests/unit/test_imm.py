"""The IMM tracker: mixing and combination against a hand-written two-model reference,
the Tracker protocol of every built-in tracker, and the scenario keys."""

import math

import numpy as np
import pytest

from isjc_cosim.errors import InputError
from isjc_cosim.isjc.physics.array import angles, upa_steering
from isjc_cosim.isjc.interfaces import Posterior, Prediction, Tracker
from isjc_cosim.isjc.tracking.motion import make_model
from isjc_cosim.isjc.sensing.measurement import (MEASUREMENT_SCALE, measurement_covariance,
                                                 measurement_function, measurement_jacobian)
from isjc_cosim.isjc.sensing.radar import RadarSensor
from isjc_cosim.isjc.tracking.factory import build_imm, build_tracker
from isjc_cosim.isjc.tracking.filters import build_filter
from isjc_cosim.scenario import Scenario
from isjc_cosim.synthetic.trajectories import turn_trajectory

SC = Scenario()
QB = np.array(SC.geometry.iuav_enu)
FC = SC.sensing.fc_hz


def _measurements(n=8, seed=3):
    truths, _ = turn_trajectory([-150.0, -120.0, 110.0], 90.0, 22.0, [(3, 0), (n, 20)], 1.0)
    sen, rng = RadarSensor(SC), np.random.default_rng(seed)
    w = np.full(16, math.sqrt(0.5 / 16))
    return [sen.measure(ts, w, rng) for ts in truths[:n]]


def _reduced(x6, snr, consts):
    """A = T^T S and R at x6, written out (tangent of (sin, cos) at the azimuth)."""
    r = x6[:3] - QB
    rho = math.hypot(r[0], r[1])
    s, c = r[0] / rho, r[1] / rho
    T = np.zeros((5, 4))
    T[0, 0] = T[1, 1] = T[4, 3] = 1.0
    T[2, 2], T[3, 2] = c, -s
    A = T.T @ np.diag(MEASUREMENT_SCALE)
    return A, A @ measurement_covariance(x6, snr, consts, QB) @ A.T


def test_imm_matches_hand_written_two_model_reference():
    sc = SC.replace(**{"tracker.model": "imm", "tracker.filter": "ekf",
                       "tracker.imm_models": "cv,ct", "tracker.imm_switch_prob": 0.1})
    imm = build_imm(sc)
    meas = _measurements()
    beta0, snr0 = meas[0]
    imm.initialise(beta0, snr0)
    tp = sc.tracker
    cv, ct = make_model("cv", 1.0, tp), make_model("ct", 1.0, tp)
    w_var = math.radians(tp.init_turn_rate_std_dps) ** 2
    # reference state: per mode (x, P); CV 6-dim, CT 7-dim
    x_cv, P_cv = imm.modes[0].xs.copy(), imm.modes[0].Ps.copy()
    x_ct, P_ct = imm.modes[1].xs.copy(), imm.modes[1].Ps.copy()
    mu = np.array([0.5, 0.5])
    p = 0.1
    Pi = np.array([[1 - p, p], [p, 1 - p]])
    for beta, snr in meas[1:]:
        # -- mixing (c_j, mu_i|j), CV's estimate extended by the turn-rate prior in CT
        c = np.array([Pi[0, 0] * mu[0] + Pi[1, 0] * mu[1], Pi[0, 1] * mu[0] + Pi[1, 1] * mu[1]])
        m = np.array([[Pi[i, j] * mu[i] / c[j] for j in range(2)] for i in range(2)])
        cv_in_ct = np.append(x_cv, 0.0)
        Pcv_in_ct = np.zeros((7, 7))
        Pcv_in_ct[:6, :6], Pcv_in_ct[6, 6] = P_cv, w_var
        x0_cv = m[0, 0] * x_cv + m[1, 0] * x_ct[:6]
        P0_cv = (m[0, 0] * (P_cv + np.outer(x_cv - x0_cv, x_cv - x0_cv))
                 + m[1, 0] * (P_ct[:6, :6] + np.outer(x_ct[:6] - x0_cv, x_ct[:6] - x0_cv)))
        x0_ct = m[0, 1] * cv_in_ct + m[1, 1] * x_ct
        P0_ct = (m[0, 1] * (Pcv_in_ct + np.outer(cv_in_ct - x0_ct, cv_in_ct - x0_ct))
                 + m[1, 1] * (P_ct + np.outer(x_ct - x0_ct, x_ct - x0_ct)))
        # -- mode predictions (EKF)
        xp_cv, Pp_cv = cv.F @ x0_cv, cv.F @ P0_cv @ cv.F.T + cv.Q
        Fct = ct.jacobian(x0_ct)
        xp_ct, Pp_ct = ct.f(x0_ct), Fct @ P0_ct @ Fct.T + ct.Q
        xp = c[0] * xp_cv + c[1] * xp_ct[:6]
        pred = imm.predict()
        assert np.allclose(pred.x, xp, rtol=0, atol=1e-9)
        assert np.allclose(pred.extras["mode_prob_cv"], c[0], atol=1e-12)
        # -- updates with the reduced measurement at the mixture's prediction
        A, R = _reduced(xp, snr, imm.consts)
        z = A @ beta
        post, lik = [], []
        for xm, Pm in ((xp_cv, Pp_cv), (xp_ct, Pp_ct)):
            H = np.zeros((4, len(xm)))
            H[:, :6] = A @ measurement_jacobian(xm[:6], QB, FC)
            S = H @ Pm @ H.T + R
            K = Pm @ H.T @ np.linalg.inv(S)
            y = z - A @ measurement_function(xm[:6], QB, FC)
            post.append((xm + K @ y, (np.eye(len(xm)) - K @ H) @ Pm))
            lik.append(math.exp(-0.5 * y @ np.linalg.inv(S) @ y)
                       / math.sqrt(np.linalg.det(2 * math.pi * S)))
        (x_cv, P_cv), (x_ct, P_ct) = post
        P_cv, P_ct = 0.5 * (P_cv + P_cv.T), 0.5 * (P_ct + P_ct.T)
        mu = c * np.array(lik) / np.dot(c, lik)
        # -- combination
        x = mu[0] * x_cv + mu[1] * x_ct[:6]
        P = (mu[0] * (P_cv + np.outer(x_cv - x, x_cv - x))
             + mu[1] * (P_ct[:6, :6] + np.outer(x_ct[:6] - x, x_ct[:6] - x)))
        got = imm.update(beta, snr)
        assert np.allclose([got.extras["mode_prob_cv"], got.extras["mode_prob_ct"]], mu,
                           rtol=0, atol=1e-9)
        assert np.allclose(got.x, x, rtol=0, atol=1e-9)
        assert np.allclose(got.cov, P, rtol=1e-9, atol=1e-9)
    assert mu[1] > 0.5            # in a sustained 20 deg/s turn the CT mode is the likelier


@pytest.mark.parametrize("filt", ["ukf", "sukf"])
def test_imm_of_one_model_twice_is_that_model(filt):
    """Mixing two modes that hold the same Gaussian must return that Gaussian: an IMM of
    CV and CV is the CV filter, slot by slot, to 1e-7.  With the sukf this holds only
    if the mixture stays in the filter's own coordinates: a round trip through the ENU
    moments widens the range std of a far, faint echo several times."""
    sc = SC.replace(**{"tracker.filter": filt, "tracker.accel_psd": 1e-4})
    imm, one = build_imm(sc, models=["cv", "cv"]), build_filter(sc)
    truths, _ = turn_trajectory([-700.0, 650.0, 150.0], 130.0, 22.0, [(8, 0)], 1.0)
    sen, rng = RadarSensor(SC), np.random.default_rng(11)
    th, ph, _ = angles(QB, truths[0].state[:3])
    w = upa_steering(th, ph, *SC.system.tx_array) / 4.0    # 1 W at ~950 m: angles to ~0.1 rad
    meas = [sen.measure(ts, w, rng) for ts in truths]
    a, b = imm.initialise(*meas[0]), one.initialise(*meas[0])
    for beta, snr in meas[1:]:
        pa, pb = imm.predict(), one.predict()
        np.testing.assert_allclose(pa.c_pred, pb.c_pred, rtol=1e-7, atol=1e-7)
        a, b = imm.update(beta, snr), one.update(beta, snr)
        np.testing.assert_allclose(a.x, b.x, rtol=0, atol=1e-7)
        np.testing.assert_allclose(a.cov, b.cov, rtol=1e-7, atol=1e-7)


def test_imm_refuses_modes_in_two_frames():
    """An IMM mixes its modes' own coordinates: ENU and spherical modes cannot be mixed."""
    from isjc_cosim.isjc.tracking.imm import IMMTracker
    modes = [build_filter(SC, filter="ukf"), build_filter(SC, filter="sukf")]
    with pytest.raises(ValueError, match="all in one frame"):
        IMMTracker(SC, modes)
    assert IMMTracker(SC, [build_filter(SC, filter="ekf"), modes[0]]).names == ["cv", "cv"]


def test_spherical_imm_mixes_azimuths_across_the_cut_at_pi():
    """Two sukf modes just either side of azimuth +/-pi (pi - 0.01 and -pi + 0.01, due
    south of the I-UAV) describe nearly the same point; their mixture must equal the one
    with the second written as pi + 0.01, not an average of +3.13 and -3.13 rad."""
    sc = SC.replace(**{"tracker.filter": "sukf", "tracker.model": "imm",
                       "tracker.imm_models": "cv,ct"})
    preds = []
    for th1 in (-math.pi + 0.01, math.pi + 0.01):
        imm = build_imm(sc)
        imm.initialise(*_measurements(1)[0])
        for m, th in zip(imm.modes, (math.pi - 0.01, th1)):
            y, P = m.own_state()
            y[0], y[1] = 600.0, th
            m.set_own_state(y, P)
        preds.append(imm.predict())
    assert preds[0].x[1] < QB[1] - 500.0          # due south, as both modes say
    np.testing.assert_allclose(preds[0].x, preds[1].x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(preds[0].c_pred, preds[1].c_pred, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("model", ["cv", "ct", "ca", "imm"])
@pytest.mark.parametrize("filt", ["ekf", "iekf", "ukf", "sukf"])
def test_every_tracker_implements_the_protocol(model, filt):
    sc = SC.replace(**{"tracker.model": model, "tracker.filter": filt})
    trk = build_tracker(sc)
    assert isinstance(trk, Tracker) and trk.model == model
    meas = _measurements(3)
    post = trk.initialise(*meas[0])
    assert isinstance(post, Posterior) and post.x.shape == (6,) and post.cov.shape == (6, 6)
    pred = trk.predict()
    assert isinstance(pred, Prediction)
    assert pred.x.shape == (6,) and pred.c_pred.shape == (6, 6)
    assert pred.fisher_per_snr.shape == (6, 6) and pred.h_be_hat.shape == (16,)
    assert pred.sigma_h2 > 0 and pred.snr_per_w > 0
    assert np.all(np.linalg.eigvalsh(pred.c_pred) > 0)
    post = trk.update(*meas[1])
    assert np.isfinite(post.nis) and np.all(np.linalg.eigvalsh(post.cov) > 0)
    assert np.trace(post.cov) < np.trace(pred.c_pred)
    if model == "imm":
        p = [post.extras[f"mode_prob_{m}"] for m in sc.tracker.imm_models.split(",")]
        assert sum(p) == pytest.approx(1.0)


@pytest.mark.parametrize("key,value", [("tracker.model", "ekf"), ("tracker.filter", "kf"),
                                       ("tracker.imm_models", "cv,cv"),
                                       ("tracker.imm_switch_prob", 0.0)])
def test_bad_tracker_key_is_one_clear_error(key, value):
    with pytest.raises(InputError, match=key.replace(".", r"\.")):
        SC.replace(**{key: value})
