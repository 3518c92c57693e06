"""Where the project's data folders live and how names in them are resolved."""

from __future__ import annotations

import os
from pathlib import Path

from .errors import InputError

#: Repository root (the package is installed editable, see README.md).  Overridable
#: with ``ISJC_COSIM_ROOT`` for installs that place the data folders elsewhere.
ROOT = Path(os.environ.get("ISJC_COSIM_ROOT", Path(__file__).resolve().parents[1]))
AIRCRAFT_DIR = ROOT / "aircraft"
FLIGHTPLAN_DIR = ROOT / "flightplans"
STUDIES_DIR = ROOT / "studies"
TEST_DATA_DIR = ROOT / "tests" / "data"


def resolve_flightplan(name_or_path: str | os.PathLike) -> Path:
    """A flight-plan path, or the stem of a file in ``flightplans/`` (``"s_turns"``)."""
    p = Path(name_or_path)
    if p.is_file():
        return p
    for cand in (FLIGHTPLAN_DIR / p, FLIGHTPLAN_DIR / f"{p}.waypoints"):
        if cand.is_file():
            return cand
    known = ", ".join(sorted(f.stem for f in FLIGHTPLAN_DIR.glob("*.waypoints")))
    raise InputError(f"no such flight plan (library plans: {known})", source=str(name_or_path))
