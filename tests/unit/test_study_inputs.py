"""A study folder names its library inputs by their place in the project, never by this
machine's path.

``study.json`` records a digest per input file so that ``--resume`` can refuse a changed
one; a library plan is named ``flightplans/...``, an aircraft file ``aircraft/...``, other
package data ``isjc_cosim/data/...``, so that a study folder resumes and reads the same on
any machine and in any install.  Folders written while the plans were package data name
them ``isjc_cosim/data/flightplans/...`` (the committed ones under docs/results/studies/):
those keys still resolve, and such a folder still resumes.
"""

from __future__ import annotations

import json
from pathlib import Path

from isjc_cosim.engine.store import (PACKAGE_DATA, canonical_key, check_inputs, input_digests,
                                  input_key, input_path)
from isjc_cosim.resources import DATA_DIR, FLIGHTPLAN_DIR, STUDIES_DIR
from isjc_cosim.study import load_study

ROOT = Path(__file__).resolve().parents[2]


def test_package_data_is_named_by_package_path_and_found_again(tmp_path):
    plan = FLIGHTPLAN_DIR / "straight.waypoints"
    key = input_key(plan)
    assert key == "flightplans/straight.waypoints"
    assert input_path(key).resolve() == plan.resolve()
    old = PACKAGE_DATA + "flightplans/straight.waypoints"     # a folder's key of before
    assert canonical_key(old) == key and input_path(old).resolve() == plan.resolve()
    assert input_key(STUDIES_DIR / "paper_fig4.toml") == PACKAGE_DATA + "studies/paper_fig4.toml"
    mine = tmp_path / "mine.waypoints"
    mine.write_text("QGC WPL 110\n")
    assert input_key(mine) == str(mine.resolve())      # the user's own file, by path


def test_a_library_study_records_no_machine_path():
    keys = input_digests(load_study("regimes_crb"))
    assert keys and all(k.startswith((PACKAGE_DATA, "flightplans/", "aircraft/"))
                        for k in keys), keys
    assert all(input_path(k).is_file() for k in keys)
    assert str(DATA_DIR) not in json.dumps(keys)


def test_committed_studies_carry_no_absolute_path():
    for f in sorted((ROOT / "docs" / "results" / "studies").glob("*/study.json")):
        for k in json.loads(f.read_text()).get("inputs", {}):
            assert not Path(k).is_absolute(), (f, k)
            assert input_path(k).is_file(), (f, k)


def test_a_folder_with_the_old_keys_resumes(tmp_path):
    """study.json written while the plans were package data: the same files, so no refusal."""
    study = load_study("regimes_crb")
    now = input_digests(study)
    old = {(PACKAGE_DATA + k if k.startswith(("flightplans/", "aircraft/")) else k): v
           for k, v in now.items()}
    assert old != now
    check_inputs(old, study, tmp_path)          # raises on a changed or unknown input



def test_a_page_says_when_an_input_changed_since_the_sweep(tmp_path):
    """``changed_inputs`` compares each recorded digest with the file now, and the page's
    text names the changed or missing file; as swept, it says nothing."""
    from isjc_cosim.app.report import inputs_text
    from isjc_cosim.engine.staging import _sha256
    from isjc_cosim.engine.store import changed_inputs
    mine = tmp_path / "mine.waypoints"
    mine.write_text("QGC WPL 110\n")
    plan = FLIGHTPLAN_DIR / "straight.waypoints"
    recorded = {input_key(plan): _sha256(plan), str(mine): _sha256(mine)}
    assert changed_inputs(recorded) == {} and inputs_text(recorded) == ""
    assert changed_inputs(None) == {} and inputs_text(None) == ""
    mine.write_text("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t0\t0\t0\t1\n")
    gone = str(tmp_path / "gone.waypoints")
    recorded[gone] = "0" * 64
    assert changed_inputs(recorded) == {str(mine): "changed", gone: "gone"}
    text = inputs_text(recorded)
    assert f"`{mine}` (changed)" in text and f"`{gone}` (gone)" in text
    assert "straight" not in text



def test_only_the_plans_a_run_flies_count_as_inputs(tmp_path):
    """The base scenario's plan is an input only where some run flies it; a page ignores a
    recorded plan that no run flew."""
    from isjc_cosim.app.report import inputs_text
    from isjc_cosim.study import study_from_dict
    over_plans = study_from_dict({"study": {"name": "t", "seeds": 1},
                                  "grid": {"eve.flightplan": ["straight", "s_turns"]}})
    names = {p.name for p in over_plans.input_files()}
    assert "straight.waypoints" in names and "s_turns.waypoints" in names
    assert "paper_intercept.waypoints" not in names          # the base plan, never flown
    generated = study_from_dict({"study": {"name": "t", "seeds": 1},
                                 "grid": {"eve.family": ["weave", "jink"]}})
    assert not [p for p in generated.input_files() if p.suffix == ".waypoints"]
    plain = study_from_dict({"study": {"name": "t", "seeds": 1},
                             "grid": {"allocation.mse_max": [8, 14]}})
    assert "paper_intercept.waypoints" in {p.name for p in plain.input_files()}
    recorded = {"flightplans/paper_intercept.waypoints": "0" * 64}
    assert "paper_intercept" in inputs_text(recorded, flown=["paper_intercept"])
    assert inputs_text(recorded, flown=["hover_dash"]) == ""
