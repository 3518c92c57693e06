"""Synthetic per-slot allocation problems for tests and benchmarks.

``make_slot_problems(n, seed, ...)`` builds :class:`SlotProblem` instances from the
default scenario geometry (I-UAV hovering at (0, 0, 100) m, the ten GUs of
``geometry.users_en``, p_max = 1 W, beta_0^2 = -50 dB, noise -99 dBm, 4x4 UPAs) with
an E-UAV 50-300 m from the I-UAV.  The tracker's prediction is imitated: the
predicted E-UAV position is the true one plus a few metres of error, ``c_pred`` is a
constant-velocity prediction covariance, ``fisher_per_snr`` a rank-5 PSD matrix scaled
so that C4 needs a chosen fraction of the largest achievable sensing SNR (so C4 binds,
as in the paper's regime), and ``sigma_h2`` a relative channel error of 2-20 %.

The true E-UAV position and channel go into ``meta`` (``q_e_true``, ``h_be_true``)
for scoring tests; nothing of the truth enters the problem itself.

The physics (steering vector, channel, eq. (7) SNR) come from
``isjc_cosim.isjc.physics.array`` / ``channel``.
"""

from __future__ import annotations

import math

import numpy as np

from ..isjc.allocation.problem import SlotProblem
from ..isjc.physics.array import angles, upa_steering
from ..isjc.physics.channel import channel_vector, mf_snr_per_w
from ..isjc.tracking.motion import process_covariance, transition_matrix
from ..isjc.sensing.information import posterior_mse
from ..scenario import Scenario

def _cv_prediction_cov(rng: np.random.Generator, delta: float = 1.0, q: float = 1.0) -> np.ndarray:
    """C[n|n-1] = F C F^T + Q_alpha (eq. 11) from a plausible posterior C[n-1]."""
    F = transition_matrix(delta)
    pos = rng.uniform(0.5, 3.0, 3)
    vel = rng.uniform(0.3, 1.5, 3)
    L = np.diag(np.sqrt(np.r_[pos, vel]))
    R = np.eye(6) + 0.15 * rng.standard_normal((6, 6))
    C = F @ (L @ R @ R.T @ L) @ F.T + process_covariance(delta, q)
    return 0.5 * (C + C.T)


def make_slot_problems(n: int, seed: int, *, n_users: int | None = None, array=(4, 4),
                       mse_max: float = 14.0, range_m=(50.0, 300.0),
                       sense_fraction=(0.05, 0.6), rel_err=(0.02, 0.2),
                       scenario: Scenario | None = None) -> list[SlotProblem]:
    """``n`` slot problems drawn with ``numpy.random.default_rng(seed)``.

    Parameters
    ----------
    n_users : the first ``n_users`` GUs of the scenario (default: all K).
    array : (M^tx, M^ty) of the I-UAV transmit UPA (the E-UAV's M_e stays the scenario's).
    sense_fraction : C4 needs this fraction (uniform in the range) of the largest
        achievable sensing SNR, snr_per_w * p_max * Nt.
    rel_err : sigma_h / ||h_be_hat|| drawn uniformly in this range.
    """
    sc = scenario or Scenario()
    sy, ge = sc.system, sc.geometry
    rng = np.random.default_rng(seed)
    mx, my = int(array[0]), int(array[1])
    q_b = np.asarray(ge.iuav_enu, float)
    users = np.asarray(ge.users_en, float)[: (n_users or sy.n_users)]
    tx = (mx, my)
    h_users = channel_vector(q_b, np.c_[users, np.zeros(len(users))], sy.beta0, tx)
    m_r = sy.rx_array[0] * sy.rx_array[1]
    out = []
    while len(out) < n:
        d_true = rng.uniform(*range_m)
        z = rng.uniform(60.0, 160.0)
        dz = z - q_b[2]
        if abs(dz) >= d_true:
            continue
        az = rng.uniform(-math.pi, math.pi)
        rho = math.sqrt(d_true ** 2 - dz ** 2)
        q_true = q_b + np.array([rho * math.sin(az), rho * math.cos(az), dz])
        q_hat = q_true + rng.normal(0.0, 1.5, 3)
        th, ph, d_hat = angles(q_b, q_hat)
        a_hat = upa_steering(th, ph, mx, my)
        h_be_hat = channel_vector(q_b, q_hat, sy.beta0, tx)
        h_be_true = channel_vector(q_b, q_true, sy.beta0, tx)
        # eq. (7) per unit |a^H w_e|^2 at the predicted distance
        snr_per_w = float(mf_snr_per_w(d_hat, sy.beta0, sy.rcs_m2, sy.g_mf, m_r, sy.sigma_b2_w))
        c_pred = _cv_prediction_cov(rng)
        R = rng.standard_normal((5, 6)) * np.r_[1.0, 1.0, 1.0, 0.3, 0.3, 0.3]
        J0 = R.T @ R
        snr_max = snr_per_w * sy.p_max_w * mx * my
        frac = rng.uniform(*sense_fraction)
        # scale J so that Tr(C_hat) = mse_max exactly at SNR = frac * snr_max
        if np.trace(c_pred) <= mse_max:
            c_pred = c_pred * (1.5 * mse_max / np.trace(c_pred))
        lo, hi = 1e-12, 1e12
        for _ in range(200):
            mid = math.sqrt(lo * hi)
            if posterior_mse(c_pred, mid * J0, frac * snr_max) > mse_max:
                lo = mid
            else:
                hi = mid
        J = hi * J0
        eps = rng.uniform(*rel_err)
        sigma_h2 = float((eps * np.linalg.norm(h_be_hat)) ** 2)
        out.append(SlotProblem(
            h_users=h_users.copy(), h_be_hat=h_be_hat, sigma_h2=sigma_h2, a_sense=a_hat,
            snr_per_w=float(snr_per_w), c_pred=c_pred, fisher_per_snr=0.5 * (J + J.T),
            p_max=sy.p_max_w, r_min=sy.r_min, r_leakage=sy.r_leakage, sigma_k2=sy.sigma_k2_w,
            sigma_e2=sy.sigma_e2_w, m_e=float(sy.m_e), mse_max=float(mse_max),
            meta={"q_e_true": q_true, "q_e_hat": q_hat, "h_be_true": h_be_true,
                  "sense_fraction": frac, "rel_err": eps, "seed": seed, "index": len(out)}))
    return out
