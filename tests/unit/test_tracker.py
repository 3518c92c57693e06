"""EKF tracker (Sec. 3.3): the paper's equations, initialisation, channel prediction,
uncertainty bounds, and filter consistency on synthetic truths."""

import math

import numpy as np
import pytest

from isjc_cosim.isjc.physics.array import angles
from isjc_cosim.isjc.physics.channel import channel_vector
from isjc_cosim.isjc.tracking.calibration import default_gamma, track_fixed_beam
from isjc_cosim.evaluation.consistency import chi2_band
from isjc_cosim.isjc.sensing.measurement import (MEASUREMENT_SCALE, measurement_covariance,
                                                 measurement_function, measurement_jacobian)
from isjc_cosim.isjc.sensing.radar import RadarSensor
from isjc_cosim.isjc.interfaces import channel_error_samples
from isjc_cosim.isjc.tracking.filters import FILTERS, build_filter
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
    trk = build_filter(sc)
    sen = RadarSensor(sc)
    truths = cv_trajectory([110.0, -70.0, 120.0, 3.0, 21.0, 0.5], n, 1.0, sc.tracker.accel_psd, rng)
    w = np.full(16, math.sqrt(0.5 / 16))
    beta, snr = sen.measure(truths[0], w, rng)
    trk.initialise(beta, snr)
    return trk, sen, truths


def test_the_factory_builds_one_class_per_filter():
    for name, cls in FILTERS.items():
        trk = build_filter(SC.replace(**{"tracker.filter": name}))
        assert type(trk) is cls and trk.filter == name
    with pytest.raises(ValueError, match="unknown filter 'kf'"):
        build_filter(SC, filter="kf")


def test_iekf_of_one_step_is_the_ekf_bit_for_bit():
    """The IEKF's Gauss-Newton loop with one step is eqs. (13)-(16) at the prediction:
    the same floats as the EKF, slot by slot."""
    sc = SC.replace(**{"tracker.filter": "iekf", "tracker.iterations": 1})
    a, b = build_filter(sc), build_filter(sc, filter="ekf")
    assert (a.filter, b.filter) == ("iekf", "ekf")
    rng = np.random.default_rng(5)
    sen = RadarSensor(sc)
    truths = cv_trajectory([110.0, -70.0, 120.0, 3.0, 21.0, 0.5], 6, 1.0, sc.tracker.accel_psd, rng)
    w = np.full(16, math.sqrt(0.5 / 16))
    meas = [sen.measure(ts, w, rng) for ts in truths]
    pa, pb = a.initialise(*meas[0]), b.initialise(*meas[0])
    assert np.array_equal(pa.x, pb.x) and np.array_equal(pa.cov, pb.cov)
    for beta, snr in meas[1:]:
        qa, qb = a.predict(), b.predict()
        assert np.array_equal(qa.x, qb.x) and np.array_equal(qa.c_pred, qb.c_pred)
        pa, pb = a.update(beta, snr), b.update(beta, snr)
        assert np.array_equal(pa.x, pb.x) and np.array_equal(pa.cov, pb.cov)
        assert pa.nis == pb.nis and np.isfinite(pa.nis)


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
    trk = build_filter(SC.replace(**{"tracker.filter": "ekf"}))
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


@pytest.mark.parametrize("filt", ["ukf", "sukf"])
def test_anees_on_constant_velocity_truth_inside_chi2_band(filt):
    """Straight CV truth with the filter's own Q_alpha: the run-averaged NEES is consistent
    (the default ``ukf`` and the ``sukf`` on the echo's coordinates)."""
    sc = SC.replace(**{"tracker.filter": filt})
    n_runs, n_slots = 60, 25
    nees, nis = [], []
    for seed in range(n_runs):
        rng = np.random.default_rng(1000 + seed)
        # an eastbound pass 110 m south of the I-UAV, 110-370 m range, 22 m/s
        truths = cv_trajectory([-250.0, -110.0, 110.0, 22.0, 0.0, 0.0], n_slots, 1.0,
                               sc.tracker.accel_psd, rng)
        out = track_fixed_beam(sc, truths, rng, p_an_w=0.5)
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


# ---------------------------------------------------------------- the spherical filter

def test_spherical_frame_round_trip_and_line_of_sight_velocity():
    """to_spherical / from_spherical invert each other; a point due north at the I-UAV's
    height has azimuth 0 and elevation 0; a velocity along the line of sight is all v_r
    (what the Doppler of eq. (8) measures), one along east at azimuth 0 is all v_theta."""
    from isjc_cosim.isjc.tracking.spherical import from_spherical, to_spherical
    rng = np.random.default_rng(4)
    X = np.column_stack([QB + rng.uniform(-900, 900, (50, 3)) * [1, 1, 0.1],
                         rng.normal(0, 20, (50, 3)), rng.normal(0, 0.1, 50)])
    np.testing.assert_allclose(from_spherical(to_spherical(X, QB), QB), X, atol=1e-9)
    north = np.r_[QB + [0.0, 500.0, 0.0], 0.0, 22.0, 0.0]
    y = to_spherical(north, QB)
    np.testing.assert_allclose(y[:6], [500.0, 0.0, 0.0, 22.0, 0.0, 0.0], atol=1e-12)
    east = north.copy()
    east[3:] = [22.0, 0.0, 0.0]
    np.testing.assert_allclose(to_spherical(east, QB)[3:6], [0.0, 22.0, 0.0], atol=1e-12)
    # the Doppler of eq. (8) is 2 f_c v_r / c in the spherical state
    for x, yy in zip(X[:, :6], to_spherical(X, QB)):
        nu = measurement_function(x, QB, FC)[1]
        assert nu == pytest.approx(2 * FC * yy[3] / 299792458.0, rel=1e-10)


def test_spherical_jacobian_matches_the_analytic_derivatives():
    """d(range, azimuth, elevation)/dq: r/d, (r_y, -r_x, 0)/rho^2 and (e_z - r_z r/d^2)/rho;
    d(v_r, v_theta, v_phi)/dqdot: the transposed line-of-sight frame."""
    from isjc_cosim.isjc.tracking.spherical import los_frame, spherical_jacobian, to_spherical
    x = np.r_[QB + [310.0, -640.0, 55.0], 18.0, 9.0, -1.5]
    J = spherical_jacobian(x, QB)
    r = x[:3] - QB
    d, rho = np.linalg.norm(r), np.hypot(r[0], r[1])
    np.testing.assert_allclose(J[0, :3], r / d, rtol=1e-6)
    np.testing.assert_allclose(J[1, :3], [r[1] / rho ** 2, -r[0] / rho ** 2, 0.0], atol=1e-9)
    np.testing.assert_allclose(J[2, :3], (np.array([0, 0, 1.0]) - r[2] * r / d ** 2) / rho,
                               atol=1e-9)
    y = to_spherical(x, QB)
    np.testing.assert_allclose(J[3:6, 3:6], los_frame(y[1], y[2]).T, atol=1e-9)


def test_spherical_filter_not_overconfident_on_far_range_shell():
    """A CV truth 480-860 m out with the filter's own small process noise (q = 1e-4): the
    echo fixes the range to metres and the angle to ~0.1 rad, so the posterior is a curved
    shell.  The sukf's run-averaged NEES never rises above the 95 % band (the ENU ukf's
    climbs to 10.8 on this pass: the single Gaussian of a curved shell) and lies inside it
    in most slots after the burn-in."""
    q = 1e-4
    sc = SC.replace(**{"tracker.filter": "sukf", "tracker.accel_psd": q})
    n_runs = 40
    nees = []
    for seed in range(n_runs):
        rng = np.random.default_rng(500 + seed)
        truths = cv_trajectory([-500.0, 700.0, 150.0, 20.0, -8.0, 0.0], 30, 1.0, q, rng)
        nees.append(track_fixed_beam(sc, truths, rng, p_an_w=1.0)["nees"])
    anees = np.mean(nees, axis=0)[5:]
    lo, hi = chi2_band(6, n_runs)
    assert anees.max() < hi, (anees.max(), hi)
    assert np.mean((anees > lo) & (anees < hi)) >= 0.75


def _shell_closed_form(md, sd, mt, st, mp, sp):
    """Mean and covariance of d u(theta, phi) - q_b for independent Gaussian d, theta, phi:
    E[cos a] = exp(-s^2/2) cos m, E[cos^2 a] = (1 + exp(-2 s^2) cos 2m) / 2, ..."""
    def e1(mu, s, f):         # E[cos a], E[sin a]
        return math.exp(-s * s / 2) * f(mu)

    def e2(mu, s, sign):      # E[cos^2 a] (sign +1), E[sin^2 a] (-1)
        return 0.5 * (1 + sign * math.exp(-2 * s * s) * math.cos(2 * mu))

    ecp, esp = e1(mp, sp, math.cos), e1(mp, sp, math.sin)
    est, ect = e1(mt, st, math.sin), e1(mt, st, math.cos)
    mean = md * np.array([ecp * est, ecp * ect, esp])
    ed2 = md ** 2 + sd ** 2
    ec2p, es2p = e2(mp, sp, 1), e2(mp, sp, -1)
    es2t, ec2t = e2(mt, st, -1), e2(mt, st, 1)
    escp = 0.5 * math.exp(-2 * sp * sp) * math.sin(2 * mp)      # E[sin a cos a]
    esct = 0.5 * math.exp(-2 * st * st) * math.sin(2 * mt)
    second = ed2 * np.array([[ec2p * es2t, ec2p * esct, escp * est],
                             [ec2p * esct, ec2p * ec2t, escp * ect],
                             [escp * est, escp * ect, es2p]])
    return mean, second - np.outer(mean, mean)


def test_spherical_moments_match_closed_form_of_independent_angles():
    """With range and angles independent, E[d u] and E[(d u)(d u)^T] have closed forms.
    The quadrature mirror meets them to 1e-9 at the angular spread of a faint far echo;
    the sigma points at sqrt(n + lam) standard deviations miss the radial spread by ~2x."""
    from isjc_cosim.isjc.tracking.spherical import spherical_moments
    md, sd, mt, st, mp, sp = 1066.0, 12.0, 0.5, 0.3, -0.1, 0.25
    y = np.array([md, mt, mp, -22.0, 0.0, 0.0])
    P = np.diag([sd ** 2, st ** 2, sp ** 2, 15.0 ** 2, 30.0 ** 2, 30.0 ** 2])
    m, C = spherical_moments(y, P, QB)
    mean, cov = _shell_closed_form(md, sd, mt, st, mp, sp)
    np.testing.assert_allclose(m[:3] - QB, mean, rtol=1e-9)
    np.testing.assert_allclose(C[:3, :3], cov, atol=1e-9 * np.abs(cov).max())
    # an angle known exactly (a singular angle block) is a limit, not an error
    P[2, 2] = 0.0
    m0, C0 = spherical_moments(y, P, QB)
    mean0, cov0 = _shell_closed_form(md, sd, mt, st, mp, 0.0)
    np.testing.assert_allclose(C0[:3, :3], cov0, atol=1e-9 * np.abs(cov0).max())


def test_spherical_filter_hands_out_the_shells_exact_moments():
    """The sukf initialised from one echo that leaves the elevation to 0.3 rad holds
    independent range, azimuth and elevation; the ENU posterior it gives the allocator
    and the metrics is that shell's closed-form mean and covariance (the sigma points
    it used before miss the mean by 0.7 m)."""
    sc = SC.replace(**{"tracker.filter": "sukf"})
    trk = build_filter(sc)
    truth = np.r_[QB + [-1000.0, 300.0, 20.0], 20.0, 0.0, 0.0]
    snr = trk.consts.c_phi / 0.3 ** 2          # elevation std 0.3 rad: a curved shell
    post = trk.initialise(measurement_function(truth, QB, FC), snr)
    sd = np.sqrt(np.diag(trk.Pys))
    assert np.all(np.isfinite(post.cov)) and sd[2] == pytest.approx(0.3)
    mean, cov = _shell_closed_form(trk.ys[0], sd[0], trk.ys[1], sd[1], trk.ys[2], sd[2])
    np.testing.assert_allclose(post.x[:3] - QB, mean, rtol=1e-9)
    np.testing.assert_allclose(post.cov[:3, :3], cov, atol=1e-8 * np.abs(cov).max())


def test_spherical_moments_agree_with_monte_carlo_for_a_correlated_state():
    """Correlated range, angles, line-of-sight velocity and an extra state: the mirror's
    mean and covariance agree with 400 000 draws through from_spherical within four
    standard errors of the draws."""
    from isjc_cosim.isjc.tracking.spherical import from_spherical, spherical_moments
    rng = np.random.default_rng(7)
    y = np.array([820.0, -2.6, 0.15, 12.0, -3.0, 1.0, 0.04])
    sd = np.array([9.0, 0.2, 0.15, 6.0, 20.0, 20.0, 0.05])
    R = np.corrcoef(rng.standard_normal((7, 30)))
    P = R * np.outer(sd, sd)
    m, C = spherical_moments(y, P, QB)
    X = from_spherical(rng.multivariate_normal(y, P, 400_000), QB)
    n = len(X)
    se_m = X.std(0) / math.sqrt(n)
    np.testing.assert_array_less(np.abs(m - X.mean(0)), 4 * se_m)
    d = X - X.mean(0)
    Cm = d.T @ d / n
    se_c = np.sqrt(np.einsum("ki,kj->ij", d ** 2, d ** 2) / n - Cm ** 2) / math.sqrt(n)
    np.testing.assert_array_less(np.abs(C - Cm), 4 * se_c + 1e-9)
