"""The built wheel is the whole product: installed without the checkout, it flies and runs.

The wheel is built from a copy of the package and of the top-level ``aircraft/`` and
``flightplans/`` that its build maps into it (not in the checkout, which a build would
litter) and installed into a fresh venv that inherits nothing: no system site packages,
none of the running environment's.  Its dependencies come from the package index pip is
configured with, pinned to the versions of the environment that runs this suite, so the
venv holds what a user's ``pip install isjc_cosim-*.whl`` gives and no more (pytest joins
it for the plugin test).  The commands then run from an empty folder with no PYTHONPATH.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from importlib import metadata
from pathlib import Path

import pytest

from isjc_cosim.resources import FLIGHTPLAN_DIR, RECORDED_DIR, STUDIES_DIR, library_names

ROOT = Path(__file__).resolve().parents[2]


def _sh(cmd, cwd, env, timeout=300):
    p = subprocess.run([str(c) for c in cmd], cwd=cwd, env=env, capture_output=True, text=True,
                       timeout=timeout)
    assert p.returncode == 0, f"{cmd} exited {p.returncode}\n{p.stdout}\n{p.stderr}"
    return p.stdout


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    src.mkdir()
    for name in ("pyproject.toml", "setup.py", "MANIFEST.in", "README.md"):
        shutil.copy2(ROOT / name, src / name)
    # the package and the top-level libraries its build maps into it (setup.py)
    for name in ("isjc_cosim", "aircraft", "flightplans"):
        shutil.copytree(ROOT / name, src / name,
                        ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    env["MPLBACKEND"] = "Agg"
    _sh([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
         "--no-index", "-q", "-w", tmp / "dist", src], cwd=tmp, env=env)
    (built,) = (tmp / "dist").glob("isjc_cosim-*.whl")
    return {"wheel": built, "tmp": tmp, "env": env}


@pytest.fixture(scope="module")
def venv(wheel):
    tmp, env = wheel["tmp"], wheel["env"]
    # the running environment's versions, so that the index serves what this suite tests
    pins = sorted({f"{d.metadata['Name']}=={d.version}" for d in metadata.distributions()
                   if d.metadata["Name"] and d.metadata["Name"].lower() != "isjc-cosim"})
    (tmp / "constraints.txt").write_text("\n".join(pins) + "\n")
    _sh([sys.executable, "-m", "venv", "--without-pip", tmp / "venv"], cwd=tmp, env=env)
    cfg = (tmp / "venv" / "pyvenv.cfg").read_text()
    assert "include-system-site-packages = false" in cfg, cfg
    py = tmp / "venv" / "bin" / "python"
    _sh([sys.executable, "-m", "pip", "--python", py, "install", "-q", "--no-compile",
         "-c", tmp / "constraints.txt", wheel["wheel"], "pytest"], cwd=tmp, env=env, timeout=900)
    empty = tmp / "empty"
    empty.mkdir()
    return {"venv": tmp / "venv", "py": py, "env": env, "cwd": empty}


def test_wheel_holds_the_data_and_no_generator(wheel):
    names = set(zipfile.ZipFile(wheel["wheel"]).namelist())
    for folder, suffix in ((FLIGHTPLAN_DIR, ".waypoints"), (STUDIES_DIR, ".toml"),
                           (RECORDED_DIR, ".tlog")):
        want = {f"isjc_cosim/data/{folder.name}/{n}{suffix}" for n in library_names(folder, suffix)}
        assert want and want <= names, want - names
    assert "isjc_cosim/data/aircraft/aerosonde/aerosonde.xml" in names
    assert "isjc_cosim/data/aircraft/aerosonde/Engines/prop_beard_20in.xml" in names
    assert not [n for n in names if n.endswith((".in", "make_library.py", "make_aerosonde.py",
                                                "make_recorded.py"))]
    assert any(n.endswith("entry_points.txt") for n in names)


def test_installed_wheel_flies_and_runs_from_an_empty_folder(venv):
    env, cwd, venv_dir = venv["env"], venv["cwd"], venv["venv"].resolve()
    where = _sh([venv["py"], "-c", "import isjc_cosim, isjc_cosim.resources as r; "
                 "print(isjc_cosim.__file__); print(r.DATA_DIR); print(r.FLIGHTPLAN_DIR); "
                 "print(r.AIRCRAFT_DIR)"], cwd, env).split()
    assert len(where) == 4
    for p in where:
        assert Path(p).resolve().is_relative_to(venv_dir), f"imported from {p}, not the venv"
    exe = venv["venv"] / "bin" / "isjc-cosim"
    _sh([exe, "fly", "paper_intercept", "--out", "x.tlog", "--duration", "92"], cwd, env)
    # the shipped recording was flown for 92 s by the same command: same bytes
    assert (cwd / "x.tlog").read_bytes() == (RECORDED_DIR / "paper_intercept.tlog").read_bytes()
    _sh([exe, "run", "--slots", "3", "--no-progress"], cwd, env)
    import pandas as pd

    slots = pd.read_parquet(cwd / "out" / "run" / "slots.parquet")
    assert list(slots["slot"]) == [1, 2, 3] and set(slots["flightplan"]) == {"paper_intercept"}
    assert (cwd / "out" / "run" / "summary.json").is_file()


_USER_TEST = '''
import pandas as pd
import pytest
from isjc_cosim.testing import assert_secure


def test_recorded_track(isjc_track, isjc_scenario):
    tr = isjc_track("s_turns", isjc_scenario())
    assert len(tr) == 921


def test_outage_message():
    slots = pd.DataFrame({"slot": [1, 2], "n_scheduled": [4, 4], "n_secure_true": [4, 1],
                          "n_leaking": [0, 3],
                          "max_true_leakage": [0.0, 0.2], "min_true_rate": [1.0, 1.0]})
    assert_secure(slots)
'''


def test_installed_plugin_serves_a_users_suite(venv):
    """The entry point brings the fixtures to a suite with no conftest of ours."""
    cwd = venv["cwd"] / "user_suite"
    cwd.mkdir()
    (cwd / "test_user.py").write_text(_USER_TEST)
    p = subprocess.run([venv["py"], "-m", "pytest", "-q", "-p", "no:cacheprovider"], cwd=cwd,
                       env=venv["env"], capture_output=True, text=True, timeout=300)
    assert p.returncode == 1, p.stdout + p.stderr
    assert "1 failed, 1 passed" in p.stdout, p.stdout
    assert "secrecy outage 0.375 > max_outage 0" in p.stdout, p.stdout
