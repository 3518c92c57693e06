"""Foreign tracks: anchors against known offsets, the flying window, reboots, several
vehicles and physically impossible telemetry (tests/data/make_synthetic.py logs)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as apm

from isjc_cosim.errors import SourceError
from isjc_cosim.frames import LocalFrame
from isjc_cosim.mavlink import TelemetryWarning, read_truth
from isjc_cosim.mavlink.placement import great_circle_m, parse_anchor, parse_window
from isjc_cosim.mavlink.sorties import LIFTOFF_HEIGHT_M
from isjc_cosim.synthetic import telemetry as syn
from isjc_cosim.synthetic import trajectories

#: degE7 quantisation (half a step, 5.6 mm) + mm altitude + 0.5 ms clock rounding at
#: 10 m/s + the reconciliation's bounded shift: positions agree to 2 cm
TOL_M = 0.02
BOOT = syn.VehicleLog().boot_offset_s
HOME = LocalFrame(*syn.BOSTON_FIELD)


def _read(path, frame=None, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("error", TelemetryWarning)
        return read_truth(path, frame, **kw)


def _truth(tr, flight=None, boot=BOOT):
    """ENU about the log's home at the track's sample instants (analytic)."""
    fl = flight or trajectories.CopterFlight()
    return np.array([fl.pos_vel(t - boot)[0] for t in tr.t])


@pytest.fixture(scope="module")
def far(request):
    from pathlib import Path
    return Path(request.config.rootpath) / "tests" / "data" / "copter_far.tlog"


def test_the_far_log_is_six_thousand_km_away(scenario_frame):
    d = great_circle_m(*syn.BOSTON_FIELD[:2], scenario_frame.lat0_deg, scenario_frame.lon0_deg)
    assert 6.0e6 < d < 6.2e6


def test_first_fix_anchor_puts_the_track_at_the_target_to_centimetres(far, scenario_frame):
    target = (-150.0, 420.0, 120.0)
    tr = _read(far, scenario_frame, anchor="first-fix:%g,%g,%g" % target)
    P = _truth(tr)
    # the first fix of the window lies at the target; every other fix keeps its offset
    expect = P - P[0] + np.array(target)
    assert np.max(np.abs(tr.pos - expect)) < TOL_M
    assert tr.frame is not None and tr.placed


def test_first_fix_default_target_is_the_eve_start(far, scenario_frame):
    from isjc_cosim.engine.sources import eve_start_enu
    from isjc_cosim.scenario import Scenario
    start = eve_start_enu(Scenario())
    tr = _read(far, scenario_frame, anchor="first-fix", start_enu=start)
    assert np.linalg.norm(tr.pos[0] - start) < 1.0       # within a metre (to centimetres in fact)
    assert np.linalg.norm(tr.pos[0] - start) < TOL_M


def test_point_anchor_makes_that_point_the_origin(far, scenario_frame):
    off = np.array([500.0, 300.0, 0.0])
    lat, lon, alt = HOME.enu_to_geodetic(off)
    tr = _read(far, scenario_frame, anchor=f"{float(lat):.9f},{float(lon):.9f},{float(alt):.4f}")
    P = _truth(tr)
    there = LocalFrame(float(lat), float(lon), float(alt))
    exact = there.geodetic_to_enu(*HOME.enu_to_geodetic(P))
    assert np.max(np.abs(tr.pos - exact)) < TOL_M
    # and that is the known offset, up to the tilt between the two tangent planes (an
    # angle <= |off| / R, over |off|) and the curvature (|off|^2 / 2R, twice: the point's
    # altitude and the drop of the plane): |off|^2 / R = 5.3 cm
    bound = float(off @ off) / 6.371e6
    assert np.max(np.abs(tr.pos - (P - off))) < bound + TOL_M


def test_point_anchor_without_altitude_uses_the_log_home(far, scenario_frame):
    tr = _read(far, scenario_frame, anchor=f"{syn.BOSTON_FIELD[0]},{syn.BOSTON_FIELD[1]}")
    assert np.max(np.abs(tr.pos - _truth(tr))) < TOL_M


def test_no_anchor_keeps_geodetic_positions(far, scenario_frame):
    with pytest.warns(TelemetryWarning, match=r"6,?074 km from the scenario origin"):
        tr = read_truth(far, scenario_frame)
    exact = scenario_frame.geodetic_to_enu(*HOME.enu_to_geodetic(_truth(tr)))
    assert np.max(np.abs(tr.pos - exact)) < TOL_M
    with pytest.raises(SourceError, match=r"6,074 km from the scenario origin.*--eve-anchor"):
        read_truth(far, scenario_frame, refuse_far_m=10e3, far_hint="use --eve-anchor")


@pytest.mark.parametrize("alt, dz", [("home", 0.0), ("100", 100.0), (-5.5, -5.5)])
def test_altitude_above_home_with_an_offset(far, scenario_frame, alt, dz):
    tr = _read(far, scenario_frame, anchor="first-fix:0,0", alt=alt)
    P = _truth(tr)
    assert np.max(np.abs(tr.pos[:, 2] - (P[:, 2] + dz))) < TOL_M
    assert np.max(np.abs(tr.pos[:, :2] - (P[:, :2] - P[0, :2]))) < TOL_M


def test_a_twenty_metre_copter_flies_at_the_scenario_altitude(far, scenario_frame):
    tr = _read(far, scenario_frame, anchor="first-fix", alt=100.0, start_enu=(0.0, 0.0, 120.0))
    cruise = tr.pos[:, 2][np.abs(tr.vel[:, 2]) < 1e-6]
    assert np.allclose(cruise, 120.0, atol=TOL_M)          # 20 m above home + 100 m


def test_ground_phase_is_skipped_by_the_armed_flag(far, scenario_frame):
    tr = _read(far, scenario_frame, anchor="first-fix:0,0")
    fl = trajectories.CopterFlight()
    every = _read(far, scenario_frame, anchor="first-fix:0,0", window="all")
    h = np.array([fl.pos_vel(t - BOOT)[0][2] for t in every.t])
    # the window runs from the first to the last sample more than the liftoff height up
    flying = np.nonzero(h > LIFTOFF_HEIGHT_M)[0]
    assert tr.t0 == every.t[flying[0]] and tr.t_end == every.t[flying[-1]]
    assert fl.takeoff_s < tr.t0 - BOOT < fl.takeoff_s + fl.climb_s
    before, after = every.t[flying[0]] - every.t0, every.t_end - every.t[flying[-1]]
    note = tr.notes[0]
    assert f"skipped {before:.1f} s before its takeoff and {after:.1f} s after its landing" in note
    assert "HEARTBEAT armed flag" in note
    assert before > fl.ground_s - 1.0 and after > fl.after_s - 1.0
    assert len(tr.sorties) == 1 and tr.sorties[0].takeoff_s == tr.t0


def test_px4_log_uses_the_landed_state(recorded_tlog, scenario_frame):
    path = recorded_tlog("px4_copter")
    tr = _read(path, scenario_frame, anchor="first-fix:0,0")
    fl = trajectories.CopterFlight(loops=1)
    assert "EXTENDED_SYS_STATE" in tr.notes[0]
    # airborne from the first sample above the liftoff height of the climb (cosine
    # climb of 20 m in 8 s: 1 m after 1.15 s), samples at 4-10 Hz
    climb = fl.climb_s * np.arccos(1 - 2 * LIFTOFF_HEIGHT_M / fl.height_m) / np.pi
    assert 0.0 <= tr.t0 - BOOT - fl.takeoff_s - climb < 0.25 + 1e-6
    assert np.max(np.abs(tr.pos - _truth(tr, fl))) < TOL_M
    assert tr.message == "GLOBAL_POSITION_INT"


def test_explicit_window_and_a_window_with_no_flight(far, scenario_frame):
    tr = _read(far, scenario_frame, anchor="first-fix:0,0", window="60:120")
    assert 60.0 <= tr.t0 < 61.0 and 119.0 < tr.t_end <= 120.0
    with pytest.raises(SourceError, match=r"copter_far.tlog.*no flight in window 13:30"):
        read_truth(far, scenario_frame, anchor="first-fix:0,0", window="13:30")
    with pytest.raises(SourceError, match=r"copter_far.tlog.*holds 0 position sample"):
        read_truth(far, scenario_frame, anchor="first-fix:0,0", window="5000:6000")


def test_several_vehicles_and_a_ground_station(recorded_tlog, scenario_frame):
    path = recorded_tlog("two_copters")
    with pytest.raises(SourceError, match=r"system ids 1, 2"):
        read_truth(path, scenario_frame, anchor="first-fix:0,0")
    pt = f"{syn.BOSTON_FIELD[0]},{syn.BOSTON_FIELD[1]},{syn.BOSTON_FIELD[2]}"
    t1 = _read(path, scenario_frame, eve_sysid=1, anchor=pt)
    t2 = _read(path, scenario_frame, eve_sysid=2, anchor=pt)
    fl = trajectories.CopterFlight(loops=1)
    assert np.max(np.abs(t1.pos - _truth(t1, fl))) < TOL_M
    assert np.max(np.abs(t2.pos - (_truth(t2, fl) + [40.0, 0.0, 0.0]))) < TOL_M


def test_reboot_uses_the_boot_that_flies(recorded_tlog, scenario_frame):
    path = recorded_tlog("copter_reboot")
    vl = syn.VehicleLog(flight=trajectories.CopterFlight(loops=1, ground_s=40.0), reboot_at_s=20.0)
    with pytest.warns(TelemetryWarning, match=r"went back \(32\.\d -> 4\.\d s: a reboot\); using boot 2 of 2"):
        tr = read_truth(path, scenario_frame, anchor="first-fix:0,0")
    P = np.array([vl.flight.pos_vel(t - vl.reboot_clock_s + vl.reboot_at_s)[0] for t in tr.t])
    assert np.max(np.abs(tr.pos - P)) < TOL_M


def test_two_flights_interleaved_under_one_sysid_are_refused(tmp_path, scenario_frame):
    fl = trajectories.CopterFlight(loops=1, ground_s=2.0, after_s=2.0)
    path = tmp_path / "mixed.tlog"
    syn.write_vehicle_log(path, [syn.VehicleLog(flight=fl, rate_hz=(10.0, 20.0)),
                                 syn.VehicleLog(flight=fl, rate_hz=(10.0, 20.0),
                                                offset_enu=(300.0, -200.0, 0.0))],
                          rng=np.random.default_rng(7))
    with pytest.raises(SourceError, match=r"jump against the reported velocity.*two flights "
                                          r"interleaved under one system id"):
        read_truth(path, scenario_frame, anchor="first-fix:0,0")


def _patched(src, dst, pick, edit):
    """Copy a tlog, re-packing the ``pick``-th GLOBAL_POSITION_INT with ``edit(msg)``."""
    data = src.read_bytes()
    out, i, k = bytearray(), 0, 0
    mav = apm.MAVLink(None)
    mav.robust_parsing = True
    while i < len(data):
        n = (12 + data[i + 9]) if data[i + 8] == 0xFD else (8 + data[i + 9])
        rec = data[i:i + 8 + n]
        if data[i + 8] == 0xFD and (rec[15] | rec[16] << 8 | rec[17] << 16) == 33:
            if k == pick:
                msg = mav.decode(bytearray(rec[8:]))
                edit(msg)
                m2 = apm.MAVLink(None, srcSystem=msg.get_srcSystem(), srcComponent=1)
                m2.seq = msg.get_seq()
                rec = rec[:8] + bytes(msg.pack(m2))
            k += 1
        out += rec
        i += 8 + n
    dst.write_bytes(bytes(out))


def test_one_position_jump_is_a_warning_and_an_error_under_strict(far, tmp_path, scenario_frame):
    path = tmp_path / "glitch.tlog"
    _patched(far, path, 150, lambda m: setattr(m, "lat", m.lat + 3000))   # 33 m north
    with pytest.warns(TelemetryWarning, match=r"2 of \d+ steps of sysid 1 jump.*largest 3\d\.\d m"):
        read_truth(path, scenario_frame, anchor="first-fix:0,0")
    with pytest.raises(SourceError, match="jump against the reported velocity"):
        read_truth(path, scenario_frame, anchor="first-fix:0,0", strict=True)


@pytest.mark.parametrize("field, value, match", [
    ("alt", 2_000_000_000, r"impossible altitude 2000\.\d+ km"),
    ("vx vy vz", 32000, r"impossible speed 55\d\.\d m/s"),   # 320 m/s on each axis
])
def test_impossible_telemetry_is_an_error(far, tmp_path, scenario_frame, field, value, match):
    path = tmp_path / "bad.tlog"
    _patched(far, path, 90, lambda m: [setattr(m, f, value) for f in field.split()])
    with pytest.raises(SourceError, match=match):
        read_truth(path, scenario_frame, anchor="first-fix:0,0")


def test_unknown_message_ids_from_a_live_link_are_dropped():
    from isjc_cosim.mavlink.live import iter_live

    good = apm.MAVLink(None, srcSystem=1, srcComponent=1)
    hb = bytes(apm.MAVLink_heartbeat_message(2, 3, 0, 0, 4, 3).pack(good))
    # a MAVLink 2 frame of an id outside the dialect: its CRC cannot be checked
    unknown = bytes([0xFD, 4, 0, 0, 0, 1, 1, 0x7F, 0x7F, 0x7F, 1, 2, 3, 4, 0xAB, 0xCD])

    class _Conn:
        port, address = None, "fake"
        chunks = [unknown + hb + unknown]

        def recv(self):
            return self.chunks.pop() if self.chunks else b""

    stats: dict = {}
    calls = iter(range(3))
    got = [m.get_type() for _, m in iter_live(_Conn(), stop=lambda: next(calls, None) is None,
                                               stats=stats)]
    assert got == ["HEARTBEAT"] and stats["unknown"] == 2


@pytest.mark.parametrize("text", ["first-fix:1", "1,2,3,4", "91,0", "abc", "first-fixx"])
def test_bad_anchor_is_one_clear_error(text):
    from isjc_cosim.errors import InputError
    with pytest.raises(InputError, match="--eve-anchor"):
        parse_anchor(text)


def test_window_syntax():
    assert parse_window("10:") == (10.0, float("inf")) and parse_window(":5")[1] == 5.0
    from isjc_cosim.errors import InputError
    with pytest.raises(InputError, match="before its end"):
        parse_window("9:3")


def test_origin_from_first_fix_is_the_first_fix_anchor(far, scenario_frame):
    a = _read(far, scenario_frame, origin_from_first_fix=True)
    b = _read(far, scenario_frame, anchor="first-fix:0,0")
    assert np.array_equal(a.pos, b.pos) and a.frame.lat0_deg == b.frame.lat0_deg
    assert np.allclose(a.pos[0, :2], 0.0, atol=1e-9)
