"""Interacting multiple model tracker (Blom & Bar-Shalom) over filter objects.

Modes (``tracker.imm_models``, e.g. ``cv,ct``) are filters
(:class:`~isjc_cosim.isjc.tracking.base.FilterTracker`, built by
:func:`~isjc_cosim.isjc.tracking.factory.build_imm`), each on its own state; as in
filterpy's ``IMMEstimator``, the IMM mixes over the modes' public state and covariance
(``own_state`` / ``set_own_state``), asks each to predict and update, and reads its
likelihood (``loglik``).  A Markov chain with switch probability p = ``tracker.imm_switch_prob``
(Pi_ii = 1 - p, Pi_ij = p / (M - 1)) links them.  One slot:

1. mixing: c_j = sum_i Pi_ij mu_i, mu_{i|j} = Pi_ij mu_i / c_j, and each mode j starts
   from the moment-matched mixture of the modes' posteriors expressed in its state.
   The common states are alpha_e = [q; qdot]; a mode's extra states (turn rate,
   acceleration) come from modes of the same model, and from that model's prior
   (``extra_mean``, ``extra_var``) for modes that lack them.  The mixture is taken in
   the filter's own coordinates (``sukf``: range, azimuth, elevation and the
   line-of-sight velocity), so a mode's range shell survives the mixing;
2. each mode predicts; the allocator sees the moment-matched mixture of the predicted
   alpha_e under the predicted mode probabilities c_j: its mean is alpha_hat[n|n-1],
   its covariance C_e[n|n-1] (spread of the means included), and from that Gaussian
   come eq. (12)'s channel, the bound sigma_h^2 and C4's Fisher term (eq. 18);
3. each mode updates with the same reduced measurement (the projection at the mixture's
   prediction, so the likelihoods compare one quantity); mu_j ~ c_j N(y_j; 0, S_j);
4. the posterior alpha_hat[n], C_e[n] is the moment-matched mixture under mu_j.
"""

from __future__ import annotations

import numpy as np

from ...evaluation.consistency import nis
from ..interfaces import Posterior, Prediction
from .base import FilterTracker, TrackerBase
from .gaussian import moment_match


def mixing_weights(mu, Pi):
    """c_j = sum_i Pi_ij mu_i and mu_{i|j} = Pi_ij mu_i / c_j (rows i, columns j)."""
    mu = np.asarray(mu, float)
    c = mu @ Pi
    return c, (Pi * mu[:, None]) / c[None, :]


def convert_state(x, P, src, dst):
    """Mode ``src``'s (x, P) in mode ``dst``'s state: alpha_e in common, extras by model."""
    if src.name == dst.name:
        return x, P
    xd = np.concatenate([x[:6], dst.extra_mean])
    Pd = np.zeros((dst.dim, dst.dim))
    Pd[:6, :6] = P[:6, :6]
    Pd[6:, 6:] = np.diag(dst.extra_var)
    return xd, Pd


class IMMTracker(TrackerBase):
    """IMM of filter objects ``modes`` (moment-matched mixture), implementing ``Tracker``.

    ``modes``: the mode filters, in one ``frame`` (their own coordinates are mixed);
    Pi from ``tracker.imm_switch_prob``; ``consts``, ``rng`` as for any tracker (the
    Monte-Carlo bound is drawn from the mixture, never from a mode).
    """

    model = "imm"

    def __init__(self, scenario, modes: list[FilterTracker], consts=None, rng=None):
        self._setup(scenario, consts, rng)
        if not modes or len({m.frame for m in modes}) > 1:
            raise ValueError("an IMM needs at least one mode, all in one frame, got "
                             f"{[(m.model, m.frame) for m in modes]}")
        self.modes = list(modes)
        self.names = [m.model for m in self.modes]
        M = len(self.modes)
        p = self.params.imm_switch_prob if M > 1 else 0.0
        self.Pi = np.full((M, M), p / max(M - 1, 1))
        np.fill_diagonal(self.Pi, 1.0 - p)
        self.mu = np.full(M, 1.0 / M)
        self.c = self.mu.copy()
        self.y = self.S = None

    def _mix6(self, w, pred: bool):
        """The modes' alpha_e (predicted or posterior) moment-matched under weights w."""
        xs = [m.x_pred if pred else m.x for m in self.modes]
        Ps = [m.c_pred if pred else m.P for m in self.modes]
        return moment_match(w, xs, Ps)

    x = property(lambda self: self._mix6(self.mu, False)[0])
    P = property(lambda self: self._mix6(self.mu, False)[1])
    x_pred = property(lambda self: self._xp)
    c_pred = property(lambda self: self._cp)

    def _probs(self, mu):
        return {f"mode_prob_{n}": float(p) for n, p in zip(self.names, mu)}

    def posterior(self) -> Posterior:
        x, P = self._mix6(self.mu, False)
        q = nis(self.y, self.S) if self.y is not None else float("nan")
        return Posterior(x=x, cov=P, nis=q, extras=self._probs(self.mu))

    def initialise(self, beta, snr=None) -> Posterior:
        for m in self.modes:
            m.initialise(beta, snr)
        self._xp, self._cp = self._mix6(self.mu, False)
        return self.posterior()

    def predict(self) -> Prediction:
        """Mixing, mode predictions and the predicted mixture (steps 1-2)."""
        self.c, mix = mixing_weights(self.mu, self.Pi)
        starts = []
        own = [mi.own_state() for mi in self.modes]
        ref = own[0][0]                         # e.g. azimuths next to the first mode's
        own = [(mi.align_own(y, ref), P) for (y, P), mi in zip(own, self.modes)]
        for j, mj in enumerate(self.modes):
            conv = [convert_state(y, P, mi.motion, mj.motion)
                    for (y, P), mi in zip(own, self.modes)]
            starts.append(moment_match(mix[:, j], [a for a, _ in conv], [b for _, b in conv]))
        for mj, (x0, P0) in zip(self.modes, starts):
            mj.set_own_state(x0, P0)
            mj.predict_state()
        self._xp, self._cp = self._mix6(self.c, True)
        return self.prediction(self._probs(self.c))

    def update(self, beta, snr) -> Posterior:
        """Mode updates with a common reduced measurement, mode probabilities (steps 3-4)."""
        beta = np.asarray(beta, float)
        if not snr > 0 or not np.all(np.isfinite(beta)):
            for m in self.modes:
                m.update(beta, snr)
            self.mu, self.y, self.S = self.c.copy(), None, None
            return self.posterior()
        A, R = self.reduced_measurement(self._xp, snr)
        zs, Ss = [], []
        for m in self.modes:
            m.update(beta, snr, A=A, R=R)
            zs.append(A @ beta - m.y)
            Ss.append(m.S)
        ll = np.array([m.loglik for m in self.modes])
        w = self.c * np.exp(ll - ll.max())
        self.mu = w / w.sum()
        # the mixture's predicted measurement and innovation covariance (for the NIS)
        zm, S = moment_match(self.c, zs, Ss)
        self.y, self.S = A @ beta - zm, S
        return self.posterior()

