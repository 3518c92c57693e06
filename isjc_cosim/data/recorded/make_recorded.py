"""Regenerate the recorded truth logs (the ``*.tlog`` next to this script), one per library plan.

    python3 isjc_cosim/data/recorded/make_recorded.py [OUT_DIR [PLAN ...]]

Each library plan is flown by the project's own command, ``isjc-cosim fly PLAN --out
PLAN.tlog --duration 92`` (with ``--aircraft quad`` for the multirotor plans,
:data:`~isjc_cosim.flight.aircraft.LIBRARY_AIRCRAFT`): the default scenario (paper geometry, no wind, no turbulence),
92 s (the paper's N = 92 one-second slots) at the default telemetry rate (10 Hz).  Lockstep
and free of random noise, so the files are byte-identical on every run with the same
JSBSim and aircraft.  They ship as package data: the pytest plugin's ``isjc_track``
fixture reads them.
"""

from __future__ import annotations

import contextlib
import io
import shutil
import sys
import tempfile
from pathlib import Path

from isjc_cosim.cli import main as cli_main
from isjc_cosim.flight.aircraft import LIBRARY_AIRCRAFT
from isjc_cosim.resources import FLIGHTPLAN_DIR, library_names

HERE = Path(__file__).resolve().parent
PLANS = tuple(library_names(FLIGHTPLAN_DIR, ".waypoints"))
DURATION_S = 92.0


def record(plan: str, out: Path) -> Path:
    """Fly ``plan`` with ``isjc-cosim fly`` into ``out/<plan>.tlog``; return that path."""
    path = Path(out) / f"{plan}.tlog"
    with contextlib.redirect_stdout(io.StringIO()):
        craft = ["--aircraft", LIBRARY_AIRCRAFT[plan]] if plan in LIBRARY_AIRCRAFT else []
        rc = cli_main(["fly", plan, "--out", str(path), "--duration", f"{DURATION_S:g}", *craft])
    if rc != 0:
        raise RuntimeError(f"isjc-cosim fly {plan} exited {rc}")
    return path


def main(out: Path = HERE, plans: tuple[str, ...] = PLANS) -> None:
    # The CLI never writes inside the installed package, so each log is flown into a
    # scratch folder and then moved next to this script.
    with tempfile.TemporaryDirectory() as scratch:
        for plan in plans:
            path = Path(shutil.move(record(plan, Path(scratch)), Path(out) / f"{plan}.tlog"))
            print(f"{path.name:24s} {path.stat().st_size:8d} bytes")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else HERE, tuple(sys.argv[2:]) or PLANS)
