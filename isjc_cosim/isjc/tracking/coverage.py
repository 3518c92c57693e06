"""C3's uncertainty ball calibrated online to its coverage (``tracker.uncertainty_bound =
"calibrated"``).

The robust design (Sec. 4, C3) guarantees secrecy for every channel error inside
||Delta h_be[n|n-1]||^2 <= sigma_h^2.  The ``mc`` bound takes sigma_h^2 as the
``mc_quantile`` quantile of the channel error under the tracker's own N(alpha_hat[n|n-1],
C_e[n|n-1]); when the tracker is overconfident (a CV model in a turn) the true channel
leaves that ball far more often than the quantile claims.  Here the I-UAV corrects the
claim from what it observes, never the truth:

sigma_h^2[n] = the ``mc`` bound of N(alpha_hat[n|n-1], lambda[n] C_e[n|n-1]),
lambda[n] = lambda_inn[n] * exp(theta[n]) >= 1,

two factors on the predicted covariance:

* **innovation inflation** lambda_inn: the normalised square of the state innovation,
  q[n] = (x[n] - x[n|n-1])^T (C[n|n-1] - C[n])^+ (x[n] - x[n|n-1]) with r[n] the rank of
  C[n|n-1] - C[n] -- for a Kalman update x[n] - x[n|n-1] = K y and
  C[n|n-1] - C[n] = K S K^T, so q is the NIS, computed from the posterior and the
  prediction alone (any tracker, no access to its innovation).  Over the last
  ``calibration_window`` echoes, lambda_inn = sum q / sum r where sum q exceeds the
  chi^2_{sum r} quantile at ``coverage`` (the covariance-matching estimate of Mehra 1972,
  gated by the NIS test of Bar-Shalom, Li & Kirubarajan 2001, Sec. 5.4), else 1: a
  consistent tracker is inflated in only 1 - coverage of its slots, an overconfident
  one from the first echo after a turn starts.
* **online conformal level** theta: adaptive conformal inference (Gibbs & Candes 2021)
  in its quantile-tracking form (Angelopoulos, Candes & Tibshirani 2023, conformal PID
  control): theta[n+1] = clip(theta[n] + eta (m[n] - (1 - coverage)), -1, log lambda_max),
  eta = ``calibration_rate``, acting as the factor exp(max(theta, 0)).  The miss m[n] of slot n is unknown (it needs the truth);
  the posterior after slot n's echo stands in for it: m[n] is the share of the fixed
  ``mc`` draws alpha ~ N(x[n], lambda' C[n]) whose channel lies outside slot n's ball
  around h_be[n|n-1], the posterior probability that the ball missed, with
  lambda' = max(lambda[n], lambda_inn[n+1] exp(max(theta[n], 0))): the posterior as
  overconfident as the prediction was taken to be, or as its own innovation (slot n's,
  in lambda_inn[n+1]) now says.  Summing the steps, eta sum_n (m[n] - alpha) = theta[T] -
  theta[0] minus what the clips removed; the lower clip only adds, so over T slots the
  mean of m exceeds alpha = 1 - coverage by at most log(lambda_max) / (eta T) unless the
  inflation saturates at lambda_max (the ACI argument, one-sided because the bound is
  never narrowed below the tracker's own).  It corrects what lambda_inn leaves, e.g. a
  lag that the echo noise hides from the innovation.

theta starts at 0 and both factors are floored at 1, so calibration only ever widens the
tracker's own ``mc`` claim: where the tracker is consistent (straight flight) the bound
stays the ``mc`` bound.  The slot loop calls :meth:`CalibratedBound.calibrate` on each
slot's :class:`Prediction` (after the tracker's predict) and :meth:`observe` with its
:class:`Posterior` (after the echo); nothing else reaches it.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque

import numpy as np

from ..interfaces import ChannelSide, Posterior, Prediction, channel_error_samples

#: the calibration's state in ``slots.parquet`` (slots of a ``calibrated`` run)
CALIBRATION_COLUMNS = ("bound_inflation", "bound_innovation", "bound_conformal",
                       "bound_miss_proxy")

#: largest total inflation lambda of C_e[n|n-1] (and exp of theta's upper clip)
MAX_INFLATION = 1e4

#: lowest conformal level theta: below 0 it narrows nothing (the factor is exp(max(theta,
#: 0))) but lets a consistent tracker's zero-drift proxy noise average out instead of
#: ratcheting the bound up, while a turn after long straight flight finds it at most one
#: e-fold below acting
THETA_MIN = -1.0

#: ``method`` of :class:`CalibratedBound` (an argument for A/B studies, not a scenario key)
METHODS = ("innovation+conformal", "innovation", "conformal")


def normalised_state_innovation(pred_x, pred_c, post_x, post_c, rel_tol: float = 1e-9):
    """(x[n] - x[n|n-1])^T (C[n|n-1] - C[n])^+ (x[n] - x[n|n-1]) and the rank of
    C[n|n-1] - C[n] (NaN, 0 when the update changed nothing)."""
    d = np.asarray(post_x, float) - np.asarray(pred_x, float)
    D = np.asarray(pred_c, float) - np.asarray(post_c, float)
    w, V = np.linalg.eigh(0.5 * (D + D.T))
    keep = w > rel_tol * max(float(w.max()), 0.0) if w.max() > 0 else np.zeros_like(w, bool)
    r = int(keep.sum())
    if r == 0:
        return math.nan, 0
    u = V[:, keep].T @ d
    return float(np.sum(u * u / w[keep])), r


class CalibratedBound:
    """The ``calibrated`` sigma_h^2 (module docstring) on a :class:`ChannelSide`'s
    geometry and its fixed ``mc`` draws.

    Parameters
    ----------
    side : the slot loop's :class:`ChannelSide` (its ``mc`` draws and ``tracker`` keys).
    method : which factors act: both (default), ``innovation`` or ``conformal`` only.
    """

    def __init__(self, side: ChannelSide, method: str = METHODS[0]):
        if method not in METHODS:
            raise ValueError(f"unknown calibration method {method!r}")
        tp = side.params
        self.side, self.method = side, method
        self.alpha = 1.0 - float(tp.coverage)
        self.rate = float(tp.calibration_rate)
        self.theta = 0.0
        self._nis = deque(maxlen=int(tp.calibration_window))
        self._gates: dict[int, float] = {}
        self._slot = None                  # (x, c, sigma_h2, lambda, h_be_hat) in flight
        self.state = self.empty_state()

    @staticmethod
    def empty_state() -> dict:
        return {c: math.nan for c in CALIBRATION_COLUMNS}

    def innovation_factor(self) -> float:
        """lambda_inn = clip(mean normalised state innovation of the window, 1, max)."""
        if "innovation" not in self.method or not self._nis:
            return 1.0
        q, dof = np.sum([a for a, _ in self._nis]), int(np.sum([r for _, r in self._nis]))
        if q <= self._gate(dof):
            return 1.0
        return float(np.clip(q / dof, 1.0, MAX_INFLATION))

    def _gate(self, dof: int) -> float:
        """The chi^2_dof quantile at ``coverage`` a consistent tracker's windowed NIS
        exceeds only in a share 1 - coverage of the slots."""
        g = self._gates.get(dof)
        if g is None:
            from scipy.stats import chi2
            g = self._gates[dof] = float(chi2.ppf(1.0 - self.alpha, dof))
        return g

    def conformal_factor(self) -> float:
        """exp(theta), the online conformal level as a covariance factor."""
        return math.exp(max(self.theta, 0.0)) if "conformal" in self.method else 1.0

    def calibrate(self, pred: Prediction) -> Prediction:
        """Slot n's prediction with sigma_h^2 of N(x, lambda C) (its other fields kept)."""
        x, c = np.asarray(pred.x, float), np.asarray(pred.c_pred, float)
        li, lc = self.innovation_factor(), self.conformal_factor()
        lam = min(li * lc, MAX_INFLATION)
        s2 = self.side.uncertainty_at(x, lam * c, "mc")
        h0 = pred.h_be_hat if pred.h_be_hat is not None else self.side.channel_at(x)
        self._slot = (x, c, s2, lam, np.asarray(h0))
        self.state = {"bound_inflation": lam, "bound_innovation": li,
                      "bound_conformal": lc, "bound_miss_proxy": math.nan}
        return dataclasses.replace(pred, sigma_h2=float(s2))

    def miss_proxy(self, post: Posterior) -> float:
        """m[n]: the share of draws alpha ~ N(x[n], lambda' C[n]) whose channel error
        against h_be[n|n-1] exceeds slot n's sigma_h^2 (NaN without an update)."""
        x, c, s2, lam, h0 = self._slot
        xp, cp = np.asarray(post.x, float), np.asarray(post.cov, float)
        if np.array_equal(xp, x) and np.array_equal(cp, c):
            return math.nan
        # the posterior is as overconfident as the prediction was taken to be, or as its
        # own innovation now says, whichever is more
        lam = max(lam, min(self.innovation_factor() * self.conformal_factor(), MAX_INFLATION))
        side = self.side
        e = channel_error_samples(xp, lam * cp, side.q_b, side.beta0, side.tx_array,
                                  side._z_mc, h_ref=h0)
        return float(np.mean(e > s2))

    def observe(self, post: Posterior) -> dict:
        """After slot n's echo: the miss proxy, theta's step and the innovation's
        normalised square; returns slot n's calibration state (:data:`CALIBRATION_COLUMNS`)."""
        if self._slot is None:
            return self.empty_state()
        x, c = self._slot[:2]
        q, r = normalised_state_innovation(x, c, post.x, post.cov)
        if r and math.isfinite(q):
            self._nis.append((q, r))
        m = self.miss_proxy(post)
        if math.isfinite(m) and "conformal" in self.method:
            self.theta = float(np.clip(self.theta + self.rate * (m - self.alpha),
                                       THETA_MIN, math.log(MAX_INFLATION)))
        self.state["bound_miss_proxy"] = m
        self._slot = None
        return dict(self.state)
