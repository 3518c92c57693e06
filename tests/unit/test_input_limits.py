"""Load-time limits of every input: each reproducer of a value that used to run and fail
deep inside (or be accepted silently) is now one InputError naming the file and the key,
the option, or the line, before any work is done."""

from __future__ import annotations

import dataclasses
import math
import time
import typing

import numpy as np
import pytest

from isjc_cosim import cli
from isjc_cosim.errors import InputError
from isjc_cosim.flight.mission import MAX_ROWS, load_mission
from isjc_cosim.scenario import (MAX_FLIGHT_S, MAX_SLOT_S, MAX_SLOTS, Scenario, check_key,
                                 load_scenario, scenario_from_dict)
from isjc_cosim.study import MAX_AXIS_VALUES, study_from_dict

GEO = Scenario().geometry
FRAME = GEO.frame()


def _leaf_fields():
    out = {}

    def walk(cls, prefix):
        hints = typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            if dataclasses.is_dataclass(hints[f.name]):
                walk(hints[f.name], f"{prefix}{f.name}.")
            else:
                out[prefix + f.name] = (f, hints[f.name])
    walk(Scenario, "")
    return out


@pytest.mark.parametrize("key", sorted(_leaf_fields()))
def test_every_number_states_its_bounds_and_unit(key):
    """The mechanism: every numeric field (and numeric list) carries lo, hi and a unit
    in its definition, and its default lies inside them; a field added without bounds
    fails here."""
    f, tp = _leaf_fields()[key]
    if tp is str or tp is bool:
        return
    meta = f.metadata
    assert meta.get("lo") is not None and meta.get("hi") is not None, key
    assert meta.get("unit") is not None, key
    default = f.default_factory() if f.default is dataclasses.MISSING else f.default
    assert check_key(key, default) == default
    assert "in " in meta["doc"]          # the bounds are stated in the doc text


def _write(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.mark.parametrize("text, key, words", [
    ("[geometry]\niuav_enu = [nan, 0, 100]\n", "geometry.iuav_enu", "finite"),
    ("[geometry]\nusers_en = [[1, 2], [3, nan], [0, 0], [0, 0], [0, 0], [0, 0], [0, 0], [0, 0],"
     " [0, 0], [0, 0]]\n", "geometry.users_en", "row 1"),
    ("[system]\nsigma_k_dbm = 1e300\n", "system.sigma_k_dbm", "dBm"),
    ("[system]\nsigma_k_dbm = 500\n", "system.sigma_k_dbm", "[-200, 30] dBm"),
    ("[tracker]\naccel_psd = 1e300\n", "tracker.accel_psd", "m^2/s^3"),
    ("[sensing]\npaper_scale = 1e300\n", "sensing.paper_scale", "1000"),
    ("[system]\nrcs_m2 = 1e300\n", "system.rcs_m2", "m^2"),
    ("[tracker]\ngamma = [nan, 0, 0, 0, 0, 0]\n", "tracker.gamma", "finite"),
    ("seed = -1\n", "seed", "9223372036854775807"),
    ("seed = 9223372036854775807\n[system]\nslot_s = 5000.0\n", "system.slot_s", "10] s"),
    ("[system]\nslot_s = 10.0\nn_slots = 400\n", "system.n_slots", "longest flight"),
    ("[system]\nn_slots = 20000\n", "system.n_slots", "10000"),
    ("[system]\nslot_s = 0.1\n", "allocation.deadline_margin_s", "leaves the allocation no time"),
    ("[allocation]\ndeadline_margin_s = 1.0\n", "allocation.deadline_margin_s", "no time"),
    ("[eve]\nwind_ned_mps = [0, inf, 0]\n", "eve.wind_ned_mps", "m/s"),
    ("[geometry]\norigin_alt_m = 1e9\n", "geometry.origin_alt_m", "m"),
    ("[geometry]\niuav_enu = [0, 0, 1e6]\n", "geometry.iuav_enu", "10000] m"),
])
def test_scenario_values_are_refused_at_load_naming_file_key_and_unit(tmp_path, text, key, words):
    p = _write(tmp_path, text)
    with pytest.raises(InputError) as ei:
        load_scenario(p)
    e = ei.value
    assert e.source == str(p) and e.key == key, str(e)
    assert words in str(e), str(e)


def test_the_largest_seed_and_the_bound_corners_load(tmp_path):
    sc = load_scenario(_write(tmp_path, "seed = 9223372036854775807\n[system]\n"
                                        f"slot_s = {MAX_SLOT_S}\nn_slots = 360\n"))
    assert sc.seed == 2**63 - 1 and sc.system.n_slots * sc.system.slot_s == MAX_FLIGHT_S


@pytest.mark.parametrize("payload", [
    "x = 1 # caf\u00e9\n".encode("latin-1"), "x = 1\n".encode("utf-16"),
    bytes(range(256)), b"x = " + b"[" * 100_000, b"x = 1\n\x00\n",
], ids=["latin-1", "utf-16", "binary", "deep-array", "nul"])
def test_undecodable_scenario_and_study_files_are_one_line(tmp_path, capsys, payload):
    p = tmp_path / "bad.toml"
    p.write_bytes(payload)
    for argv in (["run", str(p), "--out", str(tmp_path / "o")],
                 ["sweep", str(p), "--out", str(tmp_path / "o")]):
        assert cli.main(argv) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and str(p) in err and "Traceback" not in err, err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("argv, option", [
    (["run", "--mse-max", "nan"], "--mse-max"),
    (["run", "--mse-max", "-1"], "--mse-max"),
    (["run", "--seed", "-1"], "--seed"),
    (["run", "--seed", str(2**63)], "--seed"),
    (["run", "--slots", str(MAX_SLOTS + 1)], "--slots"),
    (["fly", "straight", "--duration", "inf"], "--duration"),
    (["fly", "straight", "--duration", "1e7"], "--duration"),
    (["fly", "straight", "--duration", "nan"], "--duration"),
    (["fly", "straight", "--rate", "500"], "--rate"),
    (["fly", "straight", "--wind", "0", "nan", "0"], "--wind"),
    (["fly", "straight", "--seed", "-5"], "--seed"),
])
def test_cli_options_are_named_never_override(tmp_path, capsys, argv, option):
    t0 = time.perf_counter()
    assert cli.main(argv + ["--out", str(tmp_path / "o.tlog")]) == 2
    err = capsys.readouterr().err
    assert f"'{option}'" in err and "<override>" not in err and err.count("\n") == 1, err
    assert time.perf_counter() - t0 < 60.0          # refused before flying anything
    assert not (tmp_path / "o.tlog").exists()


def test_slot_length_from_the_file_with_slots_option_names_both(tmp_path, capsys):
    p = _write(tmp_path, "[system]\nslot_s = 10.0\n")
    assert cli.main(["run", str(p), "--slots", "361", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "'--slots'" in err and "3610 s" in err and str(p) in err, err


def test_flight_names_from_the_scenario_name_file_and_key(tmp_path, capsys):
    for text, key in (('[eve]\nflightplan = "nope"\n', "eve.flightplan"),
                      ('[eve]\naircraft = "nope"\n', "eve.aircraft")):
        p = _write(tmp_path, text)
        assert cli.main(["run", str(p), "--out", str(tmp_path / "o")]) == 2
        err = capsys.readouterr().err
        assert f"{p}, key '{key}'" in err, err


@pytest.mark.parametrize("key, value, words", [
    ("anchor", "91,0", "latitude"),
    ("anchor", "first-fix:1", "2..3"),
    ("anchor", "first-fix:0,0,-5", "outside the scenario"),
    ("anchor", "somewhere", "none, first-fix or LAT,LON"),
    ("window", "9:3", "before its end"),
    ("window", "nan:5", "numbers of seconds"),
    ("window", "", "auto, all or START:END"),
    ("anchor", " ", "none, first-fix[:X,Y[,Z]] or LAT,LON[,ALT], got a blank"),
    ("alt", "", "anchor, home"),
    ("window", "soon", "START:END"),
    ("window", "a:b", "numbers of seconds"),
    ("alt", "high", "anchor, home"),
    ("alt", "nan", "finite"),
    ("alt", "-50000", "20 km"),
])
def test_placement_keys_are_checked_at_load_without_a_recorded_source(tmp_path, capsys, key,
                                                                        value, words):
    """The placement keys of a recorded source are parsed when the scenario is loaded, by
    the parser the reader uses, whether or not the run reads a recorded log."""
    p = _write(tmp_path, f'[eve]\n{key} = "{value}"\n')
    with pytest.raises(InputError) as ei:
        load_scenario(p)
    assert ei.value.source == str(p) and ei.value.key == f"eve.{key}", str(ei.value)
    assert words in ei.value.message, str(ei.value)
    with pytest.raises(InputError) as ei:
        Scenario().replace(**{f"eve.{key}": value})
    assert ei.value.key == f"eve.{key}"
    with pytest.raises(InputError) as ei:
        default = {"anchor": "none", "window": "auto", "alt": "anchor"}[key]
        study_from_dict({"grid": {f"eve.{key}": [default, value]}}, source="s.toml")
    assert ei.value.key == f"grid.eve.{key}[1]", str(ei.value)
    assert cli.main(["run", str(p), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert f"{p}, key 'eve.{key}'" in err and err.count("\n") == 1, err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("text", ['anchor = "first-fix:10,-20,120"', 'anchor = "49.5,11.0,300"',
                                  'anchor = "none"', 'alt = "home"', 'alt = "-20.5"',
                                  'window = "12.5:"', 'window = "all"'])
def test_good_placement_keys_load_as_written(tmp_path, text):
    key, value = (v.strip().strip('"') for v in text.split("="))
    sc = load_scenario(_write(tmp_path, f"[eve]\n{text}\n"))
    assert getattr(sc.eve, key) == value     # kept as written: run seeds are unchanged


def test_study_grid_values_use_the_field_bounds():
    with pytest.raises(InputError) as ei:
        study_from_dict({"grid": {"system.sigma_k_dbm": [-99, 500]}}, source="s.toml")
    assert ei.value.key == "grid.system.sigma_k_dbm[1]" and "dBm" in str(ei.value)
    with pytest.raises(InputError) as ei:
        study_from_dict({"grid": {"allocation.mse_max": {"start": 1, "stop": 1e300, "step": 1e-300}}},
                        source="s.toml")
    assert str(MAX_AXIS_VALUES) in str(ei.value)
    with pytest.raises(InputError) as ei:
        study_from_dict({"study": {"slots": 10**9}}, source="s.toml")
    assert ei.value.key == "study.slots"


# --------------------------------------------------------------------------- flight plans

def _row(seq, cmd, frame=3, p=(0, 0, 0, 0), xyz=(0, 0, 0), current=0):
    return "\t".join([str(seq), str(current), str(frame), str(cmd)] + [f"{v:.6f}" for v in p]
                     + [f"{xyz[0]:.8f}", f"{xyz[1]:.8f}", f"{xyz[2]:.6f}", "1"])


def _plan(tmp_path, rows, name="p.waypoints"):
    home = _row(0, 16, 0, xyz=(GEO.origin_lat_deg, GEO.origin_lon_deg, GEO.origin_alt_m), current=1)
    p = tmp_path / name
    p.write_text("\n".join(["QGC WPL 110", home] + rows) + "\n")
    return p


def _ll(x, y):
    lat, lon, _ = FRAME.enu_to_geodetic([x, y, 0.0])
    return float(lat), float(lon)


WP = _row(1, 16, 3, xyz=(*_ll(300, 0), 100))


@pytest.mark.parametrize("rows, line, words", [
    ([_row(1, 16, 3, xyz=(*_ll(300, 0), 30e3))], 3, "ceiling"),
    ([_row(1, 16, 3, xyz=(*_ll(300, 0), 100e3))], 3, "ceiling"),
    ([_row(1, 16, 3, xyz=(*_ll(300, 0), 12e3))], 3, "ceiling"),
    ([_row(1, 17, 3, (0, 0, 1e308, 0), (*_ll(300, 0), 100))], 3, "radius"),
    ([WP, _row(2, 178, 2, (0, 1e308, -1, 0))], 4, "envelope"),
    ([WP, _row(2, 178, 2, (0, 0.001, -1, 0))], 4, "envelope"),
    ([WP, _row(2, 178, 2, (0, 40.0, -1, 0))], 4, "aerosonde"),
    ([_row(1, 19, 3, (1e9, 0, 80, 0), (*_ll(300, 0), 100))], 3, "longest flight"),
    ([_row(1, 16, 1, xyz=(1e308, 0, -100))], 3, "km"),
    ([WP, _row(2, 177, 2, (1, 1e9, 0, 0))], 4, "repeat"),
])
def test_plan_values_refused_with_the_line(tmp_path, rows, line, words):
    p = _plan(tmp_path, rows)
    with pytest.raises(InputError) as ei:
        load_mission(p, FRAME, airspeed_range_mps=(17.0, 32.0), aircraft="aerosonde")
    assert ei.value.source == str(p) and ei.value.line == line, str(ei.value)
    assert words in str(ei.value), str(ei.value)


@pytest.mark.parametrize("col", range(4, 11))
def test_nan_in_a_used_parameter_is_refused(tmp_path, col):
    """NaN is accepted only where the command ignores the value (QGroundControl writes
    NaN for an unset yaw, param4); in any parameter a command uses it is an error."""
    used = {16: (4, 5, 8, 9, 10), 19: (4, 6, 8, 9, 10), 178: (4, 5)}
    for cmd, frame, p in ((16, 3, (0, 0, 0, 0)), (19, 3, (10, 0, 80, 0)), (178, 2, (0, 20, -1, 0))):
        cells = _row(1, cmd, frame, p, (*_ll(300, 0), 100)).split("\t")
        cells[col] = "nan"
        rows = ["\t".join(cells)] + ([] if cmd != 178 else [_row(2, 16, 3, xyz=(*_ll(300, 0), 100))])
        path = _plan(tmp_path, rows, f"n{cmd}_{col}.waypoints")
        if col in used[cmd]:
            with pytest.raises(InputError, match="finite"):
                load_mission(path, FRAME)
        else:
            load_mission(path, FRAME)


@pytest.mark.parametrize("bearing_deg", [0.0, 77.0, 200.0, 310.0])
@pytest.mark.parametrize("dist_km", [40.0, 65.0, 90.0])
def test_a_far_plan_at_120_m_above_ground_is_accepted(tmp_path, dist_km, bearing_deg):
    """Ground is the ellipsoid at the origin's altitude: 90 km away the tangent plane is
    636 m above it, and a row 120 m above ground has ENU z < 0 yet is valid."""
    b = math.radians(bearing_deg)
    x, y = dist_km * 1e3 * math.sin(b), dist_km * 1e3 * math.cos(b)
    lat, lon, _ = FRAME.enu_to_geodetic([x, y, 0.0])
    lat2, lon2, _ = FRAME.enu_to_geodetic([x + 300 * math.cos(b), y - 300 * math.sin(b), 0.0])
    p = _plan(tmp_path, [_row(1, 16, 3, xyz=(float(lat), float(lon), 120.0)),
                         _row(2, 16, 3, xyz=(float(lat2), float(lon2), 120.0))])
    m = load_mission(p, FRAME)
    enu = m.items[1].enu
    drop = (dist_km * 1e3) ** 2 / (2 * 6371e3)
    assert enu[2] == pytest.approx(120.0 - drop, abs=0.02 * drop + 1.0)
    assert float(FRAME.enu_to_geodetic(enu)[2]) - GEO.origin_alt_m == pytest.approx(120.0, abs=0.01)


def test_plan_row_cap_and_linear_loading(tmp_path):
    """MAX_ROWS rows load (a chain of DO rows, the worst case of the loop check) well
    within the case bound; one row more is refused with its line."""
    rows = [WP] + [_row(i, 178, 2, (0, 20.0, -1, 0)) for i in range(2, MAX_ROWS - 1)]
    rows.append(_row(MAX_ROWS - 1, 16, 3, xyz=(*_ll(600, 0), 100)))
    m = load_mission(_plan(tmp_path, rows), FRAME)
    assert len(m.items) == MAX_ROWS
    rows.append(_row(MAX_ROWS, 16, 3, xyz=(*_ll(900, 0), 100)))
    with pytest.raises(InputError, match="row limit") as ei:
        load_mission(_plan(tmp_path, rows, "big.waypoints"), FRAME)
    assert ei.value.line == MAX_ROWS + 2


def test_a_do_loop_that_only_ends_when_a_finite_jump_runs_out_still_loops_for_ever(tmp_path):
    """Row 2 jumps once to 4; 4 jumps for ever to 3, 3 for ever to 2; after row 2's one
    jump is used, 2 -> 3 -> 2 loops without a navigation row: refused at load."""
    p = _plan(tmp_path, [WP, _row(2, 177, 2, (4, 1, 0, 0)), _row(3, 177, 2, (2, -1, 0, 0)),
                         _row(4, 177, 2, (3, -1, 0, 0)), _row(5, 16, 3, xyz=(*_ll(600, 0), 100))])
    with pytest.raises(InputError, match="for ever"):
        load_mission(p, FRAME)


def test_a_scenario_bound_corner_runs(recorded_track):
    """Bounds are sane, not merely finite: the paper's run at several corners completes
    (3 slots on a recorded track) with finite outputs."""
    from isjc_cosim.cosim import simulate
    track = recorded_track("straight")
    for over in ({"system.sigma_k_dbm": 30.0, "system.sigma_e_dbm": -200.0},
                 {"system.rcs_m2": 1e4, "sensing.paper_scale": 1e3, "tracker.accel_psd": 1e4},
                 {"system.g_mf": 1e9, "system.beta0_sq_db": -200.0}):
        sc = Scenario().replace(**over)
        slots, summary = simulate(sc, track, n_slots=3)
        assert len(slots) == 3 and np.isfinite(slots["post_mse"]).all(), over


def test_a_long_run_of_do_commands_is_refused_at_load_not_during_the_flight(tmp_path):
    """A DO-only loop repeated 32767 times would run 65,536 DO commands in one step of
    the sequencer: refused at load with its line (it used to fail mid-flight).  The
    same repeat count around a navigation row is a legal, bounded pattern."""
    from isjc_cosim.flight.mission import MAX_DO_STEPS, MissionExecutor
    p = _plan(tmp_path, [WP, _row(2, 178, 2, (0, 20.0, -1, 0)), _row(3, 177, 2, (2, 32767, 0, 0)),
                         _row(4, 16, 3, xyz=(*_ll(600, 0), 100))])
    with pytest.raises(InputError, match=str(MAX_DO_STEPS)) as ei:
        load_mission(p, FRAME)
    assert ei.value.line == 5
    ok = _plan(tmp_path, [WP, _row(2, 178, 2, (0, 20.0, -1, 0)), _row(3, 177, 2, (1, 32767, 0, 0)),
                          _row(4, 16, 3, xyz=(*_ll(600, 0), 100))], "ok.waypoints")
    m = load_mission(ok, FRAME)
    ex = MissionExecutor(m, cruise_speed_mps=23.0, duration_s=60.0)
    for k in range(100):              # flying back and forth over row 1 never trips the guard
        ex.update(k * 0.5, [300.0 * (k % 2), 0.0, 100.0])


def test_names_the_os_cannot_look_up_and_non_regular_files(tmp_path, capsys):
    """A 10,000-character plan or aircraft name, a directory or /dev/zero as a scenario:
    one line each (no OSError), and /dev/zero is not read for ever."""
    long = "a" * 10_000
    p = _write(tmp_path, f'[eve]\nflightplan = "{long}"\n')
    for argv, needle in ((["run", str(p)], "eve.flightplan"),
                         (["run", "--flightplan", long], "no such flight plan"),
                         (["fly", long], "no such flight plan"),
                         (["fly", "straight", "--aircraft", long], "unknown aircraft"),
                         (["run", "/dev/zero"], "not a regular file"),
                         (["run", str(tmp_path)], "not a regular file")):
        assert cli.main(argv + ["--out", str(tmp_path / "o.tlog")]) == 2, argv
        err = capsys.readouterr().err
        assert needle in err and err.count("\n") == 1 and "Traceback" not in err, err[:300]
