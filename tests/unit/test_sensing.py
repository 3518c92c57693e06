"""Measurement model g (eq. 8), Jacobian, Q_beta, Fisher term (eq. 18), C4's SNR, sensor."""

import math

import cvxpy as cp
import numpy as np
import pytest

from isjc_cosim.errors import InputError
from isjc_cosim.isjc.physics.array import angles, upa_steering
from isjc_cosim.isjc.sensing.information import (fisher_per_snr, posterior_covariance,
                                                 posterior_mse, required_snr)
from isjc_cosim.isjc.sensing.measurement import (MEASUREMENT_SCALE, SPEED_OF_LIGHT,
                                                 SensingConstants, measurement_covariance,
                                                 measurement_function, measurement_jacobian)
from isjc_cosim.isjc.sensing.radar import RadarSensor
from isjc_cosim.isjc.tracking.calibration import c4_steady_state
from isjc_cosim.isjc.tracking.motion import process_covariance, transition_matrix
from isjc_cosim.scenario import Scenario
from isjc_cosim.truth import TruthState

SC = Scenario()
QB = np.array(SC.geometry.iuav_enu)
FC = SC.sensing.fc_hz
PAPER = SensingConstants.named("paper", SC)


def _random_state(rng):
    ang = rng.uniform(-np.pi, np.pi)
    r = rng.uniform(50, 400)
    return np.array([r * math.sin(ang), r * math.cos(ang), rng.uniform(60, 150),
                     *rng.uniform(-25, 25, 3)])


def test_measurement_function_eq8():
    x = np.array([30.0, 40.0, 220.0, 5.0, -3.0, 2.0])
    g = measurement_function(x, QB, FC)
    r = x[:3] - QB
    d = np.linalg.norm(r)
    assert g[0] == pytest.approx(2 * d / SPEED_OF_LIGHT)
    assert g[1] == pytest.approx(2 * (x[3:] @ r) * FC / (SPEED_OF_LIGHT * d))
    assert g[2:4] == pytest.approx([0.6, 0.8])
    assert g[4] == pytest.approx(r[2] / d)
    th, ph, _ = angles(QB, x[:3])
    assert g[2:] == pytest.approx([math.sin(th), math.cos(th), math.sin(ph)])


def test_jacobian_matches_finite_differences():
    rng = np.random.default_rng(11)
    for _ in range(25):
        x = _random_state(rng)
        G = measurement_jacobian(x, QB, FC)
        Gfd = np.zeros_like(G)
        for j in range(6):
            h = 1e-4 * max(1.0, abs(x[j]))
            e = np.zeros(6)
            e[j] = h
            Gfd[:, j] = (measurement_function(x + e, QB, FC)
                         - measurement_function(x - e, QB, FC)) / (2 * h)
        rel = np.linalg.norm(G - Gfd, axis=1) / np.linalg.norm(G, axis=1)
        assert np.all(rel < 1e-6), rel


def test_covariance_block_is_rank_one_tangent_and_fisher_is_pinv():
    rng = np.random.default_rng(12)
    for _ in range(10):
        x = _random_state(rng)
        snr = 10 ** rng.uniform(-3, 0)
        Q = measurement_covariance(x, snr, PAPER, QB)
        blk = Q[2:4, 2:4]
        assert abs(np.linalg.det(blk)) < 1e-12 * np.trace(blk) ** 2
        th, ph, _ = angles(QB, x[:3])
        # noise along the tangent d(sin, cos)/d theta = (cos, -sin)
        assert blk[0, 1] == pytest.approx(-math.sin(th) * math.cos(th) * PAPER.c_theta / snr)
        assert Q[4, 4] == pytest.approx(math.cos(ph) ** 2 * PAPER.c_phi / snr)
        G = measurement_jacobian(x, QB, FC)
        # pseudo-inverse in scaled units (well conditioned), then back: invariant
        S = np.diag(MEASUREMENT_SCALE)
        Qs = S @ (Q * snr) @ S
        J_ref = (S @ G).T @ np.linalg.pinv(Qs, rcond=1e-10, hermitian=True) @ (S @ G)
        J = fisher_per_snr(x, QB, PAPER, FC)
        assert np.allclose(J, J_ref, rtol=1e-7, atol=1e-9 * np.abs(J).max())
        assert np.linalg.matrix_rank(J, tol=1e-10 * np.abs(J).max()) == 4


def test_posterior_covariance_is_eq14():
    rng = np.random.default_rng(13)
    x = _random_state(rng)
    A = rng.standard_normal((6, 6))
    C = A @ A.T + np.eye(6)
    J = fisher_per_snr(x, QB, PAPER, FC)
    for s in (1e-3, 0.1, 10.0):
        ref = np.linalg.inv(np.linalg.inv(C) + s * J)
        assert np.allclose(posterior_covariance(C, J, s), ref, rtol=1e-8, atol=1e-10)
        assert posterior_mse(C, J, s) == pytest.approx(np.trace(ref), rel=1e-9)


def _random_instance(rng):
    """A prediction covariance C_pred = F C F^T + Q_alpha after a random sensing history."""
    x = _random_state(rng)
    J = fisher_per_snr(x, QB, PAPER, FC)
    A = rng.standard_normal((6, 6)) * np.sqrt(rng.uniform(2, 40, 6))
    C = posterior_covariance(A @ A.T + 0.5 * np.eye(6), J, 10 ** rng.uniform(-4, -1))
    F = transition_matrix(1.0)
    return F @ C @ F.T + process_covariance(1.0, rng.uniform(0.5, 4)), J


def test_required_snr_meets_c4_with_equality_and_limits():
    rng = np.random.default_rng(14)
    n_finite = 0
    for _ in range(30):
        C, J = _random_instance(rng)
        m = rng.uniform(5, 26)
        s = required_snr(C, J, m)
        if s == 0.0:
            assert np.trace(C) <= m
        elif math.isinf(s):
            assert posterior_mse(C, J, 1e12) > m       # unattainable even for huge SNR
        else:
            n_finite += 1
            assert posterior_mse(C, J, s) == pytest.approx(m, rel=1e-8)
            assert posterior_mse(C, J, 0.99 * s) > m
    assert n_finite >= 10
    assert required_snr(np.eye(6), J, 14.0) == 0.0          # C4 holds without sensing


def test_required_snr_agrees_with_c5_lmi_in_cvxpy():
    """C4 via C5: [[C^-1 + s J, e_i], [e_i^T, t_i]] >= 0, sum t_i <= MSE_max; minimise s."""
    rng = np.random.default_rng(15)
    checked = 0
    while checked < 4:
        C, J = _random_instance(rng)
        m = 14.0
        s_ref = required_snr(C, J, m)
        if not (0 < s_ref < math.inf):
            continue
        k = 1.0 / np.linalg.eigvalsh(J).max()        # scale s for the solver only
        s = cp.Variable(nonneg=True)
        t = cp.Variable(6)
        Ci = np.linalg.inv(C)
        cons = [cp.sum(t) <= m]
        for i in range(6):
            e = np.zeros((6, 1))
            e[i] = 1.0
            M = cp.bmat([[Ci + s * (J * k), e], [e.T, cp.reshape(t[i], (1, 1), order="C")]])
            cons.append(0.5 * (M + M.T) >> 0)
        cp.Problem(cp.Minimize(s), cons).solve(solver=cp.CLARABEL)
        assert s.value * k == pytest.approx(s_ref, rel=1e-4)
        checked += 1


def test_crb_constants_match_numerical_fisher_information():
    crb = SensingConstants.named("crb", SC)
    B, G = SC.sensing.bandwidth_hz, SC.system.g_mf
    # delay: flat spectrum of width B sampled finely -> B_rms^2 = B^2 / 12
    f = np.linspace(-B / 2, B / 2, 200001)
    b_rms2 = np.mean(f ** 2)
    assert crb.c_tau == pytest.approx(1 / (8 * math.pi ** 2 * b_rms2), rel=1e-4)
    # Doppler: complex exponential over N = G_MF samples at rate B, unknown phase
    n = np.arange(int(G))
    fisher_per_eta = 2 * (2 * math.pi / B) ** 2 * np.sum((n - n.mean()) ** 2)   # eta = SNR / N
    assert crb.c_nu == pytest.approx(G / fisher_per_eta, rel=1e-3)
    # direction cosine u_x of the 4x4 array with unknown complex gain, SNR = M |b|^2 / sigma^2
    a0 = upa_steering(0.3, 0.2, 4, 4)
    mx = np.repeat(np.arange(4), 4).astype(float)
    da = 1j * math.pi * mx * a0
    fisher = 2 / 16 * (np.vdot(da, da).real - abs(np.vdot(a0, da)) ** 2 / 16)
    assert crb.c_theta == pytest.approx(1 / fisher, rel=1e-9)
    paper = SensingConstants.named("paper", SC)
    assert paper.c_tau == pytest.approx(SC.sensing.paper_scale * crb.c_tau)
    with pytest.raises(InputError):
        SensingConstants.named("nope", SC)


def test_paper_set_makes_c4_bind_in_default_geometry():
    """At 150 m (alt 110 m, 22 m/s) C4 needs sensing power inside (0, p_max) for every
    MSE_max in [5, 26], and a larger MSE_max needs less (frees power)."""
    need = []
    for m in (5, 10, 14, 20, 26):
        r = c4_steady_state(SC, [90.0, 120.0, 110.0], [17.6, -13.2, 0.0], m)
        assert 0 < r["s_min"] < r["s_max"]
        need.append(r["p_needed_w"])
    assert np.all(np.diff(need) < 0)
    crb = SensingConstants.named("crb", SC)
    r = c4_steady_state(SC, [90.0, 120.0, 110.0], [17.6, -13.2, 0.0], 26, consts=crb)
    assert r["s_min"] > r["s_max"]                    # the CRB set cannot meet C4 there


def test_radar_sensor_draws_q_beta_at_true_snr():
    rng = np.random.default_rng(16)
    sen = RadarSensor(SC)
    x = np.array([70.0, -120.0, 90.0, 10.0, 15.0, -1.0])
    ts = TruthState(t_s=0.0, pos_enu=x[:3], vel_enu=x[3:])
    th, ph, d = angles(QB, x[:3])
    w = upa_steering(th + 0.05, ph, 4, 4) / 4 * math.sqrt(0.5)
    draws = []
    for _ in range(5000):
        beta, snr = sen.measure(ts, w, rng)
        draws.append(beta)
    draws = np.array(draws)
    a = upa_steering(th, ph, 4, 4)
    expect = (SC.system.rcs_m2 * SC.system.beta0 ** 2 * SC.system.g_mf * 16 * abs(np.vdot(a, w)) ** 2
              / (16 * math.pi * SC.system.sigma_b2_w * d ** 4))
    assert snr == pytest.approx(expect, rel=1e-12)
    Q = measurement_covariance(x, snr, sen.consts, QB)
    S = np.diag(MEASUREMENT_SCALE)
    emp = np.cov((draws * MEASUREMENT_SCALE).T)
    ref = S @ Q @ S
    assert np.allclose(draws.mean(0), measurement_function(x, QB, FC),
                       atol=4 * np.sqrt(np.diag(Q) / 5000).max() + 1e-18)
    d_ = np.sqrt(np.diag(ref))
    assert np.allclose(emp / np.outer(d_, d_), ref / np.outer(d_, d_), atol=0.05)
