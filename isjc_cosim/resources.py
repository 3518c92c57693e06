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


def is_file(path: str | os.PathLike) -> bool:
    """``Path.is_file`` that answers False, not OSError, for a name the OS cannot even
    look up (too long, NUL byte)."""
    try:
        return Path(path).is_file()
    except (OSError, ValueError):
        return False


def resolve_library_file(name_or_path: str | os.PathLike, folder: Path, suffix: str,
                         what: str, kinds: str) -> Path:
    """A path, or the stem of a ``suffix`` file in the library ``folder``."""
    p = Path(name_or_path)
    if is_file(p):
        return p
    for cand in (folder / p, folder / f"{p}{suffix}"):
        if is_file(cand):
            return cand
    known = ", ".join(sorted(f.stem for f in folder.glob(f"*{suffix}")))
    raise InputError(f"no such {what} (library {kinds}: {known})", source=str(name_or_path))


def resolve_flightplan(name_or_path: str | os.PathLike) -> Path:
    """A flight-plan path, or the stem of a file in ``flightplans/`` (``"s_turns"``)."""
    return resolve_library_file(name_or_path, FLIGHTPLAN_DIR, ".waypoints", "flight plan", "plans")


def resolve_study(name_or_path: str | os.PathLike) -> Path:
    """A study path, or the stem of a file in ``studies/`` (``"paper_fig4"``)."""
    return resolve_library_file(name_or_path, STUDIES_DIR, ".toml", "study file", "studies")
