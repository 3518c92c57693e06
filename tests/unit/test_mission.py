"""Flight plans: QGC WPL 110 parsing, validation and mission sequencing.

The sequencing tests drive :class:`MissionExecutor` with a kinematic unicycle (constant
speed, turn rate limited by a 45 degree bank, vector-field path following) written here,
not the JSBSim aircraft, so each command's semantics is checked on its own.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink import mavutil, mavwp

from isjc_cosim.errors import InputError
from isjc_cosim.flight.mission import (
    CMD_DO_CHANGE_SPEED, CMD_DO_JUMP, CMD_LOITER_TIME, CMD_LOITER_TURNS, CMD_LOITER_UNLIM,
    CMD_WAYPOINT, DEFAULT_ACCEPTANCE_M, DEFAULT_LOITER_RADIUS_M, MissionExecutor, load_mission)
from isjc_cosim.frames import LocalFrame
from isjc_cosim.resources import FLIGHTPLAN_DIR
from isjc_cosim.scenario import Scenario

G = 9.80665
SC = Scenario()
GEO = SC.geometry
FRAME = LocalFrame(GEO.origin_lat_deg, GEO.origin_lon_deg, GEO.origin_alt_m)
LIBRARY = ("straight", "paper_intercept", "racetrack", "s_turns", "figure8", "climbing_spiral",
           "evasive_jinks", "speed_change")
V0 = 22.0


# --------------------------------------------------------------------------- helpers

def _wrap(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


def fly_unicycle(ex, start, heading, *, duration_s, dt=0.05, bank_deg=45.0):
    """Point mass at the commanded airspeed; course from a vector field (Beard & McLain,
    lines and circles), turn rate <= g tan(bank) / V; altitude first order, 3 m/s max."""
    pos = np.array(start, dtype=float)
    psi = float(heading)               # math angle of the velocity, atan2(vy, vx)
    V = ex.cruise_speed_mps
    out = {"t": [], "pos": [], "nav": []}
    for i in range(int(round(duration_s / dt)) + 1):
        t = i * dt
        vel = np.array([V * math.cos(psi), V * math.sin(psi), 0.0])
        nav = ex.update(t, pos, vel)
        V = nav.airspeed_mps
        if nav.mode == "track":
            q = nav.target_enu[:2] - nav.prev_enu[:2]
            if np.hypot(*q) < 1e-6:
                q = nav.target_enu[:2] - pos[:2]
            u = q / np.hypot(*q)
            e = u[0] * (pos[1] - nav.prev_enu[1]) - u[1] * (pos[0] - nav.prev_enu[0])
            chi = math.atan2(u[1], u[0]) - math.radians(70) * (2 / math.pi) * math.atan(e / 40.0)
        else:
            c, R = nav.target_enu[:2], nav.loiter_radius_m
            d = float(np.hypot(*(pos[:2] - c)))
            lam = -1.0 if nav.loiter_cw else 1.0
            chi = math.atan2(pos[1] - c[1], pos[0] - c[0]) + lam * (
                math.pi / 2 + math.atan(3.0 * (d - R) / R))
        wmax = G * math.tan(math.radians(bank_deg)) / V
        w = max(-wmax, min(wmax, 1.5 * _wrap(chi - psi)))
        vz = max(-3.0, min(3.0, (nav.altitude_m - pos[2]) / 2.0))
        out["t"].append(t)
        out["pos"].append(pos.copy())
        out["nav"].append(nav)
        psi = _wrap(psi + w * dt)
        pos = pos + np.array([V * math.cos(psi), V * math.sin(psi), vz]) * dt
    out["t"] = np.array(out["t"])
    out["pos"] = np.array(out["pos"])
    return out


def row(seq, cmd, frame=3, p=(0, 0, 0, 0), xyz=(0, 0, 0), current=0, auto=1):
    return "\t".join([str(seq), str(current), str(frame), str(cmd)]
                     + [f"{v:.6f}" for v in p] + [f"{xyz[0]:.8f}", f"{xyz[1]:.8f}",
                                                  f"{xyz[2]:.6f}", str(auto)])


def home_row(lat=GEO.origin_lat_deg, lon=GEO.origin_lon_deg, alt=GEO.origin_alt_m):
    return row(0, CMD_WAYPOINT, 0, xyz=(lat, lon, alt), current=1)


def ll(x, y):
    lat, lon, _ = FRAME.enu_to_geodetic([x, y, 0.0])
    return float(lat), float(lon)


def write_plan(path, items):
    """items: ("wp", x, y, z, acc, hold) | ("turns"|"time"|"unlim", x, y, z, n, radius) |
    ("jump", row, repeat) | ("speed", v) -- ENU metres, relative altitude."""
    lines = ["QGC WPL 110", home_row()]
    for seq, it in enumerate(items, start=1):
        kind = it[0]
        if kind == "wp":
            _, x, y, z, *rest = it
            acc, hold = (list(rest) + [0.0, 0.0])[:2]
            lines.append(row(seq, CMD_WAYPOINT, 3, (hold, acc, 0, 0), (*ll(x, y), z)))
        elif kind in ("turns", "time", "unlim"):
            _, x, y, z, n, r = it
            cmd = {"turns": CMD_LOITER_TURNS, "time": CMD_LOITER_TIME, "unlim": CMD_LOITER_UNLIM}[kind]
            lines.append(row(seq, cmd, 3, (n, 0, r, 0), (*ll(x, y), z)))
        elif kind == "jump":
            lines.append(row(seq, CMD_DO_JUMP, 2, (it[1], it[2], 0, 0)))
        elif kind == "speed":
            lines.append(row(seq, CMD_DO_CHANGE_SPEED, 2, (0, it[1], -1, 0)))
    path.write_text("\n".join(lines) + "\n")
    return path


def run(path, duration_s, *, dt=0.05, cruise=V0):
    m = load_mission(path, FRAME)
    ex = MissionExecutor(m, cruise_speed_mps=cruise, duration_s=duration_s)
    a, b = m.first_leg()
    d = (b - a)[:2]
    heading = math.atan2(d[1], d[0]) if np.hypot(*d) > 0 else 0.0
    tr = fly_unicycle(ex, a, heading, duration_s=duration_s, dt=dt)
    return m, ex, tr


def passes_of(ex, index):
    return [e for e in ex.events if e["kind"] == "pass" and e["index"] == index]


# --------------------------------------------------------------------------- the library

@pytest.mark.parametrize("name", LIBRARY)
def test_library_plan_loads_and_fits_the_scenario(name):
    path = FLIGHTPLAN_DIR / f"{name}.waypoints"
    text = path.read_text()
    lines = text.splitlines()
    assert lines[0] == "QGC WPL 110"
    for ln in lines[1:]:                      # what QGroundControl's reader requires
        assert len(ln.split("\t")) == 12 and not ln.startswith("#")
    m = load_mission(path, FRAME)
    assert np.linalg.norm(m.home_enu) < 0.5   # home is the scenario origin
    assert all(it.frame == 3 for it in m.nav_items)
    users = np.asarray(GEO.users_en, dtype=float)
    for it in m.nav_items:
        assert 55.0 <= it.enu[2] <= 155.0, (it.index, it.enu)
        rng = np.hypot(*(it.enu[:2] - np.asarray(GEO.iuav_enu[:2])))
        assert rng >= 50.0 or it.is_loiter, (it.index, rng)
    if name != "straight":   # the control leg is long by design; all others stay near the GUs
        for it in m.nav_items:
            assert np.hypot(*it.enu[:2]) <= 550.0, (it.index, it.enu)
    near = min(np.min(np.hypot(*(users - it.enu[:2]).T)) for it in m.nav_items)
    assert near <= 150.0 or name == "straight"


def test_library_exercises_every_supported_command():
    cmds = set()
    for name in LIBRARY:
        cmds |= {it.command for it in load_mission(FLIGHTPLAN_DIR / f"{name}.waypoints", FRAME).items}
    assert {CMD_WAYPOINT, CMD_LOITER_UNLIM, CMD_LOITER_TURNS, CMD_LOITER_TIME, CMD_DO_JUMP,
            CMD_DO_CHANGE_SPEED} <= cmds


@pytest.mark.parametrize("name", LIBRARY)
def test_library_plan_is_flyable_by_a_point_mass(name):
    """Every waypoint of a plan is passed within its acceptance radius by the 45-degree
    unicycle within the default run (straight and paper_intercept: their last leg runs on past
    the 92 slots, on purpose, so the slots never see the loiter after the plan's end)."""
    duration = {"straight": 125.0, "paper_intercept": 110.0}.get(name, 92.0)
    m, ex, tr = run(FLIGHTPLAN_DIR / f"{name}.waypoints", duration)
    passes = ex.waypoint_passes()
    for it in m.nav_items:
        assert it.index in passes, (name, it.index)
        assert passes[it.index].miss_m <= passes[it.index].acceptance_m, (name, it.index)
    assert np.all(tr["pos"][:, 2] > 40.0)
    rh = np.hypot(*(tr["pos"][:, :2] - np.asarray(GEO.iuav_enu[:2])).T)
    assert rh.min() >= 40.0                       # never over the I-UAV
    if name != "straight":
        assert np.mean(rh[tr["t"] <= 92.0] <= 400.0) >= 0.85   # sensing SNR falls as 1/d^4


@pytest.mark.parametrize("name", LIBRARY)
def test_mavwp_round_trip(tmp_path, name):
    """pymavlink's own writer and reader keep every row; positions survive its 1e-6 deg."""
    src = FLIGHTPLAN_DIR / f"{name}.waypoints"
    wl = mavwp.MAVWPLoader()
    wl.load(str(src))
    out = tmp_path / f"{name}.waypoints"
    wl.save(str(out))
    a, b = load_mission(src, FRAME), load_mission(out, FRAME)
    assert len(a.items) == len(b.items)
    for x, y in zip(a.items, b.items):
        assert (x.command, x.frame) == (y.command, y.frame)
        np.testing.assert_allclose(x.params, y.params, atol=1e-6)
        if x.enu is not None:
            assert np.linalg.norm(x.enu - y.enu) < 0.15


def test_frames_agree(tmp_path):
    """One point written in the global, relative-altitude, local NED and local ENU frames
    (home 200 m east, 300 m north and 12 m above the origin) lands at one ENU position."""
    hx, hy, hz = 200.0, 300.0, 12.0
    hlat, hlon, halt = FRAME.enu_to_geodetic([hx, hy, hz])
    want = np.array([hx + 150.0, hy - 80.0, hz + 90.0])       # 90 m above home
    lat, lon, alt = FRAME.enu_to_geodetic(want)
    home_frame = LocalFrame(float(hlat), float(hlon), float(halt))
    e, n, u = home_frame.geodetic_to_enu(lat, lon, alt)
    rel = alt - float(halt)
    rows = [row(0, 16, 0, xyz=(float(hlat), float(hlon), float(halt)), current=1),
            row(1, 16, 0, xyz=(float(lat), float(lon), float(alt))),
            row(2, 16, 3, xyz=(float(lat), float(lon), float(rel))),
            row(3, 16, 6, xyz=(float(lat), float(lon), float(rel))),
            row(4, 16, 1, xyz=(float(n), float(e), float(-u))),
            row(5, 16, 4, xyz=(float(e), float(n), float(u)))]
    p = tmp_path / "frames.waypoints"
    p.write_text("QGC WPL 110\n" + "\n".join(rows) + "\n")
    m = load_mission(p, FRAME)
    np.testing.assert_allclose(m.home_enu, [hx, hy, hz], atol=1e-3)
    for it in m.items[1:]:
        np.testing.assert_allclose(it.enu, want, atol=0.02)   # 1e-8 deg text precision


def test_comment_and_blank_lines_keep_line_numbers(tmp_path):
    p = tmp_path / "c.waypoints"
    p.write_text("QGC WPL 110\n# a comment\n" + home_row() + "\n\n"
                 + row(1, 16, 3, xyz=(*ll(100, 0), 80)) + "\n# another\n"
                 + row(2, 16, 3, (0, -5, 0, 0), (*ll(300, 0), 80)) + "\n")
    with pytest.raises(InputError) as ei:
        load_mission(p, FRAME)
    assert ei.value.line == 7 and "acceptance" in str(ei.value)


# --------------------------------------------------------------------------- semantics

def test_waypoints_passed_in_order_with_true_miss_distance(tmp_path):
    p = write_plan(tmp_path / "sq.waypoints", [("wp", 0, 0, 100), ("wp", 300, 0, 100),
                                               ("wp", 300, 300, 120), ("wp", 0, 300, 100)])
    m, ex, tr = run(p, 60.0)
    passes = ex.waypoint_passes()
    assert sorted(passes) == [1, 2, 3, 4]
    times = [passes[i].t_s for i in (1, 2, 3, 4)]
    assert times == sorted(times)
    for it in m.nav_items:
        d = np.hypot(*(tr["pos"][:, :2] - it.enu[:2]).T)
        # the recorded miss is the closest approach, interpolated between samples
        assert passes[it.index].miss_m <= d.min() + 1e-9
        assert passes[it.index].miss_m >= d.min() - V0 * 0.05
        assert passes[it.index].miss_m <= DEFAULT_ACCEPTANCE_M
    assert ex.finished and ex.done


def test_track_altitude_is_interpolated_along_the_leg(tmp_path):
    p = write_plan(tmp_path / "alt.waypoints", [("wp", 0, 0, 100), ("wp", 400, 0, 140)])
    m, ex, tr = run(p, 10.0)
    for pos, nav in zip(tr["pos"], tr["nav"]):
        if nav.mode == "track" and nav.index == 2:
            s = np.clip(pos[0] / 400.0, 0.0, 1.0)
            assert nav.altitude_m == pytest.approx(100.0 + 40.0 * s, abs=0.5)


def test_plane_crossing_accepts_an_unreachable_waypoint(tmp_path):
    """Driven along y = 40 m while the leg runs along y = 0: the aircraft never comes within
    the acceptance radius of (300, 0); the waypoint is passed when it crosses x = 300
    (the plane perpendicular to the leg), with a miss distance of 40 m."""
    p = write_plan(tmp_path / "x.waypoints", [("wp", 0, 0, 100), ("wp", 300, 0, 100),
                                              ("wp", 300, 400, 100)])
    ex = MissionExecutor(load_mission(p, FRAME), cruise_speed_mps=V0, duration_s=60.0)
    dt, seen = 0.05, []
    for i in range(400):
        t = i * dt
        nav = ex.update(t, [-10.0 + V0 * t, 40.0, 100.0], [V0, 0.0, 0.0])
        seen.append((t, nav.index))
    ev = passes_of(ex, 2)
    assert len(ev) == 1 and ev[0]["by"] == "plane"
    # (the waypoint sits within millimetres of (300, 0): geodetic text precision)
    assert ev[0]["miss_m"] == pytest.approx(40.0, abs=0.01)
    assert ev[0]["t_s"] == pytest.approx(310.0 / V0, abs=1e-3)   # closest approach, interpolated
    first3 = min(t for t, k in seen if k == 3)
    assert 310.0 / V0 - 1e-3 <= first3 <= 310.0 / V0 + dt


@pytest.mark.parametrize("repeat", [0, 1, 3])
def test_do_jump_repeats(tmp_path, repeat):
    """DO_JUMP with repeat count N flies the loop body N + 1 times, then goes on."""
    p = write_plan(tmp_path / "j.waypoints", [
        ("wp", -150, -150, 100), ("wp", 150, -150, 100), ("wp", 150, 150, 100),
        ("wp", -150, 150, 100), ("jump", 1, repeat), ("wp", -400, 150, 100)])
    lap = 4 * 300.0 / V0 + 20.0
    m, ex, tr = run(p, (repeat + 1) * lap + 30.0)
    passes = ex.waypoint_passes()
    for i in (1, 2, 3, 4):
        assert passes[i].count == repeat + 1
    assert passes[6].count == 1 and passes[6].t_s > passes[4].times_s[-1]
    assert sum(e["kind"] == "jump" for e in ex.events) == repeat
    assert ex.finished


def test_do_jump_for_ever_is_bounded_by_the_duration(tmp_path):
    p = write_plan(tmp_path / "jf.waypoints", [
        ("wp", -150, 0, 100), ("wp", 150, 0, 100), ("jump", 1, -1), ("wp", 900, 0, 100)])
    m, ex, tr = run(p, 120.0)
    assert ex.waypoint_passes()[1].count >= 4 and 4 not in ex.waypoint_passes()
    assert not ex.finished and ex.done          # done: the run's duration is reached


@pytest.mark.parametrize("turns,radius", [(1.0, 90.0), (2.5, -70.0)])
def test_loiter_turns_complete_the_commanded_angle(tmp_path, turns, radius):
    c = np.array([250.0, 0.0])
    p = write_plan(tmp_path / "lt.waypoints", [("wp", 0, 0, 100), ("turns", *c, 100, turns, radius),
                                               ("wp", 250, 400, 100)])
    m, ex, tr = run(p, 40.0 + turns * 2 * math.pi * abs(radius) / V0 + 30.0)
    arrive = passes_of(ex, 2)[0]["t_s"]
    done = next(e for e in ex.events if e["kind"] == "loiter_turns_done")["t_s"]
    sel = (tr["t"] >= arrive) & (tr["t"] <= done)
    rel = tr["pos"][sel, :2] - c
    swept = np.unwrap(np.arctan2(rel[:, 1], rel[:, 0]))
    swept = swept[-1] - swept[0]
    step = V0 * 0.05 / abs(radius)
    # clockwise (positive radius) sweeps negative angles
    assert math.copysign(1.0, swept) == (-1.0 if radius > 0 else 1.0)
    assert 2 * math.pi * turns - step <= abs(swept) <= 2 * math.pi * turns + step
    d = np.hypot(*rel.T)
    assert np.all(np.abs(d - abs(radius)) <= m.items[2].capture_m + 1.0)
    # on a circle the time is the arc length (at the radius flown) over the speed
    assert done - arrive == pytest.approx(abs(swept) * d.mean() / V0, rel=0.02)
    assert 3 in ex.waypoint_passes()


def test_loiter_time_lasts_the_commanded_time(tmp_path):
    p = write_plan(tmp_path / "ltime.waypoints", [("wp", 0, 0, 100), ("time", 250, 0, 100, 37.0, 0),
                                                  ("wp", 250, 400, 100)])
    m, ex, tr = run(p, 110.0)
    arrive = passes_of(ex, 2)[0]["t_s"]
    done = next(e for e in ex.events if e["kind"] == "loiter_time_done")["t_s"]
    assert 37.0 <= done - arrive <= 37.0 + 0.05 + 1e-9
    assert m.items[2].loiter_radius_m == DEFAULT_LOITER_RADIUS_M and m.items[2].loiter_cw
    sel = (tr["t"] > arrive) & (tr["t"] < done)
    assert all(n.mode == "loiter" for n, s in zip(tr["nav"], sel) if s)


def test_loiter_unlimited_lasts_until_the_duration(tmp_path):
    p = write_plan(tmp_path / "lu.waypoints", [("wp", 0, 0, 100), ("unlim", 250, 0, 130, 0, -60),
                                               ("wp", 900, 0, 100)])
    m, ex, tr = run(p, 150.0)
    assert 3 not in ex.waypoint_passes() and not ex.finished and ex.done
    late = tr["t"] > 60.0
    d = np.hypot(*(tr["pos"][late, :2] - [250.0, 0.0]).T)
    assert np.all(np.abs(d - 60.0) < 10.0)
    assert np.all(np.abs(tr["pos"][late, 2] - 130.0) < 1.0)
    assert all(not n.loiter_cw for n in tr["nav"][-10:])


def test_change_speed_sets_the_airspeed_of_following_legs(tmp_path):
    p = write_plan(tmp_path / "sp.waypoints", [
        ("wp", 0, 0, 100), ("speed", 30.0), ("wp", 600, 0, 100), ("speed", -1),
        ("wp", 1200, 0, 100), ("speed", 15.0), ("wp", 1800, 0, 100), ("speed", -2),
        ("wp", 2400, 0, 100)])
    m, ex, tr = run(p, 150.0)
    # a leg's speed applies from the acceptance of the waypoint before it (15 m short of
    # it on these straight legs): speed = distance over the time between acceptances
    t = {e["index"]: e["t_accept_s"] for e in ex.events if e["kind"] == "pass"}
    assert 585.0 / (t[3] - t[1]) == pytest.approx(30.0, rel=0.01)     # starts on row 1
    assert 600.0 / (t[5] - t[3]) == pytest.approx(30.0, rel=0.01)     # -1: no change
    assert 600.0 / (t[7] - t[5]) == pytest.approx(15.0, rel=0.01)
    assert 600.0 / (t[9] - t[7]) == pytest.approx(V0, rel=0.01)       # -2: back to cruise
    assert [e["airspeed_mps"] for e in ex.events if e["kind"] == "change_speed"] == [30, 30, 15, V0]


def test_hold_time_loiters_about_the_waypoint(tmp_path):
    p = write_plan(tmp_path / "h.waypoints", [("wp", 0, 0, 100), ("wp", 300, 0, 100, 0, 25.0),
                                              ("wp", 300, 500, 100)])
    m, ex, tr = run(p, 90.0)
    t_pass = passes_of(ex, 2)[0]["t_accept_s"]
    t_done = next(e["t_s"] for e in ex.events if e["kind"] == "done" and e["index"] == 2)
    assert 25.0 <= t_done - t_pass <= 25.0 + 0.1
    sel = (tr["t"] > t_pass + 0.2) & (tr["t"] < t_done - 0.1)
    assert all(n.mode == "loiter" and n.index == 2 for n, s in zip(tr["nav"], sel) if s)
    assert 3 in ex.waypoint_passes()


def test_after_the_last_row_keep_circling_the_last_waypoint(tmp_path):
    p = write_plan(tmp_path / "end.waypoints", [("wp", 0, 0, 100), ("wp", 300, 0, 110)])
    m, ex, tr = run(p, 80.0)
    t_end = next(e["t_s"] for e in ex.events if e["kind"] == "mission_complete")
    late = tr["t"] > t_end + 20.0
    d = np.hypot(*(tr["pos"][late, :2] - m.items[2].enu[:2]).T)
    assert np.all(np.abs(d - DEFAULT_LOITER_RADIUS_M) < 10.0)
    assert ex.finished and all(n.mode == "loiter" and n.index == 2 for n in tr["nav"][-5:])


# --------------------------------------------------------------------------- errors

BAD = {
    "header": ("QGC WPL 100\n" + home_row(), 1, "header"),
    "empty": ("", 1, "header"),
    "columns": ("QGC WPL 110\n" + home_row() + "\n1\t0\t3\t16\t0\t0\t0\t0\t49.5\t11.0\t100\n", 3, "12"),
    "non-numeric": ("QGC WPL 110\n" + home_row() + "\n" + row(1, 16, 3, xyz=(49.5731, 11.027, 100))
                    .replace("49.57310000", "49.57x") + "\n", 3, "number"),
    "int-column": ("QGC WPL 110\n" + home_row() + "\n"
                   + row(1, 16, 3, xyz=(49.5731, 11.027, 100)).replace("\t16\t", "\t16.5\t", 1)
                   + "\n", 3, "integer"),
    "command": ("QGC WPL 110\n" + home_row() + "\n" + row(1, 21, 3, xyz=(49.5731, 11.027, 100)) + "\n",
                3, "unsupported command 21"),
    "frame": ("QGC WPL 110\n" + home_row() + "\n" + row(1, 16, 10, xyz=(49.5731, 11.027, 100)) + "\n",
              3, "frame 10"),
    "latitude": ("QGC WPL 110\n" + home_row() + "\n" + row(1, 16, 3, xyz=(95.0, 11.027, 100)) + "\n",
                 3, "latitude"),
    "home-latitude": ("QGC WPL 110\n" + home_row(lat=-91.0) + "\n" + row(1, 16, 3, xyz=(49.5731, 11.027, 100))
                      + "\n", 2, "latitude"),
    "nan": ("QGC WPL 110\n" + home_row() + "\n" + row(1, 16, 3, xyz=(49.5731, 11.027, 100))
            .replace("100.000000", "nan") + "\n", 3, "finite"),
    "acceptance": ("QGC WPL 110\n" + home_row() + "\n" + row(1, 16, 3, (0, -3, 0, 0), (49.5731, 11.027, 100))
                   + "\n", 3, "acceptance"),
    "hold": ("QGC WPL 110\n" + home_row() + "\n" + row(1, 16, 3, (-1, 0, 0, 0), (49.5731, 11.027, 100))
             + "\n", 3, "hold"),
    "zero-turns": ("QGC WPL 110\n" + home_row() + "\n" + row(1, 18, 3, (0, 0, 80, 0), (49.5731, 11.027, 100))
                   + "\n", 3, "turns"),
    "zero-time": ("QGC WPL 110\n" + home_row() + "\n" + row(1, 19, 3, (0, 0, 80, 0), (49.5731, 11.027, 100))
                  + "\n", 3, "time"),
    "jump-missing": ("QGC WPL 110\n" + home_row() + "\n" + row(1, 16, 3, xyz=(49.5731, 11.027, 100)) + "\n"
                     + row(2, 177, 2, (7, 1, 0, 0)) + "\n", 4, "row 7"),
    "jump-self": ("QGC WPL 110\n" + home_row() + "\n" + row(1, 16, 3, xyz=(49.5731, 11.027, 100)) + "\n"
                  + row(2, 177, 2, (2, 1, 0, 0)) + "\n", 4, "itself"),
    "jump-no-nav": ("QGC WPL 110\n" + home_row() + "\n" + row(1, 16, 3, xyz=(49.5731, 11.027, 100)) + "\n"
                    + row(2, 178, 2, (0, 20, -1, 0)) + "\n" + row(3, 177, 2, (2, -1, 0, 0)) + "\n",
                    5, "without a navigation"),
    "jump-ping-pong": ("QGC WPL 110\n" + home_row() + "\n" + row(1, 16, 3, xyz=(49.5731, 11.027, 100)) + "\n"
                       + row(2, 177, 2, (4, -1, 0, 0)) + "\n" + row(3, 16, 3, xyz=(49.5732, 11.027, 100))
                       + "\n" + row(4, 177, 2, (2, -1, 0, 0)) + "\n", 6, "for ever"),
    "repeat": ("QGC WPL 110\n" + home_row() + "\n" + row(1, 16, 3, xyz=(49.5731, 11.027, 100)) + "\n"
               + row(2, 177, 2, (1, 1.5, 0, 0)) + "\n", 4, "repeat"),
    "speed-zero": ("QGC WPL 110\n" + home_row() + "\n" + row(1, 178, 2, (0, 0, -1, 0)) + "\n"
                   + row(2, 16, 3, xyz=(49.5731, 11.027, 100)) + "\n", 3, "speed"),
    "speed-negative": ("QGC WPL 110\n" + home_row() + "\n" + row(1, 178, 2, (0, -5, -1, 0)) + "\n"
                       + row(2, 16, 3, xyz=(49.5731, 11.027, 100)) + "\n", 3, "speed"),
    "speed-type": ("QGC WPL 110\n" + home_row() + "\n" + row(1, 178, 2, (2, 3, -1, 0)) + "\n"
                   + row(2, 16, 3, xyz=(49.5731, 11.027, 100)) + "\n", 3, "speed type"),
    "below-ground": ("QGC WPL 110\n" + home_row() + "\n" + row(1, 16, 3, xyz=(49.5731, 11.027, -5)) + "\n",
                     3, "below ground"),
    "below-ground-msl": ("QGC WPL 110\n" + home_row() + "\n" + row(1, 16, 0, xyz=(49.5731, 11.027, 250)) + "\n",
                         3, "below ground"),
    "far-away": ("QGC WPL 110\n" + home_row() + "\n" + row(1, 16, 3, xyz=(11.027, 49.573, 100)) + "\n",
                 3, "km"),
    "sequence": ("QGC WPL 110\n" + home_row() + "\n" + row(2, 16, 3, xyz=(49.5731, 11.027, 100)) + "\n",
                 3, "sequence"),
    "home-command": ("QGC WPL 110\n" + row(0, 16, 3, xyz=(49.573, 11.027, 0)) + "\n"
                     + row(1, 16, 3, xyz=(49.5731, 11.027, 100)) + "\n", 2, "home"),
    "no-nav": ("QGC WPL 110\n" + home_row() + "\n" + row(1, 178, 2, (0, 20, -1, 0)) + "\n", 3, "navigation"),
    "only-home": ("QGC WPL 110\n" + home_row() + "\n", 2, "navigation"),
    "autocontinue": ("QGC WPL 110\n" + home_row() + "\n"
                     + row(1, 16, 3, xyz=(49.5731, 11.027, 100), auto=2) + "\n", 3, "autocontinue"),
    "bom": ("\ufeffQGC WPL 110\n" + home_row() + "\n" + row(1, 16, 3, xyz=(49.5731, 11.027, 100)) + "\n",
            1, "byte-order mark"),
    "inf": ("QGC WPL 110\n" + home_row() + "\n" + row(1, 16, 3, xyz=(49.5731, 11.027, 100))
            .replace("100.000000", "inf") + "\n", 3, "infinite"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_file_names_file_line_and_problem(tmp_path, case):
    text, line, words = BAD[case]
    p = tmp_path / f"{case}.waypoints"
    p.write_text(text)
    with pytest.raises(InputError) as ei:
        load_mission(p, FRAME)
    e = ei.value
    assert e.source == str(p) and e.line == line, str(e)
    assert f"{p}:{line}:" in str(e) and words.lower() in str(e).lower(), str(e)


def test_not_utf8_and_missing_file(tmp_path):
    p = tmp_path / "bin.waypoints"
    p.write_bytes(b"QGC WPL 110\n" + home_row().encode() + b"\n\xff\xfe\x00\n")
    with pytest.raises(InputError) as ei:
        load_mission(p, FRAME)
    assert ei.value.line == 3
    with pytest.raises(InputError) as ei:
        load_mission(tmp_path / "nope.waypoints", FRAME)
    assert "nope.waypoints" in str(ei.value)


def test_qgc_style_nan_in_ignored_params_is_accepted(tmp_path):
    """QGroundControl writes NaN for an unset yaw (param4); that is not an error."""
    p = tmp_path / "qgc.waypoints"
    p.write_text("QGC WPL 110\r\n" + home_row() + "\r\n"
                 + row(1, 16, 3, xyz=(*ll(100, 50), 90)).replace("0.000000\t" + f"{ll(100, 50)[0]:.8f}",
                                                                  "nan\t" + f"{ll(100, 50)[0]:.8f}")
                 + "\r\n")
    m = load_mission(p, FRAME)
    assert math.isnan(m.items[1].params[3])
    np.testing.assert_allclose(m.items[1].enu, [100, 50, 90], atol=0.05)


def test_loiter_turns_count_only_the_commanded_direction(tmp_path):
    """Circling a clockwise loiter the wrong way (counter-clockwise) never completes it;
    turns are a signed, accumulated angle about the centre."""
    p = write_plan(tmp_path / "w.waypoints", [("wp", 100, 0, 100), ("turns", 0, 0, 100, 1, 100),
                                              ("wp", 600, 0, 100)])
    ex = MissionExecutor(load_mission(p, FRAME), cruise_speed_mps=V0, duration_s=200.0)
    dt, w = 0.05, V0 / 100.0
    for i in range(int(2.5 * 2 * math.pi / w / dt)):          # 2.5 turns counter-clockwise
        a = w * i * dt
        ex.update(i * dt, [100 * math.cos(a), 100 * math.sin(a), 100.0])
    assert not any(e["kind"] == "loiter_turns_done" for e in ex.events)
    assert ex.current_index == 2


def test_a_finite_loop_of_do_rows_runs_out(tmp_path):
    """DO rows looping a finite number of times without a navigation row are legal: they
    run repeat + 1 times in one step and the mission goes on."""
    p = write_plan(tmp_path / "d.waypoints", [("wp", 0, 0, 100), ("speed", 20.0), ("jump", 2, 3),
                                              ("wp", 400, 0, 100)])
    m, ex, tr = run(p, 30.0)
    assert sum(e["kind"] == "change_speed" for e in ex.events) == 4
    assert sum(e["kind"] == "jump" for e in ex.events) == 3
    assert 4 in ex.waypoint_passes() and tr["nav"][5].airspeed_mps == 20.0


# --------------------------------------------------------------------------- multirotor

def _hop(ex, start, duration_s, dt=0.05):
    """A point that moves straight at the commanded speed towards the executor's target
    and stops on it (a perfect multirotor): its NavTargets and times."""
    p = np.asarray(start, dtype=float).copy()
    out = []
    for k in range(int(duration_s / dt) + 1):
        t = k * dt
        nav = ex.update(t, p, np.zeros(3))
        out.append((t, nav.mode, nav.index, p.copy(), nav.end_speed_mps))
        d = nav.target_enu - p
        n = float(np.linalg.norm(d))
        step = nav.airspeed_mps * dt
        p = nav.target_enu.copy() if n <= step else p + d / n * step
    return out


def test_copter_semantics_hold_vertical_leg_corner_speed(tmp_path):
    """ArduCopter's rules on an executor with copter=True: a vertical leg is reached in
    3-D (not at once, as its horizontal distance is 0); a waypoint hold and a loiter time
    are hovers of their stated length at the point; a pass-through corner of 60 deg is
    flown at cos(60 deg) of the speed; the mission ends holding the last point."""
    path = write_plan(tmp_path / "c.waypoints", [
        ("speed", 4.0), ("wp", 0, 100, 60, 0, 5.0), ("wp", 0, 100, 100), ("wp", 40, 100, 100),
        ("wp", 60, 100 + 20 * math.sqrt(3), 100), ("time", 60, 160, 100, 6.0, 0)])
    m = load_mission(path, FRAME, min_speed_mps=0.5)
    ex = MissionExecutor(m, cruise_speed_mps=4.0, copter=True)
    tr = _hop(ex, m.nav_items[0].enu, 90.0)
    ev = ex.events
    t_of = lambda kind, idx: [e["t_s"] for e in ev if e["kind"] == kind and e.get("index") == idx]  # noqa: E731
    # row 2: 5 s hover at the start; row 3 is 40 m straight up, reached after ~10 s of climb
    assert t_of("done", 2)[0] == pytest.approx(5.0, abs=0.06)
    assert t_of("pass", 3)[0] - t_of("done", 2)[0] > 9.0
    holds = [r for r in tr if r[1] == "hold" and r[2] == 2]
    assert len(holds) * 0.05 == pytest.approx(5.0, abs=0.1)
    # the 60-degree corner at row 4 is to be reached at half the speed
    ends = {r[2]: r[4] for r in tr if r[1] == "track"}
    assert ends[4] == pytest.approx(4.0 * math.cos(math.radians(60)), rel=1e-4)   # 1e-8 deg rows
    assert ends[3] == 0.0 and ends[5] == 0.0          # a 90-degree turn, and a loiter point
    # the loiter time is a hover at the point for 6 s
    lt = [e for e in ev if e["kind"] == "loiter_time_done"]
    assert lt and lt[0]["loitered_s"] == pytest.approx(6.0, abs=0.06)
    passes = ex.waypoint_passes()
    assert all(p.miss_m <= p.acceptance_m == 2.0 for p in passes.values())
    assert ex.finished and tr[-1][1] == "hold"
    assert np.linalg.norm(tr[-1][3] - m.nav_items[-1].enu) < 1e-9


def test_copter_speed_floor_is_the_aircrafts(tmp_path):
    """DO_CHANGE_SPEED 2 m/s: refused under the fixed-wing floor (5 m/s), accepted with a
    multirotor's floor."""
    path = write_plan(tmp_path / "s.waypoints", [("speed", 2.0), ("wp", 0, 100, 60)])
    with pytest.raises(InputError, match="speed 2"):
        load_mission(path, FRAME)
    assert load_mission(path, FRAME, min_speed_mps=0.5).items[1].params[1] == 2.0


@pytest.mark.parametrize("dims", [2, 3])
def test_closest_point_on_a_segment_in_floats_is_numpys(dims):
    """The sequencer's closest approach in float arithmetic gives the bits of numpy's
    ``(c - a) @ (b - a)`` and ``norm`` (a pass's miss distance and time are in the
    events, and decide the pass), and is the true closest point (a dense sample)."""
    from isjc_cosim.flight.mission import _closest_on_segment
    rng = np.random.default_rng(dims)
    for _ in range(500):
        a, b, c = rng.uniform(-500, 500, (3, dims))
        if _ % 50 == 0:
            b = a.copy()                       # a zero-length segment
        ab = b - a
        den = float(ab @ ab)
        s_np = 0.0 if den <= 0.0 else min(1.0, max(0.0, float((c - a) @ ab) / den))
        d_np = float(np.linalg.norm(a + s_np * ab - c))
        s, d = _closest_on_segment(a, b, c)
        assert (s, d) == (s_np, d_np)
        u = np.linspace(0.0, 1.0, 2001)[:, None]
        assert d <= np.min(np.linalg.norm(a + u * ab - c, axis=1)) + 1e-9
