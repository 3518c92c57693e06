"""``fly`` flies the whole plan: to its last item by default (and says when), refuses
plans that never end, warns about what a short ``--duration`` leaves out, loiters after
the end; ``run`` keeps its slot count and says when the plan ends first."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from isjc_cosim.flight.fly import Flight, plan_sequence
from isjc_cosim.flight.mission import load_mission
from isjc_cosim.scenario import Scenario
from tests.cli_helpers import cli

DATA = Path(__file__).resolve().parents[1] / "data"
HEX = DATA / "hexagon_loiter.waypoints"


def _plan(tmp_path, extra_rows, name="p.waypoints", base=HEX):
    lines = base.read_text().rstrip("\n").split("\n")
    n = len(lines) - 1
    for k, row in enumerate(extra_rows):
        lines.append(f"{n + k}\t0\t" + row)
    path = tmp_path / name
    path.write_text("\n".join(lines) + "\n")
    return path


def _messages(path, kind):
    from isjc_cosim.mavlink.tlog import iter_tlog
    return [m for _, m in iter_tlog(path) if m.get_type() == kind]


def test_hexagon_plan_is_flown_to_its_end_by_default(tmp_path):
    out = tmp_path / "hex.tlog"
    p = cli("fly", str(HEX), "--out", str(out))
    assert p.returncode == 0, p.stderr
    assert "warning" not in p.stderr.lower(), p.stderr
    line = next(x for x in p.stdout.splitlines() if x.startswith("mission complete at t = "))
    end = float(line.split("t = ")[1].split(" s")[0])
    assert 200.0 < end < 260.0                     # a ~230 s plan, not the 92 s of N slots
    assert "8 waypoints reached" in p.stdout       # six hexagon corners, the turn, the last
    gpi = _messages(out, "GLOBAL_POSITION_INT")
    t_last = gpi[-1].time_boot_ms * 1e-3
    assert end <= t_last < end + 0.1 + 1e-6          # the first sample at or after the end
    # relative_alt is above the plan's home (20 m above the scenario origin)
    home_alt_mm = 300_000
    assert all(abs(m.relative_alt - (m.alt - home_alt_mm)) <= 1 for m in gpi)
    homes = _messages(out, "HOME_POSITION")
    assert len(homes) == int(t_last) + 1 and {m.altitude for m in homes} == {home_alt_mm}


def test_plans_that_never_end_are_refused_before_flying(tmp_path):
    jump = _plan(tmp_path, ["2\t177\t2.000000\t-1.000000\t0\t0\t0\t0\t0\t1"], "jump.waypoints")
    out = tmp_path / "j.tlog"
    p = cli("fly", str(jump), "--out", str(out))
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1, p.stderr
    assert "jump.waypoints:12" in p.stderr and "never ends" in p.stderr and "DO_JUMP" in p.stderr
    assert "--duration" in p.stderr and not out.exists()
    unlim = _plan(tmp_path, ["3\t17\t0\t0\t80\t0\t49.575\t11.027\t110\t1"], "unlim.waypoints")
    p = cli("fly", str(unlim), "--out", str(out))
    assert p.returncode == 2 and "NAV_LOITER_UNLIM never completes" in p.stderr, p.stderr
    # with a stated duration both fly
    p = cli("fly", str(jump), "--out", str(out), "--duration", "3")
    assert p.returncode == 0 and out.exists(), p.stderr


def test_plan_sequence_follows_jumps_and_counts():
    mission = load_mission(HEX, Scenario().geometry.frame())
    seq, endless = plan_sequence(mission)
    assert endless is None and [it.index for it in seq] == list(range(2, 10))


def test_repeated_jump_is_flown_repeat_plus_one_times(tmp_path):
    plan = _plan(tmp_path, ["2\t177\t8.000000\t2.000000\t0\t0\t0\t0\t0\t1"])
    seq, endless = plan_sequence(load_mission(plan, Scenario().geometry.frame()))
    assert endless is None and [it.index for it in seq] == list(range(2, 10)) + [8, 9] * 2


def test_short_duration_warns_with_the_items_not_reached(tmp_path):
    p = cli("fly", str(HEX), "--out", str(tmp_path / "s.tlog"), "--duration", "30")
    assert p.returncode == 0, p.stderr
    err = p.stderr.strip()
    assert len(err.splitlines()) == 1 and "--duration 30 s ends before the plan" in err, err
    f = Flight(HEX, duration_s=30.0)
    list(f.states())
    left = [it.index for it in f.not_reached]
    assert left and left[-1] == 9 and all(f"row {i} " in err for i in left)
    assert f.end_s is None


def test_after_the_last_item_it_loiters_about_it(tmp_path):
    short = tmp_path / "short.waypoints"
    short.write_text("QGC WPL 110\n"
                     "0\t1\t0\t16\t0\t0\t0\t0\t49.57300000\t11.02700000\t280.0\t1\n"
                     "1\t0\t3\t16\t0\t0\t0\t0\t49.57300000\t11.02700000\t110.0\t1\n"
                     "2\t0\t3\t16\t0\t0\t0\t0\t49.57570000\t11.02700000\t110.0\t1\n")
    f = Flight(short, duration_s=60.0)
    states = list(f.states())
    assert f.end_s is not None and f.end_s < 20.0
    last = load_mission(short, f.frame).items[2].enu
    after = np.array([s.pos_enu for s in states if s.t_s > f.end_s + 25.0])
    r = np.hypot(*(after[:, :2] - last[:2]).T)
    assert np.all(r < 2.5 * 80.0)                   # circling it, not flying away
    # run keeps its slot count and says that the plan ended first
    p = cli("run", "--flightplan", str(short), "--slots", "25", "--out", str(tmp_path / "o"))
    assert p.returncode == 0, p.stderr
    assert "the plan ends at t = " in p.stderr and "loiters about its last item" in p.stderr
    import pandas as pd
    assert len(pd.read_parquet(tmp_path / "o" / "slots.parquet")) == 25


def test_the_default_plan_outlasts_the_default_slots():
    """The default scenario's plan is still being flown at the end of its last slot, so the
    default run never loiters about the plan's end (nor warns that it does)."""
    from isjc_cosim.resources import resolve_flightplan
    sc = Scenario()
    f = Flight(resolve_flightplan(sc.eve.flightplan), duration_s=float(sc.system.n_slots))
    states = list(f.states())
    assert states[-1].t_s >= sc.system.n_slots - 0.5
    assert f.end_s is None, f.end_s
