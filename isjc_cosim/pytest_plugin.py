"""The isjc-cosim pytest plugin: recorded maneuvers and short runs as fixtures.

Installed with the package (entry point ``pytest11``), so any test suite in the same
environment has these fixtures without a conftest:

* ``isjc_scenario(source=None, **dotted)`` -> :class:`~isjc_cosim.scenario.Scenario`:
  the paper's defaults or a scenario TOML, with ``{"allocation.mse_max": 8}`` style
  overrides;
* ``isjc_track(plan_or_path, frame=None, **read_truth_kw)`` -> a recorded
  :class:`~isjc_cosim.mavlink.TruthTrack`: a library plan's shipped tlog
  (:data:`isjc_cosim.testing.RECORDED_PLANS`) or a tlog by path, ENU about ``frame``
  (a scenario, its ``LocalFrame``, or None: the default scenario's);
* ``isjc_run(track="s_turns", *, tracker=None, allocator=None, scenario=None,
  n_slots=20, **simulate_kw)`` -> ``IsjcRun(slots, summary)``: a short
  co-simulation (:func:`isjc_cosim.cosim.simulate`) on a recorded track, with the
  user's tracker or allocator in the slot loop when given.

The fixtures are :func:`isjc_cosim.testing.make_scenario`, ``recorded_track`` and
``run_recorded``, which a notebook calls directly.  The assertions to apply to ``slots``
are in :mod:`isjc_cosim.testing`
(``assert_consistent``, ``assert_secure``, ``assert_c4``); see docs/testing.md.
"""

from __future__ import annotations

import pytest

# the fixtures import the package lazily: this module loads in every pytest run


@pytest.fixture(scope="session")
def isjc_scenario():
    """Factory: ``isjc_scenario()``, ``isjc_scenario("my.toml", **{"seed": 3})`` -> Scenario."""
    from .testing import make_scenario

    return make_scenario


@pytest.fixture(scope="session")
def isjc_track():
    """Factory: ``isjc_track("s_turns")`` or ``isjc_track("my.tlog")`` -> TruthTrack.

    Read once per process and shared: do not modify it.
    """
    from .testing import recorded_track

    return recorded_track


@pytest.fixture
def isjc_run():
    """Factory: ``isjc_run("s_turns", tracker=MyTracker(...), n_slots=20)`` -> IsjcRun."""
    from .testing import run_recorded

    return run_recorded
