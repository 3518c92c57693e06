"""Regenerate the recorded reference slot table of a short default run.

    python3 tests/data/make_reference_slots.py

Runs ``isjc-cosim run --slots 16 --seed 0`` (JSBSim flies ``paper_intercept``; slots 13-16
schedule users, so the allocator, the sensing and the scoring all leave their mark) and
stores its ``slots.parquet`` without the wall-clock column ``solve_s`` as
``tests/data/reference_slots.parquet``, and the software and the machine's arithmetic that
made it as ``reference_slots.json``.  ``tests/integration/test_reference_run.py`` runs the
same command and compares every other column: bit for bit where the fingerprint matches,
at the measured cross-machine tolerance elsewhere.  Regenerate only when a change of
behaviour is intended, and say so in the commit.
"""

from __future__ import annotations

import json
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
FINGERPRINT = HERE / "reference_slots.json"


def run_reference(out: Path) -> pd.DataFrame:
    """The reference run's slot table, wall-clock columns dropped."""
    subprocess.run([sys.executable, "-m", "isjc_cosim.cli", *ARGS, "--out", str(out)],
                   check=True, capture_output=True, text=True)
    return pd.read_parquet(out / "slots.parquet").drop(columns=WALL_CLOCK)


def fingerprint() -> dict:
    """The software and the machine's arithmetic a run of this process would use."""
    from isjc_cosim import provenance
    return {"software": provenance.software(), "machine": provenance.machine()}


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        table = run_reference(Path(tmp) / "run")
    table.to_parquet(REFERENCE, index=False)
    FINGERPRINT.write_text(json.dumps(fingerprint(), indent=2, sort_keys=True) + "\n")
    print(f"wrote {REFERENCE} ({len(table)} slots, {table.shape[1]} columns) and "
          f"{FINGERPRINT.name}")


if __name__ == "__main__":
    main()
