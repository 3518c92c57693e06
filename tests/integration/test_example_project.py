"""A user's project outside the package runs against the installed package and plugin.

``tests/data/example_project`` is copied to an empty folder (no conftest of ours, no
checkout on its path) and run with pytest in a subprocess: its test of the built-in IMM
passes, and its test of a deliberately overconfident tracker fails with
``assert_consistent``'s message.
"""

from __future__ import annotations

import importlib.util
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pandas as pd

EXAMPLE = Path(__file__).resolve().parents[1] / "data" / "example_project"


def test_example_project_passes_and_fails_as_it_should(tmp_path):
    proj = tmp_path / "project"
    shutil.copytree(EXAMPLE, proj)
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTEST")}
    p = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                        "-rA", "test_my_tracker.py"], cwd=proj, env=env,
                       capture_output=True, text=True, timeout=600)
    out = p.stdout + p.stderr
    assert p.returncode == 1, out                       # exactly: some test failed
    assert "PASSED test_my_tracker.py::test_builtin_imm_keeps_c4_on_s_turns" in out, out
    assert "FAILED test_my_tracker.py::test_overconfident_tracker_is_consistent" in out, out
    assert "tracker inconsistent after a burn-in of 3 slots: mean NEES" in out, out
    assert "overconfident" in out and "1 failed, 1 passed" in out, out


def test_a_users_tracker_gives_our_columns(isjc_scenario, isjc_run):
    """``simulate`` with a tracker class from a user's file, on a recorded maneuver,
    writes the same columns as the built-in tracker's run."""
    spec = importlib.util.spec_from_file_location("users_tracker", EXAMPLE / "test_my_tracker.py")
    user = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(user)
    sc = isjc_scenario()
    mine = isjc_run("s_turns", scenario=sc, tracker=user.Overconfident(sc), n_slots=4)
    ours = isjc_run("s_turns", scenario=sc, n_slots=4)
    assert list(mine.slots.columns) == list(ours.slots.columns)
    assert (mine.slots["tracker_model"] == "overconfident").all()
    # the same predictions reach the allocator, so the same users are served
    pd.testing.assert_series_equal(mine.slots["scheduled"], ours.slots["scheduled"])
