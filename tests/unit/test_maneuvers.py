"""Generated maneuver plans: fixed geometry, the intensity they ask for, the envelope."""

from __future__ import annotations

import hashlib
import json
import math

import numpy as np
import pytest

from tests.cli_helpers import cli, one_line_error
from isjc_cosim.errors import InputError
from isjc_cosim.flight import maneuvers as m
from isjc_cosim.flight.mission import load_mission, plan_text
from isjc_cosim.resources import resolve_flightplan
from isjc_cosim.scenario import Scenario

G0 = 9.80665
#: a shorter run keeps the guided sizing quick; every property holds for any slot count
SHORT = Scenario().replace(**{"system.n_slots": 40})


def test_envelope_from_the_aircraft_and_guidance():
    env = m.envelope(Scenario())
    # at 23 m/s the guidance's 50 deg binds before the load factor (23/16)^2 = 2.07 does
    assert env.bank_deg == pytest.approx(50.0)
    assert env.lateral_g == pytest.approx(math.tan(math.radians(50.0)))
    assert env.load_factor == pytest.approx(1.0 / math.cos(math.radians(50.0)))
    assert env.stall_margin == pytest.approx(23.0 / (16.0 * math.sqrt(env.load_factor)))
    assert env.stall_margin > 1.0
    # at 17 m/s the load factor the elevator can hold, (17/16)^2, binds instead
    slow = m.envelope(Scenario().replace(**{"eve.cruise_speed_mps": 17.0}))
    assert slow.bank_deg == pytest.approx(math.degrees(math.acos((16.0 / 17.0) ** 2)))
    assert slow.stall_margin == pytest.approx(1.0)


@pytest.mark.parametrize("family,g,needle", [("weave", 1.3, "bank 50.0 deg"),
                                             ("jink", 2.0, "load factor"),
                                             ("speed", 0.2, "slew")])
def test_beyond_the_envelope_is_refused_naming_the_limit(family, g, needle):
    with pytest.raises(InputError, match=needle) as exc:
        m.check_intensity(Scenario().replace(**{"eve.family": family, "eve.intensity_g": g}))
    assert exc.value.key == "eve.intensity_g"
    with pytest.raises(InputError, match=needle) as exc:
        m.design(Scenario(), family, g)
    assert exc.value.key == "eve.intensity_g"


def test_intensity_without_a_family_is_refused():
    with pytest.raises(InputError, match="needs eve.family"):
        Scenario().replace(**{"eve.intensity_g": 0.5})


def test_zero_intensity_is_one_straight_pass_for_every_family():
    texts = {f: plan_text(m.design(SHORT, f, 0.0).rows, SHORT.geometry.frame())
             for f in m.FAMILIES}
    assert len(set(texts.values())) == 1
    d = m.design(SHORT, "weave", 0.0)
    assert len(d.rows) == 2 and d.rows[0][7] == d.rows[1][7] == pytest.approx(m.OFFSET_M)


@pytest.mark.parametrize("family,g", [("weave", 0.6), ("jink", 0.6), ("turn", 0.6),
                                      ("speed", 0.08)])
def test_fixed_geometry(family, g):
    """Same centreline, altitude and pattern centre at every intensity; the pattern is
    centred on the point OFFSET_M north of the I-UAV at mid-run."""
    d = m.design(SHORT, family, g)
    nav = [r for r in d.rows if r[6] is not None]
    assert {r[8] for r in nav} == {m.ALT_M}
    assert d.offset_m == m.OFFSET_M
    mid = d.xy[np.argmin(np.abs(d.t_s - 0.5 * d.t_s[-1]))]
    assert mid[0] == pytest.approx(0.0, abs=1.5)      # 0.1 s of design time at 23 m/s
    if family != "turn":                               # the orbit lies north of the line
        assert abs(d.xy[:, 1] - m.OFFSET_M).max() < 100.0


def test_range_hold_keeps_the_mean_range():
    sc = SHORT.replace(**{"eve.maneuver_hold": "range"})
    ref = m.design(sc, "weave", 0.0).mean_range_m
    for f, g in (("weave", 0.8), ("turn", 0.5)):
        d = m.design(sc, f, g)
        assert d.mean_range_m == pytest.approx(ref, abs=0.5)
        assert d.offset_m != m.OFFSET_M


def test_turn_orbit_radius_and_the_guidance_on_it():
    """R = V^2 / (G g); the L1 law commands V^2 / R on the orbit (Park: exact on a circle),
    so the guided peak equals G g without any sizing."""
    g = 0.5
    d = m.design(SHORT, "turn", g)
    assert d.parameters["radius_m"] == pytest.approx(23.0 ** 2 / (g * G0))
    orbit = [r for r in d.rows if r[0] == 18]
    assert len(orbit) == 1 and orbit[0][4] == pytest.approx(-d.parameters["radius_m"])
    track = [("wp", r[6], r[7] - m.OFFSET_M, None) if r[0] == 16 else
             ("orbit", r[6], r[7] - m.OFFSET_M, r[4]) for r in d.rows]
    peak = m.guided_peak_mps2(track, SHORT, 23.0, 40.0)
    assert peak / G0 == pytest.approx(g, rel=0.05)


def test_generated_plan_loads_and_outlasts_the_run(tmp_path):
    sc = SHORT.replace(**{"eve.family": "jink", "eve.intensity_g": 0.5})
    path = m.scenario_plan(sc)
    mission = load_mission(path, sc.geometry.frame())
    first, last = mission.nav_items[0].enu, mission.nav_items[-1].enu
    # the plan spans at least the run plus MARGIN_S at cruise
    assert last[0] - first[0] > 23.0 * 40.0 * 0.9


def test_flight_key_of_a_library_plan_is_unchanged():
    """A key without a family is the one flights were cached under before families existed."""
    from isjc_cosim.engine.flights import flight_key
    sc = Scenario()
    plan = resolve_flightplan(sc.eve.flightplan)
    d = {"plan": hashlib.sha256(plan.read_bytes()).hexdigest(), "aircraft": sc.eve.aircraft,
         "wind": sc.eve.wind_ned_mps, "turbulence": sc.eve.turbulence, "seed": sc.seed,
         "duration": 92.0, "rate": sc.eve.telemetry_hz,
         "origin": [sc.geometry.origin_lat_deg, sc.geometry.origin_lon_deg,
                    sc.geometry.origin_alt_m]}
    h = hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]
    assert flight_key(sc, 92.0) == f"{plan.stem}-{h}"
    a = flight_key(Scenario().replace(**{"eve.family": "speed", "eve.intensity_g": 0.0}), 92.0)
    b = flight_key(Scenario().replace(**{"eve.family": "weave", "eve.intensity_g": 0.0}), 92.0)
    assert a != b and a.startswith("speed_0g-")


def _plan(capsys, *args):
    from isjc_cosim.cli import main
    rc = main(["plan", *args])
    out, err = capsys.readouterr()
    return rc, out, err


def test_plan_command_writes_and_refuses(tmp_path, capsys):
    out = tmp_path / "t.waypoints"
    rc, text_out, err = _plan(capsys, "turn", "--intensity", "0.75", "--out", str(out))
    assert rc == 0, err
    assert "radius_m 71.92" in text_out and "bank 50.0 deg" in text_out
    text = out.read_text()
    assert text == plan_text(m.design(Scenario(), "turn", 0.75).rows, Scenario().geometry.frame())
    rc, _, err = _plan(capsys, "turn", "--intensity", "0.75", "--out", str(out))   # same plan
    assert rc == 0, err
    rc, _, err = _plan(capsys, "turn", "--intensity", "0.5", "--out", str(out))    # another
    assert rc == 2 and "never replaced" in err and len(err.strip().splitlines()) == 1
    assert out.read_text() == text
    bad = tmp_path / "b.waypoints"
    # the installed command: one line, exit 2, nothing written
    one_line_error(cli("plan", "weave", "--intensity", "1.5", "--out", str(bad)),
                   "--intensity", "beyond the envelope", "bank")
    assert not bad.exists()


def test_a_generated_plan_flies_to_its_waypoints_at_its_intensity():
    """JSBSim flies the 0.5 g orbit: every row passed close, peak lateral acceleration G."""
    from isjc_cosim.flight.fly import Flight
    sc = SHORT.replace(**{"eve.family": "turn", "eve.intensity_g": 0.5})
    fl = Flight(m.scenario_plan(sc), scenario=sc)          # to the plan's end
    st = list(fl.states())
    assert fl.end_s is not None and not fl.not_reached
    for i, wp in fl.executor.waypoint_passes().items():   # each within the mission's radius
        assert wp.miss_m <= fl.mission.items[i].acceptance_m
    t = np.array([s.t_s for s in st])
    v = np.array([s.vel_enu for s in st])[:, :2]
    a = np.gradient(v, t, axis=0)
    u = v / np.linalg.norm(v, axis=1, keepdims=True)
    lat = np.abs(u[:, 0] * a[:, 1] - u[:, 1] * a[:, 0]) / G0
    assert lat.max() == pytest.approx(0.5, rel=0.06)
    assert max(abs(s.roll_rad) for s in st) < math.radians(50.0)


def test_the_dose_study_crosses_families_levels_and_trackers():
    from isjc_cosim.study import load_study
    st = load_study("maneuver_dose")
    runs = st.runs()
    levels: dict = {}
    for r in runs:
        levels.setdefault(r.params["eve.family"], set()).add(r.params["eve.intensity_g"])
    assert set(levels) == set(m.FAMILIES)
    assert all(len(v) >= 5 and 0.0 in v for v in levels.values())
    assert {r.params["tracker.model"] for r in runs} == {"cv", "imm", "matched", "genie"}
    assert len(st.replicates) >= 3 and len(runs) <= 240 and st.figures == ["dose"]
    sc = runs[0].build_scenario()
    assert sc.allocation.mse_max == 14 and sc.allocation.scheme == "isjc"
    # every level lies inside its family's envelope (the study loads: each was checked)
    env = m.envelope(sc)
    assert all(max(v) <= env.limit_g(f) for f, v in levels.items())


def test_a_joint_axis_refuses_repeats_and_mixed_keys():
    from isjc_cosim.study import study_from_dict
    a = {"eve.family": "weave", "eve.intensity_g": 0.5}
    with pytest.raises(InputError, match="the same"):
        study_from_dict({"grid": {"maneuver": [a, dict(a)]}})
    with pytest.raises(InputError, match="same keys"):
        study_from_dict({"grid": {"maneuver": [a, {"eve.family": "turn"}]}})
    with pytest.raises(InputError, match="beyond the envelope"):
        study_from_dict({"grid": {"maneuver": [a, {"eve.family": "speed", "eve.intensity_g": 0.5}]}})
    st = study_from_dict({"grid": {"maneuver": [a, {"eve.family": "speed", "eve.intensity_g": 0.05}],
                                   "tracker.model": ["cv", "imm"]}})
    assert [r.params for r in st.runs()][:2] == [{**a, "tracker.model": "cv"},
                                                 {**a, "tracker.model": "imm"}]
    from isjc_cosim.study import axis_keys   # what the pages and figures read as the grid
    assert axis_keys(st.axes) == ["eve.family", "eve.intensity_g", "tracker.model"]


def test_a_sweep_names_generated_plans_in_its_tables(tmp_path):
    """The joint axis's keys are columns, and the runs' flightplan is the plan's name."""
    from isjc_cosim.engine.sweep import run_sweep
    from isjc_cosim.study import study_from_dict
    from tests.integration.sweep_helpers import fake_run
    st = study_from_dict({"study": {"slots": 3}, "grid": {"maneuver": [
        {"eve.family": "turn", "eve.intensity_g": 0.5},
        {"eve.family": "speed", "eve.intensity_g": 0.05}]}})
    runs, _ = run_sweep(st, tmp_path / "s", fake_run, workers=1)
    assert list(runs["flightplan"]) == ["turn_0.5g", "speed_0.05g"]
    assert list(runs["family"]) == ["turn", "speed"]
    assert list(runs["intensity_g"]) == [0.5, 0.05]
