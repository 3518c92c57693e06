"""The slot loop's two plug-in points: a tracker and an allocator (paper Fig. 2).

The flow through one slot n is one way (Sec. 2, Fig. 2):

    tracker.predict() -> Prediction -> SlotProblem -> allocator.allocate() -> Allocation
    -> echo beta_e[n] -> tracker.update(beta, snr) -> Posterior

A :class:`Prediction` carries everything the allocator needs of the tracker at the
start of slot n, computed from alpha_hat_e[n|n-1] and C_e[n|n-1] alone (no truth).
The state the allocator sees is always position and velocity in ENU,
alpha_e = [q; q_dot] (6,); states a motion model adds (turn rate, acceleration) stay
inside the tracker.  The built-in trackers and allocators implement these protocols;
a user's class that does runs in the same loop and is scored against the same truth.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np


@dataclass(frozen=True)
class Prediction:
    """What the allocator of slot n knows of the E-UAV (Sec. 3.3, eqs. 7, 11, 12, 14).

    Attributes
    ----------
    x : (6,) float
        alpha_hat_e[n|n-1], ENU position [m] and velocity [m/s].
    c_pred : (6, 6) float
        C_e[n|n-1] of that state, eq. (11) (for a mixture: its moment-matched covariance).
    h_be_hat : (Nt,) complex
        Predicted I-UAV -> E-UAV channel h_be[n|n-1], eq. (12).
    sigma_h2 : float
        Uncertainty radius of C3: ||Delta h_be[n|n-1]||^2 <= sigma_h^2.
    a_sense : (Nt,) complex
        Transmit steering vector at the predicted angles (the a of eq. 7).
    snr_per_w : float
        kappa of eq. (7) at the predicted distance: SNR = kappa |a^H w_e|^2.
    fisher_per_snr : (6, 6) float
        J with C_hat_e[n]^-1 = C_e[n|n-1]^-1 + SNR J, eq. (14); Tr(C_hat_e) is C4's side.
    extras : dict
        Tracker-specific values recorded per slot (for example mode probabilities).
    """

    x: np.ndarray
    c_pred: np.ndarray
    h_be_hat: np.ndarray
    sigma_h2: float
    a_sense: np.ndarray
    snr_per_w: float
    fisher_per_snr: np.ndarray
    extras: dict = field(default_factory=dict)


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
    allocation and the echo) :meth:`update`.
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
