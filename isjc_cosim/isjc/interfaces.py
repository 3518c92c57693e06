"""The slot's value types and the slot loop's two plug-in points (paper Fig. 2).

The flow through one slot n is one way (Sec. 2, Fig. 2):

    tracker.predict() -> Prediction -> SlotProblem -> allocator.allocate() -> Allocation
    -> echo beta_e[n] -> tracker.update(beta, snr) -> Posterior

A :class:`Prediction` carries everything the allocator needs of the tracker at the
start of slot n, computed from alpha_hat_e[n|n-1] and C_e[n|n-1] alone (no truth); a
tracker supplies those two and the loop derives the rest.
The state the allocator sees is always position and velocity in ENU,
alpha_e = [q; q_dot] (6,); states a motion model adds (turn rate, acceleration) stay
inside the tracker.  The built-in trackers and allocators implement these protocols;
a user's class that does runs in the same loop and is scored against the same truth.

What the allocator needs of a prediction, derived from alpha_hat[n|n-1] and C_e[n|n-1]
(:class:`ChannelSide`, Sec. 3.3):

- the predicted channel h_be[n|n-1] = beta0 / d_hat A(theta_hat, phi_hat), eq. (12);
- the uncertainty radius sigma_h^2 of C3, ||Delta h_be[n|n-1]||^2 <= sigma_h^2
  (``tracker.uncertainty_bound``: ``mc`` or the paper's ``gamma``; ``calibrated`` is
  the ``mc`` bound here, widened by the slot loop from what the I-UAV observes,
  :mod:`isjc_cosim.isjc.tracking.coverage`);
- the steering vector a and the SNR per unit beam gain kappa of eq. (7) at the predicted
  distance (SNR = kappa |a^H w_e|^2);
- the Fisher term J of eq. (14), C_hat_e[n]^-1 = C_e[n|n-1]^-1 + SNR J.

The built-in trackers use :class:`ChannelSide` for their own :class:`Prediction`, and the
slot loop uses it to complete a user's ``Prediction(x=..., c_pred=...)``, with the same
seeded Monte-Carlo draws, so a tracker that predicts the same state and covariance gets
the same slot problem.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from ..errors import InputError
from .physics.array import angles, upa_steering
from .physics.channel import channel_vector, mf_snr_per_w
from .sensing.information import covariance_factor, fisher_per_snr
from .sensing.measurement import SensingConstants, check_model_args

#: What an :class:`Allocation`'s ``status`` may say, and so the ``status`` column of a
#: run's slots table: ``optimal`` (a verified solution of (17)), ``an_only`` (nobody
#: served: AN only), ``solver_failed``, ``deadline`` (the allocation deadline cut the search).
STATUSES: tuple[str, ...] = ("optimal", "an_only", "solver_failed", "deadline")


@dataclass(frozen=True)
class Prediction:
    """What the allocator of slot n knows of the E-UAV (Sec. 3.3, eqs. 7, 11, 12, 14).

    A tracker supplies ``x`` and ``c_pred``; that is its whole contract.  The slot loop
    derives every field it leaves ``None`` from those two
    (:meth:`ChannelSide.complete`, the same code the built-in
    trackers use), so ``Prediction(x=x, c_pred=c)`` is a complete answer.  A tracker that
    knows better (a mixture's own bound, say) may give any of them itself.

    Attributes
    ----------
    x : (6,) float
        alpha_hat_e[n|n-1], ENU position [m] and velocity [m/s].
    c_pred : (6, 6) float
        C_e[n|n-1] of that state, eq. (11) (for a mixture: its moment-matched covariance).
    h_be_hat : (Nt,) complex, optional
        Predicted I-UAV -> E-UAV channel h_be[n|n-1], eq. (12).
    sigma_h2 : float, optional
        Uncertainty radius of C3: ||Delta h_be[n|n-1]||^2 <= sigma_h^2
        (``tracker.uncertainty_bound`` at ``x``, ``c_pred``).
    a_sense : (Nt,) complex, optional
        Transmit steering vector at the predicted angles (the a of eq. 7).
    snr_per_w : float, optional
        kappa of eq. (7) at the predicted distance: SNR = kappa |a^H w_e|^2.
    fisher_per_snr : (6, 6) float, optional
        J with C_hat_e[n]^-1 = C_e[n|n-1]^-1 + SNR J, eq. (14); Tr(C_hat_e) is C4's side.
    extras : dict
        Tracker-specific values recorded per slot (for example mode probabilities).
    """

    x: np.ndarray
    c_pred: np.ndarray
    h_be_hat: np.ndarray | None = None
    sigma_h2: float | None = None
    a_sense: np.ndarray | None = None
    snr_per_w: float | None = None
    fisher_per_snr: np.ndarray | None = None
    extras: dict = field(default_factory=dict)


#: the fields of :class:`Prediction` the slot loop derives from ``x`` and ``c_pred``
DERIVED_FIELDS = ("h_be_hat", "sigma_h2", "a_sense", "snr_per_w", "fisher_per_snr")


@dataclass(frozen=True)
class Posterior:
    """The tracker's estimate after slot n's echo: alpha_hat_e[n] and C_e[n] (eqs. 13, 15).

    ``nis`` is the normalised innovation squared of that update (NaN when the update
    was skipped); ``extras`` as in :class:`Prediction`.
    """

    x: np.ndarray
    cov: np.ndarray
    nis: float = float("nan")
    extras: dict = field(default_factory=dict)


@dataclass
class Allocation:
    """One slot's resource allocation (the row data of slots.parquet), what an
    :class:`Allocator` returns (:func:`check_allocation` checks it): user k receives
    h_k^H w_k, so ``w_users`` is (K, Nt) with a zero row for every user not in
    ``scheduled``, ``w_e`` is (Nt,), ``p_info_w`` / ``p_an_w`` their powers and
    ``status`` one of :data:`STATUSES`."""

    scheduled: tuple[int, ...]
    w_users: np.ndarray             # (K, Nt), zero rows for unscheduled users
    w_e: np.ndarray                 # (Nt,)
    status: str                     # "optimal" | "an_only" | "solver_failed" | "deadline"
    pred_mse: float                 # Tr(C_hat) with the SNR delivered by w_e (baseline: rho * probe)
    p_info_w: float
    p_an_w: float
    n_solves: int = 0
    solve_s: float = 0.0
    rank_one: bool | None = None
    eig_ratio: float | None = None
    verify_failures: list = field(default_factory=list)
    rho: float = 0.0                # sensing sub-slot share (separate baseline); 0 for isjc
    # factor on the leakage rate that is scored (None: 1 - rho, the rate's own share)
    leakage_share: float | None = None
    sensing_snr: float = 0.0        # predicted MF SNR of the sensing echo (eq. 7, times sense_gain)
    # the beam whose echo is used for sensing and the factor on its eq. (7) SNR: isjc: w_e
    # and 1; separate: the probe beam sqrt(p_max) a/||a|| and rho (MF gain scaled by rho).
    # The runner draws the radar measurement with SNR = sense_gain * eq7(true geometry, w_sense).
    w_sense: np.ndarray | None = None
    sense_gain: float = 1.0
    scheme: str = "isjc"
    info: dict = field(default_factory=dict)

    @property
    def n_scheduled(self) -> int:
        return len(self.scheduled)


@runtime_checkable
class Tracker(Protocol):
    """A tracker of the E-UAV as the slot loop drives it.

    ``model`` labels the ``tracker_model`` column.  Slot 1 calls :meth:`initialise`
    with the first echo; every later slot calls :meth:`predict`, then (after the
    allocation and the echo) :meth:`update`.  An analysis oracle (not a deployable
    tracker: :mod:`isjc_cosim.isjc.tracking.oracles`) also has a non-empty ``oracle`` name and
    ``reveal(state_prev, state)``, which the loop calls with the true alpha_e[n-1]
    (None in slot 1) and alpha_e[n] before each slot's first call.
    """

    model: str

    def initialise(self, beta: np.ndarray, snr: float) -> Posterior: ...

    def predict(self) -> Prediction: ...

    def update(self, beta: np.ndarray, snr: float) -> Posterior: ...


@runtime_checkable
class Allocator(Protocol):
    """Per-slot resource allocation: users and beamformers for one :class:`SlotProblem`.

    Returns an :class:`Allocation`.
    """

    def allocate(self, problem, rng: np.random.Generator): ...


def check_allocation(alloc, problem) -> None:
    """An allocator's answer, checked before anything of it reaches the air: one
    :class:`~isjc_cosim.errors.InputError` naming the field that is wrong.

    The beamformer convention is the paper's: user k receives h_k^H w_k, so ``w_users``
    is (K, Nt) with a zero row for every user not in ``scheduled``, ``w_e`` is (Nt,), and
    ``p_info_w`` / ``p_an_w`` are sum_k ||w_k||^2 and ||w_e||^2 within C1's p_max.
    """
    if not isinstance(alloc, Allocation):
        raise InputError(f"allocate() returned {type(alloc).__name__}, expected an "
                         "Allocation", key="Allocation")
    K, nt = problem.h_users.shape
    try:
        sched = tuple(int(k) for k in alloc.scheduled)
    except (TypeError, ValueError):
        raise InputError("expected a tuple of user indices", key="Allocation.scheduled") from None
    if len(set(sched)) != len(sched) or any(not 0 <= k < K for k in sched):
        raise InputError(f"expected distinct user indices in 0..{K - 1}, got {sched}",
                         key="Allocation.scheduled")
    for name, shape in (("w_users", (K, nt)), ("w_e", (nt,))):
        w = getattr(alloc, name)
        a = np.asarray(w) if w is not None else None
        if a is None or a.shape != shape or not np.issubdtype(a.dtype, np.number) \
                or not np.all(np.isfinite(a)):
            got = "None" if a is None else f"shape {a.shape}, dtype {a.dtype}"
            raise InputError(f"expected finite complex {shape} (user k receives h_k^H w_k; "
                             f"one row per user, zero if not scheduled), got {got}",
                             key=f"Allocation.{name}")
    W = np.asarray(alloc.w_users)
    idle = np.setdiff1d(np.arange(K), sched)
    if idle.size and np.any(np.abs(W[idle]) > 0):
        raise InputError(f"users {idle[np.any(np.abs(W[idle]) > 0, axis=1)].tolist()} are "
                         "not scheduled but have a nonzero beamformer",
                         key="Allocation.w_users")
    if alloc.status not in STATUSES:
        raise InputError(f"expected one of {', '.join(STATUSES)}, got {alloc.status!r}",
                         key="Allocation.status")
    for name, value in (("p_info_w", float(np.sum(np.abs(W) ** 2))),
                        ("p_an_w", float(np.sum(np.abs(np.asarray(alloc.w_e)) ** 2)))):
        got = getattr(alloc, name)
        if not isinstance(got, (int, float, np.floating)) or not math.isclose(
                float(got), value, rel_tol=1e-6, abs_tol=1e-12 * problem.p_max):
            raise InputError(f"expected the beams' power {value:.6g} W, got {got!r}",
                             key=f"Allocation.{name}")
    total = float(alloc.p_info_w) + float(alloc.p_an_w)
    if total > problem.p_max * (1 + 1e-6):
        raise InputError(f"total power {total:.6g} W exceeds p_max = {problem.p_max:g} W (C1)",
                         key="Allocation")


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
        :class:`~isjc_cosim.isjc.tracking.coverage.CalibratedBound` replaces by that of the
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
