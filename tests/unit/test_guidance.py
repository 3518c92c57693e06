"""L1 guidance geometry, autopilot signs and aircraft lookup (no JSBSim flight)."""

import math

import numpy as np
import pytest

from isjc_cosim.errors import InputError
from isjc_cosim.flight.aircraft import available_aircraft, resolve_aircraft
from isjc_cosim.flight.autopilot import Autopilot, AutopilotGains, Sensors
from isjc_cosim.flight.guidance import G0, GuidanceParams, L1Guidance, l1_loiter, l1_track
from isjc_cosim.flight.mission import NavTarget


def _loiter(R, cw, centre=(0.0, 0.0)):
    c = np.array([centre[0], centre[1], 100.0])
    return NavTarget("loiter", c.copy(), c, 100.0, 23.0, R, cw, 10.0, 1)


def _track(a, b):
    return NavTarget("track", np.array([*a, 100.0]), np.array([*b, 100.0]), 100.0, 23.0, 80.0,
                     True, 10.0, 1)


@pytest.mark.parametrize("R", [40.0, 80.0, 150.0])
@pytest.mark.parametrize("cw", [True, False])
@pytest.mark.parametrize("theta", [0.3, 2.0, -2.5])
def test_l1_on_circle_commands_centripetal_acceleration(R, cw, theta):
    """On the circle, moving tangentially, Park's law gives exactly V^2/R towards the centre."""
    g = L1Guidance(GuidanceParams(bank_limit_deg=80.0))
    V = 23.0
    px, py = R * math.cos(theta), R * math.sin(theta)
    # tangent direction: clockwise = -(d/dtheta) of the position
    tx, ty = -math.sin(theta), math.cos(theta)
    if cw:
        tx, ty = -tx, -ty
    a = g.lateral_accel(_loiter(R, cw), px, py, V * tx, V * ty)
    expected = V * V / R * (1.0 if cw else -1.0)   # clockwise = turning right
    assert a == pytest.approx(expected, rel=1e-9)


def test_l1_track_zero_on_line_and_symmetric_off_it():
    g = L1Guidance()
    nav = _track((0.0, 0.0), (0.0, 1000.0))           # due north
    assert g.lateral_accel(nav, 0.0, 200.0, 0.0, 23.0) == pytest.approx(0.0, abs=1e-12)
    left = g.lateral_accel(nav, -30.0, 200.0, 0.0, 23.0)    # west of the line: turn right
    right = g.lateral_accel(nav, 30.0, 200.0, 0.0, 23.0)
    assert left > 0 > right
    assert left == pytest.approx(-right, rel=1e-12)


def test_l1_track_far_and_heading_away_turns_at_full_rate():
    g = L1Guidance()
    nav = _track((0.0, 0.0), (0.0, 1000.0))
    vg = 23.0
    a = g.lateral_accel(nav, -500.0, 200.0, -vg, 0.0)      # far west, flying west
    assert abs(a) == pytest.approx(2 * vg * vg / g.l1_distance(vg), rel=1e-12)


def test_l1_reference_point_lies_at_l1_on_the_path():
    """The track law's reference point is on the line at distance L1 from the aircraft."""
    px, py, l1 = -20.0, 100.0, 60.0
    eta = l1_track(px, py, 0.0, 1.0, 0.0, 0.0, 0.0, 500.0, l1)
    # line of sight at angle eta clockwise from north, length l1, must end on x = 0
    assert px + l1 * math.sin(eta) == pytest.approx(0.0, abs=1e-9)


def test_l1_loiter_from_outside_aims_at_tangent_point():
    R, r = 50.0, 400.0
    eta = l1_loiter(r, 0.0, -1.0, 0.0, 0.0, 0.0, R, True, 60.0)   # flying at the centre
    assert abs(eta) == pytest.approx(math.asin(R / r), rel=1e-9)


def test_bank_command_is_limited():
    g = L1Guidance(GuidanceParams(bank_limit_deg=45.0))
    sp = g.update(_loiter(10.0, True), 10.0, 0.0, 0.0, -30.0)   # tiny circle, fast
    assert sp.roll_rad == pytest.approx(math.radians(45.0))
    assert sp.lat_accel_mps2 > G0


def _sensors(**kw):
    base = dict(phi=0.0, theta=0.05, p=0.0, q=0.0, r=0.0, alpha=0.05, beta=0.0,
                airspeed=23.0, h=100.0, hdot=0.0)
    base.update(kw)
    return Sensors(**base)


def test_autopilot_signs_follow_jsbsim_conventions():
    gains = AutopilotGains()
    ap = Autopilot(gains, 0.01, throttle0=0.5, alpha0=0.05)
    e, a, r, t = ap.step(_sensors(), math.radians(20.0), 100.0, 23.0)
    assert a > 0                       # roll right: positive aileron
    ap = Autopilot(gains, 0.01, throttle0=0.5, alpha0=0.05)
    e_lo, *_ = ap.step(_sensors(h=80.0), 0.0, 100.0, 23.0)
    ap = Autopilot(gains, 0.01, throttle0=0.5, alpha0=0.05)
    e_hi, *_ = ap.step(_sensors(h=120.0), 0.0, 100.0, 23.0)
    assert e_lo < e_hi                 # too low: more nose-up (negative) elevator
    ap = Autopilot(gains, 0.01, throttle0=0.5, alpha0=0.05)
    *_, t_slow = ap.step(_sensors(airspeed=20.0), 0.0, 100.0, 23.0)
    assert t_slow > 0.5                # too slow: more throttle
    ap = Autopilot(gains, 0.01, throttle0=0.5, alpha0=0.05)
    _, _, r_b, _ = ap.step(_sensors(beta=0.1), 0.0, 100.0, 23.0)
    assert r_b < 0                     # wind from the right: yaw right = negative rudder


def test_autopilot_integrators_hold_while_saturated():
    ap = Autopilot(AutopilotGains(), 0.01, throttle0=0.5)
    for _ in range(1000):
        ap.step(_sensors(), math.radians(89.0), 100.0, 23.0)
    assert abs(ap.i_phi) < 1.0


def test_aircraft_lookup_ours_shipped_and_unknown():
    ours = resolve_aircraft("aerosonde")
    assert ours.ours and (ours.aircraft_path / "aerosonde" / "aerosonde.xml").is_file()
    shipped = resolve_aircraft("c172x")
    assert not shipped.ours
    assert "aerosonde" in available_aircraft()["ours"]
    with pytest.raises(InputError) as exc:
        resolve_aircraft("no_such_plane")
    msg = str(exc.value)
    assert "no_such_plane" in msg and "aerosonde" in msg and "c172x" in msg
