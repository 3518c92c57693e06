"""The E-UAV flying in JSBSim: coordinated-turn physics, cruise holding, the library
plans, environment and repeatability.  All flights are lockstep."""

import math

import numpy as np
import pytest

from isjc_cosim.cli import main as cli_main
from isjc_cosim.errors import InputError
from isjc_cosim.flight.aircraft import LIBRARY_AIRCRAFT
from isjc_cosim.flight.fly import Flight, fly
from isjc_cosim.flight.guidance import G0
from isjc_cosim.flight.mission import NavTarget
from isjc_cosim.resources import FLIGHTPLAN_DIR
from isjc_cosim.scenario import Scenario

LIBRARY = sorted(p.stem for p in FLIGHTPLAN_DIR.glob("*.waypoints"))
FLY_TO_END_S = 130.0     # long enough for every library plan to reach its last row


class _FixedNav:
    """A navigator for one NavTarget held for the whole flight."""

    def __init__(self, nav: NavTarget, start):
        self.nav, self.start = nav, start

    def update(self, t_s, pos, vel):
        return self.nav


def _arrays(states):
    t = np.array([s.t_s for s in states])
    pos = np.array([s.pos_enu for s in states])
    vel = np.array([s.vel_enu for s in states])
    return t, pos, vel


def _horizontal_accel(t, vel):
    a = np.diff(vel[:, :2], axis=0) / np.diff(t)[:, None]
    return np.hypot(a[:, 0], a[:, 1]), t[1:]


@pytest.fixture(scope="module")
def library_flights():
    """Each library plan flown once in still air to its end (cached for the module)."""
    out = {}
    for name in LIBRARY:
        f = Flight(name, aircraft=LIBRARY_AIRCRAFT.get(name), duration_s=FLY_TO_END_S)
        out[name] = (f, list(f.states()))
    return out


# --------------------------------------------------------------------------- physics

@pytest.mark.parametrize("R,cw", [(80.0, True), (55.0, False)])
def test_steady_loiter_obeys_coordinated_turn(R, cw):
    """Flown radius within 15 % of R; bank within 3 deg of atan(V^2 / (g R))."""
    V, alt = 23.0, 100.0
    centre = np.array([0.0, 0.0, alt])
    nav = NavTarget("loiter", centre.copy(), centre, alt, V, R, cw, 10.0, 1)
    f = Flight(navigator=_FixedNav(nav, (np.array([R, -200.0, alt]), 0.0, V)), duration_s=70.0)
    st = [s for s in f.states() if s.t_s >= 35.0]          # steady after capture
    pos = np.array([s.pos_enu for s in st])
    radius = np.hypot(pos[:, 0], pos[:, 1])
    assert abs(radius.mean() - R) / R < 0.15
    assert np.all(np.abs(radius - R) / R < 0.15)
    va = np.array([s.airspeed_mps for s in st])
    bank = np.degrees([s.roll_rad for s in st])
    expected = np.degrees(np.arctan(va ** 2 / (G0 * R)))
    sign = 1.0 if cw else -1.0                              # clockwise = right bank
    assert np.all(np.abs(sign * bank - expected) < 3.0)
    # the flown circle turns the commanded way
    ang = np.unwrap(np.arctan2(pos[:, 1], pos[:, 0]))
    assert (ang[-1] - ang[0]) * sign < 0


def test_level_cruise_holds_altitude_and_airspeed(library_flights):
    """Straight plan after capture: altitude error RMS < 5 m, airspeed error RMS < 1 m/s."""
    f, states = library_flights["straight"]
    cmd_alt = f.executor.mission.nav_items[0].enu[2]
    st = [s for s in states if 10.0 <= s.t_s <= 92.0]
    z = np.array([s.pos_enu[2] for s in st])
    va = np.array([s.airspeed_mps for s in st])
    assert np.sqrt(np.mean((z - cmd_alt) ** 2)) < 5.0
    assert np.sqrt(np.mean((va - f.cruise_mps) ** 2)) < 1.0


def test_level_cruise_in_steady_wind():
    """With a 6 m/s crosswind the autopilot still holds airspeed; ground velocity minus
    wind has the airspeed's magnitude (JSBSim's wind applied in the stated direction)."""
    wind_ned = (0.0, 6.0, 0.0)                       # towards east
    alt, V = 100.0, 23.0
    nav = NavTarget("track", np.array([0.0, -300.0, alt]), np.array([0.0, 3000.0, alt]),
                    alt, V, 80.0, True, 10.0, 1)
    f = Flight(navigator=_FixedNav(nav, (np.array([0.0, -300.0, alt]), 0.0, V)),
               wind_ned=wind_ned, duration_s=40.0)
    st = [s for s in f.states() if s.t_s >= 15.0]
    vel = np.array([s.vel_enu for s in st])
    air = vel - np.array([wind_ned[1], wind_ned[0], -wind_ned[2]])
    va = np.array([s.airspeed_mps for s in st])
    assert np.allclose(np.linalg.norm(air, axis=1), va, atol=0.05)
    assert np.sqrt(np.mean((va - V) ** 2)) < 1.0
    x = np.array([s.pos_enu[0] for s in st])
    assert np.max(np.abs(x)) < 5.0                   # crabs along the track, not drifting


def test_aerosonde_trims_and_flies_hands_off():
    """Trimmed by the inner loops in level cruise, then controls frozen for 40 s: the
    airframe stays level (a statically and dynamically stable model, Beard App. E)."""
    from isjc_cosim.flight.aircraft import resolve_aircraft
    from isjc_cosim.flight.autopilot import Autopilot
    from isjc_cosim.flight.fdm import FlightDynamics

    spec = resolve_aircraft("aerosonde")
    dyn = FlightDynamics(spec, Scenario().geometry.frame())
    V, h = 23.0, 100.0
    dyn.initialise([0.0, 0.0, h], 0.0, V, spec.throttle0)
    ap = Autopilot(spec.gains, dyn.dt, throttle0=spec.throttle0, alpha0=spec.alpha0_rad)
    for _ in range(int(30 * dyn.fdm_hz)):
        dyn.command(*ap.step(dyn.sensors(), 0.0, h, V))
        dyn.step()
    s0 = dyn.sensors()
    assert abs(s0.h - h) < 0.5 and abs(s0.airspeed - V) < 0.1 and abs(s0.phi) < 0.01
    elevator, aileron, rudder, throttle = ap.out
    assert -1 < elevator < 0 and 0 < throttle < 1        # nose-up trim, part throttle
    for _ in range(int(40 * dyn.fdm_hz)):                # hands off: commands unchanged
        dyn.step()
    s1 = dyn.sensors()
    assert abs(s1.h - h) < 5.0
    assert abs(s1.airspeed - V) < 1.0
    assert abs(math.degrees(s1.phi)) < 5.0


# --------------------------------------------------------------------------- the library

@pytest.mark.parametrize("name", LIBRARY)
def test_library_plan_every_waypoint_passed_never_on_the_ground(library_flights, name):
    f, states = library_flights[name]
    passes = f.executor.waypoint_passes()
    for it in f.executor.mission.nav_items:
        assert it.index in passes, f"{name}: row {it.index} never reached"
        wp = passes[it.index]
        assert wp.miss_m <= wp.acceptance_m, f"{name}: row {it.index} missed by {wp.miss_m:.1f} m"
    assert f.min_agl_m > 0.0
    assert min(s.pos_enu[2] for s in states) > 0.0


@pytest.mark.parametrize("name", ["s_turns", "evasive_jinks"])
def test_manoeuvring_plans_pull_at_least_7_mps2(library_flights, name):
    f, states = library_flights[name]
    t, _, vel = _arrays(states)
    a, _ = _horizontal_accel(t, vel)
    assert a.max() >= 7.0


def test_straight_plan_is_constant_velocity_after_capture(library_flights):
    f, states = library_flights["straight"]
    st = [s for s in states if s.t_s <= 92.0]
    t, _, vel = _arrays(st)
    a, ta = _horizontal_accel(t, vel)
    assert a[ta >= 5.0].max() < 0.5


# --------------------------------------------------------------------------- the truth

def test_truth_covers_every_slot_instant_and_is_complete():
    sc = Scenario()
    states = list(fly("paper_intercept", scenario=sc, duration_s=10.0, rate_hz=10.0))
    t = np.array([s.t_s for s in states])
    assert len(states) == 101 and t[0] == 0.0 and t[-1] == 10.0
    assert np.all(np.diff(t) > 0)
    for k in range(11):                               # every 1 s slot instant exactly
        assert float(k) in set(t.tolist())
    s = states[50]
    vals = [s.lat_deg, s.lon_deg, s.alt_msl_m, s.roll_rad, s.pitch_rad, s.yaw_rad,
            s.airspeed_mps, *s.pos_enu, *s.vel_enu, *s.rates_rps, *s.accel_body_mps2]
    assert np.all(np.isfinite(vals))
    # specific force in level flight: about -g along body z
    assert -12.0 < s.accel_body_mps2[2] < -7.0


def test_truth_geodetic_and_enu_agree():
    frame = Scenario().geometry.frame()
    for s in list(fly("racetrack", duration_s=5.0))[::10]:
        enu = frame.geodetic_to_enu(s.lat_deg, s.lon_deg, s.alt_msl_m)
        assert np.allclose(enu, s.pos_enu, atol=1e-6)


def test_velocity_is_the_derivative_of_position():
    st = list(fly("s_turns", duration_s=30.0, rate_hz=50.0))
    t, pos, vel = _arrays(st)
    fd = (pos[2:] - pos[:-2]) / (t[2:] - t[:-2])[:, None]
    assert np.max(np.abs(fd - vel[1:-1])) < 0.2


# --------------------------------------------------------------------------- repeatability

def _fly_tlog(tmp_path, name, seed, turb="moderate"):
    out = tmp_path / f"{name}.tlog"
    rc = cli_main(["fly", "paper_intercept", "--out", str(out), "--turbulence", turb,
                   "--seed", str(seed), "--duration", "30"])
    assert rc == 0
    return out.read_bytes()


def test_same_plan_seed_turbulence_gives_identical_tlog(tmp_path):
    a = _fly_tlog(tmp_path, "a", 7)
    b = _fly_tlog(tmp_path, "b", 7)
    assert len(a) > 10000 and a == b


def test_turbulence_seeds_differ_and_turbulence_acts():
    def track(seed, turb):
        return np.array([s.pos_enu for s in fly("straight", duration_s=30.0, seed=seed,
                                                   turbulence=turb)])
    p1, p2, p0 = track(1, "moderate"), track(2, "moderate"), track(1, "none")
    assert np.max(np.abs(p1 - p2)) > 0.5
    assert np.max(np.abs(p1 - p0)) > 0.5


# --------------------------------------------------------------------------- other aircraft and CLI

def test_a_shipped_jsbsim_aircraft_flies_the_same_guidance():
    f = Flight("straight", aircraft="c172x", duration_s=20.0)
    st = list(f.states())
    z = np.array([s.pos_enu[2] for s in st])
    assert f.min_agl_m > 50.0 and np.ptp(z) < 40.0
    assert min(s.airspeed_mps for s in st) > 25.0


def test_tlog_reads_back_as_the_flown_truth(tmp_path):
    """What fly_command records is what fly() yields (read back through the MAVLink reader)."""
    from isjc_cosim.mavlink import read_truth

    out = tmp_path / "f8.tlog"
    assert cli_main(["fly", "figure8", "--out", str(out), "--duration", "20", "--rate", "20"]) == 0
    track = read_truth(str(out), Scenario().geometry.frame())
    st = list(fly("figure8", duration_s=20.0, rate_hz=20.0))
    assert len(track.t) == len(st) == 401
    assert np.max(np.abs(track.pos - np.array([s.pos_enu for s in st]))) < 1e-3
    assert np.max(np.abs(track.vel - np.array([s.vel_enu for s in st]))) < 1e-2


def test_cli_fly_bad_input_is_one_line_exit_2(tmp_path, capsys):
    rc = cli_main(["fly", "straight", "--out", str(tmp_path / "x.tlog"), "--aircraft", "nope"])
    assert rc == 2
    err = capsys.readouterr().err
    assert "nope" in err and "aerosonde" in err and "Traceback" not in err
    assert not (tmp_path / "x.tlog").exists()


def test_flying_into_the_ground_is_reported(tmp_path):
    alt = 15.0
    nav = NavTarget("track", np.array([0.0, 0.0, alt]), np.array([0.0, 5000.0, -50.0]),
                    -50.0, 23.0, 80.0, True, 10.0, 1)
    f = Flight(navigator=_FixedNav(nav, (np.array([0.0, 0.0, alt]), 0.0, 23.0)), duration_s=60.0)
    with pytest.raises(InputError, match="touched the ground"):
        list(f.states())
