"""The Gaussian filters of the E-UAV tracker (paper Sec. 3.3), one class each, over
:class:`~isjc_cosim.isjc.tracking.base.FilterTracker`; :func:`build_filter` picks one by
``tracker.filter``.

State alpha_e = [q; qdot] (ENU m, m/s) plus the motion model's extra states
(:mod:`isjc_cosim.isjc.tracking.motion`: ``cv`` = eq. (10), ``ct``, ``ca``).  Filters
(``tracker.filter``):

``ekf``   (:class:`EKF`) the paper's extended Kalman filter, eqs. (11)-(16), one
          linearisation at the prediction; initialised by inverting g at the first echo
          (linearised covariance).
``iekf``  (:class:`IEKF`) the iterated EKF (Gauss-Newton, ``tracker.iterations`` steps).
``ukf``   (:class:`UKF`) the unscented Kalman filter (default): sigma points through f
          and g, and an unscented initialiser.  At the default geometry's far range the
          echo fixes the range to ~2 m while the angle error is ~0.14 rad (~140 m across
          the beam); the range sphere then curves by d sigma_theta^2 / 2 ~ 10 m inside one
          sigma, which a linearised update ignores (it reports ~2 m along the line of
          sight and is biased outward).  The sigma points carry that curvature into the
          innovation covariance (docs/calibration.md, tracker section).
``sukf``  (:class:`SUKF`) the unscented filter on the echo's own coordinates: the position
          as range, azimuth and elevation about the I-UAV and the velocity in the
          line-of-sight frame (:func:`~.spherical.to_spherical`), so the range shell is a
          plane of the state and the Doppler is linear in it; f runs in ENU between
          :func:`~.spherical.from_spherical` and back, Q_alpha enters through the Jacobian
          of the map, and the covariance weights are those of the scaled unscented
          transform with alpha = 1, beta = 2 (:data:`COV_BETA`; ``ukf`` keeps beta = 0).
          Singular within metres of the I-UAV's vertical, where the azimuth is undefined.
          The allocator and the metrics see the ENU moments of its Gaussian (the curved
          shell's mean and covariance), by quadrature over the two angles
          (:func:`~.spherical.spherical_moments`); an IMM mixes its modes in this frame.

The slot loop drives any tracker through :class:`~isjc_cosim.isjc.interfaces.Tracker`:
``initialise`` -> ``predict`` (a ``Prediction``) -> ``update`` (a ``Posterior``).
"""

from __future__ import annotations

import math

import numpy as np

from ..sensing.measurement import (SPEED_OF_LIGHT, SensingConstants, measurement_function,
                                   measurement_jacobian)
from .base import DIM_Z, FilterTracker
from .gaussian import moment_match, sample_moments, sigma_points
from .spherical import (from_spherical, spherical_jacobian, spherical_moments, to_spherical,
                        wrap_azimuth)

#: beta of the covariance weights (the scaled unscented transform with alpha = 1: the
#: centre sigma point's covariance weight + beta) per filter; the EKFs have none.  Read
#: when a filter is built.
COV_BETA = {"ukf": 0.0, "sukf": 2.0}


class EKF(FilterTracker):
    """The paper's extended Kalman filter: one linearisation at the prediction
    (eqs. 13-16); initialised through the linearised inverse of g."""

    filter = "ekf"

    @property
    def n_iterations(self) -> int:
        """Gauss-Newton steps of the update (1: the EKF)."""
        return 1

    def _echo_prior(self, fix, x, snr, sv2):
        """Position covariance: the measurement covariance mapped through the linearised
        inverse of g; velocity: the radial speed's variance along the line of sight."""
        u, d, theta, phi = fix.unit, fix.range_m, fix.theta, fix.phi
        c = self.consts
        P = np.zeros((6, 6))
        dq = np.column_stack([
            u,
            d * np.array([math.cos(phi) * math.cos(theta), -math.cos(phi) * math.sin(theta), 0.0]),
            d * np.array([-math.sin(phi) * math.sin(theta), -math.sin(phi) * math.cos(theta),
                          math.cos(phi)])])
        var = np.array([(SPEED_OF_LIGHT / 2) ** 2 * c.c_tau, c.c_theta, c.c_phi]) / snr
        P[:3, :3] = dq @ np.diag(var) @ dq.T
        svr2 = (SPEED_OF_LIGHT / (2 * self.fc)) ** 2 * c.c_nu / snr
        P[3:, 3:] = svr2 * np.outer(u, u) + sv2 * (np.eye(3) - np.outer(u, u))
        return x, P

    def _propagate(self):
        F = self.motion.jacobian(self.xs)
        return self.motion.f(self.xs), F @ self.Ps @ F.T

    def _correct(self, z, A, R):
        xp, Pp = self.xs_pred, self.Ps_pred
        n_it = self.n_iterations
        xi = xp
        for _ in range(n_it):
            # Gauss-Newton (IEKF) step x_pred + K_i (z - g(x_i) - G_i (x_pred - x_i));
            # one step at x_0 = prediction is the paper's EKF
            G = np.zeros((DIM_Z, self.dim))
            G[:, :6] = A @ measurement_jacobian(xi[:6], self.q_b, self.fc)
            gi = A @ measurement_function(xi[:6], self.q_b, self.fc)
            S = G @ Pp @ G.T + R
            K = np.linalg.solve(S, G @ Pp).T
            y = z - gi - G @ (xp - xi)
            xi = xp + K @ y
        x = xi
        IKG = np.eye(self.dim) - K @ G
        P = IKG @ Pp
        y = z - A @ measurement_function(xp[:6], self.q_b, self.fc) if n_it > 1 else y
        return x, P, y, S


class IEKF(EKF):
    """The iterated EKF: ``tracker.iterations`` Gauss-Newton steps of the update; the
    innovation reported is the one at the prediction."""

    filter = "iekf"

    @property
    def n_iterations(self) -> int:
        return max(1, int(self.params.iterations))


class UKF(FilterTracker):
    """The unscented Kalman filter: sigma points through f and g, and an unscented
    initialiser (the range sphere's curvature included)."""

    filter = "ukf"

    def _default_cov_beta(self) -> float:
        return COV_BETA.get(self.filter, 0.0)

    def _wc(self, w):
        """Covariance weights: the mean's, the centre's + ``cov_beta`` (alpha = 1).  With
        alpha = 1 the beta term adds beta times the centre point's deviation from the
        propagated mean, i.e. it widens every sigma-point covariance where f or g bends."""
        if not self.cov_beta:
            return w
        wc = w.copy()
        wc[0] += self.cov_beta
        return wc

    def _echo_variances(self, phi: float, snr: float) -> np.ndarray:
        """Variances of (range, azimuth, elevation, radial speed) of one echo at ``snr``."""
        c = self.consts
        return np.array([(SPEED_OF_LIGHT / 2) ** 2 * c.c_tau, c.c_theta / math.cos(phi) ** 2,
                         c.c_phi, (SPEED_OF_LIGHT / (2 * self.fc)) ** 2 * c.c_nu]) / snr

    def _echo_prior(self, fix, x, snr, sv2):
        """Mean and covariance of the inverse of g over sigma points of (range, azimuth,
        elevation, radial speed)."""
        var = self._echo_variances(fix.phi, snr)
        W, wts = sigma_points(np.array([fix.range_m, fix.theta, fix.phi, fix.radial_speed]),
                              np.diag(var), self.lam)
        cp, sp = np.cos(W[:, 2]), np.sin(W[:, 2])
        U = np.stack([cp * np.sin(W[:, 1]), cp * np.cos(W[:, 1]), sp], axis=1)
        x, P = moment_match(wts, np.hstack([self.q_b + W[:, :1] * U, W[:, 3:4] * U]),
                            np.zeros((len(wts), 6, 6)))
        u = fix.unit
        P[3:, 3:] += sv2 * (np.eye(3) - np.outer(u, u))
        return x, P

    def _propagate(self):
        X, w = sigma_points(self.xs, self.Ps, self.lam)
        return sample_moments(w, self._wc(w), self.motion.f(X))

    def _h(self, X, A):
        return measurement_function(X[..., :6], self.q_b, self.fc) @ A.T

    def _prior(self):
        """The predicted Gaussian the update's sigma points are drawn from."""
        return self.xs_pred, self.Ps_pred

    def _enu_points(self, X):
        """Sigma points as ENU states (the argument of g)."""
        return X

    def _correct(self, z, A, R):
        xp, Pp = self._prior()
        X, w = sigma_points(xp, Pp, self.lam)
        Z = self._h(self._enu_points(X), A)
        wc = self._wc(w)
        zm = w @ Z
        dZ, dX = Z - zm, X - xp
        S = (wc[:, None] * dZ).T @ dZ + R
        C = (wc[:, None] * dX).T @ dZ
        K = np.linalg.solve(S, C.T).T
        y = z - zm
        x = xp + K @ y
        P = Pp - K @ S @ K.T
        return x, P, y, S


class SUKF(UKF):
    """The unscented filter on the echo's own coordinates (module docstring): its Gaussian
    (``ys``, ``Pys``) is in the spherical frame; ``xs``/``Ps`` mirror its ENU moments."""

    filter = "sukf"
    frame = "spherical"

    def __init__(self, scenario, consts: SensingConstants | None = None,
                 rng: np.random.Generator | None = None, *, model: str | None = None,
                 cov_beta: float | None = None):
        super().__init__(scenario, consts, rng, model=model, cov_beta=cov_beta)
        # the filter's own Gaussian, position as (range, azimuth, elevation)
        self.ys, self.Pys = self.xs.copy(), self.Ps.copy()
        self.ys_pred, self.Pys_pred = self.ys.copy(), self.Pys.copy()

    def set_state(self, x, P) -> None:
        """Start from the ENU Gaussian (x, P): its unscented image in the filter's frame;
        ``xs``/``Ps`` stay as given until the next prediction."""
        super().set_state(x, P)
        self.ys, self.Pys = self._to_sph(self.xs, self.Ps)

    def own_state(self):
        """(mean, covariance) of the spherical state."""
        return self.ys.copy(), self.Pys.copy()

    def set_own_state(self, y, P) -> None:
        """Start from a spherical Gaussian; the ENU moments ``xs``/``Ps`` follow at the
        next prediction, not computed twice."""
        self.ys, self.Pys = np.array(y, float), np.array(P, float)

    def align_own(self, y, ref):
        """The azimuth of ``y`` unwrapped next to that of ``ref``, so the mixture's mean
        is meaningful."""
        return wrap_azimuth(y, ref[1])

    def _to_sph(self, x, P):
        """Unscented transform of N(x, P) (ENU) into the spherical state."""
        X, w = sigma_points(x, P, self.lam)
        Y = to_spherical(X, self.q_b)
        return sample_moments(w, self._wc(w), wrap_azimuth(Y, Y[0, 1]))

    def _to_enu(self, y, Py):
        """The spherical N(y, Py) in ENU: the moment-matched Gaussian of the curved range
        shell (what the allocator and the metrics see), :func:`~.spherical.spherical_moments`."""
        return spherical_moments(y, Py, self.q_b)

    def _mirror(self, pred: bool = False) -> None:
        self.xs, self.Ps = self._to_enu(self.ys, self.Pys)
        if pred:
            self.ys_pred, self.Pys_pred = self.ys.copy(), self.Pys.copy()
            self.xs_pred, self.Ps_pred = self.xs.copy(), self.Ps.copy()

    def _echo_prior(self, fix, x, snr, sv2):
        """The echo's quantities as measured: its own frame needs no transform."""
        var = self._echo_variances(fix.phi, snr)
        x = np.array([fix.range_m, fix.theta, fix.phi, fix.radial_speed, 0.0, 0.0])
        return x, np.diag(np.r_[var, sv2, sv2])

    def _start(self, xs, Ps, from_echo: bool) -> None:
        if from_echo:
            self.ys, self.Pys = xs, Ps
        else:             # an isotropic ENU prior: into the filter's frame
            self.ys, self.Pys = self._to_sph(xs, Ps)
        self._mirror(pred=True)

    def predict_state(self) -> None:
        """Sigma points of the spherical state through ENU, f and back; Q_alpha enters
        through the Jacobian of the spherical map at the predicted mean (its position
        spread, ~1 m per slot at q = 2, is straight on the scale of the shell's
        curvature)."""
        m = self.motion
        Y, w = sigma_points(self.ys, self.Pys, self.lam)
        Yp = to_spherical(m.f(from_spherical(Y, self.q_b)), self.q_b)
        yp, Pf = sample_moments(w, self._wc(w), wrap_azimuth(Yp, Yp[0, 1]))
        self._update_fading()
        J = spherical_jacobian(from_spherical(yp, self.q_b), self.q_b)
        Pp = self.fading * Pf + J @ m.Q @ J.T
        self.ys, self.Pys = yp, 0.5 * (Pp + Pp.T)
        self._mirror(pred=True)

    def _prior(self):
        return self.ys_pred, self.Pys_pred

    def _enu_points(self, X):
        return from_spherical(X, self.q_b)

    def _store(self, x, P) -> None:
        self.ys, self.Pys = x, P
        self._mirror()


#: ``tracker.filter`` -> its class
FILTERS = {cls.filter: cls for cls in (EKF, IEKF, UKF, SUKF)}


def build_filter(scenario, consts: SensingConstants | None = None,
                 rng: np.random.Generator | None = None, *, model: str | None = None,
                 filter: str | None = None, cov_beta: float | None = None) -> FilterTracker:
    """The filter of ``tracker.filter`` (or ``filter``) on the motion model of
    ``tracker.model`` (or ``model``)."""
    name = filter or scenario.tracker.filter
    if name not in FILTERS:
        raise ValueError(f"unknown filter {name!r}")
    return FILTERS[name](scenario, consts, rng, model=model, cov_beta=cov_beta)
