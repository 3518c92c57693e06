"""Package data: found by name, a user's file by path, and a real folder even from a zip.

``aircraft/`` and ``flightplans/`` sit at the checkout's top level; a wheel carries them
inside the package (``isjc_cosim/data/``), and :func:`library_dir` finds either."""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from isjc_cosim.errors import InputError
from isjc_cosim.resources import (AIRCRAFT_DIR, DATA_DIR, FLIGHTPLAN_DIR, TOP_LEVEL_LIBRARIES,
                                  resolve_flightplan, resolve_recorded, resolve_study)

PKG = Path(__file__).resolve().parents[2] / "isjc_cosim"


def test_library_names_resolve_inside_the_checkout():
    assert DATA_DIR == PKG / "data"
    # the checkout is the source of truth: no second copy inside the package
    assert FLIGHTPLAN_DIR == PKG.parent / "flightplans" and AIRCRAFT_DIR == PKG.parent / "aircraft"
    assert not any((DATA_DIR / name).exists() for name in TOP_LEVEL_LIBRARIES)
    assert resolve_flightplan("s_turns") == FLIGHTPLAN_DIR / "s_turns.waypoints"
    assert resolve_study("paper_fig4").parent.name == "studies"
    assert resolve_recorded("straight").name == "straight.tlog"
    assert (AIRCRAFT_DIR / "aerosonde" / "aerosonde.xml").is_file()


def test_a_users_file_wins_over_the_library_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "s_turns").write_text("QGC WPL 110\n")
    assert resolve_flightplan("s_turns") == Path("s_turns")
    with pytest.raises(InputError, match="library plans: climbing_spiral, .*straight"):
        resolve_flightplan("no_such_plan")


def test_a_zip_import_gets_a_real_data_folder_removed_at_exit(tmp_path):
    archive = tmp_path / "isjc.zip"
    with zipfile.ZipFile(archive, "w") as z:
        # the wheel's layout: the top-level libraries mapped into isjc_cosim/data/
        for f in PKG.rglob("*"):
            if f.is_file() and "__pycache__" not in f.parts:
                z.write(f, f.relative_to(PKG.parent).as_posix())
        for name in TOP_LEVEL_LIBRARIES:
            for f in (PKG.parent / name).rglob("*"):
                if f.is_file() and f.suffix in (".xml", ".waypoints"):
                    z.write(f, f"isjc_cosim/data/{f.relative_to(PKG.parent).as_posix()}")
    code = ("import isjc_cosim.resources as r, isjc_cosim.flight.aircraft as a; "
            "print(r.__file__); print(r.DATA_DIR); "
            "print(a.resolve_aircraft('aerosonde').aircraft_path); "
            "print(r.resolve_flightplan('figure8').read_text().splitlines()[0])")
    env = {**os.environ, "PYTHONPATH": str(archive)}
    p = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                       cwd=tmp_path, timeout=120)
    assert p.returncode == 0, p.stderr
    module, data, aircraft, first = p.stdout.split("\n")[:4]
    assert module.startswith(str(archive))
    assert Path(aircraft) == Path(data) / "aircraft" and first == "QGC WPL 110"
    assert not Path(data).exists()                     # extracted copy gone with the process


@pytest.mark.parametrize("path", sorted((PKG.parent / "scenarios").glob("*.toml")),
                         ids=lambda p: p.name)
def test_shipped_scenario_files_load_and_change_something(path):
    """Every scenario the docs run from scenarios/ is valid and differs from the default."""
    from isjc_cosim.scenario import Scenario, load_scenario
    assert load_scenario(path).to_dict() != Scenario().to_dict()
