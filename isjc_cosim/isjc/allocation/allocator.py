"""The built-in slot allocator: the :class:`~isjc_cosim.isjc.interfaces.Allocator` the
slot loop uses unless it is given another (paper Sec. 4, Fig. 2).

One object per run.  Each :meth:`SlotAllocator.allocate` call is one slot's
correlation scheduling over (17) (:func:`allocate`) with

- a **warm start**: the de-selection search starts at the previous slot's scheduled
  count and verifies upwards or downwards along the slot's own correlation order
  (consecutive slots differ little; feasibility is monotone along the order, so the
  scheduled set is the one the search from all users finds, see :func:`scheduling.schedule`);
- a **deadline** (:mod:`deadline`): live runs cut on the wall clock at ``deadline_s``,
  lockstep runs on the deterministic work budget ``deadline_s / lockstep_iter_s``.

Live, the ISJC search runs in a worker thread and :meth:`SlotAllocator.allocate` returns
at the deadline whatever the solver is doing: Clarabel checks its time limit only between
interior-point iterations (50-200 ms each on a loaded 2-core machine), so without the
thread a slot could overrun by one iteration plus recovery.  At the deadline the slot
takes the largest set the search has verified (``Deadline.best``) or AN only, and the
worker is told to stop at its next iteration (its result is discarded).  The separate
baseline's live search is cut inside its solves only.
"""

from __future__ import annotations

import functools
import math
import threading
from typing import Callable

import numpy as np

from ...errors import InputError
from . import scheduling
from .scheduling import METHODS, SEARCHES
from .baseline import LEAKAGE_READINGS, allocate_separate
from .solvers import SOLVER_THREADS
from .deadline import Deadline
from .problem import SlotProblem


#: seconds before the live deadline at which the caller stops waiting for the worker
#: (thread wake-up and building the fallback allocation take a few ms under load)
JOIN_GUARD_S = 0.02

#: ``allocation.witness``: the fast path's zero-forcing witness on or off
WITNESSES = ("zf", "none")


def deadline_seconds(slot_s: float, deadline_s: float, margin_s: float) -> float:
    """The allocation deadline of a slot: ``deadline_s`` when > 0, else slot_s - margin_s
    (a scenario keeps that positive).  ``deadline_s = inf`` (API only: the scenario key
    is bounded by the slot) switches the deadline off."""
    if deadline_s > 0.0:
        return float(deadline_s)
    return max(float(slot_s) - float(margin_s), 0.0)


def allocate(problem: SlotProblem, *, scheme: str = "isjc", solver: str = "clarabel",
             method: str = "fast", search: str = "linear", rng: np.random.Generator | None = None,
             feasibility: Callable | None = None, start_size: int | None = None,
             deadline=None, baseline_leakage: str = "time_scaled") -> scheduling.Allocation:
    """One slot's allocation: ``scheme="isjc"`` (paper Sec. 4) or ``"separate"`` (baseline,
    its leakage bound read as ``baseline_leakage``, see :mod:`.baseline`).

    ``start_size``: warm start of the linear search, ``deadline``: the anytime cut (see
    :func:`scheduling.schedule`; the separate-sensing baseline passes both to its sub-slot
    search).
    """
    if scheme == "isjc":
        return scheduling.schedule(problem, solver=solver, method=method, search=search,
                                   rng=rng, feasibility=feasibility, start_size=start_size,
                                   deadline=deadline)
    if scheme == "separate":
        return allocate_separate(problem, solver=solver, method=method, search=search, rng=rng,
                                 feasibility=feasibility, start_size=start_size,
                                 deadline=deadline, leakage=baseline_leakage)
    raise InputError(f"unknown scheme {scheme!r} (expected one of {scheduling.SCHEMES})",
                     key="allocation.scheme")


class SlotAllocator:
    """Per-slot ISJC (or separate-baseline) allocation with warm start and deadline.

    Parameters
    ----------
    scheme, solver, method, search : as :func:`allocate`.
    deadline_s : float
        Allocation deadline of each slot [s] (``inf``: none).
    realtime : bool
        Live: cut on the wall clock.  Lockstep (False): cut on ``deadline_s /
        lockstep_iter_s`` work units (robust Clarabel iterations), deterministic.
    lockstep_iter_s : float
        Calibrated wall time of one robust Clarabel iteration at K = 10 [s].
    warm : bool
        Start each slot's search at the previous slot's scheduled count.
    witness : str
        ``"zf"``: the fast path tries its zero-forcing witness before the SDR
        (:mod:`.witness`); ``"none"``: the SDR decides every set.
    baseline_leakage : str
        The separate baseline's leakage reading (:data:`.baseline.LEAKAGE_READINGS`).
    solver_threads : int
        Threads of each Clarabel solve of the fast path (default
        :data:`.solvers.SOLVER_THREADS`); the robust solutions depend on it at the 1e-5
        level, so it is a scenario key (``allocation.solver_threads``).
    """

    def __init__(self, *, scheme: str = "isjc", solver: str = "clarabel", method: str = "fast",
                 search: str = "linear", deadline_s: float = math.inf, realtime: bool = False,
                 lockstep_iter_s: float = 0.03, warm: bool = True, witness: str = "zf",
                 baseline_leakage: str = "time_scaled", solver_threads: int = SOLVER_THREADS):
        from ...arguments import check_bool, check_int, check_number
        from ...scenario import check_key
        check_key("allocation.scheme", scheme, key="scheme")
        check_key("allocation.solver", solver, key="solver")
        for name, value, allowed in (("method", method, METHODS), ("search", search, SEARCHES)):
            if value not in allowed:
                raise InputError(f"expected one of {', '.join(allowed)}, got {value!r}",
                                 key=name)
        if not (isinstance(deadline_s, (int, float)) and deadline_s == math.inf):
            check_number(deadline_s, "deadline_s", lo=0.0, hi=86400.0, open_lo=True)
        check_number(lockstep_iter_s, "lockstep_iter_s", lo=0.0, hi=60.0, open_lo=True)
        check_bool(realtime, "realtime")
        check_bool(warm, "warm")
        check_int(solver_threads, "solver_threads", lo=1, hi=64)
        self.solver_threads = int(solver_threads)
        self.scheme, self.solver, self.method, self.search = scheme, solver, method, search
        self.deadline_s = float(deadline_s)
        self.realtime = bool(realtime)
        self.lockstep_iter_s = float(lockstep_iter_s)
        self.warm = bool(warm)
        if witness not in WITNESSES:
            raise InputError(f"unknown witness {witness!r} (expected one of {WITNESSES})",
                             key="allocation.witness")
        self.witness = witness
        if baseline_leakage not in LEAKAGE_READINGS:
            raise InputError(f"unknown leakage reading {baseline_leakage!r} (expected one "
                             f"of {LEAKAGE_READINGS})", key="allocation.baseline_leakage")
        self.baseline_leakage = baseline_leakage
        self.previous: int | None = None

    @classmethod
    def from_scenario(cls, sc, *, realtime: bool = False) -> "SlotAllocator":
        """The allocator of a scenario's ``[allocation]`` section."""
        al = sc.allocation
        return cls(scheme=al.scheme, solver=al.solver,
                   deadline_s=deadline_seconds(sc.system.slot_s, al.deadline_s,
                                               al.deadline_margin_s),
                   realtime=realtime, lockstep_iter_s=al.lockstep_iter_s,
                   warm=al.warm_start, witness=al.witness,
                   baseline_leakage=al.baseline_leakage, solver_threads=al.solver_threads)

    def new_deadline(self) -> Deadline | None:
        """A fresh budget for one slot (None when ``deadline_s`` is infinite)."""
        if not math.isfinite(self.deadline_s):
            return None
        if self.realtime:
            return Deadline(wall_s=self.deadline_s)
        return Deadline(work=self.deadline_s / self.lockstep_iter_s)

    def allocate(self, problem: SlotProblem, rng: np.random.Generator):
        """One slot's :class:`~.scheduling.Allocation` (the Allocator protocol)."""
        hint = self.previous if (self.warm and self.previous) else None
        dl = self.new_deadline()
        kw = dict(scheme=self.scheme, solver=self.solver, method=self.method,
                  search=self.search, rng=rng, start_size=hint, deadline=dl,
                  baseline_leakage=self.baseline_leakage)
        fast_kw = {}
        if self.witness == "none":
            fast_kw["witness"] = False
        if self.solver_threads != SOLVER_THREADS and self.solver == "clarabel":
            fast_kw["settings"] = {"max_threads": self.solver_threads}   # SCS has no threads
        if self.method == "fast" and fast_kw:
            from .fast import solve_feasibility_fast
            kw["feasibility"] = functools.partial(solve_feasibility_fast, **fast_kw)
        if self.realtime and dl is not None and self.scheme == "isjc":
            a = _within(problem, kw, dl)
        else:
            a = allocate(problem, **kw)
        if not (a.status == "deadline" and not a.scheduled):
            self.previous = a.n_scheduled    # a slot cut empty-handed says nothing new
        return a


def _within(problem: SlotProblem, kw: dict, dl: Deadline):
    """:func:`allocate` in a worker thread, returned by the wall deadline."""
    out = []
    worker = threading.Thread(target=lambda: out.append(allocate(problem, **kw)),
                              daemon=True, name="isjc-allocation")
    worker.start()
    worker.join(max(dl.wall_s - JOIN_GUARD_S - dl.elapsed_s(), 0.0))
    if out:
        return out[0]
    dl.abandon()
    best = dl.best
    if best is None:
        best = scheduling.an_only(problem, status="deadline")
    best.status = "deadline"
    best.solve_s = dl.elapsed_s()
    best.info["abandoned"] = True
    return best
