"""Motion models of the E-UAV: transition f, its Jacobian, and the process noise Q.

Every state starts with the paper's alpha_e = [q; qdot] (ENU m, m/s); a model's extra
states follow and stay inside the tracker:

``cv``  [q; qdot] (6): eq. (10), white acceleration of PSD q = ``tracker.accel_psd``.
``ct``  [q; qdot; omega] (7): horizontal coordinated turn at rate omega [rad/s]
        (positive counter-clockwise seen from above, ENU), vertical CV; Q: white
        acceleration of PSD ``tracker.ct_accel_psd`` (0: ``tracker.accel_psd``, so an
        IMM's quiet cv mode and its maneuvering ct mode can differ) plus a turn-rate
        random walk of PSD ``tracker.turn_rate_psd``.
``matched`` [q; qdot] (6): eq. (10) with the acceleration a known input,
        x[n|n-1] = F x[n-1] + B a_bar, B = [delta^2/2 I_3; delta I_3]; white acceleration
        of PSD ``tracker.matched_accel_psd`` beside it.  The analysis oracle
        ``tracker.model = "matched"`` sets a_bar each slot (:mod:`isjc_cosim.isjc.tracking.oracles`).
``ca``  [q; qdot; a] (9): constant acceleration, white jerk of PSD ``tracker.jerk_psd``
        (filterpy's ``Q_discrete_white_noise(dim=3, order_by_dim=False)``: order
        [q; qdot; a], not [x, xdot, xddot, ...]).

The discrete white-noise Q is :func:`discrete_white_noise`, the formula of filterpy's
``Q_discrete_white_noise`` (a unit test checks they agree exactly): importing
``filterpy.common`` pulls in ``scipy.stats`` (about 0.7 s of every run's start-up).
"""

from __future__ import annotations

import math

import numpy as np


def discrete_white_noise(dim: int, dt: float, var: float, block_size: int) -> np.ndarray:
    """Piecewise-constant white noise of the highest derivative over a step ``dt``, for
    ``block_size`` axes, ordered by derivative ([q; qdot] or [q; qdot; a], each of
    ``block_size`` entries): filterpy's ``Q_discrete_white_noise(dim, dt, var,
    block_size, order_by_dim=False)``."""
    if dim == 2:
        Q = [[.25 * dt**4, .5 * dt**3],
             [.5 * dt**3, dt**2]]
    elif dim == 3:
        Q = [[.25 * dt**4, .5 * dt**3, .5 * dt**2],
             [.5 * dt**3, dt**2, dt],
             [.5 * dt**2, dt, 1]]
    else:
        raise ValueError(f"dim must be 2 or 3, got {dim}")
    return np.kron(np.array(Q), np.eye(block_size)) * var


def transition_matrix(delta: float) -> np.ndarray:
    """F of eq. (10): I_6 with delta at (1,4), (2,5), (3,6)."""
    F = np.eye(6)
    F[0, 3] = F[1, 4] = F[2, 5] = delta
    return F


def process_covariance(delta: float, accel_psd: float) -> np.ndarray:
    """Q_alpha of eq. (10): white acceleration, state order [q; qdot] (order_by_dim=False)."""
    return discrete_white_noise(2, delta, accel_psd / delta, 3)


class MotionModel:
    """Base: ``dim``, ``f(x)``, ``jacobian(x)``, ``Q`` for a slot of ``delta`` seconds.

    ``extra_mean`` / ``extra_var`` are the prior of the states beyond alpha_e (used at
    initialisation and when an IMM mixes a smaller model's estimate into this one).
    """

    name = "base"
    dim = 6

    def __init__(self, delta: float, params):
        self.delta = float(delta)
        self.Q = self._q(params)
        self.extra_mean = np.zeros(self.dim - 6)
        self.extra_var = np.zeros(self.dim - 6)

    def f(self, x: np.ndarray) -> np.ndarray:
        """x[n|n-1] = f(x[n-1]); ``x`` is (dim,) or (k, dim)."""
        raise NotImplementedError

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _q(self, params) -> np.ndarray:
        raise NotImplementedError


class ConstantVelocity(MotionModel):
    """The paper's model, eq. (10)."""

    name, dim = "cv", 6

    def _q(self, params):
        self.F = transition_matrix(self.delta)
        return process_covariance(self.delta, params.accel_psd)

    def f(self, x):
        return np.asarray(x, float) @ self.F.T

    def jacobian(self, x):
        return self.F


class KnownAcceleration(ConstantVelocity):
    """Eq. (10) with a known mean acceleration a_bar over the step (a control input):
    q += qdot delta + a_bar delta^2 / 2, qdot += a_bar delta, exact for a constant
    acceleration; F and the Jacobian are eq. (10)'s, Q that of
    ``tracker.matched_accel_psd``.  ``accel`` is zero until set (then it is ``cv``)."""

    name = "matched"

    def _q(self, params):
        super()._q(params)
        d = self.delta
        self.B = np.vstack([0.5 * d * d * np.eye(3), d * np.eye(3)])
        self.accel = np.zeros(3)
        return process_covariance(d, params.matched_accel_psd)

    def f(self, x):
        return super().f(x) + self.B @ self.accel


class CoordinatedTurn(MotionModel):
    """Horizontal coordinated turn with the turn rate omega in the state (Bar-Shalom 11.7)."""

    name, dim = "ct", 7

    def __init__(self, delta, params):
        super().__init__(delta, params)
        self.extra_var = np.array([params.init_turn_rate_std_dps ** 2]) * (math.pi / 180) ** 2

    def _q(self, params):
        Q = np.zeros((7, 7))
        Q[:6, :6] = process_covariance(self.delta, params.ct_accel_psd or params.accel_psd)
        Q[6, 6] = params.turn_rate_psd * self.delta
        return Q

    @staticmethod
    def _terms(wT, T):
        """sin(wT)/w, (1-cos wT)/w and their w-derivatives times 1 (series near w = 0)."""
        if abs(wT) < 1e-4:
            a = T * (1 - wT * wT / 6)
            b = T * (wT / 2 - wT ** 3 / 24)
            da = T * T * (-wT / 3)
            db = T * T * (0.5 - wT * wT / 8)
            return a, b, da, db
        w = wT / T
        s, c = math.sin(wT), math.cos(wT)
        return s / w, (1 - c) / w, (T * c * w - s) / (w * w), (T * s * w - (1 - c)) / (w * w)

    def f(self, x):
        x = np.asarray(x, float)
        T = self.delta
        vx, vy, w = x[..., 3], x[..., 4], x[..., 6]
        wT = w * T
        s, c = np.sin(wT), np.cos(wT)
        small = np.abs(wT) < 1e-4
        ws = np.where(small, 1.0, w)
        a = np.where(small, T * (1 - wT * wT / 6), s / ws)
        b = np.where(small, T * (wT / 2 - wT ** 3 / 24), (1 - c) / ws)
        out = x.copy()
        out[..., 0] = x[..., 0] + a * vx - b * vy
        out[..., 1] = x[..., 1] + b * vx + a * vy
        out[..., 2] = x[..., 2] + T * x[..., 5]
        out[..., 3] = c * vx - s * vy
        out[..., 4] = s * vx + c * vy
        return out

    def jacobian(self, x):
        x = np.asarray(x, float)
        T = self.delta
        vx, vy, w = x[3], x[4], x[6]
        a, b, da, db = self._terms(w * T, T)
        s, c = math.sin(w * T), math.cos(w * T)
        J = np.eye(7)
        J[0, 3], J[0, 4], J[0, 6] = a, -b, da * vx - db * vy
        J[1, 3], J[1, 4], J[1, 6] = b, a, db * vx + da * vy
        J[2, 5] = T
        J[3, 3], J[3, 4], J[3, 6] = c, -s, -T * (s * vx + c * vy)
        J[4, 3], J[4, 4], J[4, 6] = s, c, T * (c * vx - s * vy)
        return J


class ConstantAcceleration(MotionModel):
    """Constant acceleration per axis, white jerk (state [q; qdot; a])."""

    name, dim = "ca", 9

    def __init__(self, delta, params):
        super().__init__(delta, params)
        self.extra_var = np.full(3, params.init_accel_std_mps2 ** 2)

    def _q(self, params):
        T = self.delta
        F = np.eye(9)
        F[0:3, 3:6] = T * np.eye(3)
        F[0:3, 6:9] = 0.5 * T * T * np.eye(3)
        F[3:6, 6:9] = T * np.eye(3)
        self.F = F
        return discrete_white_noise(3, T, params.jerk_psd / T, 3)

    def f(self, x):
        return np.asarray(x, float) @ self.F.T

    def jacobian(self, x):
        return self.F


MODELS = {"cv": ConstantVelocity, "ct": CoordinatedTurn, "ca": ConstantAcceleration,
          "matched": KnownAcceleration}


def make_model(name: str, delta: float, params) -> MotionModel:
    """The motion model called ``name`` (``cv``, ``ct``, ``ca``, ``matched``)."""
    return MODELS[name](delta, params)
