"""The calibrated channel-uncertainty bound (isjc_cosim.isjc.tracking.coverage).

An overconfident Gaussian tracker, simulated exactly: the truth is drawn from
N(x_pred, k C_pred) while the tracker reports C_pred, and a position fix updates it by
the Kalman equations with the reported covariances.  The ``mc`` ball then misses far more
than 5 % of the time; the calibrated ball, which sees only the predictions and the
posteriors, must hold the true channel in at least ``coverage`` - 0.03 of the slots.
With k = 1 (a consistent tracker) it must stay the ``mc`` ball.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from isjc_cosim.isjc.physics.channel import channel_vector
from isjc_cosim.isjc.tracking.coverage import (MAX_INFLATION, THETA_MIN, CalibratedBound,
                                      normalised_state_innovation)
from isjc_cosim.isjc.interfaces import ChannelSide, Posterior, Prediction
from isjc_cosim.scenario import Scenario


def _stream(k: float, slots: int = 300, seed: int = 3):
    """(coverage of mc, coverage of calibrated, median sigma_h^2 ratio cal / mc) over a
    stream of predictions of an E-UAV 250 m out whose error is k times overconfident."""
    sc = Scenario().replace(**{"tracker.uncertainty_bound": "calibrated"})
    side = ChannelSide(sc, rng=np.random.default_rng(1))
    cal = CalibratedBound(side)
    rng = np.random.default_rng(seed)
    s = sc.system
    C = np.diag([25.0, 25.0, 9.0, 4.0, 4.0, 4.0])            # reported C_e[n|n-1]
    R = np.diag([100.0, 100.0, 100.0])                        # position fix noise (true)
    H = np.hstack([np.eye(3), np.zeros((3, 3))])
    K = C @ H.T @ np.linalg.inv(H @ C @ H.T + R)
    C_post = (np.eye(6) - K @ H) @ C
    in_mc, in_cal, ratio = [], [], []
    for n in range(slots):
        x = np.array([-150.0 + 0.5 * n, 200.0, 120.0, 20.0, 0.0, 0.0])
        truth = x + np.linalg.cholesky(k * C) @ rng.standard_normal(6)
        pred = side.complete(Prediction(x=x, c_pred=C))
        got = cal.calibrate(pred)
        err = float(np.sum(np.abs(channel_vector(side.q_b, truth[:3], s.beta0, s.tx_array)
                                  - pred.h_be_hat) ** 2))
        in_mc.append(err <= pred.sigma_h2)
        in_cal.append(err <= got.sigma_h2)
        ratio.append(got.sigma_h2 / pred.sigma_h2)
        z = truth[:3] + rng.multivariate_normal(np.zeros(3), R)
        cal.observe(Posterior(x=x + K @ (z - x[:3]), cov=C_post))
    return np.mean(in_mc), np.mean(in_cal), float(np.median(ratio))


def test_calibrated_ball_keeps_its_coverage_and_widens_only_where_it_must():
    """k = 9: the tracker's own ball breaks its 95 %, the calibrated one holds it; k = 1
    (consistent): the calibrated ball holds it too, widened a small fraction as much."""
    mc9, cal9, ratio9 = _stream(k=9.0)
    mc1, cal1, ratio1 = _stream(k=1.0)
    assert mc9 < 0.8
    for cal in (cal9, cal1):
        assert cal >= 0.95 - 0.03
    assert cal1 >= mc1 and 1.0 <= ratio1 < ratio9 / 10


def test_normalised_state_innovation_is_the_nis_of_a_kalman_update():
    """(x - x_pred)^T (C_pred - C)^+ (x - x_pred) = y^T S^-1 y for x = x_pred + K y."""
    rng = np.random.default_rng(0)
    A = rng.standard_normal((6, 6))
    P = A @ A.T + np.eye(6)
    H = rng.standard_normal((4, 6))
    S = H @ P @ H.T + np.eye(4)
    K = P @ H.T @ np.linalg.inv(S)
    y = rng.standard_normal(4)
    q, r = normalised_state_innovation(np.zeros(6), P, K @ y, P - K @ S @ K.T)
    assert r == 4 and q == pytest.approx(float(y @ np.linalg.solve(S, y)), rel=1e-6)
    assert math.isnan(normalised_state_innovation(np.zeros(6), P, np.zeros(6), P)[0])


def test_conformal_level_rises_with_misses_never_narrows_and_skips_a_missing_echo():
    sc = Scenario().replace(**{"tracker.uncertainty_bound": "calibrated"})
    side = ChannelSide(sc, rng=np.random.default_rng(1))
    cal = CalibratedBound(side, method="conformal")
    x, C = np.array([100.0, 200.0, 120.0, 0, 0, 0]), np.eye(6)
    pred = side.complete(Prediction(x=x, c_pred=C))
    for _ in range(50):                    # posteriors on the prediction: no miss at all
        assert cal.calibrate(pred).sigma_h2 == pred.sigma_h2          # never below mc
        cal.observe(Posterior(x=x, cov=0.01 * C))
    assert cal.theta == THETA_MIN and cal.conformal_factor() == 1.0
    alpha, rate = 1.0 - sc.tracker.coverage, sc.tracker.calibration_rate
    for _ in range(20):                    # posteriors 40 m off: the ball widens until
        before = cal.theta                 # it holds them (the ACI step, eta (m - alpha))
        cal.calibrate(pred)
        m = cal.observe(Posterior(x=x + np.r_[40.0, 0, 0, 0, 0, 0], cov=0.01 * C))[
            "bound_miss_proxy"]
        assert cal.theta == pytest.approx(float(np.clip(before + rate * (m - alpha), THETA_MIN,
                                                        math.log(MAX_INFLATION))))
    assert cal.theta > 0 and cal.calibrate(pred).sigma_h2 > pred.sigma_h2
    theta = cal.theta
    cal.calibrate(pred)
    state = cal.observe(Posterior(x=x, cov=C))  # no echo: the posterior is the prediction
    assert math.isnan(state["bound_miss_proxy"]) and cal.theta == theta
