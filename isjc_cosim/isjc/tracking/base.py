"""What the built-in trackers share, and the bookkeeping of one Gaussian filter.

:class:`TrackerBase` is the channel side every built-in tracker derives from its own
prediction (the filters and the IMM).  :class:`FilterTracker` is one motion model
(:mod:`~isjc_cosim.isjc.tracking.motion`) under one Gaussian filter; a filter class
(:mod:`~isjc_cosim.isjc.tracking.filters`) supplies only its echo prior, its propagation
and its correction, and the base does the rest: the state, the fading factor, the
innovation statistics and the :class:`Prediction` / :class:`Posterior` it hands the loop.

Measurement update in the 4-dimensional range of Q_beta (see
:mod:`isjc_cosim.isjc.sensing.measurement`): z = T^T S beta with S = ``MEASUREMENT_SCALE``
and T = [e_tau, e_nu, (0,0,cos theta,-sin theta,0), e_sinphi] at the predicted state,
i.e. eqs. (13)-(16) with S^+ in place of S^-1 for the rank-deficient Q_beta.

Adaptive process noise (``tracker.adaptive``): a NIS-driven fading factor
lambda = clip(mean NIS of the last ``adaptive_window`` updates / 4, 1, ``adaptive_max``)
scales F C F^T in eq. (11).
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from ...evaluation.consistency import nees, nis, squared_error
from ..interfaces import ChannelSide, Posterior, Prediction
from ..sensing.information import posterior_covariance, posterior_mse, required_snr
from ..sensing.measurement import (MEASUREMENT_SCALE, SensingConstants, invert_measurement,
                                   measurement_covariance)
from .motion import make_model

#: the 4 reduced measurement components (dof of the NIS)
DIM_Z = 4


def range_projection(alpha, q_b) -> np.ndarray:
    """T (5, 4): orthonormal basis of the range of Q_beta at ``alpha`` (tangent of (sin, cos))."""
    r = np.asarray(alpha, float)[:3] - np.asarray(q_b, float)
    rho = math.hypot(r[0], r[1])
    s, c = r[0] / rho, r[1] / rho
    T = np.zeros((5, 4))
    T[0, 0] = T[1, 1] = T[4, 3] = 1.0
    T[2, 2], T[3, 2] = c, -s
    return T



class TrackerBase(ChannelSide):
    """What every built-in tracker shares (the filters and the IMM): the geometry,
    eq. (7)/(12) at its own predicted state (:class:`~isjc_cosim.isjc.interfaces.ChannelSide`),
    the uncertainty bound sigma_h^2, the reduced measurement and the metrics of a
    posterior.  A subclass keeps ``x_pred``, ``c_pred`` (the prediction), ``x``, ``P``
    (the posterior) and ``y``, ``S`` (the last reduced innovation and its covariance)."""

    def _setup(self, scenario, consts, rng):
        self._setup_side(scenario, consts, rng)

    def predicted_channel(self) -> np.ndarray:
        """h_be[n|n-1] at the prediction, eq. (12)."""
        return self.channel_at(self.x_pred)

    def predicted_steering(self) -> np.ndarray:
        """A_tx(theta_hat, phi_hat) at the prediction: the a in eq. (7)'s |a^H w_e|^2."""
        return self.steering_at(self.x_pred)

    def predicted_snr_per_w(self) -> float:
        """kappa of eq. (7) at the predicted distance."""
        return self.snr_per_w_at(self.x_pred)

    def channel_uncertainty(self, method: str | None = None) -> float:
        """sigma_h^2 of C3 at the prediction (:meth:`ChannelSide.uncertainty_at`)."""
        return self.uncertainty_at(self.x_pred, self.c_pred, method)

    def fisher_per_snr(self) -> np.ndarray:
        """J at the prediction: C_hat^-1 = C_pred^-1 + SNR J (eq. 14)."""
        return self.fisher_at(self.x_pred)

    def predicted_posterior_covariance(self, snr: float) -> np.ndarray:
        """C_hat_e[n] of eq. (18) for a planned sensing SNR."""
        return posterior_covariance(self.c_pred, self.fisher_per_snr(), snr)

    def predicted_mse(self, snr: float) -> float:
        """Tr(C_hat_e[n]) (C4's left side) for a planned sensing SNR."""
        return posterior_mse(self.c_pred, self.fisher_per_snr(), snr)

    def required_snr(self, mse_max: float) -> float:
        """Smallest sensing SNR meeting C4 this slot (inf if none)."""
        return required_snr(self.c_pred, self.fisher_per_snr(), mse_max)

    def prediction(self, extras: dict | None = None) -> Prediction:
        """The :class:`Prediction` of this slot from alpha_hat[n|n-1], C_e[n|n-1] alone."""
        return self.prediction_at(self.x_pred, self.c_pred, extras)

    def reduced_measurement(self, alpha, snr):
        """A = T^T S (4, 5) at ``alpha`` and the reduced noise covariance R = A Q_beta A^T."""
        T = range_projection(alpha, self.q_b)
        A = T.T * MEASUREMENT_SCALE[None, :]
        return A, A @ measurement_covariance(alpha, snr, self.consts, self.q_b) @ A.T

    def metrics(self, x_true) -> dict:
        """Squared error, NEES (6 dof) and NIS (4 dof) of the current posterior."""
        out = {"sq_err": squared_error(self.x, x_true), "nees": nees(self.x, self.P, x_true),
               "post_mse": float(np.trace(self.P))}
        out["nis"] = nis(self.y, self.S) if self.y is not None else float("nan")
        return out



class FilterTracker(TrackerBase):
    """One motion model (``tracker.model`` in cv, ct, ca; ``matched`` for the oracle) under
    one Gaussian filter; a subclass per filter (:data:`~.filters.FILTERS`).

    Parameters
    ----------
    scenario : :class:`isjc_cosim.scenario.Scenario`
    consts : sensing constants (default from the scenario).
    rng : numpy Generator for the Monte-Carlo uncertainty bound's draws (fixed once:
        common random numbers across slots); default seeded from ``scenario.seed``.
    model : override ``tracker.model``.
    cov_beta : the covariance weights' beta of a sigma-point filter (an argument for A/B
        studies, not a scenario key; default the filter's own).

    Slot order (paper Fig. 2): ``predict()`` -> allocation uses the :class:`Prediction`
    (``x_pred``, ``c_pred``, ``predicted_channel()``, ``channel_uncertainty()``,
    ``fisher_per_snr()``) -> transmit -> ``update(beta, snr)`` -> :class:`Posterior`.

    A subclass supplies :meth:`_echo_prior` (the initial Gaussian from the first echo),
    :meth:`_propagate` (f and its spread, eq. 11 before fading and Q) and :meth:`_correct`
    (eqs. 13-16 in the reduced measurement).  An IMM mixes its modes through
    :meth:`own_state` / :meth:`set_own_state` and :meth:`align_own`; ``frame`` names the
    coordinates they are in.
    """

    #: ``tracker.filter`` of the class
    filter = ""
    #: the coordinates of :meth:`own_state` (modes of one IMM share them)
    frame = "enu"

    def __init__(self, scenario, consts: SensingConstants | None = None,
                 rng: np.random.Generator | None = None, *, model: str | None = None,
                 cov_beta: float | None = None):
        self._setup(scenario, consts, rng)
        tp = self.params
        self.motion = make_model(model or tp.model, self.delta, tp)
        self.model = self.motion.name
        self.lam = float(tp.ukf_kappa)
        self.cov_beta = float(self._default_cov_beta() if cov_beta is None else cov_beta)
        self.dim = self.motion.dim
        self.xs = np.zeros(self.dim)            # full state (posterior or prediction)
        self.Ps = np.eye(self.dim)
        self.xs_pred, self.Ps_pred = self.xs.copy(), self.Ps.copy()
        self._nis_hist = deque(maxlen=int(tp.adaptive_window))
        self.fading = 1.0
        self.initialised = False
        self.y = None           # last reduced innovation (scaled units)
        self.S = None           # its covariance
        self.loglik = 0.0       # log N(y; 0, S) of the last update (IMM mode likelihood)

    def _default_cov_beta(self) -> float:
        return 0.0

    # ------------------------------------------------------------------ state
    x = property(lambda self: self.xs[:6].copy(),
                 doc="alpha_hat_e[n] (after update) or the prediction (after predict)")
    P = property(lambda self: self.Ps[:6, :6].copy())
    x_pred = property(lambda self: self.xs_pred[:6].copy(),
                      doc="alpha_hat_e[n|n-1] = f(alpha_hat_e[n-1]) (Sec. 3.3)")
    c_pred = property(lambda self: self.Ps_pred[:6, :6].copy(), doc="C_e[n|n-1], eq. (11)")

    def set_state(self, x, P) -> None:
        """Start from the ENU Gaussian (x, P) of the full state; ``xs``/``Ps`` stay as
        given until the next prediction.  (The IMM mixes in the filter's own frame:
        :meth:`set_own_state`.)"""
        self.xs, self.Ps = np.array(x, float), np.array(P, float)

    def own_state(self):
        """(mean, covariance) in the filter's own coordinates (``frame``; ENU here): what an
        IMM mixes, so no mode leaves its frame."""
        return self.xs.copy(), self.Ps.copy()

    def set_own_state(self, y, P) -> None:
        """Start from a Gaussian given in the filter's own coordinates (:meth:`own_state`),
        to be predicted next (the IMM's mixed start)."""
        self.set_state(y, P)

    def align_own(self, y, ref):
        """An own-frame mean made comparable with ``ref`` before mixing (ENU: as it is)."""
        return y

    def posterior(self, extras: dict | None = None) -> Posterior:
        n = nis(self.y, self.S) if self.y is not None else float("nan")
        return Posterior(x=self.x, cov=self.P, nis=n, extras=dict(extras or {}))

    # ------------------------------------------------------------------ init
    def initialise(self, beta, snr: float | None = None) -> Posterior:
        """Initial state from the first measurement by inverting g (eq. 8).

        d = c tau / 2, theta = atan2(sin, cos), phi = arcsin(sin phi), radial speed
        c nu / (2 f_c) along the line of sight; cross-range velocity 0 with std
        ``tracker.init_vel_std_mps``.  The position covariance is the filter's
        (:meth:`_echo_prior`); with ``snr=None`` an isotropic ``tracker.init_pos_std_m``.
        Extra states: the model's prior.
        """
        beta = np.asarray(beta, float)
        fix = invert_measurement(beta, self.q_b, self.fc)
        x = np.concatenate([fix.position, fix.radial_speed * fix.unit])
        P = np.zeros((6, 6))
        sv2 = self.params.init_vel_std_mps ** 2
        if snr is None:
            P[:3, :3] = self.params.init_pos_std_m ** 2 * np.eye(3)
            P[3:, 3:] = sv2 * np.eye(3)
        else:
            x, P = self._echo_prior(fix, x, snr, sv2)
        xs = np.concatenate([x, self.motion.extra_mean])
        Ps = np.zeros((self.dim, self.dim))
        Ps[:6, :6] = P
        Ps[6:, 6:] = np.diag(self.motion.extra_var)
        self._start(xs, Ps, from_echo=snr is not None)
        self.y = self.S = None
        self.initialised = True
        return self.posterior()

    def _echo_prior(self, fix, x, snr: float, sv2: float):
        """(x, P) of [q; qdot] from one echo ``fix`` at ``snr`` (``x``: its point estimate,
        ``sv2``: the cross-range velocity variance)."""
        raise NotImplementedError

    def _start(self, xs, Ps, from_echo: bool) -> None:
        """Take the initial Gaussian of the full state (ENU, or the filter's own frame
        where it came from the echo)."""
        self.xs, self.Ps = xs, Ps
        self.xs_pred, self.Ps_pred = xs.copy(), Ps.copy()

    # ------------------------------------------------------------------ predict
    def predict_state(self) -> None:
        """alpha_hat[n|n-1] = f(alpha_hat[n-1]); C[n|n-1] = lambda F C F^T + Q (eq. 11)."""
        xp, Pf = self._propagate()
        self._update_fading()
        Pp = self.fading * Pf + self.motion.Q
        self.xs, self.Ps = xp, 0.5 * (Pp + Pp.T)
        self.xs_pred, self.Ps_pred = self.xs.copy(), self.Ps.copy()

    def _propagate(self):
        """(f(x), F C F^T or its sigma-point equivalent) of the posterior."""
        raise NotImplementedError

    def _update_fading(self) -> None:
        """lambda = clip(mean NIS of the last ``adaptive_window`` updates / 4, 1,
        ``adaptive_max``) when ``tracker.adaptive`` (module docstring)."""
        if self.params.adaptive and self._nis_hist:
            self.fading = float(np.clip(np.mean(self._nis_hist) / DIM_Z, 1.0,
                                        self.params.adaptive_max))

    def predict(self) -> Prediction:
        """Predict and return what the allocator needs (:class:`Prediction`)."""
        self.predict_state()
        return self.prediction()

    # ------------------------------------------------------------------ update
    def update(self, beta, snr: float, *, A=None, R=None) -> Posterior:
        """Measurement update, eqs. (13)-(16), with beta_e[n] (physical units).

        ``snr`` is the MF output SNR of this slot's echo (the MF peak gives it); Q_beta is
        evaluated at the predicted angles (``A``, ``R``: a reduced measurement given by
        an IMM, common to its modes).  A NaN measurement or snr <= 0 skips the update.
        """
        beta = np.asarray(beta, float)
        if not snr > 0 or not np.all(np.isfinite(beta)):
            self.y = self.S = None
            self.loglik = 0.0
            return self.posterior()
        if A is None:
            A, R = self.reduced_measurement(self.xs_pred[:6], snr)
        z = A @ beta
        x, P, y, S = self._correct(z, A, R)
        self._store(x, 0.5 * (P + P.T))
        self.y, self.S = y, S
        q = nis(y, S)
        self.loglik = float(-0.5 * (q + np.linalg.slogdet(2 * math.pi * S)[1]))
        self._nis_hist.append(q)
        return self.posterior()

    def _correct(self, z, A, R):
        """(x, P, y, S): the posterior of the reduced measurement z = A beta with noise R,
        the innovation y and its covariance S."""
        raise NotImplementedError

    def _store(self, x, P) -> None:
        """Keep the posterior (ENU here)."""
        self.xs, self.Ps = x, P
