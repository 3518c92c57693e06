"""Build hook: the library folders at the checkout's top level go into the wheel.

``aircraft/`` (our JSBSim aircraft) and ``flightplans/`` (the maneuver library) are kept
at the top of the checkout.  A wheel (and a non-editable install) carries them as package
data, ``isjc_cosim/data/aircraft`` and ``isjc_cosim/data/flightplans``, where
:func:`isjc_cosim.resources.library_dir` finds them; an editable install reads the
checkout's folders through the same lookup.  Their generator scripts (``make_*.py``) and
templates (``*.in``) stay in the checkout.  Everything else is in ``pyproject.toml``.
"""

from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

ROOT = Path(__file__).resolve().parent
#: top-level folder -> the files of it that a wheel carries
LIBRARIES = {
    "aircraft": ("*/*.xml", "*/Engines/*.xml", "*/Systems/*.xml"),
    "flightplans": ("*.waypoints",),
}


class BuildPyWithLibraries(build_py):
    """``build_py`` that also copies :data:`LIBRARIES` into ``isjc_cosim/data/``."""

    def run(self):
        super().run()
        if getattr(self, "editable_mode", False):
            return                  # the editable install reads the checkout's folders
        for name, patterns in LIBRARIES.items():
            src = ROOT / name
            for pattern in patterns:
                for f in sorted(src.glob(pattern)):
                    dst = Path(self.build_lib, "isjc_cosim", "data", name, f.relative_to(src))
                    self.mkpath(str(dst.parent))
                    self.copy_file(str(f), str(dst))


setup(cmdclass={"build_py": BuildPyWithLibraries})
