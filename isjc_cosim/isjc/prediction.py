"""What the allocator needs of a prediction, derived from alpha_hat[n|n-1] and C_e[n|n-1].

A tracker's whole contract with the slot loop is a state and its covariance: the
predicted ENU state alpha_hat_e[n|n-1] (6,) and C_e[n|n-1] (6, 6).  Everything channel-side
follows from those two and the scenario's geometry (Sec. 3.3):

- the predicted channel h_be[n|n-1] = beta0 / d_hat A(theta_hat, phi_hat), eq. (12);
- the uncertainty radius sigma_h^2 of C3, ||Delta h_be[n|n-1]||^2 <= sigma_h^2
  (``tracker.uncertainty_bound``: ``mc`` or the paper's ``gamma``; ``calibrated`` is
  the ``mc`` bound here, widened by the slot loop from what the I-UAV observes,
  :mod:`isjc_cosim.isjc.coverage`);
- the steering vector a and the SNR per unit beam gain kappa of eq. (7) at the predicted
  distance (SNR = kappa |a^H w_e|^2);
- the Fisher term J of eq. (14), C_hat_e[n]^-1 = C_e[n|n-1]^-1 + SNR J.

:class:`ChannelSide` computes them; the built-in trackers use it for their own
:class:`~isjc_cosim.isjc.interfaces.Prediction`, and the slot loop uses it to complete a
user's ``Prediction(x=..., c_pred=...)``, with the same seeded Monte-Carlo draws, so a
tracker that predicts the same state and covariance gets the same slot problem.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..errors import InputError
from .physics.array import angles, upa_steering
from .physics.channel import channel_vector, mf_snr_per_w
from .interfaces import DERIVED_FIELDS, Prediction
from .sensing.information import covariance_factor, fisher_per_snr
from .sensing.measurement import SensingConstants, check_model_args


def channel_error_samples(x, c, q_b, beta0, tx_array, z, h_ref=None) -> np.ndarray:
    """||h_be(alpha_i) - h_ref||^2 for alpha_i = x + L z_i, L L^T = C (positions only);
    ``h_ref`` defaults to h_be(x)."""
    L = covariance_factor(c)
    pos = x[:3] + z @ L[:3, :].T
    h0 = channel_vector(q_b, x[:3], beta0, tx_array) if h_ref is None else h_ref
    dh = channel_vector(q_b, pos, beta0, tx_array) - h0
    return np.sum(np.abs(dh) ** 2, axis=-1)


class ChannelSide:
    """Eqs. (7), (12), (14) and the C3 bound at a predicted state (module docstring).

    ``rng`` draws the ``tracker.mc_samples`` standard normals of the ``mc`` bound once;
    the slot loop passes the run's tracker stream, as the built-in trackers get it.
    """

    def __init__(self, scenario, consts: SensingConstants | None = None, rng=None):
        self._setup_side(scenario, consts, rng)

    def _setup_side(self, scenario, consts, rng):
        check_model_args(scenario, consts, rng)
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
        rng = rng if rng is not None else np.random.default_rng(scenario.seed)
        self._z_mc = rng.standard_normal((tp.mc_samples, 6))
        self.gamma = np.asarray(tp.gamma, float)

    def channel_at(self, x) -> np.ndarray:
        """h_be[n|n-1] = beta0 / d_hat A(theta_hat, phi_hat), eq. (12)."""
        return channel_vector(self.q_b, np.asarray(x, float)[:3], self.beta0, self.tx_array)

    def steering_at(self, x) -> np.ndarray:
        """A_tx(theta_hat, phi_hat): the a in eq. (7)'s |a^H w_e|^2."""
        theta, phi, _ = angles(self.q_b, np.asarray(x, float)[:3])
        return upa_steering(theta, phi, *self.tx_array)

    def snr_per_w_at(self, x) -> float:
        """kappa of eq. (7) at the predicted distance: SNR = kappa |a^H w_e|^2."""
        _, _, d = angles(self.q_b, np.asarray(x, float)[:3])
        return float(mf_snr_per_w(d, *self._link))

    def uncertainty_at(self, x, c, method: str | None = None) -> float:
        """sigma_h^2 with ||Delta h_be[n|n-1]||^2 <= sigma_h^2 (Sec. 3.3).

        ``gamma``: the paper's ||gamma^H C_e[n|n-1]||^2 with the fitted gamma.
        ``mc``: the ``tracker.mc_quantile`` quantile of ||h_be(alpha) - h_be(x)||^2 over
        ``mc_samples`` draws alpha ~ N(x, C) (fixed seeded draws).
        ``calibrated``: the ``mc`` bound, which the slot loop's
        :class:`~isjc_cosim.isjc.coverage.CalibratedBound` replaces by that of the
        inflated covariance (a state across slots no single prediction has).
        Default: ``tracker.uncertainty_bound``.
        """
        method = method or self.params.uncertainty_bound
        if method == "calibrated":
            method = "mc"
        if method == "gamma":
            return float(np.sum((self.gamma @ c) ** 2))
        if method == "mc":
            e = channel_error_samples(np.asarray(x, float), c, self.q_b, self.beta0,
                                      self.tx_array, self._z_mc)
            return float(np.quantile(e, self.params.mc_quantile))
        raise ValueError(f"unknown uncertainty bound {method!r}")

    def fisher_at(self, x) -> np.ndarray:
        """J at the prediction: C_hat^-1 = C_pred^-1 + SNR J (eq. 14)."""
        return fisher_per_snr(np.asarray(x, float), self.q_b, self.consts, self.fc)

    def prediction_at(self, x, c, extras: dict | None = None) -> Prediction:
        """The whole :class:`Prediction` from alpha_hat[n|n-1] and C_e[n|n-1] alone."""
        x, c = np.array(x, float), np.array(c, float)
        return Prediction(x=x, c_pred=c, h_be_hat=self.channel_at(x),
                          sigma_h2=float(self.uncertainty_at(x, c)),
                          a_sense=self.steering_at(x), snr_per_w=self.snr_per_w_at(x),
                          fisher_per_snr=self.fisher_at(x), extras=dict(extras or {}))

    def complete(self, pred) -> Prediction:
        """A tracker's prediction, checked, with every channel-side field it left ``None``
        derived from its ``x`` and ``c_pred``; one it gave is kept."""
        x, c = check_state(pred)
        missing = [f for f in DERIVED_FIELDS if getattr(pred, f) is None]
        if not missing:
            return pred
        full = self.prediction_at(x, c)
        return dataclasses.replace(pred, x=x, c_pred=c,
                                   **{f: getattr(full, f) for f in missing})


def check_state(pred) -> tuple[np.ndarray, np.ndarray]:
    """A prediction's ``x`` (6,) and ``c_pred`` (6, 6) as floats, or one InputError naming
    the field: finite, the covariance symmetric with no negative eigenvalue."""
    if not isinstance(pred, Prediction):
        raise InputError(f"tracker.predict() returned {type(pred).__name__}, expected a "
                         "Prediction", key="Prediction")
    try:
        x = np.array(pred.x, float)
    except (TypeError, ValueError):
        raise InputError("is not a float vector", key="Prediction.x") from None
    if x.shape != (6,) or not np.all(np.isfinite(x)):
        raise InputError(f"expected 6 finite values (ENU position [m], velocity [m/s]), "
                         f"got shape {x.shape}", key="Prediction.x")
    try:
        c = np.array(pred.c_pred, float)
    except (TypeError, ValueError):
        raise InputError("is not a float matrix", key="Prediction.c_pred") from None
    if c.shape != (6, 6) or not np.all(np.isfinite(c)):
        raise InputError(f"expected a finite 6 x 6 covariance, got shape {c.shape}",
                         key="Prediction.c_pred")
    scale = max(float(np.max(np.abs(np.diag(c)))), 1e-300)
    if np.max(np.abs(c - c.T)) > 1e-9 * scale:
        raise InputError("is not symmetric", key="Prediction.c_pred")
    if float(np.linalg.eigvalsh(c).min()) < -1e-9 * scale:
        raise InputError("has a negative eigenvalue (not a covariance)",
                         key="Prediction.c_pred")
    return x, c
