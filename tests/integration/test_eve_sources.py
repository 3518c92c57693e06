"""Recorded logs of real vehicles as the E-UAV (``run --eve-source``): a far log is
refused without an anchor, placed by one, and its ground phase skipped and reported."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

DATA = Path(__file__).resolve().parents[1] / "data"


from tests.cli_helpers import cli as _cli, one_line_error as _one_line_error


@pytest.mark.parametrize("log, km", [("copter_far", "6,074 km"), ("ardupilot_copter", "16,296 km")])
def test_far_log_without_anchor_is_refused_in_one_line(tmp_path, log, km):
    p = _cli("run", "--eve-source", str(DATA / f"{log}.tlog"), "--slots", "3",
             "--out", str(tmp_path / "o"))
    _one_line_error(p, f"{log}.tlog", km, "--eve-anchor first-fix")
    assert "origin-from-first-fix" not in p.stderr and not (tmp_path / "o").exists()


def test_first_fix_anchor_starts_at_the_eve_start_and_skips_the_ground(tmp_path):
    from isjc_cosim.engine.sources import eve_start_enu
    from isjc_cosim.scenario import Scenario

    out = tmp_path / "o"
    p = _cli("run", "--eve-source", str(DATA / "copter_far.tlog"), "--eve-anchor", "first-fix",
             "--slots", "4", "--out", str(out))
    assert p.returncode == 0, p.stderr
    assert "Traceback" not in p.stderr and "warning" not in p.stderr.lower(), p.stderr
    assert "skipped 3" in p.stderr and "s before its takeoff" in p.stderr
    slots = pd.read_parquet(out / "slots.parquet")
    first = slots.iloc[0][["true_x", "true_y", "true_z"]].to_numpy(float)
    assert np.linalg.norm(first - eve_start_enu(Scenario())) < 1.0
    # the stored telemetry is the placed track (read back without an anchor, it is here)
    from isjc_cosim.mavlink import read_truth
    tr = read_truth(out / "telemetry.tlog", None, window="all")
    assert np.linalg.norm(tr.pos[0] - first) < 0.05


def test_shipped_copter_log_runs_with_an_anchor(tmp_path):
    p = _cli("run", "--eve-source", str(DATA / "ardupilot_copter.tlog"), "--eve-anchor",
             "first-fix", "--eve-alt", "100", "--slots", "3", "--out", str(tmp_path / "o"))
    assert p.returncode == 0, p.stderr
    assert "LinAlgError" not in p.stderr and "Traceback" not in p.stderr


def test_anchor_from_the_scenario_and_a_window_without_flight(tmp_path):
    from isjc_cosim.engine.sources import eve_start_enu, read_source
    from isjc_cosim.scenario import load_scenario

    sc_path = tmp_path / "sc.toml"
    sc_path.write_text('[eve]\nanchor = "first-fix"\nwindow = "13:30"\n')
    p = _cli("run", str(sc_path), "--eve-source", str(DATA / "copter_far.tlog"), "--slots", "3",
             "--out", str(tmp_path / "o"))
    _one_line_error(p, "copter_far.tlog", "no flight in window 13:30")
    # the scenario's eve.anchor places it; the CLI's --eve-window overrides eve.window
    sc = load_scenario(sc_path)
    tr = read_source(DATA / "copter_far.tlog", sc, window="auto")
    assert np.linalg.norm(tr.pos[0] - eve_start_enu(sc)) < 0.05
    p = _cli("run", "--eve-source", str(DATA / "copter_far.tlog"), "--eve-anchor", "nowhere",
             "--out", str(tmp_path / "o2"))
    _one_line_error(p, "--eve-anchor", "nowhere")
