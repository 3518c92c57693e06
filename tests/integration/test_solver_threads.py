"""A seeded allocation does not depend on how many cores the machine lets it use.

Clarabel's factorisation (faer) runs in parallel, and its sums come out in an order set
by the thread count; left at Clarabel's default, that count is the number of cores the
process may use, so a robust solve gave results 2e-5 apart on one core and on two.  The
fast path pins the count (``solvers.SOLVER_THREADS``).  Each solve here runs in a fresh
interpreter whose CPU affinity is one core or every core, which is what Clarabel reads.
"""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

pytestmark = pytest.mark.skipif(
    not hasattr(os, "sched_setaffinity") or len(os.sched_getaffinity(0)) < 2,
    reason="needs CPU affinity control and at least two usable cores")

SCRIPT = r"""
import os, sys
import numpy as np
if sys.argv[1] == "one":
    os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
from isjc_cosim.isjc.allocation.conic import build_conic
from isjc_cosim.isjc.allocation.solvers import run_clarabel
from isjc_cosim.synthetic.slot_problems import make_slot_problems
problem = make_slot_problems(1, seed=3)[0]
users = tuple(range(len(problem.h_users)))
out = run_clarabel(build_conic(problem, users, objective="margin"), None)
np.save(sys.argv[2], np.asarray(out.x))
"""


def _solve(cores: str, path) -> np.ndarray:
    subprocess.run([sys.executable, "-c", SCRIPT, cores, str(path)], check=True,
                   timeout=300)
    return np.load(path)


def test_robust_solve_is_identical_on_one_core_and_on_all(tmp_path):
    """The full robust model of (17) for all ten users (ten S-procedure LMIs): bit for bit
    the same solution whatever the process's CPU affinity."""
    one = _solve("one", tmp_path / "one.npy")
    every = _solve("all", tmp_path / "all.npy")
    assert one.shape == every.shape and one.size > 100
    np.testing.assert_array_equal(one, every)


def test_the_scenario_key_sets_every_clarabel_solve_of_a_slot(monkeypatch):
    """``allocation.solver_threads`` reaches each Clarabel solve of the fast path (both
    schemes), and a slot's scheduled set and status do not depend on it."""
    import dataclasses

    from tests.allocation_cases import make_slot_problems
    from isjc_cosim.isjc.allocation import solvers
    from isjc_cosim.isjc.allocation.allocator import SlotAllocator
    from isjc_cosim.scenario import Scenario, with_overrides

    seen = []
    inner = solvers._run_clarabel_conf

    def spy(cd, conf, *args, **kw):
        seen.append(conf["max_threads"])
        return inner(cd, conf, *args, **kw)

    monkeypatch.setattr(solvers, "_run_clarabel_conf", spy)
    problems = [dataclasses.replace(p, r_min=4.0)
                for p in make_slot_problems(2, 5, array=(3, 3), n_users=6)]
    for scheme in ("isjc", "separate"):
        got = {}
        for threads in (1, 2):
            sc = with_overrides(Scenario(), {"allocation.solver_threads": (threads, None),
                                             "allocation.scheme": (scheme, None),
                                             "allocation.witness": ("none", None)})
            al = SlotAllocator.from_scenario(sc)
            seen.clear()
            got[threads] = [al.allocate(p, np.random.default_rng(0)) for p in problems]
            assert seen and set(seen) == {threads}
        for a, b in zip(got[1], got[2]):
            assert a.scheduled == b.scheduled and a.status == b.status


def test_the_thread_count_leaves_scs_alone():
    """SCS takes no thread count: ``allocation.solver_threads`` away from its default
    with ``allocation.solver = "scs"`` allocates as the default count does."""
    import dataclasses

    from tests.allocation_cases import make_slot_problems
    from isjc_cosim.isjc.allocation.allocator import SlotAllocator
    from isjc_cosim.scenario import Scenario, with_overrides

    p = dataclasses.replace(make_slot_problems(1, 5, array=(3, 3), n_users=6)[0], r_min=4.0)
    got = []
    for threads in (1, 2):
        sc = with_overrides(Scenario(), {"allocation.solver_threads": (threads, None),
                                         "allocation.solver": ("scs", None),
                                         "allocation.witness": ("none", None)})
        got.append(SlotAllocator.from_scenario(sc).allocate(p, np.random.default_rng(0)))
    assert got[0].n_solves >= 1
    assert got[0].scheduled == got[1].scheduled and got[0].status == got[1].status
    np.testing.assert_array_equal(got[0].w_e, got[1].w_e)
