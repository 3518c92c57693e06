"""The command line's options: each names its default, and an option that sets a scenario
key takes its type, choices, bounds and default from the key's field."""

from __future__ import annotations

import argparse

import pytest

from isjc_cosim.app.flags import (FLY_FLAGS, PLAN_FLAGS, RUN_FLAGS, SOURCE_FLAGS,
                                  WORST_CASE_FLAGS, overrides)
from isjc_cosim.cli import build_parser
from isjc_cosim.errors import InputError
from isjc_cosim.scenario import Scenario, scenario_field, with_overrides


def _subparser(name: str) -> argparse.ArgumentParser:
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices[name]


def _options(name: str):
    return [a for a in _subparser(name)._actions
            if a.option_strings and not isinstance(a, argparse._HelpAction)]


def _value(dotted: str):
    node = Scenario().to_dict()
    for part in dotted.split("."):
        node = node[part]
    return node


@pytest.mark.parametrize("command", ["run", "fly", "sweep", "plan", "worst-case", "inspect", "replay",
                                     "report"])
def test_every_option_has_help_naming_its_default(command):
    for action in _options(command):
        text = action.help or ""
        assert "default" in text or (action.required and "required" in text), \
            f"{command} {action.option_strings[0]}: {text!r}"


@pytest.mark.parametrize("command, rows", [("run", RUN_FLAGS + SOURCE_FLAGS),
                                           ("fly", FLY_FLAGS), ("plan", PLAN_FLAGS),
                                           ("worst-case", WORST_CASE_FLAGS)])
def test_a_key_option_says_the_keys_default_and_bounds(command, rows):
    """The help names the key and the paper's value of it (read from a default Scenario,
    not from the field the help was made from); the option parses to that key's type
    and, for a choice key, offers exactly its choices."""
    by_flag = {a.option_strings[0]: a for a in _options(command)}
    for row in rows:
        action = by_flag[row.flag]
        default = _value(row.key)
        shown = (" ".join(f"{v:g}" for v in default) if isinstance(default, list)
                 else ("off" if default is False else f"{default:g}")
                 if isinstance(default, (int, float)) else str(default))
        assert row.key in action.help and f"{shown} in the paper's" in action.help, action.help
        meta = scenario_field(row.key).metadata
        if meta.get("choices"):
            assert tuple(action.choices) == tuple(meta["choices"])
        if meta.get("unit") is not None and meta.get("hi") is not None:
            assert " in " in action.help and (meta["unit"] in action.help)


def test_the_run_options_set_their_keys_in_the_tables_order():
    args = _subparser("run").parse_args(["--slots", "5", "--mse-max", "8", "--seed", "3",
                                         "--scheme", "separate", "--solver", "scs"])
    over = overrides(args, RUN_FLAGS)
    assert over == {"allocation.scheme": ("separate", "--scheme"),
                    "allocation.mse_max": (8.0, "--mse-max"), "allocation.solver": ("scs", "--solver"),
                    "seed": (3, "--seed"), "system.n_slots": (5, "--slots")}
    assert list(over) == [r.key for r in RUN_FLAGS if r.key in over]
    sc = with_overrides(Scenario(), over)
    assert (sc.system.n_slots, sc.allocation.mse_max, sc.seed) == (5, 8.0, 3)
    assert overrides(_subparser("run").parse_args([]), RUN_FLAGS) == {}


def test_a_bad_value_names_the_option_and_the_key():
    args = _subparser("fly").parse_args(["x.waypoints", "--out", "x.tlog", "--rate", "500",
                                         "--wind", "1", "2", "3"])
    over = overrides(args, FLY_FLAGS)
    assert over["eve.wind_ned_mps"] == ([1.0, 2.0, 3.0], "--wind")
    with pytest.raises(InputError) as exc:
        with_overrides(Scenario(), over)
    assert "--rate" in str(exc.value) and "eve.telemetry_hz" in str(exc.value)
