"""Fuzz: flight plans (QGC WPL 110), mutated from the shipped library.

Every mutant either loads into a mission whose every row is physically sound (finite,
within 100 km, above the ellipsoid ground and below the ceiling, radii, times and speeds
within their limits) and which the mission sequencer then executes without error, or
is refused with one InputError naming the file.  A few accepted mutants are flown
through ``isjc-cosim fly`` for 1 s.  Classes: 3 (decoding), 5 (work), 6 (plan values).
"""

from __future__ import annotations

import math
import random

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tests.fuzz.fuzz_harness import expect_clean, run_cli, time_bound, undecodable_variants
from isjc_cosim.errors import InputError
from isjc_cosim.flight.mission import (CMD_DO_CHANGE_SPEED, CMD_DO_JUMP, MAX_RADIUS_M, MAX_ROWS,
                                       MissionExecutor, load_mission)
from isjc_cosim.resources import FLIGHTPLAN_DIR
from isjc_cosim.scenario import MAX_ALT_M, MAX_RANGE_M, Scenario

FRAME = Scenario().geometry.frame()
LIBRARY = {p.stem: p.read_text() for p in sorted(FLIGHTPLAN_DIR.glob("*.waypoints"))}
ENVELOPE = (17.0, 32.0)           # the Aerosonde's, as resolve_aircraft states it
TOKENS = ["nan", "NaN", "inf", "-inf", "1e308", "-1e308", "0.001", "30000", "100000", "-5", "0",
          "1e9", "2147483648", "-1", "-2", "abc", "", "1.5", "1e-300", "0x10", "1_000", "16",
          "177", "178", "3", "1"]
FUZZ = settings(max_examples=120, derandomize=True, database=None, deadline=None,
                suppress_health_check=list(HealthCheck))


@st.composite
def mutant_plan(draw) -> bytes:
    text = LIBRARY[draw(st.sampled_from(sorted(LIBRARY)))]
    lines = text.splitlines()
    for _ in range(draw(st.integers(1, 3))):
        op = draw(st.sampled_from(["cell", "cell", "cell", "delete", "duplicate", "jump",
                                   "speed", "header", "number"]))
        body = list(range(1, len(lines)))
        if op == "header":
            lines[0] = draw(st.sampled_from(["QGC WPL 100", "", "qgc wpl 110", "QGC WPL 110 x"]))
        elif not body:
            continue
        elif op in ("cell", "number"):
            i = draw(st.sampled_from(body))
            cells = lines[i].split("\t")
            c = draw(st.integers(0, len(cells) - 1))
            cells[c] = (draw(st.sampled_from(TOKENS)) if op == "cell" else
                        repr(draw(st.floats(allow_nan=True, allow_infinity=True))))
            lines[i] = "\t".join(cells)
        elif op == "delete":
            del lines[draw(st.sampled_from(body))]
        elif op == "duplicate":
            i = draw(st.sampled_from(body))
            lines.insert(i, lines[i])
        else:
            seq = len(lines) - 1
            if op == "jump":
                p = (draw(st.integers(-1, seq + 2)), draw(st.sampled_from([-1, 0, 1, 3, 40000])))
                lines.append(f"{seq}\t0\t2\t{CMD_DO_JUMP}\t{p[0]}\t{p[1]}\t0\t0\t0\t0\t0\t1")
            else:
                v = draw(st.sampled_from([1e308, 0.001, 20.0, 40.0, -2, 5.0, 100.0, math.nan]))
                lines.append(f"{seq}\t0\t2\t{CMD_DO_CHANGE_SPEED}\t0\t{v}\t-1\t0\t0\t0\t0\t1")
    return ("\n".join(lines) + "\n").encode()


def _fly_sequencer(mission) -> None:
    """Drive the sequencer along its own targets (a point mass at 25 m/s) for 300 s."""
    ex = MissionExecutor(mission, cruise_speed_mps=23.0, duration_s=300.0)
    a, _ = mission.first_leg()
    pos = np.array(a, dtype=float)
    for k in range(600):
        nav = ex.update(k * 0.5, pos)
        d = nav.target_enu - pos
        n = float(np.linalg.norm(d))
        pos = pos + (d / n * min(n, 12.5) if n > 0 else 0.0)


def check_plan(path, klass: str = "6 plans") -> object:
    out = expect_clean(lambda: load_mission(path, FRAME, airspeed_range_mps=ENVELOPE,
                                            aircraft="aerosonde"), klass, str(path))
    if isinstance(out, InputError):
        assert out.source == str(path), str(out)
        return out
    for it in out.items[1:]:
        if it.is_nav:
            assert np.isfinite(it.enu).all() and math.hypot(*it.enu[:2]) <= MAX_RANGE_M
            agl = float(FRAME.enu_to_geodetic(it.enu)[2]) - FRAME.alt0_m
            assert 0.0 < agl <= MAX_ALT_M, agl
            assert it.loiter_radius_m <= MAX_RADIUS_M and math.isfinite(it.params[0])
        if it.command == CMD_DO_CHANGE_SPEED:
            v = it.params[1]
            assert v in (-1, -2) or ENVELOPE[0] <= v <= ENVELOPE[1], v
    with time_bound():
        _fly_sequencer(out)              # no InputError or crash while it is executed
    return out


@FUZZ
@given(data=mutant_plan())
def test_fuzz_plans(tmp_path_factory, data):
    p = tmp_path_factory.mktemp("plan") / "m.waypoints"
    p.write_bytes(data)
    check_plan(p)


@pytest.mark.slow
@settings(FUZZ, max_examples=3000)
@given(data=mutant_plan())
def test_fuzz_plans_long(tmp_path_factory, data):
    p = tmp_path_factory.mktemp("plan") / "m.waypoints"
    p.write_bytes(data)
    check_plan(p)


def test_undecodable_and_huge_plans(tmp_path):
    """Class 3 and 5: encodings, binary, and plans beyond the row cap or full of DO rows."""
    for name, payload in undecodable_variants(LIBRARY["straight"]).items():
        p = tmp_path / f"{name}.waypoints"
        p.write_bytes(payload)
        out = check_plan(p, "3 decoding")
        assert isinstance(out, InputError), name
    home, wp = LIBRARY["straight"].splitlines()[1:3]
    for n, ok in ((MAX_ROWS, True), (MAX_ROWS + 1, False), (200_000, False)):
        rows = [home, wp] + [f"{i}\t0\t2\t178\t0\t20\t-1\t0\t0\t0\t0\t1" for i in range(2, n - 1)]
        rows.append(wp.replace("1\t0\t3", f"{n - 1}\t0\t3", 1))
        p = tmp_path / f"rows{n}.waypoints"
        p.write_text("QGC WPL 110\n" + "\n".join(rows) + "\n")
        out = expect_clean(lambda: load_mission(p, FRAME), "5 work", str(p))
        assert isinstance(out, InputError) != ok, (n, out)


def test_accepted_mutants_fly(tmp_path, capsys):
    """A few mutants that load are flown through the CLI for 1 s: exit 0, or exit 2 with
    one line naming the plan (e.g. the aircraft would touch the ground)."""
    rng = random.Random(5)
    flown = 0
    for k in range(200):
        if flown == 3:
            break
        lines = LIBRARY[rng.choice(sorted(LIBRARY))].splitlines()
        i = rng.randrange(2, len(lines))
        cells = lines[i].split("\t")
        c = rng.choice([4, 5, 6, 10])
        cells[c] = rng.choice(["0", "5", "40", "-70", "300", "2500"])
        lines[i] = "\t".join(cells)
        p = tmp_path / f"f{k}.waypoints"
        p.write_text("\n".join(lines) + "\n")
        try:
            load_mission(p, FRAME, airspeed_range_mps=ENVELOPE)
        except InputError:
            continue
        rc, err = run_cli(["fly", str(p), "--duration", "1", "--out", str(tmp_path / f"{k}.tlog")],
                          capsys, "6 plans", str(p))
        flown += 1
    assert flown == 3
