"""Echo sensing: the measurement model g (eq. 8), its Jacobian G, the noise model
Q_beta (Sec. 3.1-3.2), the Fisher term of the predicted posterior (eq. 18), the
smallest sensing SNR meeting C4, and a radar sensor drawing beta_e[n] from the truth.

Measurement vector beta = [tau, nu, sin theta, cos theta, sin phi] in physical units
(s, Hz, -, -, -).  Numerics (the EKF) use ``MEASUREMENT_SCALE``: tau in microseconds
and nu in kHz, so that every entry is O(1).

The (sin theta, cos theta) block.  The paper writes the variances
sigma_sin = cos(theta) sigma_theta, sigma_cos = sin(theta) sigma_theta and the
off-diagonal sigma_cos sigma_sin.  Read as signed first-order sensitivities, the
trigonometric identities it cites give d sin(theta) = cos(theta) d theta and
d cos(theta) = -sin(theta) d theta, so the block is sigma_theta^2 t t^T with
t = (cos theta, -sin theta), the tangent of the unit circle: rank one, off-diagonal
-sin(theta) cos(theta) sigma_theta^2.  We use that sign (with the printed positive
sign the noise would point radially at theta = 45 deg and carry no angle error at
all).  Since the rows of G for (sin, cos) are t d(theta)/d(alpha), this block is the
information of one azimuth measurement with variance sigma_theta^2.  Treatment:
the Fisher term uses the pseudo-inverse, G^T Q^+ G (exact here, computed in closed
form), and the EKF works in the 4-dimensional range of Q (the tangent projection of
the (sin, cos) innovation), which is the same as using S^+ in the gain, eq. (16).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from ...errors import InputError
from ..physics.array import angles, upa_steering
from ..physics.channel import mf_snr_per_w

SPEED_OF_LIGHT = 299_792_458.0
#: multiply beta by this for the numerics: tau [s] -> [us], nu [Hz] -> [kHz]
MEASUREMENT_SCALE = np.array([1e6, 1e-3, 1.0, 1.0, 1.0])
#: waveform sensing: smallest gate half-width, in resolution cells (1/B, 1/T, 2/M)
GATE_FLOOR_CELLS = 0.5


def measurement_function(alpha, q_b, fc: float) -> np.ndarray:
    """g(alpha), eq. (8): [tau, nu, sin theta, cos theta, sin phi] (physical units).

    tau = 2 ||q - q_b|| / c;  nu = 2 qdot^T (q - q_b) f_c / (c ||q - q_b||) (the paper's
    sign: positive when receding);  sin theta = dx / rho;  cos theta = dy / rho;
    sin phi = dz / d.

    Parameters
    ----------
    alpha : (..., 6) state [q; qdot] (ENU).  q_b : (3,) I-UAV.  fc : carrier [Hz].
    """
    alpha = np.asarray(alpha, dtype=float)
    r = alpha[..., :3] - np.asarray(q_b, dtype=float)
    v = alpha[..., 3:]
    d = np.linalg.norm(r, axis=-1)
    rho = np.hypot(r[..., 0], r[..., 1])
    return np.stack([
        2.0 * d / SPEED_OF_LIGHT,
        2.0 * fc * np.sum(v * r, axis=-1) / (SPEED_OF_LIGHT * d),
        r[..., 0] / rho,
        r[..., 1] / rho,
        r[..., 2] / d,
    ], axis=-1)


def measurement_jacobian(alpha, q_b, fc: float) -> np.ndarray:
    """G = d g / d alpha, the (5, 6) Jacobian of eq. (8) used in eqs. (13)-(16) and (18)."""
    alpha = np.asarray(alpha, dtype=float)
    r = alpha[:3] - np.asarray(q_b, dtype=float)
    v = alpha[3:]
    d = float(np.linalg.norm(r))
    rx, ry, rz = r
    rho2 = rx * rx + ry * ry
    rho3 = rho2 ** 1.5
    k = 2.0 * fc / SPEED_OF_LIGHT
    G = np.zeros((5, 6))
    G[0, :3] = 2.0 * r / (SPEED_OF_LIGHT * d)
    G[1, :3] = k * (v / d - np.dot(v, r) * r / d ** 3)
    G[1, 3:] = k * r / d
    G[2, :3] = [ry * ry / rho3, -rx * ry / rho3, 0.0]
    G[3, :3] = [-rx * ry / rho3, rx * rx / rho3, 0.0]
    G[4, :3] = -rz * r / d ** 3
    G[4, 2] += 1.0 / d
    return G


@dataclass(frozen=True)
class SensingConstants:
    """c_tau [s^2], c_nu [Hz^2], c_theta [rad^2], c_phi [rad^2] of sigma_i^2 = c_i / SNR (Sec. 3.1).

    Two named sets (docs/calibration.md):

    ``crb``
        Cramer-Rao bounds of a stated waveform and the receive UPA: AN with a flat
        spectrum of bandwidth B (B_rms^2 = B^2 / 12), a coherent processing interval of
        G_MF symbols at rate B (T = G_MF / B), an Mx x My half-wavelength array.
        c_tau = 1 / (8 pi^2 B_rms^2);  c_nu = 6 / (4 pi^2 T^2);
        c_theta = c_phi = 6 / (pi^2 (M^2 - 1)) (direction-cosine bound of an
        M-element aperture, M = mean of Mx, My evaluated per axis; best case,
        cos(phi) = 1 for theta and |sin(phi)| = 1 for phi).
    ``paper`` (default)
        ``paper_scale`` times the ``crb`` set: the paper "initialised [them]
        numerically"; the scale is chosen so that C4 binds across MSE_max in [5, 26]
        in the default geometry (see the calibration note).
    """

    c_tau: float
    c_nu: float
    c_theta: float
    c_phi: float
    name: str = "custom"

    @staticmethod
    def crb(bandwidth_hz: float, g_mf: float, rx_array) -> "SensingConstants":
        """The Cramer-Rao set for bandwidth B, G_MF symbols per CPI, receive UPA (Mx, My)."""
        b_rms2 = bandwidth_hz ** 2 / 12.0
        t_cpi = g_mf / bandwidth_hz
        mx, my = rx_array
        var_u = 0.5 * sum(6.0 / (math.pi ** 2 * (m * m - 1.0)) for m in (mx, my))
        return SensingConstants(c_tau=1.0 / (8.0 * math.pi ** 2 * b_rms2),
                                c_nu=6.0 / (4.0 * math.pi ** 2 * t_cpi ** 2),
                                c_theta=var_u, c_phi=var_u, name="crb")

    @classmethod
    def named(cls, name: str, scenario=None) -> "SensingConstants":
        """``named("paper" | "crb", scenario)``; ``scenario`` defaults to ``Scenario()``."""
        if scenario is None:
            from ...scenario import Scenario
            scenario = Scenario()
        s = scenario.system
        if min(s.rx_array) < 2:
            raise InputError("the crb/paper sets need at least 2 receive elements per axis",
                             key="system.rx_array")
        base = cls.crb(scenario.sensing.bandwidth_hz, s.g_mf, s.rx_array)
        if name == "crb":
            return base
        if name == "paper":
            k = scenario.sensing.paper_scale
            return SensingConstants(base.c_tau * k, base.c_nu * k, base.c_theta * k,
                                    base.c_phi * k, name="paper")
        raise InputError(f"unknown sensing parameter set {name!r} (expected 'paper' or 'crb')",
                         key="sensing.parameter_set")

    @classmethod
    def from_scenario(cls, scenario) -> "SensingConstants":
        """The set named by ``scenario.sensing.parameter_set``."""
        return cls.named(scenario.sensing.parameter_set, scenario)

    def std_at(self, snr: float, fc: float) -> dict:
        """One-sigma accuracies at a given SNR: range [m], radial speed [m/s], angles [rad]."""
        return {"range_m": SPEED_OF_LIGHT / 2 * math.sqrt(self.c_tau / snr),
                "radial_speed_mps": SPEED_OF_LIGHT / (2 * fc) * math.sqrt(self.c_nu / snr),
                "theta_rad": math.sqrt(self.c_theta / snr),
                "phi_rad": math.sqrt(self.c_phi / snr)}


def _angle_terms(alpha, q_b):
    r = np.asarray(alpha, dtype=float)[:3] - np.asarray(q_b, dtype=float)
    rho = math.hypot(r[0], r[1])
    d = float(np.linalg.norm(r))
    return r[0] / rho, r[1] / rho, rho / d       # sin theta, cos theta, cos phi


def measurement_covariance(alpha, snr: float, consts: SensingConstants, q_b) -> np.ndarray:
    """Q_beta (5, 5), physical units, Sec. 3.2: diagonal c_i / SNR and the rank-one block.

    sigma_tau^2 = c_tau / SNR, sigma_nu^2 = c_nu / SNR, the (sin, cos) block
    (c_theta / SNR) t t^T with t = (cos theta, -sin theta) (module docstring),
    sigma_sin(phi)^2 = cos^2(phi) c_phi / SNR.  Angles from ``alpha`` seen from ``q_b``.
    """
    if not snr > 0:
        raise ValueError(f"SNR must be positive, got {snr!r}")
    s, c, cphi = _angle_terms(alpha, q_b)
    Q = np.zeros((5, 5))
    Q[0, 0] = consts.c_tau
    Q[1, 1] = consts.c_nu
    t = np.array([c, -s])
    Q[2:4, 2:4] = consts.c_theta * np.outer(t, t)
    Q[4, 4] = consts.c_phi * cphi ** 2
    return Q / snr


def whitened_rows(alpha, q_b, consts: SensingConstants, fc: float) -> np.ndarray:
    """(4, 6) rows H with H^T H = G^T (SNR Q_beta)^+ G: tau, nu, theta, phi per unit SNR."""
    G = measurement_jacobian(alpha, q_b, fc)
    s, c, cphi = _angle_terms(alpha, q_b)
    return np.vstack([G[0] / math.sqrt(consts.c_tau),
                      G[1] / math.sqrt(consts.c_nu),
                      (c * G[2] - s * G[3]) / math.sqrt(consts.c_theta),
                      G[4] / (cphi * math.sqrt(consts.c_phi))])


def fisher_per_snr(alpha, q_b, consts: SensingConstants, fc: float) -> np.ndarray:
    """J (6, 6) with C_hat^-1 = C_pred^-1 + SNR J, eq. (18) with Q_hat = Q0 / SNR.

    J = G^T Q0^+ G (pseudo-inverse of the rank-deficient Q0 = SNR Q_beta, evaluated at
    the predicted state), computed in closed form from :func:`whitened_rows`.
    """
    H = whitened_rows(alpha, q_b, consts, fc)
    return H.T @ H


def covariance_factor(c):
    """L with L L^T = C from the symmetric eigendecomposition (robust to near-singular C)."""
    C = 0.5 * (np.asarray(c, float) + np.asarray(c, float).T)
    lam, V = np.linalg.eigh(C)
    return V * np.sqrt(np.clip(lam, 0.0, None))[None, :]


def _mse_terms(c_pred, J):
    """w, mu with Tr((C^-1 + s J)^-1) = sum_i w_i / (1 + s mu_i)."""
    L = covariance_factor(c_pred)
    M = L.T @ (0.5 * (J + J.T)) @ L
    mu, U = np.linalg.eigh(M)
    mu = np.clip(mu, 0.0, None)
    mu[mu <= 1e-12 * max(mu.max(), 1e-300)] = 0.0
    w = np.sum((L @ U) ** 2, axis=0)
    return w, mu


def posterior_mse(c_pred, J, snr) -> float:
    """Tr(C_hat) = Tr((C_pred^-1 + SNR J)^-1), eq. (18) (C4's left side)."""
    w, mu = _mse_terms(c_pred, J)
    return float(np.sum(w / (1.0 + snr * mu)))


def posterior_covariance(c_pred, J, snr) -> np.ndarray:
    """C_hat = (C_pred^-1 + SNR J)^-1, eq. (18), as L (I + SNR L^T J L)^-1 L^T with L L^T = C_pred."""
    L = covariance_factor(c_pred)
    mu, U = np.linalg.eigh(L.T @ (0.5 * (J + J.T)) @ L)
    B = L @ U                                   # in the eigenbasis: robust for huge SNR
    return (B / (1.0 + snr * np.clip(mu, 0.0, None))[None, :]) @ B.T


def required_snr(c_pred, J, mse_max: float) -> float:
    """Smallest SNR s with Tr((C_pred^-1 + s J)^-1) <= MSE_max (C4 of eq. 17 via eq. 18).

    Only the SNR depends on the AN beamformer, and the trace is decreasing in s, so
    C4 <=> s >= s_min.  Returns 0 when C4 holds without sensing and ``inf`` when even
    s -> inf cannot meet it (the unobserved directions of C_pred alone exceed MSE_max).
    Root found by Brent's method on log s between exact brackets.
    """
    w, mu = _mse_terms(c_pred, J)
    total = float(w.sum())
    if total <= mse_max:
        return 0.0
    pos = mu > 0
    floor = float(w[~pos].sum())
    if floor >= mse_max:
        return math.inf
    lo = (total - mse_max) / float(np.sum(w * mu))          # f(lo) >= mse_max
    hi = float(np.sum(w[pos] / mu[pos])) / (mse_max - floor)  # f(hi) <= mse_max
    if hi <= lo:
        return hi

    def f(x):
        s = math.exp(x)
        return float(np.sum(w / (1.0 + s * mu))) - mse_max

    x = brentq(f, math.log(lo), math.log(hi), xtol=1e-13, rtol=1e-12)
    return math.exp(x)


#: beta's components in order, with their units (eq. 8)
MEASUREMENT_LAYOUT = (("tau", "s"), ("nu", "Hz"), ("sin_theta", "1"), ("cos_theta", "1"),
                      ("sin_phi", "1"))


@dataclass(frozen=True)
class EchoFix:
    """One echo inverted (eq. 8): the position, the unit vector and range from the I-UAV,
    the angles, and the radial speed (positive receding)."""

    position: np.ndarray
    unit: np.ndarray
    range_m: float
    theta: float
    phi: float
    radial_speed: float


def invert_measurement(beta, q_b, fc: float) -> EchoFix:
    """The position and radial speed one echo beta implies (g of eq. 8 inverted)."""
    beta = np.asarray(beta, float)
    d = SPEED_OF_LIGHT * beta[0] / 2.0
    theta = math.atan2(beta[2], beta[3])
    phi = math.asin(max(-1.0, min(1.0, beta[4])))
    u = np.array([math.cos(phi) * math.sin(theta), math.cos(phi) * math.cos(theta),
                  math.sin(phi)])
    vr = SPEED_OF_LIGHT * beta[1] / (2.0 * fc)
    return EchoFix(np.asarray(q_b, float) + d * u, u, float(d), theta, phi, float(vr))


@dataclass(frozen=True)
class MeasurementModel:
    """The echo's measurement model, everything a tracker needs to write its update
    (Sec. 3.1-3.2): beta = g(alpha) + noise, beta laid out as :data:`MEASUREMENT_LAYOUT`
    ([tau (s), nu (Hz), sin theta, cos theta, sin phi]), noise N(0, Q_beta(alpha, SNR)).

    The update's SNR is the one the slot loop hands ``Tracker.update(beta, snr)``.
    Q_beta is rank 4 (the (sin, cos) block is rank one): use its pseudo-inverse, or
    update in its range (:func:`isjc_cosim.isjc.tracker.range_projection`).
    """

    q_b: np.ndarray
    fc: float
    consts: SensingConstants

    layout = MEASUREMENT_LAYOUT

    @classmethod
    def from_scenario(cls, scenario, consts: SensingConstants | None = None):
        check_model_args(scenario, consts)
        return cls(np.asarray(scenario.geometry.iuav_enu, float), scenario.sensing.fc_hz,
                   consts or SensingConstants.from_scenario(scenario))

    def h(self, alpha) -> np.ndarray:
        """g(alpha), eq. (8), for one state (6,) or a stack (..., 6)."""
        return measurement_function(alpha, self.q_b, self.fc)

    def jacobian(self, alpha) -> np.ndarray:
        """G = dg/dalpha (5, 6)."""
        return measurement_jacobian(alpha, self.q_b, self.fc)

    def R(self, alpha, snr: float) -> np.ndarray:
        """Q_beta (5, 5) at ``alpha`` for the echo's SNR (Sec. 3.2)."""
        return measurement_covariance(alpha, snr, self.consts, self.q_b)

    def invert(self, beta) -> EchoFix:
        """The position and radial speed one echo implies."""
        return invert_measurement(beta, self.q_b, self.fc)


class RadarSensor:
    """beta_e[n] from the TRUE state and the AN beamformer actually transmitted.

    ``sensing.measurement = "gaussian"`` (eq. 9): beta = g(alpha_true) + v,
    v ~ N(0, Q_beta(alpha_true, SNR_true)), SNR_true of eq. (7).
    ``"waveform"``: the echo of eq. (5) on the receive UPA for one CPI of G_MF AN
    samples, estimated by the matched filter (:mod:`isjc_cosim.isjc.echo`); the SNR
    returned is the one measured from the MF peak, and beta is NaN when the peak fails
    the detection test.  The truth is used here and nowhere else on the tracking side.

    Parameters
    ----------
    scenario : :class:`isjc_cosim.scenario.Scenario`
    consts : sensing constants; default from the scenario.
    """

    def __init__(self, scenario, consts: SensingConstants | None = None):
        self.scenario = scenario
        self.consts = consts or SensingConstants.from_scenario(scenario)
        s, se = scenario.system, scenario.sensing
        self.q_b = np.asarray(scenario.geometry.iuav_enu, dtype=float)
        self.fc = se.fc_hz
        self.tx_array = tuple(s.tx_array)
        self.rx_array = tuple(s.rx_array)
        self.m_r = int(s.rx_array[0] * s.rx_array[1])
        self._link = (s.beta0, s.rcs_m2, s.g_mf, self.m_r, s.sigma_b2_w)
        self.mode = se.measurement
        self.max_angle_std_rad = se.max_angle_std_rad
        self.waveform = None
        if self.mode == "waveform":
            from ..physics.echo import EchoWaveform
            n = int(round(s.g_mf))
            if not 16 <= n <= 200_000:
                raise InputError(f"the waveform measurement needs 16 <= G_MF <= 200000 samples "
                                 f"per CPI, got {s.g_mf:g}", key="system.g_mf")
            self.waveform = EchoWaveform(n, se.bandwidth_hz, self.rx_array,
                                         2.0 * se.max_range_m / SPEED_OF_LIGHT,
                                         2.0 * self.fc * se.max_speed_mps / SPEED_OF_LIGHT)

    def snr(self, alpha_true, w_e) -> float:
        """Eq. (7) at the true state for the transmitted w_e."""
        theta, phi, d = angles(self.q_b, np.asarray(alpha_true, float)[:3])
        a = upa_steering(theta, phi, *self.tx_array)
        return float(mf_snr_per_w(d, *self._link) * abs(np.vdot(a, w_e)) ** 2)

    def detects(self, snr: float) -> bool:
        """Whether a Gaussian-model echo of MF output SNR ``snr`` is a measurement at all.

        Eq. (9)'s variances come from a small-noise linearisation (sigma_theta, sigma_phi
        -> 0).  Past ``sensing.max_angle_std_rad`` (0.5 rad: a drawn direction cosine then
        leaves [-1, 1] with probability up to 5 %) the echo says nothing of the angles and
        is treated as not detected: beta is NaN and the tracker coasts on its prediction.
        """
        lim2 = self.max_angle_std_rad ** 2
        return snr > 0 and max(self.consts.c_theta, self.consts.c_phi) / snr <= lim2

    def measure(self, truth, w_e, rng: np.random.Generator,
                prior=None) -> tuple[np.ndarray, float]:
        """(beta_e[n] in physical units, SNR) for a TruthState (or a state vector).

        ``prior`` = (x_pred, C_pred), what the I-UAV expects (its prediction): the
        waveform path searches a gate about it and takes the sign of sin(phi) from it
        (the horizontal UPA cannot tell up from down); ``None`` searches the whole
        window and takes the upper hemisphere.  The Gaussian path ignores it."""
        alpha = truth.state if hasattr(truth, "state") else np.asarray(truth, float)
        if self.waveform is not None:
            return self._measure_waveform(alpha, w_e, rng, prior)
        snr = self.snr(alpha, w_e)
        g = measurement_function(alpha, self.q_b, self.fc)
        # rank-one block: draw through a factor, never a Cholesky of the singular Q (the
        # draw comes first, so the radar stream stays aligned whether or not it detects)
        e = rng.standard_normal(4)
        if not self.detects(snr):
            return np.full(5, np.nan), snr
        Q = measurement_covariance(alpha, snr, self.consts, self.q_b)
        s, c, cphi = _angle_terms(alpha, self.q_b)
        noise = np.array([math.sqrt(Q[0, 0]) * e[0], math.sqrt(Q[1, 1]) * e[1],
                          c * math.sqrt(self.consts.c_theta / snr) * e[2],
                          -s * math.sqrt(self.consts.c_theta / snr) * e[2],
                          math.sqrt(Q[4, 4]) * e[3]])
        return g + noise, snr

    def gate(self, prior):
        """Search gate about the predicted measurement: half-widths ``gate_sigma`` times
        the predicted std of tau, nu, u_x, u_y (G C_pred G^T), at least GATE_FLOOR_CELLS
        resolution cells (1/B, 1/T, 2/M: half the mainlobe, so that a noise peak at the
        mainlobe's edge cannot win when the prediction is that good); and whether the
        prediction lies above the I-UAV."""
        from ..physics.echo import Gate
        if prior is None:
            return Gate(), True
        x, C = np.asarray(prior[0], float), np.asarray(prior[1], float)
        wf, k = self.waveform, self.scenario.sensing.gate_sigma
        g = measurement_function(x, self.q_b, self.fc)
        G = measurement_jacobian(x, self.q_b, self.fc)
        r = x[:3] - self.q_b
        d = float(np.linalg.norm(r))
        u = r[:2] / d
        Ju = np.zeros((2, 6))
        Ju[:, :3] = (np.eye(3)[:2] - np.outer(u, r / d)) / d
        J = np.vstack([G[:2], Ju])
        std = np.sqrt(np.clip(np.diag(J @ C @ J.T), 0.0, None))
        floor = GATE_FLOOR_CELLS * np.array([1.0 / wf.bw, 1.0 / wf.t_cpi, 2.0 / wf.mx,
                                             2.0 / wf.my])
        h = np.maximum(k * std, floor)
        return Gate(g[0], g[1], u[0], u[1], *h), bool(r[2] >= 0.0)

    def _measure_waveform(self, alpha, w_e, rng, prior):
        from ..physics.channel import round_trip_channel
        from ..physics.echo import beta_from_estimate
        s = self.scenario.system
        wf = self.waveform
        spec = wf.an_spectrum(rng)
        h_rw = round_trip_channel(self.q_b, alpha[:3], s.beta0, s.rcs_m2, self.tx_array,
                                  self.rx_array) @ np.asarray(w_e, complex)
        g = measurement_function(alpha, self.q_b, self.fc)
        r = wf.echo(spec, h_rw, g[0], g[1], s.sigma_b2_w, rng)
        gate, up = self.gate(prior)
        est = wf.estimate(r, spec, gate, self.scenario.sensing.detection_pfa)
        if not est.detected:
            return np.full(5, np.nan), est.snr
        return beta_from_estimate(est, up), est.snr


def check_model_args(scenario: Any, consts: Any = None, rng: Any = None) -> None:
    """The arguments of the I-UAV side's builders (``build_tracker``, ``ChannelSide``,
    ``MeasurementModel.from_scenario``): a Scenario, SensingConstants or None, a numpy
    Generator or None."""
    from ...scenario import Scenario
    for value, name, kind, optional in ((scenario, "scenario", Scenario, False),
                                        (consts, "consts", SensingConstants, True),
                                        (rng, "rng", np.random.Generator, True)):
        if not (isinstance(value, kind) or (optional and value is None)):
            raise InputError(f"expected {kind.__name__}{' or None' if optional else ''}, got "
                             f"{type(value).__name__}", key=name)
