"""The isjc-cosim pytest plugin: recorded maneuvers and short runs as fixtures.

Installed with the package (entry point ``pytest11``), so any test suite in the same
environment has these fixtures without a conftest:

* ``isjc_scenario(source=None, **dotted)`` -> :class:`~isjc_cosim.scenario.Scenario`:
  the paper's defaults or a scenario TOML, with ``{"allocation.mse_max": 8}`` style
  overrides;
* ``isjc_track(plan_or_path, scenario=None, **read_truth_kw)`` -> a recorded
  :class:`~isjc_cosim.mavlink.TruthTrack`: a library plan's shipped tlog
  (:data:`isjc_cosim.testing.RECORDED_PLANS`) or a tlog by path, in the scenario's frame;
* ``isjc_run(track="s_turns", *, tracker=None, allocator=None, scenario=None,
  n_slots=20, **simulate_kw)`` -> :class:`IsjcRun` ``(slots, summary)``: a short
  co-simulation (:func:`isjc_cosim.cosim.simulate`) on a recorded track, with the
  user's tracker or allocator in the slot loop when given.

The assertions to apply to ``slots`` are in :mod:`isjc_cosim.testing`
(``assert_consistent``, ``assert_secure``, ``assert_c4``); see docs/testing.md.
"""

from __future__ import annotations

import os
from typing import Any, NamedTuple

import pytest


class IsjcRun(NamedTuple):
    """A run's per-slot table (``results.SLOT_COLUMNS``) and its summary dict."""

    slots: Any
    summary: dict


def _scenario(source=None, **dotted):
    from .scenario import Scenario, load_scenario

    sc = source if isinstance(source, Scenario) else load_scenario(source)
    return sc.replace(**dotted) if dotted else sc


def _track(plan_or_path, scenario=None, **read_truth_kw):
    from .testing import recorded_track

    frame = (scenario or _scenario()).geometry.frame()
    return recorded_track(plan_or_path, frame, **read_truth_kw)


def _run(track: Any = "s_turns", *, tracker=None, allocator=None, scenario=None,
         n_slots: int | None = 20, **simulate_kw) -> IsjcRun:
    from .cosim import plan_label, simulate

    sc = scenario if scenario is not None else _scenario()
    label = ""
    if isinstance(track, (str, os.PathLike)):
        label = plan_label(str(track))
        track = _track(track, sc)
    # only what is given: a simulate without these keywords still runs the built-ins
    for name, value in (("tracker", tracker), ("allocator", allocator)):
        if value is not None:
            simulate_kw[name] = value
    simulate_kw.setdefault("flightplan", label)
    out = simulate(sc, track, n_slots=n_slots, **simulate_kw)
    if hasattr(out, "slots"):
        return IsjcRun(out.slots, out.summary)
    slots, summary = out
    return IsjcRun(slots, summary)


@pytest.fixture(scope="session")
def isjc_scenario():
    """Factory: ``isjc_scenario()``, ``isjc_scenario("my.toml", **{"seed": 3})`` -> Scenario."""
    return _scenario


@pytest.fixture(scope="session")
def isjc_track():
    """Factory: ``isjc_track("s_turns")`` or ``isjc_track("my.tlog")`` -> TruthTrack.

    Read once per process and shared: do not modify it.
    """
    return _track


@pytest.fixture
def isjc_run():
    """Factory: ``isjc_run("s_turns", tracker=MyTracker(...), n_slots=20)`` -> IsjcRun."""
    return _run
