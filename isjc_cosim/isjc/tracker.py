"""E-UAV tracking by an extended Kalman filter (paper Sec. 3.3) on filterpy.

State alpha_e = [q; qdot] (ENU m, m/s).  Constant-velocity transition F (eq. 10) with
{F}_{1,4} = {F}_{2,5} = {F}_{3,6} = delta; Q_alpha the white-acceleration model,
filterpy's ``Q_discrete_white_noise(dim=2, dt=delta, var=q/delta, block_size=3,
order_by_dim=False)`` (q = ``tracker.accel_psd``: velocity variance q delta per slot).

Measurement update in the 4-dimensional range of Q_beta (see
:mod:`isjc_cosim.isjc.sensing`): z = T^T S beta with S = ``MEASUREMENT_SCALE`` and
T = [e_tau, e_nu, (0,0,cos theta,-sin theta,0), e_sinphi] at the predicted state,
i.e. eqs. (13)-(16) with S^+ in place of S^-1 for the rank-deficient Q_beta.
"""

from __future__ import annotations

import math

import numpy as np
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import ExtendedKalmanFilter

from .array import angles, upa_steering
from .channel import channel_vector, mf_snr_per_w
from .consistency import nees, nis, squared_error
from .sensing import (MEASUREMENT_SCALE, SPEED_OF_LIGHT, RadarSensor, SensingConstants,
                      covariance_factor, fisher_per_snr, measurement_covariance,
                      measurement_function, measurement_jacobian, posterior_covariance,
                      posterior_mse, required_snr)


def transition_matrix(delta: float) -> np.ndarray:
    """F of eq. (10): I_6 with delta at (1,4), (2,5), (3,6)."""
    F = np.eye(6)
    F[0, 3] = F[1, 4] = F[2, 5] = delta
    return F


def process_covariance(delta: float, accel_psd: float) -> np.ndarray:
    """Q_alpha of eq. (10): white acceleration, state order [q; qdot] (order_by_dim=False)."""
    return Q_discrete_white_noise(dim=2, dt=delta, var=accel_psd / delta, block_size=3,
                                  order_by_dim=False)


def range_projection(alpha, q_b) -> np.ndarray:
    """T (5, 4): orthonormal basis of the range of Q_beta at ``alpha`` (tangent of (sin, cos))."""
    r = np.asarray(alpha, float)[:3] - np.asarray(q_b, float)
    rho = math.hypot(r[0], r[1])
    s, c = r[0] / rho, r[1] / rho
    T = np.zeros((5, 4))
    T[0, 0] = T[1, 1] = T[4, 3] = 1.0
    T[2, 2], T[3, 2] = c, -s
    return T


def channel_error_samples(x, c, q_b, beta0, tx_array, z) -> np.ndarray:
    """||h_be(alpha_i) - h_be(x)||^2 for alpha_i = x + L z_i, L L^T = C (positions only)."""
    L = covariance_factor(c)
    pos = x[:3] + z @ L[:3, :].T
    h0 = channel_vector(q_b, x[:3], beta0, tx_array)
    dh = channel_vector(q_b, pos, beta0, tx_array) - h0
    return np.sum(np.abs(dh) ** 2, axis=-1)


class EUAVTracker:
    """EKF tracker of the E-UAV (Sec. 3.3) seeing only measurements.

    Parameters
    ----------
    scenario : :class:`isjc_cosim.scenario.Scenario`
    consts : sensing constants (default from the scenario).
    rng : numpy Generator for the Monte-Carlo uncertainty bound's draws (fixed once:
        common random numbers across slots); default seeded from ``scenario.seed``.

    Slot order (paper Fig. 2): ``predict()`` -> allocation uses ``x_pred``, ``c_pred``,
    ``predicted_channel()``, ``channel_uncertainty()``, ``fisher_per_snr()`` ->
    transmit -> ``update(beta, snr)``.
    """

    def __init__(self, scenario, consts: SensingConstants | None = None,
                 rng: np.random.Generator | None = None):
        self.scenario = scenario
        self.consts = consts or SensingConstants.from_scenario(scenario)
        sy, tp = scenario.system, scenario.tracker
        self.params = tp
        self.q_b = np.asarray(scenario.geometry.iuav_enu, float)
        self.fc = scenario.sensing.fc_hz
        self.delta = sy.slot_s
        self.beta0 = sy.beta0
        self.tx_array = tuple(sy.tx_array)
        self.m_r = int(sy.rx_array[0] * sy.rx_array[1])
        self._link = (sy.beta0, sy.rcs_m2, sy.g_mf, self.m_r, sy.sigma_b2_w)
        self.ekf = ExtendedKalmanFilter(dim_x=6, dim_z=4)
        self.ekf.F = transition_matrix(self.delta)
        self.ekf.Q = process_covariance(self.delta, tp.accel_psd)
        rng = rng if rng is not None else np.random.default_rng(scenario.seed)
        self._z_mc = rng.standard_normal((tp.mc_samples, 6))
        self.gamma = np.asarray(tp.gamma, float)
        self.initialised = False
        self.y = None           # last reduced innovation (scaled units)
        self.S = None           # its covariance

    # ------------------------------------------------------------------ state
    @property
    def x(self) -> np.ndarray:
        """alpha_hat_e[n] (after update) or the prediction (after predict)."""
        return np.asarray(self.ekf.x, float).ravel()

    @property
    def P(self) -> np.ndarray:
        return np.asarray(self.ekf.P, float)

    x_pred = property(lambda self: np.asarray(self.ekf.x_prior, float).ravel(),
                      doc="alpha_hat_e[n|n-1] = F alpha_hat_e[n-1] (Sec. 3.3)")
    c_pred = property(lambda self: np.asarray(self.ekf.P_prior, float),
                      doc="C_e[n|n-1], eq. (11)")

    # ------------------------------------------------------------------ init
    def initialise(self, beta, snr: float | None = None) -> None:
        """Initial state from the first measurement by inverting g (eq. 8).

        d = c tau / 2, theta = atan2(sin, cos), phi = arcsin(sin phi), radial speed
        c nu / (2 f_c) along the line of sight; cross-range velocity 0 with std
        ``tracker.init_vel_std_mps``.  Position covariance: the measurement covariance
        mapped through the inverse (linearised); with ``snr=None`` an isotropic
        ``tracker.init_pos_std_m``.
        """
        beta = np.asarray(beta, float)
        d = SPEED_OF_LIGHT * beta[0] / 2.0
        theta = math.atan2(beta[2], beta[3])
        phi = math.asin(max(-1.0, min(1.0, beta[4])))
        u = np.array([math.cos(phi) * math.sin(theta), math.cos(phi) * math.cos(theta),
                      math.sin(phi)])
        q = self.q_b + d * u
        vr = SPEED_OF_LIGHT * beta[1] / (2.0 * self.fc)
        x = np.concatenate([q, vr * u])
        P = np.zeros((6, 6))
        sv2 = self.params.init_vel_std_mps ** 2
        if snr is None:
            P[:3, :3] = self.params.init_pos_std_m ** 2 * np.eye(3)
            svr2 = sv2
        else:
            c = self.consts
            dq = np.column_stack([
                u,
                d * np.array([math.cos(phi) * math.cos(theta), -math.cos(phi) * math.sin(theta), 0.0]),
                d * np.array([-math.sin(phi) * math.sin(theta), -math.sin(phi) * math.cos(theta),
                              math.cos(phi)])])
            var = np.array([(SPEED_OF_LIGHT / 2) ** 2 * c.c_tau, c.c_theta, c.c_phi]) / snr
            P[:3, :3] = dq @ np.diag(var) @ dq.T
            svr2 = (SPEED_OF_LIGHT / (2 * self.fc)) ** 2 * c.c_nu / snr
        P[3:, 3:] = svr2 * np.outer(u, u) + sv2 * (np.eye(3) - np.outer(u, u))
        self.ekf.x = x
        self.ekf.P = P
        self.ekf.x_prior, self.ekf.P_prior = x.copy(), P.copy()
        self.ekf.x_post, self.ekf.P_post = x.copy(), P.copy()
        self.initialised = True

    # ------------------------------------------------------------------ predict
    def predict(self) -> None:
        """alpha_hat[n|n-1] = F alpha_hat[n-1]; C[n|n-1] = F C[n-1] F^T + Q_alpha (eq. 11)."""
        self.ekf.predict()

    def predicted_channel(self) -> np.ndarray:
        """h_be[n|n-1] = beta0 / d_hat A(theta_hat, phi_hat), eq. (12)."""
        return channel_vector(self.q_b, self.x_pred[:3], self.beta0, self.tx_array)

    def predicted_steering(self) -> np.ndarray:
        """A_tx(theta_hat, phi_hat) at the prediction: the a in eq. (7)'s |a^H w_e|^2."""
        theta, phi, _ = angles(self.q_b, self.x_pred[:3])
        return upa_steering(theta, phi, *self.tx_array)

    def predicted_snr_per_w(self) -> float:
        """kappa of eq. (7) at the predicted distance: SNR = kappa |a^H w_e|^2."""
        _, _, d = angles(self.q_b, self.x_pred[:3])
        return float(mf_snr_per_w(d, *self._link))

    def channel_uncertainty(self, method: str | None = None) -> float:
        """sigma_h^2 with ||Delta h_be[n|n-1]||^2 <= sigma_h^2 (Sec. 3.3).

        ``gamma``: the paper's ||gamma^H C_e[n|n-1]||^2 with the fitted gamma.
        ``mc``: the ``tracker.mc_quantile`` quantile of ||h_be(alpha) - h_be(x_pred)||^2
        over ``mc_samples`` draws alpha ~ N(x_pred, C_pred) (fixed seeded draws).
        Default: ``tracker.uncertainty_bound``.
        """
        method = method or self.params.uncertainty_bound
        if method == "gamma":
            return float(np.sum((self.gamma @ self.c_pred) ** 2))
        if method == "mc":
            e = channel_error_samples(self.x_pred, self.c_pred, self.q_b, self.beta0,
                                      self.tx_array, self._z_mc)
            return float(np.quantile(e, self.params.mc_quantile))
        raise ValueError(f"unknown uncertainty bound {method!r}")

    def fisher_per_snr(self) -> np.ndarray:
        """J at the prediction: C_hat^-1 = C_pred^-1 + SNR J (eq. 18)."""
        return fisher_per_snr(self.x_pred, self.q_b, self.consts, self.fc)

    def predicted_posterior_covariance(self, snr: float) -> np.ndarray:
        """C_hat_e[n] of eq. (18) for a planned sensing SNR."""
        return posterior_covariance(self.c_pred, self.fisher_per_snr(), snr)

    def predicted_mse(self, snr: float) -> float:
        """Tr(C_hat_e[n]) (C4's left side) for a planned sensing SNR."""
        return posterior_mse(self.c_pred, self.fisher_per_snr(), snr)

    def required_snr(self, mse_max: float) -> float:
        """Smallest sensing SNR meeting C4 this slot (inf if none)."""
        return required_snr(self.c_pred, self.fisher_per_snr(), mse_max)

    # ------------------------------------------------------------------ update
    def _reduced(self, snr):
        T = range_projection(self.x, self.q_b)
        A = T.T * MEASUREMENT_SCALE[None, :]          # (4, 5) = T^T S
        R = A @ measurement_covariance(self.x, snr, self.consts, self.q_b) @ A.T
        return A, R

    def update(self, beta, snr: float) -> None:
        """EKF update, eqs. (13)-(16), with measurement beta_e[n] (physical units).

        ``snr`` is the MF output SNR of this slot's echo (the MF peak gives it); Q_beta is
        evaluated at the predicted angles.  A NaN measurement or snr <= 0 skips the update.
        """
        beta = np.asarray(beta, float)
        if not snr > 0 or not np.all(np.isfinite(beta)):
            self.ekf.x_post, self.ekf.P_post = self.ekf.x.copy(), self.ekf.P.copy()
            self.y = self.S = None
            return
        A, R = self._reduced(snr)
        z = A @ beta
        x_prior, p_prior = self.x.copy(), self.P.copy()
        xi = x_prior
        for _ in range(max(1, int(self.params.iterations))):
            # linearise at x_i (x_0 = prediction: the plain EKF of eqs. 10-13); filterpy
            # evaluates both callbacks at the prior, giving the Gauss-Newton (IEKF) step
            # x_pred + K_i (z - g(x_i) - G_i (x_pred - x_i)).
            Gi = A @ measurement_jacobian(xi, self.q_b, self.fc)
            gi = A @ measurement_function(xi, self.q_b, self.fc)
            self.ekf.x, self.ekf.P = x_prior.copy(), p_prior.copy()
            self.ekf.update(z, HJacobian=lambda x, Gi=Gi: Gi,
                            Hx=lambda x, Gi=Gi, gi=gi, xi=xi: gi + Gi @ (x - xi), R=R)
            xi = self.x.copy()
        self.y = np.asarray(self.ekf.y, float).ravel()
        self.S = np.asarray(self.ekf.S, float)

    # ------------------------------------------------------------------ metrics
    def metrics(self, x_true) -> dict:
        """Squared error, NEES (6 dof) and NIS (4 dof) of the current posterior."""
        out = {"sq_err": squared_error(self.x, x_true), "nees": nees(self.x, self.P, x_true),
               "post_mse": float(np.trace(self.P))}
        out["nis"] = nis(self.y, self.S) if self.y is not None else float("nan")
        return out


# ------------------------------------------------------------------ calibration helpers
def c4_steady_state(scenario, q_e, v_e, mse_max: float, consts: SensingConstants | None = None,
                    n_slots: int = 40, p_cap_w: float | None = None) -> dict:
    """Covariance recursion (eqs. 11, 14) at a frozen geometry under the C4-binding policy.

    Each slot the sensing SNR is the smallest meeting C4, :func:`required_snr`, capped at
    the SNR of the whole power on a perfect beam (16 p_max kappa).  Returns the final
    slot's required SNR ``s_min``, the cap ``s_max``, the AN power a perfectly aimed MRT
    beam needs (``p_needed_w``), and Tr(C_pred), Tr(C_hat).  Used for the calibration of
    the ``paper`` set (docs/calibration.md).
    """
    consts = consts or SensingConstants.from_scenario(scenario)
    sy = scenario.system
    q_b = np.asarray(scenario.geometry.iuav_enu, float)
    x = np.concatenate([np.asarray(q_e, float), np.asarray(v_e, float)])
    F = transition_matrix(sy.slot_s)
    Q = process_covariance(sy.slot_s, scenario.tracker.accel_psd)
    J = fisher_per_snr(x, q_b, consts, scenario.sensing.fc_hz)
    _, _, d = angles(q_b, x[:3])
    m_t = int(sy.tx_array[0] * sy.tx_array[1])
    kappa = float(mf_snr_per_w(d, sy.beta0, sy.rcs_m2, sy.g_mf,
                               int(sy.rx_array[0] * sy.rx_array[1]), sy.sigma_b2_w))
    s_max = kappa * m_t * (sy.p_max_w if p_cap_w is None else p_cap_w)
    C = np.diag([100.0] * 3 + [900.0] * 3)
    s = 0.0
    for _ in range(n_slots):
        Cp = F @ C @ F.T + Q
        s = required_snr(Cp, J, mse_max)
        C = posterior_covariance(Cp, J, min(s, s_max))
    return {"s_min": s, "s_max": s_max, "p_needed_w": s / (kappa * m_t),
            "tr_pred": float(np.trace(Cp)), "tr_post": float(np.trace(C)), "range_m": float(d)}


def mrt_beam(a_tx, p_w: float) -> np.ndarray:
    """Maximum-ratio AN beam sqrt(p) a / ||a|| (the paper's AN-only fallback, Sec. 4.2)."""
    return a_tx / np.linalg.norm(a_tx) * math.sqrt(p_w)


def track_fixed_beam(scenario, truths, rng: np.random.Generator, *, p_an_w: float = 0.5,
                     consts: SensingConstants | None = None, keep_cov: bool = False) -> dict:
    """Track a truth sequence with an MRT AN beam of ``p_an_w`` on the predicted E-UAV.

    The stand-in for the allocator in tracking studies: slot 0 initialises from a
    measurement with the beam on the true direction (acquisition), later slots aim at
    alpha_hat[n|n-1].  Returns per-slot arrays: t, x, x_true, sq_err, nees, nis, snr,
    post_mse, pred_mse (and x_pred, c_pred, P with ``keep_cov``).
    """
    sensor = RadarSensor(scenario, consts)
    trk = EUAVTracker(scenario, sensor.consts, rng=np.random.default_rng(rng.integers(2**63)))
    rows = {k: [] for k in ("t", "x", "x_true", "sq_err", "nees", "nis", "snr", "post_mse",
                            "pred_mse", "x_pred", "c_pred", "P")}
    for i, ts in enumerate(truths):
        if i == 0:
            theta, phi, _ = angles(trk.q_b, ts.pos_enu)
            beta, snr = sensor.measure(ts, mrt_beam(upa_steering(theta, phi, *trk.tx_array),
                                                    p_an_w), rng)
            trk.initialise(beta, snr)
            pred_mse = float("nan")
        else:
            trk.predict()
            rows["x_pred"].append(trk.x_pred)
            rows["c_pred"].append(trk.c_pred)
            pred_mse = float(np.trace(trk.c_pred))
            beta, snr = sensor.measure(ts, mrt_beam(trk.predicted_steering(), p_an_w), rng)
            trk.update(beta, snr)
        m = trk.metrics(ts.state)
        for k in ("sq_err", "nees", "nis", "post_mse"):
            rows[k].append(m[k])
        rows["t"].append(ts.t_s)
        rows["x"].append(trk.x)
        rows["x_true"].append(ts.state)
        rows["snr"].append(snr)
        rows["pred_mse"].append(pred_mse)
        rows["P"].append(trk.P)
    out = {k: np.asarray(v) for k, v in rows.items() if keep_cov or k not in ("x_pred", "c_pred", "P")}
    return out


# ------------------------------------------------------------------ gamma of sigma_h^2
def representative_cases(scenario, rng: np.random.Generator, n_runs: int = 6) -> list:
    """(x_pred, C_pred) pairs from fixed-beam tracking of synthetic fixed-wing flights.

    Flights at 22 m/s, 60-150 m altitude, 50-300 m from the I-UAV: straight CV legs
    and S-turns at 15 deg/s, MRT AN powers 0.1-1 W (the default geometry's regime).
    """
    from .consistency import cv_trajectory, turn_trajectory
    cases = []
    for i in range(n_runs):
        alt = rng.uniform(60.0, 150.0)
        p = float(rng.choice([0.1, 0.3, 0.5, 1.0]))
        if i % 2 == 0:
            ang = rng.uniform(0, 2 * math.pi)
            r0 = rng.uniform(80.0, 200.0)
            start = [r0 * math.sin(ang), r0 * math.cos(ang), alt]
            v = 22.0 * np.array([math.cos(ang), -math.sin(ang), 0.0])
            truths = cv_trajectory(np.concatenate([start, v]), 15, scenario.system.slot_s,
                                   scenario.tracker.accel_psd, rng)
        else:
            legs = [(12, 0), (12, -15), (10, 0), (12, 15), (12, 0)]
            truths, _ = turn_trajectory([-110, -120, alt], 90.0, 22.0, legs, scenario.system.slot_s)
        out = track_fixed_beam(scenario, truths, rng, p_an_w=p, keep_cov=True)
        cases += list(zip(out["x_pred"], out["c_pred"]))
    return cases


def fit_gamma(scenario, cases, rng: np.random.Generator, *, quantile: float = 0.95,
              coverage: float = 0.95, n_samples: int = 2000) -> tuple[np.ndarray, dict]:
    """Monte-Carlo fit of gamma in sigma_h^2 = ||gamma^H C_e[n|n-1]||^2 (Sec. 3.3).

    For each case the ``quantile`` of ||h_be(alpha) - h_be(x_pred)||^2, alpha ~
    N(x_pred, C_pred), is estimated from ``n_samples`` draws; gamma minimises the squared
    log-ratio between ||C gamma||^2 and those quantiles (least squares), and is then
    scaled so the bound covers the quantile in a ``coverage`` share of the cases.
    Returns gamma and fit statistics (coverage, median / 95 % looseness ratio).
    """
    from scipy.optimize import least_squares
    sy = scenario.system
    q_b = np.asarray(scenario.geometry.iuav_enu, float)
    z = rng.standard_normal((n_samples, 6))
    target = np.array([np.quantile(channel_error_samples(x, c, q_b, sy.beta0, sy.tx_array, z),
                                   quantile) for x, c in cases])
    Cs = np.array([c for _, c in cases])
    lt = np.log(target)

    def resid(g):
        return np.log(np.sum((Cs @ g) ** 2, axis=1) + 1e-300) - lt

    g0 = np.full(6, math.sqrt(np.median(target) / np.median(np.sum(Cs ** 2, axis=(1, 2)))))
    g = least_squares(resid, g0, method="lm").x
    ratio = np.exp(-resid(g))                      # target / bound
    g = g * math.sqrt(np.quantile(ratio, coverage))
    bound = np.sum((Cs @ g) ** 2, axis=1)
    stats = {"n_cases": len(cases), "coverage": float(np.mean(bound >= target)),
             "looseness_median": float(np.median(bound / target)),
             "looseness_p95": float(np.quantile(bound / target, 0.95)),
             "log10_rms_misfit": float(np.sqrt(np.mean(resid(g) ** 2)) / math.log(10))}
    return g, stats


def default_gamma(scenario=None) -> tuple[np.ndarray, dict]:
    """Regenerate the documented default ``tracker.gamma`` (seeds 2022 and 7, 8 runs)."""
    if scenario is None:
        from ..scenario import Scenario
        scenario = Scenario()
    cases = representative_cases(scenario, np.random.default_rng(2022), n_runs=8)
    return fit_gamma(scenario, cases, np.random.default_rng(7))


def c4_power_table(scenario, truths, mse_values=(5, 8, 11, 14, 17, 20, 23, 26),
                   consts: SensingConstants | None = None) -> list[dict]:
    """Per MSE_max: the AN power C4 needs along a flight (frozen-geometry steady state).

    For each slot's true position and velocity, :func:`c4_steady_state` without a power
    cap; reports the median and quartiles of the power a perfectly aimed MRT beam needs
    [W], the median s_min, and the share of slots where 0 < p_needed < p_max (C4 binds
    and is attainable).  The calibration table of docs/calibration.md.
    """
    p_max = scenario.system.p_max_w
    rows = []
    for m in mse_values:
        res = [c4_steady_state(scenario, ts.pos_enu, ts.vel_enu, m, consts, p_cap_w=1e12)
               for ts in truths]
        p = np.array([r["p_needed_w"] for r in res])
        s = np.array([r["s_min"] for r in res])
        rows.append({"mse_max": m, "p_median_w": float(np.median(p)),
                     "p_q25_w": float(np.quantile(p, 0.25)), "p_q75_w": float(np.quantile(p, 0.75)),
                     "s_min_median": float(np.median(s)),
                     "binding_share": float(np.mean((p > 0) & (p < p_max)))})
    return rows
