"""The echo's measurement model (Sec. 3.1-3.2): g (eq. 8), its Jacobian G, the noise
model Q_beta, the sensing constants, and the inverse of one echo.  C4's information maths
is :mod:`~isjc_cosim.isjc.sensing.information`; the truth-side sensor that draws beta_e[n]
is :mod:`~isjc_cosim.isjc.sensing.radar`.

Measurement vector beta = [tau, nu, sin theta, cos theta, sin phi] in physical units
(s, Hz, -, -, -).  Numerics (the EKF) use ``MEASUREMENT_SCALE``: tau in microseconds
and nu in kHz, so that every entry is O(1).

The (sin theta, cos theta) block.  The paper writes the variances
sigma_sin = cos(theta) sigma_theta, sigma_cos = sin(theta) sigma_theta and the
off-diagonal sigma_cos sigma_sin.  Read as signed first-order sensitivities, the
trigonometric identities it cites give d sin(theta) = cos(theta) d theta and
d cos(theta) = -sin(theta) d theta, so the block is sigma_theta^2 t t^T with
t = (cos theta, -sin theta), the tangent of the unit circle: rank one, off-diagonal
-sin(theta) cos(theta) sigma_theta^2.  We use that sign (with the printed positive
sign the noise would point radially at theta = 45 deg and carry no angle error at
all).  Since the rows of G for (sin, cos) are t d(theta)/d(alpha), this block is the
information of one azimuth measurement with variance sigma_theta^2.  Treatment:
the Fisher term uses the pseudo-inverse, G^T Q^+ G (exact here, computed in closed
form), and the EKF works in the 4-dimensional range of Q (the tangent projection of
the (sin, cos) innovation), which is the same as using S^+ in the gain, eq. (16).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ...errors import InputError

SPEED_OF_LIGHT = 299_792_458.0
#: multiply beta by this for the numerics: tau [s] -> [us], nu [Hz] -> [kHz]
MEASUREMENT_SCALE = np.array([1e6, 1e-3, 1.0, 1.0, 1.0])


def measurement_function(alpha, q_b, fc: float) -> np.ndarray:
    """g(alpha), eq. (8): [tau, nu, sin theta, cos theta, sin phi] (physical units).

    tau = 2 ||q - q_b|| / c;  nu = 2 qdot^T (q - q_b) f_c / (c ||q - q_b||) (the paper's
    sign: positive when receding);  sin theta = dx / rho;  cos theta = dy / rho;
    sin phi = dz / d.

    Parameters
    ----------
    alpha : (..., 6) state [q; qdot] (ENU).  q_b : (3,) I-UAV.  fc : carrier [Hz].
    """
    alpha = np.asarray(alpha, dtype=float)
    r = alpha[..., :3] - np.asarray(q_b, dtype=float)
    v = alpha[..., 3:]
    d = np.linalg.norm(r, axis=-1)
    rho = np.hypot(r[..., 0], r[..., 1])
    return np.stack([
        2.0 * d / SPEED_OF_LIGHT,
        2.0 * fc * np.sum(v * r, axis=-1) / (SPEED_OF_LIGHT * d),
        r[..., 0] / rho,
        r[..., 1] / rho,
        r[..., 2] / d,
    ], axis=-1)


def measurement_jacobian(alpha, q_b, fc: float) -> np.ndarray:
    """G = d g / d alpha, the (5, 6) Jacobian of eq. (8) used in eqs. (13)-(16) and (18)."""
    alpha = np.asarray(alpha, dtype=float)
    r = alpha[:3] - np.asarray(q_b, dtype=float)
    v = alpha[3:]
    d = float(np.linalg.norm(r))
    rx, ry, rz = r
    rho2 = rx * rx + ry * ry
    rho3 = rho2 ** 1.5
    k = 2.0 * fc / SPEED_OF_LIGHT
    G = np.zeros((5, 6))
    G[0, :3] = 2.0 * r / (SPEED_OF_LIGHT * d)
    G[1, :3] = k * (v / d - np.dot(v, r) * r / d ** 3)
    G[1, 3:] = k * r / d
    G[2, :3] = [ry * ry / rho3, -rx * ry / rho3, 0.0]
    G[3, :3] = [-rx * ry / rho3, rx * rx / rho3, 0.0]
    G[4, :3] = -rz * r / d ** 3
    G[4, 2] += 1.0 / d
    return G


@dataclass(frozen=True)
class SensingConstants:
    """c_tau [s^2], c_nu [Hz^2], c_theta [rad^2], c_phi [rad^2] of sigma_i^2 = c_i / SNR (Sec. 3.1).

    Two named sets (docs/calibration.md):

    ``crb``
        Cramer-Rao bounds of a stated waveform and the receive UPA: AN with a flat
        spectrum of bandwidth B (B_rms^2 = B^2 / 12), a coherent processing interval of
        G_MF symbols at rate B (T = G_MF / B), an Mx x My half-wavelength array.
        c_tau = 1 / (8 pi^2 B_rms^2);  c_nu = 6 / (4 pi^2 T^2);
        c_theta = c_phi = 6 / (pi^2 (M^2 - 1)) (direction-cosine bound of an
        M-element aperture, M = mean of Mx, My evaluated per axis; best case,
        cos(phi) = 1 for theta and |sin(phi)| = 1 for phi).
    ``paper`` (default)
        ``paper_scale`` times the ``crb`` set: the paper "initialised [them]
        numerically"; the scale is chosen so that C4 binds across MSE_max in [5, 26]
        in the default geometry (see the calibration note).
    """

    c_tau: float
    c_nu: float
    c_theta: float
    c_phi: float
    name: str = "custom"

    @staticmethod
    def crb(bandwidth_hz: float, g_mf: float, rx_array) -> "SensingConstants":
        """The Cramer-Rao set for bandwidth B, G_MF symbols per CPI, receive UPA (Mx, My)."""
        b_rms2 = bandwidth_hz ** 2 / 12.0
        t_cpi = g_mf / bandwidth_hz
        mx, my = rx_array
        var_u = 0.5 * sum(6.0 / (math.pi ** 2 * (m * m - 1.0)) for m in (mx, my))
        return SensingConstants(c_tau=1.0 / (8.0 * math.pi ** 2 * b_rms2),
                                c_nu=6.0 / (4.0 * math.pi ** 2 * t_cpi ** 2),
                                c_theta=var_u, c_phi=var_u, name="crb")

    @classmethod
    def named(cls, name: str, scenario=None) -> "SensingConstants":
        """``named("paper" | "crb", scenario)``; ``scenario`` defaults to ``Scenario()``."""
        if scenario is None:
            from ...scenario import Scenario
            scenario = Scenario()
        s = scenario.system
        if min(s.rx_array) < 2:
            raise InputError("the crb/paper sets need at least 2 receive elements per axis",
                             key="system.rx_array")
        base = cls.crb(scenario.sensing.bandwidth_hz, s.g_mf, s.rx_array)
        if name == "crb":
            return base
        if name == "paper":
            k = scenario.sensing.paper_scale
            return SensingConstants(base.c_tau * k, base.c_nu * k, base.c_theta * k,
                                    base.c_phi * k, name="paper")
        raise InputError(f"unknown sensing parameter set {name!r} (expected 'paper' or 'crb')",
                         key="sensing.parameter_set")

    @classmethod
    def from_scenario(cls, scenario) -> "SensingConstants":
        """The set named by ``scenario.sensing.parameter_set``."""
        return cls.named(scenario.sensing.parameter_set, scenario)

    def std_at(self, snr: float, fc: float) -> dict:
        """One-sigma accuracies at a given SNR: range [m], radial speed [m/s], angles [rad]."""
        return {"range_m": SPEED_OF_LIGHT / 2 * math.sqrt(self.c_tau / snr),
                "radial_speed_mps": SPEED_OF_LIGHT / (2 * fc) * math.sqrt(self.c_nu / snr),
                "theta_rad": math.sqrt(self.c_theta / snr),
                "phi_rad": math.sqrt(self.c_phi / snr)}


def angle_terms(alpha, q_b):
    """sin theta, cos theta and cos phi of ``alpha`` seen from ``q_b``."""
    r = np.asarray(alpha, dtype=float)[:3] - np.asarray(q_b, dtype=float)
    rho = math.hypot(r[0], r[1])
    d = float(np.linalg.norm(r))
    return r[0] / rho, r[1] / rho, rho / d       # sin theta, cos theta, cos phi


def measurement_covariance(alpha, snr: float, consts: SensingConstants, q_b) -> np.ndarray:
    """Q_beta (5, 5), physical units, Sec. 3.2: diagonal c_i / SNR and the rank-one block.

    sigma_tau^2 = c_tau / SNR, sigma_nu^2 = c_nu / SNR, the (sin, cos) block
    (c_theta / SNR) t t^T with t = (cos theta, -sin theta) (module docstring),
    sigma_sin(phi)^2 = cos^2(phi) c_phi / SNR.  Angles from ``alpha`` seen from ``q_b``.
    """
    if not snr > 0:
        raise ValueError(f"SNR must be positive, got {snr!r}")
    s, c, cphi = angle_terms(alpha, q_b)
    Q = np.zeros((5, 5))
    Q[0, 0] = consts.c_tau
    Q[1, 1] = consts.c_nu
    t = np.array([c, -s])
    Q[2:4, 2:4] = consts.c_theta * np.outer(t, t)
    Q[4, 4] = consts.c_phi * cphi ** 2
    return Q / snr


#: beta's components in order, with their units (eq. 8)
MEASUREMENT_LAYOUT = (("tau", "s"), ("nu", "Hz"), ("sin_theta", "1"), ("cos_theta", "1"),
                      ("sin_phi", "1"))


@dataclass(frozen=True)
class EchoFix:
    """One echo inverted (eq. 8): the position, the unit vector and range from the I-UAV,
    the angles, and the radial speed (positive receding)."""

    position: np.ndarray
    unit: np.ndarray
    range_m: float
    theta: float
    phi: float
    radial_speed: float


def invert_measurement(beta, q_b, fc: float) -> EchoFix:
    """The position and radial speed one echo beta implies (g of eq. 8 inverted)."""
    beta = np.asarray(beta, float)
    d = SPEED_OF_LIGHT * beta[0] / 2.0
    theta = math.atan2(beta[2], beta[3])
    phi = math.asin(max(-1.0, min(1.0, beta[4])))
    u = np.array([math.cos(phi) * math.sin(theta), math.cos(phi) * math.cos(theta),
                  math.sin(phi)])
    vr = SPEED_OF_LIGHT * beta[1] / (2.0 * fc)
    return EchoFix(np.asarray(q_b, float) + d * u, u, float(d), theta, phi, float(vr))


@dataclass(frozen=True)
class MeasurementModel:
    """The echo's measurement model, everything a tracker needs to write its update
    (Sec. 3.1-3.2): beta = g(alpha) + noise, beta laid out as :data:`MEASUREMENT_LAYOUT`
    ([tau (s), nu (Hz), sin theta, cos theta, sin phi]), noise N(0, Q_beta(alpha, SNR)).

    The update's SNR is the one the slot loop hands ``Tracker.update(beta, snr)``.
    Q_beta is rank 4 (the (sin, cos) block is rank one): use its pseudo-inverse, or
    update in its range (:func:`isjc_cosim.isjc.tracking.base.range_projection`).
    """

    q_b: np.ndarray
    fc: float
    consts: SensingConstants

    layout = MEASUREMENT_LAYOUT

    @classmethod
    def from_scenario(cls, scenario, consts: SensingConstants | None = None):
        check_model_args(scenario, consts)
        return cls(np.asarray(scenario.geometry.iuav_enu, float), scenario.sensing.fc_hz,
                   consts or SensingConstants.from_scenario(scenario))

    def h(self, alpha) -> np.ndarray:
        """g(alpha), eq. (8), for one state (6,) or a stack (..., 6)."""
        return measurement_function(alpha, self.q_b, self.fc)

    def jacobian(self, alpha) -> np.ndarray:
        """G = dg/dalpha (5, 6)."""
        return measurement_jacobian(alpha, self.q_b, self.fc)

    def R(self, alpha, snr: float) -> np.ndarray:
        """Q_beta (5, 5) at ``alpha`` for the echo's SNR (Sec. 3.2)."""
        return measurement_covariance(alpha, snr, self.consts, self.q_b)

    def invert(self, beta) -> EchoFix:
        """The position and radial speed one echo implies."""
        return invert_measurement(beta, self.q_b, self.fc)



def check_model_args(scenario: Any, consts: Any = None, rng: Any = None) -> None:
    """The arguments of the I-UAV side's builders (``build_tracker``, ``ChannelSide``,
    ``MeasurementModel.from_scenario``): a Scenario, SensingConstants or None, a numpy
    Generator or None."""
    from ...scenario import Scenario
    for value, name, kind, optional in ((scenario, "scenario", Scenario, False),
                                        (consts, "consts", SensingConstants, True),
                                        (rng, "rng", np.random.Generator, True)):
        if not (isinstance(value, kind) or (optional and value is None)):
            raise InputError(f"expected {kind.__name__}{' or None' if optional else ''}, got "
                             f"{type(value).__name__}", key=name)
