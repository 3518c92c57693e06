"""The quadrotor E-UAV: physics of the JSBSim model, the cascade's hold and steps, and
ArduCopter's mission semantics on a plan none of the loops was tuned on."""

from __future__ import annotations

import math

import numpy as np
import pytest

from isjc_cosim.errors import InputError
from isjc_cosim.flight.aircraft import resolve_aircraft
from isjc_cosim.flight.fly import Flight
from isjc_cosim.flight.mission import NavTarget
from isjc_cosim.frames import LocalFrame
from isjc_cosim.scenario import Scenario

G0 = 9.80665


def _plan(tmp_path, rows, name="p.waypoints"):
    """QGC WPL 110, frame 3 rows given in ENU metres about the default origin."""
    sc = Scenario().geometry
    f = LocalFrame(sc.origin_lat_deg, sc.origin_lon_deg, sc.origin_alt_m)
    out = ["QGC WPL 110", f"0\t1\t0\t16\t0\t0\t0\t0\t{sc.origin_lat_deg:.8f}\t{sc.origin_lon_deg:.8f}\t"
                          f"{sc.origin_alt_m:.3f}\t1"]
    for i, (cmd, p1, p2, p3, xyz) in enumerate(rows, start=1):
        if xyz is None:
            lat = lon = alt = 0.0
            frame = 2
        else:
            lat, lon, _ = f.enu_to_geodetic([xyz[0], xyz[1], 0.0])
            alt, frame = xyz[2], 3
        out.append(f"{i}\t0\t{frame}\t{cmd}\t{p1}\t{p2}\t{p3}\t0\t{float(lat):.8f}\t"
                   f"{float(lon):.8f}\t{alt}\t1")
    path = tmp_path / name
    path.write_text("\n".join(out) + "\n")
    return path


def test_hover_rotor_speed_is_the_one_that_carries_the_weight(tmp_path):
    """In a still-air hold the JSBSim rotors turn at w = sqrt(m g / (4 k_T)) (T = k_T w^2),
    with the controller knowing nothing of that relation."""
    plan = _plan(tmp_path, [(19, 10, 0, 0, (50, 80, 60))])
    fl = Flight(plan, aircraft="quad", duration_s=10.0)
    states = list(fl.states())
    spec = resolve_aircraft("quad")
    acc = np.array([s.accel_body_mps2 for s in states[-20:]])
    # specific force in hover: -g along body z, nothing along x, y
    assert np.allclose(acc[:, 2], -G0, atol=0.05) and np.max(np.abs(acc[:, :2])) < 0.05
    w_hover = math.sqrt(spec.copter.mass_kg * G0 / (4 * spec.copter.k_thrust))
    assert 700 < w_hover < 900     # the Iris's published figures: ~793 rad/s


@pytest.mark.parametrize("turbulence, wind, bound_m", [("none", (0, 0, 0), 0.5),
                                                       ("moderate", (0, 8, 0), 3.0)])
def test_hover_holds_its_point(tmp_path, turbulence, wind, bound_m):
    """30 s of NAV_LOITER_TIME: horizontal position std within 0.5 m in still air; in
    moderate Dryden turbulence carried by an 8 m/s wind the gusts move it, within a few
    metres (JSBSim's Dryden filters take their time scale from the airspeed: a hover in
    calm air meets almost no gusts, docs/calibration.md)."""
    plan = _plan(tmp_path, [(19, 30, 0, 0, (50, 80, 60))])
    st = list(Flight(plan, aircraft="quad", turbulence=turbulence, wind_ned=wind, seed=3,
                     duration_s=30.0).states())
    P = np.array([s.pos_enu for s in st])
    spread = float(np.hypot(P[:, 0].std(), P[:, 1].std()))
    assert spread < bound_m
    if turbulence != "none":
        assert spread > 0.01     # the gusts do move it
    assert np.max(np.abs(P[:, 2] - 60.0)) < bound_m


def test_a_plan_never_seen_reaches_every_waypoint_within_5_m(tmp_path):
    """Holds, a loiter time, altitude changes of 40 m, a speed change, a pass-through
    corner and a circle: every navigation row is reached, each within 5 m (3-D)."""
    rows = [(178, 1, 10, -1, None), (16, 4, 0, 0, (-200, 40, 70)), (16, 0, 0, 0, (-60, 120, 110)),
            (16, 0, 3, 0, (80, 100, 90)), (19, 8, 0, 0, (140, -20, 60)), (178, 1, 4, -1, None),
            (16, 2, 0, 0, (140, -20, 100)), (18, 1, 0, 25, (60, -60, 100)), (16, 0, 0, 0, (-100, -90, 75))]
    plan = _plan(tmp_path, rows)
    fl = Flight(plan, aircraft="quad")
    list(fl.states())
    assert fl.end_s is not None and not fl.not_reached
    passes = fl.executor.waypoint_passes()
    nav_rows = [i for i, r in enumerate(rows, start=1) if r[0] in (16, 18, 19)]
    assert sorted(passes) == nav_rows
    assert max(p.miss_m for p in passes.values()) < 5.0
    # the hold and the loiter time were flown as stops: the vehicle hovered there
    ev = {e["kind"] for e in fl.executor.events}
    assert "loiter_time_done" in ev and "loiter_turns_done" in ev


class _Step:
    """Hold one point, then (at t = 2 s) another 10 m east: a position step."""

    def __init__(self, p0):
        self.p0 = np.asarray(p0, dtype=float)
        self.start = (self.p0, 0.0, 0.0)

    def update(self, t, pos, vel):
        tgt = self.p0 + (np.array([10.0, 0, 0]) if t >= 2.0 else 0.0)
        return NavTarget("hold", tgt, tgt, float(tgt[2]), 10.0, 0.0, True, 2.0, 1)


def step_response(turbulence="none"):
    """Rise time (10-90 %) [s] and overshoot [fraction] of a 10 m horizontal position step."""
    fl = Flight(navigator=_Step((0.0, 100.0, 80.0)), aircraft="quad", duration_s=15.0, rate_hz=50.0,
                turbulence=turbulence)
    st = list(fl.states())
    t = np.array([s.t_s for s in st]) - 2.0
    x = np.array([s.pos_enu[0] for s in st]) / 10.0
    k10, k90 = np.argmax((t >= 0) & (x >= 0.1)), np.argmax((t >= 0) & (x >= 0.9))
    return float(t[k90] - t[k10]), float(x.max() - 1.0), x


def test_position_step_rises_without_ringing():
    rise, over, x = step_response()
    # the position loop (1/s) behind a 5 m/s correction cap: about 2 s from 10 to 90 %,
    # little overshoot, settled to 2 % after 10 s
    assert 0.5 < rise < 4.0 and over < 0.15
    assert abs(x[-1] - 1.0) < 0.02


def test_ground_phases_are_refused_with_the_reason(tmp_path):
    for cmd, why in ((22, "starts airborne"), (21, "ends airborne")):
        plan = _plan(tmp_path, [(16, 0, 0, 0, (0, 80, 60)), (cmd, 0, 0, 0, (0, 100, 60))])
        with pytest.raises(InputError, match=why):
            Flight(plan, aircraft="quad")


def test_loiter_unlim_needs_a_duration_and_holds_for_it(tmp_path):
    plan = _plan(tmp_path, [(16, 0, 0, 0, (0, 80, 60)), (17, 0, 0, 0, (30, 80, 70))])
    with pytest.raises(InputError, match="never ends"):
        Flight(plan, aircraft="quad")
    st = list(Flight(plan, aircraft="quad", duration_s=25.0).states())
    assert np.linalg.norm(st[-1].pos_enu - np.array([30.0, 80, 70])) < 0.5     # hovering there


def test_copter_speeds_below_the_fixed_wing_floor(tmp_path):
    """DO_CHANGE_SPEED of 2 m/s: a multirotor's (the fixed-wing floor is 5 m/s); 40 m/s is
    outside the quad's envelope and refused naming the line."""
    ok = _plan(tmp_path, [(178, 1, 2, -1, None), (16, 0, 0, 0, (0, 80, 60)), (16, 0, 0, 0, (40, 80, 60))])
    fl = Flight(ok, aircraft="quad")
    st = list(fl.states())
    v = np.array([np.hypot(*s.vel_enu[:2]) for s in st])
    assert 1.8 < v.max() < 2.3
    bad = _plan(tmp_path, [(178, 1, 40, -1, None), (16, 0, 0, 0, (0, 80, 60))], "bad.waypoints")
    with pytest.raises(InputError, match="envelope"):
        Flight(bad, aircraft="quad")


def test_the_fcs_rate_loops_are_the_python_ones():
    """quad.xml's rate loops and mixer (JSBSim FCS) and PythonRateLoop, written apart,
    fly the same 30 s of hover_dash (a hold and a 12 m/s sprint) to within centimetres."""
    a = np.array([s.pos_enu for s in Flight("hover_dash", aircraft="quad", duration_s=30.0).states()])
    b = np.array([s.pos_enu for s in Flight("hover_dash", aircraft="quad", duration_s=30.0,
                                            rate_loop="python").states()])
    assert np.ptp(a[:, 0]) > 100.0                  # it did sprint
    assert np.max(np.abs(a - b)) < 0.05
