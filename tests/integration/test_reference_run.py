"""Behaviour unchanged: a short default run reproduces the recorded reference table.

The reference (``tests/data/reference_slots.parquet``) is written by
``python3 tests/data/make_reference_slots.py``: ``isjc-cosim run --slots 16 --seed 0``
with JSBSim flying ``paper_intercept``, slots 13-16 scheduling users, with the software
and the machine that made it beside it (``reference_slots.json``).  Every column but the
wall-clock ``solve_s`` is compared, under the policy of ``tests/tolerances.py``:

- on the recording machine and software, and between two runs of the command on any one
  machine, bit for bit;
- elsewhere, strings, integers and flags exactly (``REFERENCE_FLIPS`` schedule changes at
  most) and floats to ``REFERENCE_RTOL``, the measured cross-machine spread with a margin.
  Any change of the slot loop's step order, of a random draw or of a formula moves these
  columns by far more.
"""

from __future__ import annotations

import json

import pandas as pd
import pytest
from tests.data.make_reference_slots import FINGERPRINT, REFERENCE, fingerprint, run_reference
from tests.tolerances import REFERENCE_FLIPS, REFERENCE_RTOL, decision_flips, scaled_close


@pytest.fixture(scope="module")
def reference_run(tmp_path_factory):
    return run_reference(tmp_path_factory.mktemp("reference") / "run")


def test_default_run_matches_the_recorded_reference(reference_run):
    ref, got = pd.read_parquet(REFERENCE), reference_run
    assert list(got.columns) == list(ref.columns)
    assert len(got) == len(ref)
    assert ref["n_scheduled"].max() > 0  # the reference exercises the allocator
    for col in ref.columns:
        assert got[col].dtype == ref[col].dtype, col
    if fingerprint() == json.loads(FINGERPRINT.read_text()):
        pd.testing.assert_frame_equal(got, ref, check_exact=True)
        return
    floats = [c for c in ref.columns if pd.api.types.is_float_dtype(ref[c])]
    exact = [c for c in ref.columns if c not in floats]
    assert decision_flips(got, ref, ["scheduled", "status"]) <= REFERENCE_FLIPS
    for col in exact:
        if col not in ("scheduled", "status"):
            assert decision_flips(got, ref, [col]) == 0, col
    for col in floats:
        assert scaled_close(got[col], ref[col], REFERENCE_RTOL), col


def test_a_seeded_run_is_bit_exact_on_one_machine(reference_run, tmp_path):
    """The same command in a second process (another hash seed, another start-up) gives
    the same bytes: nothing in a run depends on the process, only on the seed."""
    again = run_reference(tmp_path / "again")
    pd.testing.assert_frame_equal(again, reference_run, check_exact=True)
