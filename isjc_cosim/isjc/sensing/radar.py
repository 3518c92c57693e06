"""The truth-side radar sensor: beta_e[n] drawn from the TRUE E-UAV state and the beam
actually transmitted (eq. 9, or the waveform-level matched filter of
:mod:`isjc_cosim.isjc.physics.echo`).  The truth is used here and nowhere else on the
tracking side.
"""

from __future__ import annotations

import math

import numpy as np

from ...errors import InputError
from ..physics.array import angles, upa_steering
from ..physics.channel import mf_snr_per_w
from .measurement import (SPEED_OF_LIGHT, SensingConstants, angle_terms,
                          measurement_covariance, measurement_function, measurement_jacobian)

#: waveform sensing: smallest gate half-width, in resolution cells (1/B, 1/T, 2/M)
GATE_FLOOR_CELLS = 0.5


class RadarSensor:
    """beta_e[n] from the TRUE state and the AN beamformer actually transmitted.

    ``sensing.measurement = "gaussian"`` (eq. 9): beta = g(alpha_true) + v,
    v ~ N(0, Q_beta(alpha_true, SNR_true)), SNR_true of eq. (7).
    ``"waveform"``: the echo of eq. (5) on the receive UPA for one CPI of G_MF AN
    samples, estimated by the matched filter (:mod:`isjc_cosim.isjc.physics.echo`); the SNR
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
        s, c, cphi = angle_terms(alpha, self.q_b)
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
