"""E-UAV tracking (paper Sec. 3.3): Gaussian filters on a motion model, and the IMM.

State alpha_e = [q; qdot] (ENU m, m/s) plus the motion model's extra states
(:mod:`isjc_cosim.isjc.motion`: ``cv`` = eq. (10), ``ct``, ``ca``).  Filters
(``tracker.filter``):

``ekf``   the paper's extended Kalman filter, eqs. (11)-(16), one linearisation at the
          prediction; initialised by inverting g at the first echo (linearised covariance).
``iekf``  the iterated EKF (Gauss-Newton, ``tracker.iterations`` steps).
``ukf``   the unscented Kalman filter (default): sigma points through f and g, and an
          unscented initialiser.  At the default geometry's far range the echo fixes the
          range to ~2 m while the angle error is ~0.14 rad (~140 m across the beam); the
          range sphere then curves by d sigma_theta^2 / 2 ~ 10 m inside one sigma, which a
          linearised update ignores (it reports ~2 m along the line of sight and is biased
          outward).  The sigma points carry that curvature into the innovation covariance
          (docs/calibration.md, tracker section).
``sukf``  the unscented filter on the echo's own coordinates: the position as range,
          azimuth and elevation about the I-UAV and the velocity in the line-of-sight
          frame (:func:`to_spherical`), so the range shell is a plane of the state and
          the Doppler is linear in it; f runs in ENU between :func:`from_spherical` and
          back, Q_alpha enters through the Jacobian of the map, and the covariance
          weights are those of the scaled unscented transform with alpha = 1, beta = 2
          (:data:`COV_BETA`; ``ukf`` keeps beta = 0).  Singular within metres of the
          I-UAV's vertical, where the azimuth is undefined.
          The allocator and the metrics see the ENU moments of its Gaussian (the curved
          shell's mean and covariance), by quadrature over the two angles
          (:func:`spherical_moments`); an IMM mixes its modes in this frame.

Measurement update in the 4-dimensional range of Q_beta (see
:mod:`isjc_cosim.isjc.sensing`): z = T^T S beta with S = ``MEASUREMENT_SCALE`` and
T = [e_tau, e_nu, (0,0,cos theta,-sin theta,0), e_sinphi] at the predicted state,
i.e. eqs. (13)-(16) with S^+ in place of S^-1 for the rank-deficient Q_beta.

Adaptive process noise (``tracker.adaptive``): a NIS-driven fading factor
lambda = clip(mean NIS of the last ``adaptive_window`` updates / 4, 1, ``adaptive_max``)
scales F C F^T in eq. (11).

The slot loop drives any tracker through :class:`~isjc_cosim.isjc.interfaces.Tracker`:
``initialise`` -> ``predict`` (a :class:`Prediction`) -> ``update`` (a :class:`Posterior`).
"""

from __future__ import annotations

import math
from collections import deque
from functools import lru_cache

import numpy as np

from ..consistency import nees, nis, squared_error
from ..interfaces import ChannelSide, Posterior, Prediction
from .motion import make_model, process_covariance, transition_matrix  # noqa: F401 (re-export)
from ..sensing.information import (covariance_factor, posterior_covariance, posterior_mse,
                                   required_snr)
from ..sensing.measurement import (MEASUREMENT_SCALE, SPEED_OF_LIGHT, SensingConstants,
                                   invert_measurement, measurement_covariance,
                                   measurement_function, measurement_jacobian)

#: the 4 reduced measurement components (dof of the NIS)
DIM_Z = 4

#: ``tracker.filter``
FILTERS = ("ekf", "iekf", "ukf", "sukf")

#: beta of the covariance weights (the scaled unscented transform with alpha = 1: the
#: centre sigma point's covariance weight + beta) per filter; the EKFs have none
COV_BETA = {"ukf": 0.0, "sukf": 2.0}


def range_projection(alpha, q_b) -> np.ndarray:
    """T (5, 4): orthonormal basis of the range of Q_beta at ``alpha`` (tangent of (sin, cos))."""
    r = np.asarray(alpha, float)[:3] - np.asarray(q_b, float)
    rho = math.hypot(r[0], r[1])
    s, c = r[0] / rho, r[1] / rho
    T = np.zeros((5, 4))
    T[0, 0] = T[1, 1] = T[4, 3] = 1.0
    T[2, 2], T[3, 2] = c, -s
    return T


def _factor(C):
    """L L^T = C: Cholesky, or the eigendecomposition's factor where C is singular."""
    try:
        return np.linalg.cholesky(C)
    except np.linalg.LinAlgError:
        return covariance_factor(C)


def sigma_points(x, P, lam: float):
    """Symmetric sigma points x, x +/- columns of sqrt((n + lam) P), and their weights."""
    n = len(x)
    L = _factor((n + lam) * 0.5 * (P + P.T))
    X = np.vstack([x, x + L.T, x - L.T])
    w = np.full(2 * n + 1, 0.5 / (n + lam))
    w[0] = lam / (n + lam)
    return X, w


def sample_moments(wm, wc, Y):
    """Mean (weights ``wm``) and covariance (weights ``wc``) of sigma points ``Y``."""
    m = wm @ Y
    d = Y - m
    P = (wc[:, None] * d).T @ d
    return m, 0.5 * (P + P.T)


def moment_match(weights, means, covs):
    """Mean and covariance of a Gaussian mixture (the IMM's combination)."""
    w = np.asarray(weights, float)
    m = np.asarray(means, float)
    x = w @ m
    d = m - x
    P = np.einsum("i,ijk->jk", w, np.asarray(covs, float)) + (w[:, None] * d).T @ d
    return x, 0.5 * (P + P.T)


def _los_frame(theta, phi):
    """(..., 3, 3): columns u (line of sight), e_theta, e_phi at azimuth theta (from
    north, atan2(E, N)) and elevation phi; orthonormal (left-handed: the two maps use it
    and its transpose only)."""
    st, ct, sp, cp = np.sin(theta), np.cos(theta), np.sin(phi), np.cos(phi)
    # filled in place: four np.stack calls cost ~14 % of the CV sukf's time per slot
    F = np.zeros(np.broadcast(st, sp).shape + (3, 3), dtype=np.result_type(st, sp))
    F[..., 0, 0], F[..., 1, 0], F[..., 2, 0] = cp * st, cp * ct, sp
    F[..., 0, 1], F[..., 1, 1] = ct, -st
    F[..., 0, 2], F[..., 1, 2], F[..., 2, 2] = -sp * st, -sp * ct, cp
    return F


def to_spherical(X, q_b):
    """[q; qdot; rest] -> [d, theta, phi; v_r, v_theta, v_phi; rest]: the position as range,
    azimuth and elevation about ``q_b``, the velocity in the line-of-sight frame
    (:func:`_los_frame`; v_r is what the Doppler measures).  Inverse of
    :func:`from_spherical`."""
    X = np.asarray(X, float)
    r = X[..., :3] - q_b
    d = np.linalg.norm(r, axis=-1)
    out = X.copy()
    out[..., 0] = d
    out[..., 1] = th = np.arctan2(r[..., 0], r[..., 1])
    out[..., 2] = ph = np.arcsin(np.clip(r[..., 2] / d, -1.0, 1.0))
    out[..., 3:6] = np.einsum("...ji,...j->...i", _los_frame(th, ph), X[..., 3:6])
    return out


def from_spherical(Y, q_b):
    """[d, theta, phi; v_r, v_theta, v_phi; rest] -> [q; qdot; rest] with
    q = q_b + d u(theta, phi) (the line of sight of :func:`_inverse_g`)."""
    Y = np.asarray(Y, float)
    F = _los_frame(Y[..., 1], Y[..., 2])
    out = Y.copy()
    out[..., :3] = q_b + Y[..., :1] * F[..., :, 0]
    out[..., 3:6] = np.einsum("...ij,...j->...i", F, Y[..., 3:6])
    return out


#: Gauss-Hermite nodes per angle of :func:`spherical_moments` (exact for polynomials of
#: degree 13 in each angle)
SPHERICAL_NODES = 7


@lru_cache(maxsize=4)
def _hermite_grid(nodes: int):
    """Nodes (k, 2) and weights (k,) of the tensor Gauss-Hermite rule for N(0, I_2)."""
    xi, wi = np.polynomial.hermite_e.hermegauss(nodes)
    wi = wi / wi.sum()
    Z = np.stack(np.meshgrid(xi, xi, indexing="ij"), -1).reshape(-1, 2)
    return Z, np.outer(wi, wi).ravel()


def spherical_moments(y, Py, q_b, nodes: int = SPHERICAL_NODES):
    """ENU mean and covariance of the spherical Gaussian N(y, Py) mapped by
    :func:`from_spherical`, the angles integrated by Gauss-Hermite quadrature.

    Given the angles a = (theta, phi) the map is linear in the rest b (range,
    line-of-sight velocity, extra states), X = c + M(a) b, and b | a is Gaussian with
    mean mu_b + P_ba P_aa^-1 (a - mu_a) and covariance P_bb - P_ba P_aa^-1 P_ab, so
    E[X] = E_a[c + M(a) mu(a)] and Cov X = E_a[M Sigma M^T + (E[X|a] - E[X])(...)^T]
    with only a two-dimensional integral left.  Unlike sigma points at sqrt(n + lam)
    standard deviations, this gets the curved range shell's fourth moments right at the
    angular spreads of a far, faint echo (0.1-0.5 rad, the detection limit
    ``sensing.max_angle_std_rad``): covariance to ~1e-5 of its scale there; at 1 rad the
    7-node rule is off by ~1e-2, at 2 rad by ~20 %.
    """
    y, Py = np.asarray(y, float), np.asarray(Py, float)
    n = len(y)
    ia, ib = [1, 2], [0] + list(range(3, n))
    Pr = Py[ia + ib][:, ia + ib]                       # angles first
    Paa, Pab, Pbb = Pr[:2, :2], Pr[:2, 2:], Pr[2:, 2:]
    try:
        G = np.linalg.solve(Paa, Pab).T                # P_ba P_aa^-1
    except np.linalg.LinAlgError:                      # an angle known exactly
        G = Pab.T @ np.linalg.pinv(Paa, hermitian=True)
    Sc = Pbb - G @ Pab
    Z, W = _hermite_grid(int(nodes))
    A = y[ia] + Z @ _factor(Paa).T                     # angle nodes
    Mb = y[ib] + (A - y[ia]) @ G.T                     # conditional means of b
    F = _los_frame(A[:, 0], A[:, 1])                   # (k, 3, 3)
    M = np.zeros((len(A), n, n - 2))
    M[:, :3, 0] = F[:, :, 0]
    M[:, 3:6, 1:4] = F
    M[:, 6:, 4:] = np.eye(n - 6)
    Xc = np.einsum("kij,kj->ki", M, Mb)
    Xc[:, :3] += q_b
    m = W @ Xc
    d = Xc - m
    B = np.sqrt(W)[:, None, None] * (M @ _factor(Sc))  # sum_k B_k B_k^T
    B = B.transpose(1, 0, 2).reshape(n, -1)
    P = B @ B.T + (W[:, None] * d).T @ d
    return m, 0.5 * (P + P.T)


def spherical_jacobian(x, q_b, eps: float = 1e-6) -> np.ndarray:
    """d to_spherical / d x at ``x`` (central differences, steps relative to the range)."""
    x = np.asarray(x, float)
    n = len(x)
    h = eps * max(float(np.linalg.norm(x[:3] - q_b)), 1.0)
    E = np.eye(n) * h
    Ym = to_spherical(x - E, q_b)
    Yp = _wrap_azimuth(to_spherical(x + E, q_b), Ym[:, 1])
    return ((Yp - Ym) / (2.0 * h)).T


def _wrap_azimuth(Y, ref):
    """Azimuths of sigma points unwrapped next to ``ref`` (a value, or one per point), so
    their mean and differences are meaningful."""
    Y = np.array(Y, float)
    Y[..., 1] = ref + (Y[..., 1] - ref + math.pi) % (2.0 * math.pi) - math.pi
    return Y


class _SlotSide(ChannelSide):
    """What every tracker shares: the geometry, eq. (7)/(12) at its own predicted state
    (:class:`~isjc_cosim.isjc.prediction.ChannelSide`), the uncertainty bound sigma_h^2
    and the metrics of a posterior."""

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


def _inverse_g(beta, q_b, fc):
    """(q, u, d, theta, phi, v_r) from one echo by inverting g (eq. 8)."""
    f = invert_measurement(beta, q_b, fc)
    return f.position, f.unit, f.range_m, f.theta, f.phi, f.radial_speed


class EUAVTracker(_SlotSide):
    """One motion model (``tracker.model`` in cv, ct, ca) under one filter (``tracker.filter``).

    Parameters
    ----------
    scenario : :class:`isjc_cosim.scenario.Scenario`
    consts : sensing constants (default from the scenario).
    rng : numpy Generator for the Monte-Carlo uncertainty bound's draws (fixed once:
        common random numbers across slots); default seeded from ``scenario.seed``.
    model, filter : override ``tracker.model`` / ``tracker.filter``.
    cov_beta : override the filter's :data:`COV_BETA` (sigma-point filters; an argument for
        A/B studies, not a scenario key).

    Slot order (paper Fig. 2): ``predict()`` -> allocation uses the :class:`Prediction`
    (``x_pred``, ``c_pred``, ``predicted_channel()``, ``channel_uncertainty()``,
    ``fisher_per_snr()``) -> transmit -> ``update(beta, snr)`` -> :class:`Posterior`.
    """

    def __init__(self, scenario, consts: SensingConstants | None = None,
                 rng: np.random.Generator | None = None, *, model: str | None = None,
                 filter: str | None = None, cov_beta: float | None = None):
        self._setup(scenario, consts, rng)
        tp = self.params
        self.motion = make_model(model or tp.model, self.delta, tp)
        self.model = self.motion.name
        self.filter = filter or tp.filter
        if self.filter not in FILTERS:
            raise ValueError(f"unknown filter {self.filter!r}")
        self.lam = float(tp.ukf_kappa)
        self.cov_beta = float(COV_BETA.get(self.filter, 0.0) if cov_beta is None else cov_beta)
        self.dim = self.motion.dim
        self.xs = np.zeros(self.dim)            # full state (posterior or prediction)
        self.Ps = np.eye(self.dim)
        self.xs_pred, self.Ps_pred = self.xs.copy(), self.Ps.copy()
        # sukf: the filter's own Gaussian, position as (range, azimuth, elevation)
        self.ys, self.Pys = self.xs.copy(), self.Ps.copy()
        self.ys_pred, self.Pys_pred = self.ys.copy(), self.Pys.copy()
        self._nis_hist = deque(maxlen=int(tp.adaptive_window))
        self.fading = 1.0
        self.initialised = False
        self.y = None           # last reduced innovation (scaled units)
        self.S = None           # its covariance
        self.loglik = 0.0       # log N(y; 0, S) of the last update (IMM mode likelihood)

    # ------------------------------------------------------------------ state
    x = property(lambda self: self.xs[:6].copy(),
                 doc="alpha_hat_e[n] (after update) or the prediction (after predict)")
    P = property(lambda self: self.Ps[:6, :6].copy())
    x_pred = property(lambda self: self.xs_pred[:6].copy(),
                      doc="alpha_hat_e[n|n-1] = f(alpha_hat_e[n-1]) (Sec. 3.3)")
    c_pred = property(lambda self: self.Ps_pred[:6, :6].copy(), doc="C_e[n|n-1], eq. (11)")

    def set_state(self, x, P) -> None:
        """Start from the ENU Gaussian (x, P); ``sukf`` keeps its unscented image in its
        own frame, and ``xs``/``Ps`` stay as given until the next prediction.  (The IMM
        mixes in the filter's own frame: :meth:`set_own_state`.)"""
        self.xs, self.Ps = np.array(x, float), np.array(P, float)
        if self.filter == "sukf":
            self.ys, self.Pys = self._to_sph(self.xs, self.Ps)

    def own_state(self):
        """(mean, covariance) in the filter's own coordinates: the spherical state for
        ``sukf``, ENU otherwise (what an IMM mixes, so no mode leaves its frame)."""
        if self.filter == "sukf":
            return self.ys.copy(), self.Pys.copy()
        return self.xs.copy(), self.Ps.copy()

    def set_own_state(self, y, P) -> None:
        """Start from a Gaussian given in the filter's own coordinates (:meth:`own_state`),
        to be predicted next (the IMM's mixed start): for ``sukf`` the ENU moments
        ``xs``/``Ps`` follow at that prediction, not computed twice."""
        if self.filter == "sukf":
            self.ys, self.Pys = np.array(y, float), np.array(P, float)
        else:
            self.set_state(y, P)

    # ------------------------------------------------------------------ sukf frames
    def _to_sph(self, x, P):
        """Unscented transform of N(x, P) (ENU) into the spherical state."""
        X, w = sigma_points(x, P, self.lam)
        Y = to_spherical(X, self.q_b)
        return sample_moments(w, self._wc(w), _wrap_azimuth(Y, Y[0, 1]))

    def _to_enu(self, y, Py):
        """The spherical N(y, Py) in ENU: the moment-matched Gaussian of the curved range
        shell (what the allocator and the metrics see), :func:`spherical_moments`."""
        return spherical_moments(y, Py, self.q_b)

    def _wc(self, w):
        """Covariance weights: the mean's, the centre's + ``cov_beta`` (alpha = 1).  With
        alpha = 1 the beta term adds beta times the centre point's deviation from the
        propagated mean, i.e. it widens every sigma-point covariance where f or g bends."""
        if not self.cov_beta:
            return w
        wc = w.copy()
        wc[0] += self.cov_beta
        return wc

    def _mirror(self, pred: bool = False) -> None:
        self.xs, self.Ps = self._to_enu(self.ys, self.Pys)
        if pred:
            self.ys_pred, self.Pys_pred = self.ys.copy(), self.Pys.copy()
            self.xs_pred, self.Ps_pred = self.xs.copy(), self.Ps.copy()

    def posterior(self, extras: dict | None = None) -> Posterior:
        n = nis(self.y, self.S) if self.y is not None else float("nan")
        return Posterior(x=self.x, cov=self.P, nis=n, extras=dict(extras or {}))

    # ------------------------------------------------------------------ init
    def initialise(self, beta, snr: float | None = None) -> Posterior:
        """Initial state from the first measurement by inverting g (eq. 8).

        d = c tau / 2, theta = atan2(sin, cos), phi = arcsin(sin phi), radial speed
        c nu / (2 f_c) along the line of sight; cross-range velocity 0 with std
        ``tracker.init_vel_std_mps``.  Position covariance: ``ekf``/``iekf`` map the
        measurement covariance through the linearised inverse; ``ukf`` takes the mean
        and covariance of the inverse over sigma points of (range, azimuth, elevation,
        radial speed) (the range sphere's curvature included).  With ``snr=None`` an
        isotropic ``tracker.init_pos_std_m``.  Extra states: the model's prior.
        """
        beta = np.asarray(beta, float)
        q, u, d, theta, phi, vr = _inverse_g(beta, self.q_b, self.fc)
        x = np.concatenate([q, vr * u])
        P = np.zeros((6, 6))
        sv2 = self.params.init_vel_std_mps ** 2
        c = self.consts
        if snr is None:
            P[:3, :3] = self.params.init_pos_std_m ** 2 * np.eye(3)
            P[3:, 3:] = sv2 * np.eye(3)
        elif self.filter in ("ukf", "sukf"):
            var = np.array([(SPEED_OF_LIGHT / 2) ** 2 * c.c_tau, c.c_theta / math.cos(phi) ** 2,
                            c.c_phi, (SPEED_OF_LIGHT / (2 * self.fc)) ** 2 * c.c_nu]) / snr
            if self.filter == "sukf":    # its own frame: the echo's quantities as measured
                x = np.array([d, theta, phi, vr, 0.0, 0.0])
                P = np.diag(np.r_[var, sv2, sv2])
            else:
                W, wts = sigma_points(np.array([d, theta, phi, vr]), np.diag(var), self.lam)
                cp, sp = np.cos(W[:, 2]), np.sin(W[:, 2])
                U = np.stack([cp * np.sin(W[:, 1]), cp * np.cos(W[:, 1]), sp], axis=1)
                x, P = moment_match(wts, np.hstack([self.q_b + W[:, :1] * U, W[:, 3:4] * U]),
                                    np.zeros((len(wts), 6, 6)))
                P[3:, 3:] += sv2 * (np.eye(3) - np.outer(u, u))
        else:
            dq = np.column_stack([
                u,
                d * np.array([math.cos(phi) * math.cos(theta), -math.cos(phi) * math.sin(theta), 0.0]),
                d * np.array([-math.sin(phi) * math.sin(theta), -math.sin(phi) * math.cos(theta),
                              math.cos(phi)])])
            var = np.array([(SPEED_OF_LIGHT / 2) ** 2 * c.c_tau, c.c_theta, c.c_phi]) / snr
            P[:3, :3] = dq @ np.diag(var) @ dq.T
            svr2 = (SPEED_OF_LIGHT / (2 * self.fc)) ** 2 * c.c_nu / snr
            P[3:, 3:] = svr2 * np.outer(u, u) + sv2 * (np.eye(3) - np.outer(u, u))
        xs = np.concatenate([x, self.motion.extra_mean])
        Ps = np.zeros((self.dim, self.dim))
        Ps[:6, :6] = P
        Ps[6:, 6:] = np.diag(self.motion.extra_var)
        if self.filter == "sukf":
            if snr is None:       # an isotropic ENU prior: into the filter's frame
                self.ys, self.Pys = self._to_sph(xs, Ps)
            else:
                self.ys, self.Pys = xs, Ps
            self._mirror(pred=True)
        else:
            self.xs, self.Ps = xs, Ps
            self.xs_pred, self.Ps_pred = xs.copy(), Ps.copy()
        self.y = self.S = None
        self.initialised = True
        return self.posterior()

    # ------------------------------------------------------------------ predict
    def predict_state(self) -> None:
        """alpha_hat[n|n-1] = f(alpha_hat[n-1]); C[n|n-1] = lambda F C F^T + Q (eq. 11)."""
        m = self.motion
        if self.filter == "sukf":
            self._predict_spherical()
            return
        if self.filter == "ukf":
            X, w = sigma_points(self.xs, self.Ps, self.lam)
            xp, Pf = sample_moments(w, self._wc(w), m.f(X))
        else:
            F = m.jacobian(self.xs)
            xp, Pf = m.f(self.xs), F @ self.Ps @ F.T
        self._update_fading()
        Pp = self.fading * Pf + m.Q
        self.xs, self.Ps = xp, 0.5 * (Pp + Pp.T)
        self.xs_pred, self.Ps_pred = self.xs.copy(), self.Ps.copy()

    def _update_fading(self) -> None:
        """lambda = clip(mean NIS of the last ``adaptive_window`` updates / 4, 1,
        ``adaptive_max``) when ``tracker.adaptive`` (module docstring)."""
        if self.params.adaptive and self._nis_hist:
            self.fading = float(np.clip(np.mean(self._nis_hist) / DIM_Z, 1.0,
                                        self.params.adaptive_max))

    def _predict_spherical(self) -> None:
        """sukf prediction: sigma points of the spherical state through ENU, f and back;
        Q_alpha enters through the Jacobian of the spherical map at the predicted mean
        (its position spread, ~1 m per slot at q = 2, is straight on the scale of the
        shell's curvature)."""
        m = self.motion
        Y, w = sigma_points(self.ys, self.Pys, self.lam)
        Yp = to_spherical(m.f(from_spherical(Y, self.q_b)), self.q_b)
        yp, Pf = sample_moments(w, self._wc(w), _wrap_azimuth(Yp, Yp[0, 1]))
        self._update_fading()
        J = spherical_jacobian(from_spherical(yp, self.q_b), self.q_b)
        Pp = self.fading * Pf + J @ m.Q @ J.T
        self.ys, self.Pys = yp, 0.5 * (Pp + Pp.T)
        self._mirror(pred=True)

    def predict(self) -> Prediction:
        """Predict and return what the allocator needs (:class:`Prediction`)."""
        self.predict_state()
        return self.prediction()

    # ------------------------------------------------------------------ update
    def _h(self, X, A):
        return measurement_function(X[..., :6], self.q_b, self.fc) @ A.T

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
        xp, Pp = self.xs_pred, self.Ps_pred
        if self.filter == "sukf":
            xp, Pp = self.ys_pred, self.Pys_pred
        if self.filter in ("ukf", "sukf"):
            X, w = sigma_points(xp, Pp, self.lam)
            Z = self._h(from_spherical(X, self.q_b) if self.filter == "sukf" else X, A)
            wc = self._wc(w)
            zm = w @ Z
            dZ, dX = Z - zm, X - xp
            S = (wc[:, None] * dZ).T @ dZ + R
            C = (wc[:, None] * dX).T @ dZ
            K = np.linalg.solve(S, C.T).T
            y = z - zm
            x = xp + K @ y
            P = Pp - K @ S @ K.T
        else:
            n_it = 1 if self.filter == "ekf" else max(1, int(self.params.iterations))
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
        if self.filter == "sukf":
            self.ys, self.Pys = x, 0.5 * (P + P.T)
            self._mirror()
        else:
            self.xs, self.Ps = x, 0.5 * (P + P.T)
        self.y, self.S = y, S
        q = nis(y, S)
        self.loglik = float(-0.5 * (q + np.linalg.slogdet(2 * math.pi * S)[1]))
        self._nis_hist.append(q)
        return self.posterior()
