"""A study folder names its package-data inputs by package path, never by this machine's.

``study.json`` records a digest per input file so that ``--resume`` can refuse a changed
one; package data is named ``isjc_cosim/data/...`` so that a study folder (and the
committed ones under docs/results/studies/) resumes and reads the same on any machine.
"""

from __future__ import annotations

import json
from pathlib import Path

from isjc_cosim.app.store import PACKAGE_DATA, input_digests, input_key, input_path
from isjc_cosim.resources import DATA_DIR, FLIGHTPLAN_DIR
from isjc_cosim.study import load_study

ROOT = Path(__file__).resolve().parents[2]


def test_package_data_is_named_by_package_path_and_found_again(tmp_path):
    plan = FLIGHTPLAN_DIR / "straight.waypoints"
    key = input_key(plan)
    assert key == PACKAGE_DATA + "flightplans/straight.waypoints"
    assert input_path(key).resolve() == plan.resolve()
    mine = tmp_path / "mine.waypoints"
    mine.write_text("QGC WPL 110\n")
    assert input_key(mine) == str(mine.resolve())      # the user's own file, by path


def test_a_library_study_records_no_machine_path():
    keys = input_digests(load_study("regimes_crb"))
    assert keys and all(k.startswith(PACKAGE_DATA) for k in keys), keys
    assert all(input_path(k).is_file() for k in keys)
    assert str(DATA_DIR) not in json.dumps(keys)


def test_committed_studies_carry_no_absolute_path():
    for f in sorted((ROOT / "docs" / "results" / "studies").glob("*/study.json")):
        for k in json.loads(f.read_text()).get("inputs", {}):
            assert not Path(k).is_absolute(), (f, k)
            assert input_path(k).is_file(), (f, k)
