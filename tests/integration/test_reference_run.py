"""Behaviour unchanged: a short default run reproduces the recorded reference table.

The reference (``tests/data/reference_slots.parquet``) is written by
``python3 tests/data/make_reference_slots.py``: ``isjc-cosim run --slots 16 --seed 0``
with JSBSim flying ``paper_intercept``, slots 13-16 scheduling users.  Every column but
the wall-clock ``solve_s`` must agree: strings, integers and flags exactly, floats to
1e-12 relative (and 1e-12 absolute near zero).  On the machine that recorded the table
the run is bitwise equal; the 1e-12 slack only absorbs the last-bit differences a
different BLAS build or CPU vector width gives a summation, while any change of the slot
loop's step order, of a random draw or of a formula moves these columns by far more.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from make_reference_slots import REFERENCE, run_reference


def test_default_run_matches_the_recorded_reference(tmp_path):
    ref = pd.read_parquet(REFERENCE)
    got = run_reference(tmp_path / "run")
    assert list(got.columns) == list(ref.columns)
    assert len(got) == len(ref)
    assert ref["n_scheduled"].max() > 0  # the reference exercises the allocator
    for col in ref.columns:
        a, b = got[col], ref[col]
        assert a.dtype == b.dtype, col
        if pd.api.types.is_float_dtype(b):
            assert np.allclose(a.to_numpy(), b.to_numpy(), rtol=1e-12, atol=1e-12,
                               equal_nan=True), col
        else:
            assert a.isna().equals(b.isna()), col
            assert (a[b.notna()] == b[b.notna()]).all(), col
