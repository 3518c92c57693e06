"""Where the package's data lives and how names in it are resolved.

The library flight plans and our aircraft live at the checkout's top level,
``flightplans/`` and ``aircraft/``; the studies and the recorded truth logs are package
data under ``isjc_cosim/data/``.  A wheel carries the two top-level folders as package
data too: its build maps them to ``isjc_cosim/data/flightplans`` and
``isjc_cosim/data/aircraft`` (``setup.py``).  :func:`library_dir` is the one lookup: the
package's copy where there is one (a wheel, a non-editable install), else the
checkout's folder (an editable install, the checkout itself), so every install flies
``paper_intercept`` alike.  A name that is an existing file is always taken as the
user's file, by path.

JSBSim opens aircraft by folder, so the data must be a real directory.  For a package
on the file system (a wheel, an editable install, the checkout) ``files()`` is that
directory.  A package imported from a zip archive has no directory: its data is
copied once per process into a temporary folder, removed at exit.
"""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile
from importlib import resources
from importlib.abc import Traversable
from pathlib import Path

from .errors import InputError


def _copy_tree(src: Traversable, dst: Path) -> None:
    dst.mkdir(parents=True, exist_ok=True)
    for entry in src.iterdir():
        if entry.is_dir():
            _copy_tree(entry, dst / entry.name)
        else:
            (dst / entry.name).write_bytes(entry.read_bytes())


def _data_root() -> Path:
    root = resources.files(__package__).joinpath("data")
    if isinstance(root, Path):
        return root
    # A zip import: resources.as_file extracts single files only (directories
    # from Python 3.12), and JSBSim needs the whole aircraft folder.
    tmp = Path(tempfile.mkdtemp(prefix="isjc-cosim-data-"))
    atexit.register(shutil.rmtree, tmp, ignore_errors=True)
    _copy_tree(root, tmp)
    return tmp


#: The package's data folder (a real directory, see the module docstring).
DATA_DIR = _data_root()
#: The checkout a package imported from its source tree sits in.
CHECKOUT_DIR = Path(__file__).resolve().parents[1]
#: The library folders kept at the checkout's top level, mapped into the package by the build.
TOP_LEVEL_LIBRARIES = ("aircraft", "flightplans")


def library_dir(name: str) -> Path:
    """A top-level library folder (:data:`TOP_LEVEL_LIBRARIES`): the package's copy under
    :data:`DATA_DIR` where the install has one, else the checkout's own."""
    packaged = DATA_DIR / name
    return packaged if packaged.is_dir() else CHECKOUT_DIR / name


AIRCRAFT_DIR = library_dir("aircraft")
FLIGHTPLAN_DIR = library_dir("flightplans")
STUDIES_DIR = DATA_DIR / "studies"
#: Truth telemetry of each library plan flown by ``isjc-cosim fly`` (``make_recorded.py``).
RECORDED_DIR = DATA_DIR / "recorded"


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
    known = ", ".join(library_names(folder, suffix))
    raise InputError(f"no such {what} (library {kinds}: {known})", source=str(name_or_path))


def library_names(folder: Path, suffix: str) -> list[str]:
    """Stems of the ``suffix`` files in a library ``folder``, sorted."""
    return sorted(f.stem for f in folder.glob(f"*{suffix}"))


def resolve_flightplan(name_or_path: str | os.PathLike) -> Path:
    """A flight-plan path, or the name of a library plan (``"s_turns"``)."""
    return resolve_library_file(name_or_path, FLIGHTPLAN_DIR, ".waypoints", "flight plan", "plans")


def resolve_study(name_or_path: str | os.PathLike) -> Path:
    """A study path, or the name of a library study (``"paper_fig4"``)."""
    return resolve_library_file(name_or_path, STUDIES_DIR, ".toml", "study file", "studies")


def resolve_recorded(name_or_path: str | os.PathLike) -> Path:
    """A tlog path, or the name of a library plan whose recorded truth ships (``"s_turns"``)."""
    return resolve_library_file(name_or_path, RECORDED_DIR, ".tlog", "recorded tlog",
                                "recordings")
