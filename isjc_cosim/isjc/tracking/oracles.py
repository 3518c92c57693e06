"""The two references a tracker's cost is measured against: analysis oracles, never
deployable trackers.

Both are told part of the truth by the slot loop (:func:`isjc_cosim.cosim.reveal`, before
each slot's prediction) through :meth:`reveal`; their ``oracle`` attribute names them in
``summary.json``.  Nothing here reads the flight side: the loop hands over the true
states alpha_e[n-1], alpha_e[n] at the slot instants, as it does to the scorer.

``matched``  (:class:`MatchedTracker`) the default filter (``tracker.filter``, UKF) on
    eq. (10) with its motion model made exactly right: the truth's mean acceleration over
    the step t_{n-1} -> t_n,

        a_bar[n] = (qdot(t_n) - qdot(t_{n-1})) / delta,

    enters the prediction as a known input, q += qdot delta + a_bar delta^2 / 2,
    qdot += a_bar delta (:class:`~isjc_cosim.isjc.tracking.motion.KnownAcceleration`), beside a
    white acceleration of the straight flight's level (``tracker.matched_accel_psd``).
    The velocity it predicts is then the truth's to within the filter's own error; the
    position is off by the acceleration's variation within the slot,
    int_0^delta (qdot(t_{n-1} + s) - qdot(t_{n-1}) - a_bar s) ds.  With no acceleration it
    is the ``cv`` filter.
``genie``  (:class:`GenieTracker`) knows the true state alpha_e[n] at every slot; its
    covariance is the posterior Cramer-Rao bound (Tichavsky et al. 1998) of the same
    echoes at the true states under the matched motion model (known input, the same Q):

        P[1]     = (P0^-1 + SNR_1 J(alpha[1]))^-1,  P0 = the cue's prior (init_pos_std_m,
                   init_vel_std_mps per axis, as the slot loop's cue),
        P[n|n-1] = F P[n-1] F^T + Q,                 (eq. 11 with eq. 10's F)
        P[n]     = (P[n|n-1]^-1 + SNR_n J(alpha[n]))^-1   (eq. 18 at the true state)

    with J the Fisher information per unit SNR of eq. (18) and SNR_n the echo's.  No
    estimator of the state from these echoes and this motion prior has a smaller error
    covariance, so the ball of C3 it draws (centred on the true channel, radius from
    P[n|n-1]) and C4's trace are the least any tracker could honestly claim.  Its error is
    zero (NEES 0); ``post_mse`` = Tr(P[n]).
"""

from __future__ import annotations

import numpy as np

from ..interfaces import Posterior, Prediction
from .motion import process_covariance, transition_matrix
from ..sensing.information import fisher_per_snr, posterior_covariance
from ..sensing.measurement import SensingConstants, check_model_args
from .filters import build_filter

#: ``tracker.model`` values of the analysis oracles
ORACLES = ("matched", "genie")


def mean_acceleration(state_prev, state, delta: float) -> np.ndarray:
    """a_bar = (qdot(t_n) - qdot(t_{n-1})) / delta from two true states [q; qdot]."""
    return (np.asarray(state, float)[3:6] - np.asarray(state_prev, float)[3:6]) / float(delta)


class MatchedTracker:
    """The scenario's filter on the known-acceleration CV model (module docstring): the
    filter of ``tracker.filter`` (:func:`~.filters.build_filter`), told a_bar."""

    oracle = "matched"

    def __init__(self, scenario, consts: SensingConstants | None = None,
                 rng: np.random.Generator | None = None):
        self.inner = build_filter(scenario, consts, rng, model="matched")
        self.model = self.inner.model
        self.motion = self.inner.motion
        self.delta = self.inner.delta

    def reveal(self, state_prev, state) -> None:
        """The truth before slot n's prediction: sets a_bar of the step t_{n-1} -> t_n
        (nothing to set in slot 1, ``state_prev`` None)."""
        if state_prev is not None:
            self.motion.accel = mean_acceleration(state_prev, state, self.delta)

    def initialise(self, beta, snr: float | None = None) -> Posterior:
        return self.inner.initialise(beta, snr)

    def predict(self) -> Prediction:
        return self.inner.predict()

    def update(self, beta, snr: float) -> Posterior:
        return self.inner.update(beta, snr)


class GenieTracker:
    """The true state with the posterior Cramer-Rao bound as its covariance (module
    docstring).  Implements :class:`~isjc_cosim.isjc.interfaces.Tracker`; the slot loop
    derives the channel side of its ``Prediction(x, c_pred)`` as for any tracker."""

    model = oracle = "genie"

    def __init__(self, scenario, consts: SensingConstants | None = None,
                 rng: np.random.Generator | None = None):
        check_model_args(scenario, consts, rng)
        tp = scenario.tracker
        self.consts = consts or SensingConstants.from_scenario(scenario)
        self.q_b = np.asarray(scenario.geometry.iuav_enu, float)
        self.fc = scenario.sensing.fc_hz
        self.delta = scenario.system.slot_s
        self.F = transition_matrix(self.delta)
        self.Q = process_covariance(self.delta, tp.matched_accel_psd)
        self.P0 = np.diag([tp.init_pos_std_m ** 2] * 3 + [tp.init_vel_std_mps ** 2] * 3)
        self.state = None                 # alpha_e[n], told by reveal()
        self.P = self.P0.copy()           # the bound after the last echo
        self.P_pred = self.P0.copy()

    def reveal(self, state_prev, state) -> None:
        """The true state alpha_e[n] at slot n, before its prediction."""
        self.state = np.array(state, float)

    def _truth(self) -> np.ndarray:
        if self.state is None:
            raise RuntimeError("the genie has not been told the true state: the slot loop "
                               "calls reveal() before each slot")
        return self.state.copy()

    def _absorb(self, P_prior, snr) -> Posterior:
        """P = (P_prior^-1 + SNR J(alpha))^-1, eq. (18) at the true state; no echo
        (NaN, snr <= 0 or None): P = P_prior."""
        x = self._truth()
        if snr is not None and np.isfinite(snr) and snr > 0:
            J = fisher_per_snr(x, self.q_b, self.consts, self.fc)
            P = posterior_covariance(P_prior, J, float(snr))
        else:
            P = P_prior
        self.P = 0.5 * (P + P.T)
        return Posterior(x=x, cov=self.P.copy())

    def initialise(self, beta, snr: float | None = None) -> Posterior:
        """Slot 1: the cue's prior and the first echo's information at the true state."""
        return self._absorb(self.P0, snr if np.all(np.isfinite(beta)) else None)

    def predict(self) -> Prediction:
        """alpha_e[n] itself, with P[n|n-1] = F P[n-1] F^T + Q."""
        P = self.F @ self.P @ self.F.T + self.Q
        self.P_pred = 0.5 * (P + P.T)
        return Prediction(x=self._truth(), c_pred=self.P_pred.copy())

    def update(self, beta, snr: float) -> Posterior:
        """P[n] from P[n|n-1] and the echo's SNR (skipped for a missed echo)."""
        return self._absorb(self.P_pred, snr if np.all(np.isfinite(np.asarray(beta, float)))
                            else None)
