"""Each configuration choice has one definition: the scenario field's ``choices``.

The command line's ``choices=``, the study validator (through the scenario's checks) and
the tables keyed by a choice (JSBSim's turbulence severities, the allocator's schemes)
must list exactly those values, or a value would pass one check and fail another.
"""

from __future__ import annotations

import pytest

from isjc_cosim.cli import build_parser
from isjc_cosim.errors import InputError
from isjc_cosim.flight.fdm import TURBULENCE
from isjc_cosim.isjc.allocation.baseline import LEAKAGE_READINGS
from isjc_cosim.isjc.allocation.scheduling import SCHEMES
from isjc_cosim.isjc.tracking.filters import FILTERS
from isjc_cosim.scenario import Scenario, choices
from isjc_cosim.study import study_from_dict


def _option_choices(command: str, dest: str):
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    action = next(a for a in sub.choices[command]._actions if a.dest == dest)
    return tuple(action.choices)


@pytest.mark.parametrize("command, dest, key", [
    ("run", "scheme", "allocation.scheme"), ("run", "solver", "allocation.solver"),
    ("fly", "turbulence", "eve.turbulence")])
def test_cli_choices_are_the_scenario_choices(command, dest, key):
    assert _option_choices(command, dest) == choices(key)


def test_tables_keyed_by_a_choice_cover_exactly_its_values():
    assert tuple(TURBULENCE) == choices("eve.turbulence")
    assert tuple(SCHEMES) == choices("allocation.scheme")
    assert tuple(LEAKAGE_READINGS) == choices("allocation.baseline_leakage")
    assert tuple(FILTERS) == choices("tracker.filter")


@pytest.mark.parametrize("key", ["allocation.scheme", "allocation.solver", "eve.turbulence",
                                 "tracker.model", "tracker.filter", "sensing.measurement",
                                 "allocation.baseline_leakage"])
def test_scenario_and_study_refuse_a_value_outside_the_choices(key):
    assert len(choices(key)) >= 2
    for value in choices(key):
        Scenario().replace(**{key: value})
    with pytest.raises(InputError, match="expected one of"):
        Scenario().replace(**{key: "no-such-choice"})
    with pytest.raises(InputError, match=f"expected one of.*{key}|{key}.*expected one of"):
        study_from_dict({"study": {"name": "s"}, "grid": {key: ["no-such-choice"]}},
                        source="s.toml")


def test_choices_refuses_a_key_without_choices():
    with pytest.raises(KeyError):
        choices("system.slot_s")
