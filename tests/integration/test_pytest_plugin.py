"""The pytest plugin's fixtures: recorded tracks, scenarios and short runs."""

from __future__ import annotations

import types

import numpy as np
import pytest

from isjc_cosim import cosim, results
from isjc_cosim.errors import InputError
from isjc_cosim.mavlink import read_truth
from isjc_cosim.resources import RECORDED_DIR
from isjc_cosim.testing import RECORDED_PLANS, assert_c4


def test_isjc_track_reads_the_shipped_recording_by_name_or_path(isjc_track, isjc_scenario):
    sc = isjc_scenario()
    by_name = isjc_track("s_turns")
    path = RECORDED_DIR / "s_turns.tlog"
    assert isjc_track(path) is by_name                    # one read per session
    ref = read_truth(str(path), sc.geometry.frame())
    assert np.array_equal(by_name.pos, ref.pos) and np.array_equal(by_name.t, ref.t)
    # another origin 100 m east: the same flight, 100 m further west in its ENU
    far = sc.replace(**{"geometry.origin_lon_deg": sc.geometry.origin_lon_deg
                        + 100.0 / (111_320.0 * np.cos(np.radians(sc.geometry.origin_lat_deg)))})
    shifted = isjc_track("s_turns", far)
    assert np.allclose(by_name.pos[:, 0] - shifted.pos[:, 0], 100.0, atol=0.5)
    with pytest.raises(InputError, match="library recordings: " + ", ".join(RECORDED_PLANS)):
        isjc_track("no_such_plan")


def test_isjc_scenario_defaults_file_and_overrides(isjc_scenario, tmp_path):
    assert isjc_scenario().allocation.mse_max == 14
    assert isjc_scenario(**{"allocation.mse_max": 8, "seed": 3}).allocation.mse_max == 8
    f = tmp_path / "s.toml"
    f.write_text("seed = 5\n[allocation]\nscheme = \"separate\"\n")
    sc = isjc_scenario(f, **{"allocation.mse_max": 20})
    assert (sc.seed, sc.allocation.scheme, sc.allocation.mse_max) == (5, "separate", 20)
    with pytest.raises(InputError):
        isjc_scenario(**{"allocation.mse_max": -1})


def test_isjc_run_forwards_tracker_and_allocator_only_when_given(isjc_run, monkeypatch):
    seen = []

    def fake_simulate(sc, track, **kw):
        seen.append(kw)
        return "slots", {"summary": 1}

    monkeypatch.setattr(cosim, "simulate", fake_simulate)
    run = isjc_run("straight", n_slots=2)
    assert run == ("slots", {"summary": 1}) and run.slots == "slots"
    # stand-ins with the protocols' methods (an object without them is refused)
    mine = types.SimpleNamespace(initialise=print, predict=print, update=print)
    alloc = types.SimpleNamespace(allocate=print)
    isjc_run("straight", tracker=mine)
    isjc_run("straight", allocator=alloc)
    assert "tracker" not in seen[0] and "allocator" not in seen[0]
    assert seen[1]["tracker"] is mine and "allocator" not in seen[1]
    assert seen[2]["allocator"] is alloc and "tracker" not in seen[2]
    assert {s["flightplan"] for s in seen} == {"straight"} and seen[0]["n_slots"] == 2


def test_isjc_run_simulates_on_the_recorded_truth(isjc_run, isjc_track):
    # slots 1-3 send AN only (initialisation, then C4 not yet attainable): 6 slots
    # reach the allocator's C4
    run = isjc_run("s_turns", n_slots=6)
    slots = run.slots
    assert tuple(slots.columns) == (results.SLOT_COLUMNS + results.TRACKER_COLUMNS
                                  + results.C4_COLUMNS + results.SECRECY_COLUMNS) and list(slots["slot"]) == [1, 2, 3, 4, 5, 6]
    assert set(slots["flightplan"]) == {"s_turns"} and run.summary["slots"] == 6
    track = isjc_track("s_turns")
    truth = np.array([track.at(float(t)).state for t in slots["t_s"]])
    got = slots[["true_x", "true_y", "true_z", "true_vx", "true_vy", "true_vz"]].to_numpy()
    assert np.array_equal(got, truth)
    assert_c4(slots)
