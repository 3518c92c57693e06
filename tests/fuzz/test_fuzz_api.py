"""Fuzz: the Python API's argument space.  Every bad call is one InputError naming it.

A table of bad calls covers every callable name of ``isjc_cosim.__all__`` (a name
missing from it fails the walk, so a new function cannot go unchecked); the names that
are data (records, protocols, constants, the error type) are listed with why.  Each
call must raise :class:`InputError` whose key names the argument -- never a
``TypeError``, ``KeyError``, ``AttributeError`` or numpy ``ValueError`` from inside.
Hypothesis draws further values for the integer, number and key arguments.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

import isjc_cosim as ic
from tests.fuzz.fuzz_harness import count
from isjc_cosim.errors import InputError

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import given, settings, strategies as st  # noqa: E402

#: Names of __all__ that are data, not calls that take user arguments.
DATA = {
    "InputError": "the error type itself",
    "RECORDED_PLANS": "a tuple of names",
    "Tracker": "a Protocol (implemented by the user, checked where passed: simulate)",
    "Allocator": "a Protocol (checked where passed: simulate)",
    "Prediction": "a record a tracker returns",
    "Posterior": "a record a tracker returns",
    "Allocation": "a record an allocator returns",
    "SlotProblem": "a record the slot loop builds for an allocator",
    "TruthState": "a record the MAVLink reader builds",
    "TruthTrack": "built by read_truth / fly / recorded_track, checked there",
    "Result": "a record simulate returns",
    "SweepResult": "a record sweep returns",
}

EMPTY = pd.DataFrame({c: [] for c in ("slot", "nees", "nis", "n_scheduled", "n_secure_true",
                                      "status", "pred_mse", "mse_max")})
ONE = pd.DataFrame({"slot": [1], "nees": [1.0], "nis": [1.0], "n_scheduled": [1],
                    "n_secure_true": [1], "n_leaking": [0], "max_true_leakage": [0.0],
                    "min_true_rate": [5.0], "status": ["optimal"], "pred_mse": [1.0],
                    "mse_max": [14.0]})
NAN, INF = float("nan"), float("inf")


def _sc():
    return ic.Scenario()


#: (name, call, the argument the error must name)
BAD_CALLS = [
    ("load_scenario", lambda: ic.load_scenario(42), "path"),
    ("load_scenario", lambda: ic.load_scenario(""), "path"),
    ("load_scenario", lambda: ic.load_scenario("a\0b.toml"), "path"),
    ("load_scenario", lambda: ic.load_scenario(["x.toml"]), "path"),
    ("Scenario", lambda: _sc().replace(**{"nosuch.key": 1}), "nosuch.key"),
    ("Scenario", lambda: _sc().replace(**{"system": 1}), "system"),
    ("Scenario", lambda: _sc().replace(**{"system.n_slots": 2.5}), "system.n_slots"),
    ("Scenario", lambda: _sc().replace(**{"allocation.mse_max": NAN}), "allocation.mse_max"),
    ("Scenario", lambda: _sc().replace(**{"seed": -1}), "seed"),
    ("simulate", lambda: ic.simulate(42, None), "scenario"),
    ("simulate", lambda: ic.simulate(None, None), "truth"),
    ("simulate", lambda: ic.simulate(None, 42), "truth"),
    ("simulate", lambda: ic.simulate(None, "s_turns.tlog", n_slots=2.5), "n_slots"),
    ("simulate", lambda: ic.simulate(None, "s_turns.tlog", n_slots=NAN), "n_slots"),
    ("simulate", lambda: ic.simulate(None, "s_turns.tlog", n_slots=1), "n_slots"),
    ("simulate", lambda: ic.simulate(None, "s_turns.tlog", n_slots=True), "n_slots"),
    ("simulate", lambda: ic.simulate(None, "s_turns.tlog", n_slots=10**9), "n_slots"),
    ("simulate", lambda: ic.simulate(None, "s_turns.tlog", tracker=object()), "tracker"),
    ("simulate", lambda: ic.simulate(None, "s_turns.tlog", allocator=object()), "allocator"),
    ("simulate", lambda: ic.simulate(None, "s_turns.tlog", flightplan=3), "flightplan"),
    ("simulate", lambda: ic.simulate(None, "s_turns.tlog", progress="yes"), "progress"),
    ("fly", lambda: ic.fly(42), "plan"),
    ("fly", lambda: ic.fly("s_turns", duration_s=-5), "duration_s"),
    ("fly", lambda: ic.fly("s_turns", duration_s=NAN), "duration_s"),
    ("fly", lambda: ic.fly("s_turns", seed=1.5), "seed"),
    ("fly", lambda: ic.fly("s_turns", out=3), "out"),
    ("fly", lambda: ic.fly("s_turns", scenario=3.0), "scenario"),
    ("read_truth", lambda: ic.read_truth(42), "source"),
    ("read_truth", lambda: ic.read_truth("x.tlog", scenario=[]), "scenario"),
    ("read_truth", lambda: ic.read_truth("x.tlog", nosuch=1), "options.nosuch"),
    ("read_truth", lambda: ic.read_truth("udpin:127.0.0.1:9", timeout_s=INF), "timeout_s"),
    ("read_truth", lambda: ic.read_truth("udpin:127.0.0.1:9", duration_s=-5), "duration_s"),
    ("read_truth", lambda: ic.read_truth("udpin:127.0.0.1:9", max_gap_s=NAN), "max_gap_s"),
    ("sweep", lambda: ic.sweep("paper_fig4", "out/x", workers=0), "workers"),
    ("sweep", lambda: ic.sweep("paper_fig4", "out/x", workers=2.5), "workers"),
    ("sweep", lambda: ic.sweep("paper_fig4", None), "out"),
    ("sweep", lambda: ic.sweep(42, "out/x"), "study"),
    ("sweep", lambda: ic.sweep("paper_fig4", "out/x", resume="no"), "resume"),
    ("sweep", lambda: ic.sweep("paper_fig4", "out/x", dask=5), "dask"),
    ("recorded_track", lambda: ic.recorded_track(42), "name_or_path"),
    ("recorded_track", lambda: ic.recorded_track("s_turns", frame=3), "frame"),
    ("recorded_track", lambda: ic.recorded_track("s_turns", bogus=1), "read_truth_kw.bogus"),
    ("assert_consistent", lambda: ic.assert_consistent(EMPTY), "slots"),
    ("assert_consistent", lambda: ic.assert_consistent(None), "slots"),
    ("assert_consistent", lambda: ic.assert_consistent(pd.DataFrame({"x": [1]})), "slots"),
    ("assert_consistent", lambda: ic.assert_consistent(ONE, prob=1.0), "prob"),
    ("assert_consistent", lambda: ic.assert_consistent(ONE, prob=NAN), "prob"),
    ("assert_consistent", lambda: ic.assert_consistent(ONE, burn_in=-1), "burn_in"),
    ("assert_consistent", lambda: ic.assert_consistent(ONE, state_dim=0), "state_dim"),
    ("assert_secure", lambda: ic.assert_secure(EMPTY), "slots"),
    ("assert_secure", lambda: ic.assert_secure([1, 2]), "slots"),
    ("assert_secure", lambda: ic.assert_secure(ONE, max_outage=2.0), "max_outage"),
    ("assert_secure", lambda: ic.assert_secure(ONE, n_worst=-1), "n_worst"),
    ("assert_c4", lambda: ic.assert_c4(EMPTY), "slots"),
    ("assert_c4", lambda: ic.assert_c4({"slot": [1]}), "slots"),
    ("assert_c4", lambda: ic.assert_c4(ONE, rtol=NAN), "rtol"),
    ("build_tracker", lambda: ic.build_tracker(None), "scenario"),
    ("build_tracker", lambda: ic.build_tracker(_sc(), consts=3), "consts"),
    ("build_tracker", lambda: ic.build_tracker(_sc(), rng=42), "rng"),
    ("ChannelSide", lambda: ic.ChannelSide(None), "scenario"),
    ("ChannelSide", lambda: ic.ChannelSide(_sc(), consts="x"), "consts"),
    ("ChannelSide", lambda: ic.ChannelSide(_sc(), rng=7), "rng"),
    ("MeasurementModel", lambda: ic.MeasurementModel.from_scenario(42), "scenario"),
    ("MeasurementModel", lambda: ic.MeasurementModel.from_scenario(_sc(), consts=1.0),
     "consts"),
    ("SlotAllocator", lambda: ic.SlotAllocator(scheme="nope"), "scheme"),
    ("SlotAllocator", lambda: ic.SlotAllocator(solver=3), "solver"),
    ("SlotAllocator", lambda: ic.SlotAllocator(method="slow"), "method"),
    ("SlotAllocator", lambda: ic.SlotAllocator(deadline_s=NAN), "deadline_s"),
    ("SlotAllocator", lambda: ic.SlotAllocator(deadline_s=-1), "deadline_s"),
    ("SlotAllocator", lambda: ic.SlotAllocator(realtime="yes"), "realtime"),
    ("SlotAllocator", lambda: ic.SlotAllocator(witness="x"), "allocation.witness"),
]


def test_the_walk_covers_every_public_name():
    called = {name for name, _, _ in BAD_CALLS}
    assert set(ic.__all__) == called | set(DATA), set(ic.__all__) ^ (called | set(DATA))
    assert not called & set(DATA)


@pytest.mark.parametrize("name, call, arg", BAD_CALLS,
                         ids=[f"{n}-{i}" for i, (n, _, _) in enumerate(BAD_CALLS)])
def test_a_bad_call_is_one_input_error_naming_the_argument(name, call, arg):
    with pytest.raises(InputError) as info:
        call()
    assert info.value.key == arg, str(info.value)
    assert "\n" not in str(info.value)
    count("api", "InputError")


def test_the_plugin_factories_check_their_arguments():
    from isjc_cosim.testing import make_scenario, run_recorded
    for call, arg in ((lambda: make_scenario(42), "path"),
                      (lambda: make_scenario(**{"no.key": 1}), "no.key"),
                      (lambda: run_recorded(42), "track"),
                      (lambda: run_recorded("nosuch_plan"), "name_or_path"),
                      (lambda: run_recorded("s_turns", n_slots=0), "n_slots"),
                      (lambda: run_recorded("s_turns", tracker=object()), "tracker")):
        with pytest.raises(InputError) as info:
            call()
        assert info.value.key == arg
        count("api", "InputError")


_NOT_SLOTS = st.one_of(st.floats(), st.text(max_size=4), st.booleans(),
                       st.integers(max_value=1), st.integers(min_value=10**7),
                       st.lists(st.integers(), max_size=2))


@settings(max_examples=40, deadline=None)
@given(_NOT_SLOTS)
def test_any_value_that_is_no_slot_count_is_refused(value):
    with pytest.raises(InputError) as info:
        ic.simulate(None, "s_turns.tlog", n_slots=value)
    assert info.value.key == "n_slots"
    count("api", "InputError")


@settings(max_examples=40, deadline=None)
@given(st.text(min_size=1, max_size=20).filter(lambda k: k != "seed"))
def test_any_key_that_is_no_scenario_key_is_refused(key):
    try:
        sc = _sc().replace(**{key: 1.0})
    except InputError as exc:
        assert exc.key is not None and "\n" not in str(exc)
        count("api", "InputError")
    else:                      # a real numeric key took the value
        assert isinstance(sc, ic.Scenario)
        count("api", "accepted")


@settings(max_examples=30, deadline=None)
@given(st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.none(), st.text(max_size=3)))
def test_any_wait_that_is_not_finite_positive_is_refused(value):
    if isinstance(value, float) and math.isfinite(value) and 0 < value <= 86400:
        value = -value if value else -1.0
    with pytest.raises(InputError) as info:
        ic.read_truth("udpin:127.0.0.1:9", timeout_s=value)
    assert info.value.key == "timeout_s"
    count("api", "InputError")


def test_the_checks_accept_the_documented_calls():
    """The checks refuse only what is wrong: numpy integers and paths pass."""
    from isjc_cosim.arguments import check_int, check_path
    from pathlib import Path
    assert check_int(np.int64(5), "n", lo=2) == 5
    assert check_path(Path("a.toml"), "p") == "a.toml"
    assert ic.SlotAllocator().deadline_s == math.inf
