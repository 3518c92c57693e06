"""The slot loop's two plug-in points: a tracker and an allocator (paper Fig. 2).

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
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

#: What an :class:`Allocation`'s ``status`` may say, and so the ``status`` column of a
#: run's slots table: ``optimal`` (a verified solution of (17)), ``an_only`` (nobody
#: served: AN only), ``solver_failed``, ``deadline`` (the allocation deadline cut the search).
STATUSES: tuple[str, ...] = ("optimal", "an_only", "solver_failed", "deadline")


@dataclass(frozen=True)
class Prediction:
    """What the allocator of slot n knows of the E-UAV (Sec. 3.3, eqs. 7, 11, 12, 14).

    A tracker supplies ``x`` and ``c_pred``; that is its whole contract.  The slot loop
    derives every field it leaves ``None`` from those two
    (:meth:`isjc_cosim.isjc.prediction.ChannelSide.complete`, the same code the built-in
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


@runtime_checkable
class Tracker(Protocol):
    """A tracker of the E-UAV as the slot loop drives it.

    ``model`` labels the ``tracker_model`` column.  Slot 1 calls :meth:`initialise`
    with the first echo; every later slot calls :meth:`predict`, then (after the
    allocation and the echo) :meth:`update`.  An analysis oracle (not a deployable
    tracker: :mod:`isjc_cosim.isjc.oracles`) also has a non-empty ``oracle`` name and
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

    Returns an :class:`~isjc_cosim.isjc.allocation.scheduling.Allocation`.
    """

    def allocate(self, problem, rng: np.random.Generator): ...


def check_allocation(alloc, problem) -> None:
    """An allocator's answer, checked before anything of it reaches the air: one
    :class:`~isjc_cosim.errors.InputError` naming the field that is wrong.

    The beamformer convention is the paper's: user k receives h_k^H w_k, so ``w_users``
    is (K, Nt) with a zero row for every user not in ``scheduled``, ``w_e`` is (Nt,), and
    ``p_info_w`` / ``p_an_w`` are sum_k ||w_k||^2 and ||w_e||^2 within C1's p_max.
    """
    from ..errors import InputError
    from .allocation.scheduling import Allocation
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
