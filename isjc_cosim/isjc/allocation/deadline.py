"""The allocation deadline of one slot: an anytime cut of the scheduling search.

Each slot's allocation must be decided before the slot is used (paper Sec. 2: the
scheme is online).  A :class:`Deadline` bounds the scheduling search of one slot:

- **live** (``wall_s``): wall-clock seconds from the start of the slot's allocation.
  Every conic solve gets Clarabel's ``time_limit`` = the time left minus
  :data:`VERIFY_RESERVE_S` (kept for beamformer recovery and the numpy verification),
  and no new candidate set is started once that time is gone.
- **lockstep** (``work``): a deterministic budget, so a run repeats bit for bit whatever
  the machine's load.  Clarabel iterations are charged in *work units*: one unit per
  iteration of a robust solve (C3 as S-procedure LMIs), :data:`NOMINAL_ITER_WEIGHT` per
  iteration of the nominal screen (linear C3 rows; measured 4-6 ms against 20-45 ms per
  iteration at K = 10).  The budget is ``deadline_s / allocation.lockstep_iter_s``: the
  deadline in units of the measured time of one robust iteration, so a lockstep slot is
  cut where a live slot on the calibration machine would be.

A search that is cut keeps the largest user set it has already verified feasible (or
none: AN only); the slot's status is then ``deadline`` (:mod:`scheduling`).  A solve cut
by the deadline is never read as infeasible: its set is simply not decided.
"""

from __future__ import annotations

import math
import time

#: work units per Clarabel iteration of the nominal screen (robust iteration = 1)
NOMINAL_ITER_WEIGHT = 0.25

#: wall seconds the live deadline keeps back for recovery and numpy verification of the
#: last set solved (measured 40-70 ms for a K = 10 set; the rest is margin under load)
VERIFY_RESERVE_S = 0.1


class Deadline:
    """Budget of one slot's allocation (module docstring); ``None`` parts are unlimited.

    Parameters
    ----------
    wall_s : float, optional
        Live mode: wall-clock seconds from construction (or :meth:`restart`).
    work : float, optional
        Lockstep mode: work units (robust Clarabel iterations).
    reserve_s : float
        Wall seconds kept back from each solve's time limit for recovery and verification.
    """

    def __init__(self, wall_s: float | None = None, work: float | None = None, *,
                 reserve_s: float = VERIFY_RESERVE_S):
        self.wall_s = None if wall_s is None else float(wall_s)
        self.work = None if work is None else float(work)
        self.reserve_s = float(reserve_s)
        self.restart()

    def restart(self) -> None:
        self.t0 = time.perf_counter()
        self.used = 0.0          # work units charged so far
        self.hit = False         # set once a solve or the search was cut
        self.abandoned = False   # set by a caller that stopped waiting: stop at once
        self.best = None         # the allocation of the largest set verified so far

    def elapsed_s(self) -> float:
        return time.perf_counter() - self.t0

    def remaining_s(self) -> float:
        """Wall seconds left for solving (the verification reserve taken off)."""
        if self.wall_s is None:
            return math.inf
        return self.wall_s - self.reserve_s - self.elapsed_s()

    def remaining_iters(self, weight: float = 1.0) -> float:
        """Clarabel iterations of a given weight still affordable (inf: no work budget)."""
        if self.work is None:
            return math.inf
        return math.floor((self.work - self.used) / weight + 1e-9)

    def abandon(self) -> None:
        """The caller has stopped waiting: every solve stops at its next iteration."""
        self.abandoned = self.hit = True

    def expired(self) -> bool:
        """True when no further solve may start (and marks the cut)."""
        if (self.abandoned or self.remaining_s() <= 0.0
                or self.remaining_iters(NOMINAL_ITER_WEIGHT) < 1):
            self.hit = True
        return self.hit

    def charge(self, iterations: int, weight: float = 1.0) -> None:
        self.used += float(iterations) * float(weight)

    def clarabel_limits(self, weight: float = 1.0) -> dict:
        """Clarabel settings that stop a solve at the deadline (empty when unlimited)."""
        out = {}
        t = self.remaining_s()
        if math.isfinite(t):
            out["time_limit"] = max(t, 1e-3)
        n = self.remaining_iters(weight)
        if math.isfinite(n):
            out["max_iter"] = int(max(n, 0))
        return out

    def __repr__(self) -> str:
        return (f"Deadline(wall_s={self.wall_s}, work={self.work}, used={self.used:g}, "
                f"hit={self.hit})")
