"""Regenerate the recorded reference slot table of a short default run.

    python3 tests/data/make_reference_slots.py

Runs ``isjc-cosim run --slots 16 --seed 0`` (JSBSim flies ``paper_intercept``; slots 13-16
schedule users, so the allocator, the sensing and the scoring all leave their mark) and
stores its ``slots.parquet`` without the wall-clock column ``solve_s`` as
``tests/data/reference_slots.parquet``.  ``tests/integration/test_reference_run.py``
runs the same command and compares every other column.  Regenerate only when a change
of behaviour is intended, and say so in the commit.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path

import pandas as pd

#: the command line of the reference run (the test runs the same)
ARGS = ["run", "--slots", "16", "--seed", "0", "--no-progress"]
#: columns measured on the wall clock: they differ between any two runs
WALL_CLOCK = ["solve_s"]
HERE = Path(__file__).resolve().parent
REFERENCE = HERE / "reference_slots.parquet"


def run_reference(out: Path) -> pd.DataFrame:
    """The reference run's slot table, wall-clock columns dropped."""
    subprocess.run([sys.executable, "-m", "isjc_cosim.cli", *ARGS, "--out", str(out)],
                   check=True, capture_output=True, text=True)
    return pd.read_parquet(out / "slots.parquet").drop(columns=WALL_CLOCK)


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        table = run_reference(Path(tmp) / "run")
    table.to_parquet(REFERENCE, index=False)
    print(f"wrote {REFERENCE} ({len(table)} slots, {table.shape[1]} columns)")


if __name__ == "__main__":
    main()
