"""read_truth on our own logs, ArduPilot-style logs and damaged logs."""

from __future__ import annotations

import struct
import warnings

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as apm

from isjc_cosim.errors import SourceError
from isjc_cosim.frames import LocalFrame
from isjc_cosim.mavlink import TelemetryWarning, read_truth
from isjc_cosim.synthetic import telemetry as syn
from isjc_cosim.synthetic import trajectories


HALF_DEG_E7_M = 0.5e-7 * np.pi / 180 * 6.40e6  # half a degE7 step in metres (upper bound)


def walk(data: bytes):
    """Independent record walker: [(stamp_us, record_bytes, msgid)]."""
    out, i = [], 0
    while i < len(data):
        magic, n = data[i + 8], data[i + 9]
        size = 12 + n if magic == 0xFD else 8 + n
        pkt = data[i + 8:i + 8 + size]
        msgid = (pkt[7] | pkt[8] << 8 | pkt[9] << 16) if magic == 0xFD else pkt[5]
        out.append((struct.unpack(">Q", data[i:i + 8])[0], data[i:i + 8 + size], msgid))
        i += 8 + size
    return out


def _filtered(src, dst, drop_ids=(), keep=lambda rec: True):
    recs = [r for r in walk(src.read_bytes()) if r[2] not in drop_ids and keep(r)]
    dst.write_bytes(b"".join(r[1] for r in recs))
    return dst


def _quiet_read(*a, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("error", TelemetryWarning)  # any warning fails the test
        return read_truth(*a, **kw)


def _truth(traj, ts):
    pv = [traj.pos_vel(t) for t in ts]
    return np.array([p for p, _ in pv]), np.array([v for _, v in pv])


# ------------------------------------------------------------------ our own logs
def test_own_log_matches_the_flown_trajectory(recorded_tlog, scenario_frame):
    tr = _quiet_read(recorded_tlog("synthetic_turn"), scenario_frame)
    assert tr.message == "HIL_STATE_QUATERNION+LOCAL_POSITION_NED" and tr.sysid == 1
    assert len(tr) == 921 and tr.t0 == 0.0 and tr.duration == pytest.approx(92.0)
    ts = np.linspace(0, 92, 1237)
    P, V = tr.sample(ts)
    Pt, Vt = _truth(trajectories.coordinated_turn(), ts)
    assert np.max(np.abs(P - Pt)) < 1e-3 and np.max(np.abs(V - Vt)) < 1e-3
    s = tr.at(40.0)  # attitude of a coordinated turn: bank atan(V^2 / g R)
    assert s.roll_rad == pytest.approx(np.arctan(20.0 ** 2 / (9.80665 * 150.0)), abs=1e-5)


@pytest.mark.parametrize("drop, expect, warn", [
    ((apm.MAVLINK_MSG_ID_HIL_STATE_QUATERNION,), "GLOBAL_POSITION_INT+LOCAL_POSITION_NED", False),
    ((apm.MAVLINK_MSG_ID_HIL_STATE_QUATERNION, apm.MAVLINK_MSG_ID_LOCAL_POSITION_NED),
     "GLOBAL_POSITION_INT", False),
    ((apm.MAVLINK_MSG_ID_HIL_STATE_QUATERNION, apm.MAVLINK_MSG_ID_GLOBAL_POSITION_INT),
     "LOCAL_POSITION_NED", False),
    ((apm.MAVLINK_MSG_ID_HIL_STATE_QUATERNION, apm.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
      apm.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN), "LOCAL_POSITION_NED", True),
])
def test_message_priority_and_fallbacks(tmp_path, recorded_tlog, scenario_frame, drop, expect, warn):
    path = _filtered(recorded_tlog("synthetic_straight"), tmp_path / "f.tlog", drop)
    if warn:
        with pytest.warns(TelemetryWarning, match="GPS_GLOBAL_ORIGIN"):
            tr = read_truth(path, scenario_frame)
    else:
        tr = _quiet_read(path, scenario_frame)
    assert tr.message == expect
    ts = np.linspace(0, 92, 500)
    P, V = tr.sample(ts)
    Pt, Vt = _truth(trajectories.constant_velocity(), ts)
    if "LOCAL" in expect:  # float32 positions and velocities
        assert np.max(np.abs(P - Pt)) < 1e-3 and np.max(np.abs(V - Vt)) < 1e-3
    else:  # degE7 / mm positions, cm/s velocities: half a quantum, and the velocity
        # reconciliation keeps interpolated velocities within a few cm/s at 10 Hz
        assert np.max(np.abs(P - Pt)) < HALF_DEG_E7_M + 1e-3 and np.max(np.abs(V - Vt)) < 0.03


def test_reconciled_velocities_at_10_hz_in_a_turn(tmp_path, recorded_tlog, scenario_frame):
    # GLOBAL_POSITION_INT only: without reconciling positions with the reported velocities,
    # the Hermite velocity between 0.1 s samples carries 1.5 x 1.1 cm / 0.1 s ~ 0.17 m/s
    drop = (apm.MAVLINK_MSG_ID_HIL_STATE_QUATERNION, apm.MAVLINK_MSG_ID_LOCAL_POSITION_NED)
    tr = _quiet_read(_filtered(recorded_tlog("synthetic_turn"), tmp_path / "g.tlog", drop), scenario_frame)
    assert tr.message == "GLOBAL_POSITION_INT"
    ts = np.linspace(0, 92, 3001)
    P, V = tr.sample(ts)
    Pt, Vt = _truth(trajectories.coordinated_turn(), ts)
    assert np.max(np.abs(P - Pt)) < HALF_DEG_E7_M and np.max(np.abs(V - Vt)) < 0.03


def test_local_positions_about_another_origin_are_not_mixed_in(tmp_path, scenario_frame):
    # a log written about another origin: its LOCAL_POSITION_NED disagrees with our frame
    other = LocalFrame(scenario_frame.lat0_deg + 0.01, scenario_frame.lon0_deg, 300.0)
    syn.write_tlog(tmp_path / "o.tlog", other, trajectories.constant_velocity().states(10.0, 10.0))
    tr = _quiet_read(tmp_path / "o.tlog", scenario_frame)
    assert tr.message == "HIL_STATE_QUATERNION"
    p_other, _ = trajectories.constant_velocity().pos_vel(5.0)
    expect = scenario_frame.geodetic_to_enu(*other.enu_to_geodetic(p_other))
    assert np.allclose(tr.at(5.0).pos_enu, expect, atol=0.02)


# ------------------------------------------------------------------ ArduPilot style
def _copter_truth(tr, ts, boot=35.2):
    """The figure eight at vehicle clock ts, in the track's frame."""
    home = LocalFrame(*syn.CMAC_HOME)
    P, V = _truth(trajectories.figure_eight(), ts - boot)
    P = tr.frame.geodetic_to_enu(*home.enu_to_geodetic(P))
    return P, V


def test_ardupilot_log_gives_a_smooth_consistent_enu_track(recorded_tlog):
    with warnings.catch_warnings():
        warnings.simplefilter("error", TelemetryWarning)
        tr = read_truth(recorded_tlog("ardupilot_copter"), None, origin_from_first_fix=True)
    assert tr.sysid == 1 and tr.message == "GLOBAL_POSITION_INT"  # the GCS (255) is ignored
    dt = np.diff(tr.t)
    assert dt.min() >= 0.25 - 1e-3 and dt.max() <= 1.0 + 1e-3 and dt.std() > 0.1  # irregular 1-4 Hz
    assert np.allclose(tr.pos[0, :2], 0.0, atol=1e-6)          # origin under the first fix
    assert tr.frame.alt0_m == pytest.approx(syn.CMAC_HOME[2])   # z = height above home
    ts = np.linspace(tr.t0, tr.t_end, 3001)
    P, V = tr.sample(ts)
    Pt, Vt = _copter_truth(tr, ts)
    # position: half a degE7 step + time_boot_ms rounding (0.5 ms x speed) + Hermite error;
    # velocity: the Hermite derivative carries ~3 x that position error / shortest interval
    pos_tol = HALF_DEG_E7_M + 0.5e-3 * np.max(np.linalg.norm(tr.vel, axis=1)) + 1e-3
    assert np.max(np.abs(P - Pt)) < pos_tol
    assert np.max(np.abs(V - Vt)) < 3 * pos_tol / dt.min() + 0.005
    # velocities are the derivative of the positions (finite differences), everywhere
    h = 1e-3
    fd = (tr.sample(ts[1:-1] + h)[0] - tr.sample(ts[1:-1] - h)[0]) / (2 * h)
    assert np.max(np.abs(fd - V[1:-1])) < 1e-3
    # no kinks at the samples: left and right velocities agree
    for tk in tr.t[1:-1]:
        _, vv = tr.sample([tk - 1e-9, tk + 1e-9])
        assert np.max(np.abs(vv[0] - vv[1])) < 1e-4


def test_far_away_source_is_warned_about(recorded_tlog, scenario_frame):
    with pytest.warns(TelemetryWarning, match="km from the scenario origin"):
        read_truth(recorded_tlog("ardupilot_copter"), scenario_frame)


def test_several_vehicles_need_eve_sysid(tmp_path):
    path = tmp_path / "two.tlog"
    syn.write_ardupilot_style(path, rng=np.random.default_rng(4), duration_s=20.0, vehicles=(1, 2))
    with pytest.raises(SourceError, match=r"system ids 1, 2.*--eve-sysid"):
        read_truth(path, None, origin_from_first_fix=True)
    with pytest.raises(SourceError, match=r"system id 7 .*1, 2"):
        read_truth(path, None, eve_sysid=7)
    home = LocalFrame(*syn.CMAC_HOME)
    t1 = _quiet_read(path, home, eve_sysid=1)
    t2 = _quiet_read(path, home, eve_sysid=2)
    t = 0.5 * (max(t1.t0, t2.t0) + min(t1.t_end, t2.t_end))
    assert t2.sysid == 2 and np.allclose(t2.at(t).pos_enu - t1.at(t).pos_enu, [50, 0, 0], atol=0.05)


def test_ground_station_only_is_a_source_error(tmp_path, recorded_tlog):
    path = _filtered(recorded_tlog("ardupilot_copter"), tmp_path / "gcs.tlog",
                     keep=lambda r: r[1][8] == 0xFE)  # the GCS's MAVLink 1 heartbeats only
    with pytest.raises(SourceError, match=r"no position message.*sysid 255 \(ground station\)"):
        read_truth(path, None)


# ------------------------------------------------------------------ damaged logs
def test_gap_is_warned_and_refused(tmp_path, recorded_tlog):
    src = recorded_tlog("ardupilot_copter")
    t_of = {}
    for stamp, rec, msgid in walk(src.read_bytes()):
        if msgid == apm.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
            t_of[rec] = struct.unpack("<I", rec[18:22])[0] * 1e-3  # time_boot_ms
    path = _filtered(src, tmp_path / "gap.tlog",
                     keep=lambda r: not (r[1] in t_of and 60.0 < t_of[r[1]] < 70.0))
    with pytest.warns(TelemetryWarning, match=r"1 gap\(s\) longer than max_gap_s = 5 s.*59\.\d\d\.\.70\.\d\d"):
        tr = read_truth(path, None, origin_from_first_fix=True, window="all")
    a, b = tr.gaps[0]
    assert 59.0 < a <= 60.0 and 70.0 <= b < 71.0
    with pytest.raises(SourceError, match="gap"):
        tr.at(65.0)
    P, _ = tr.sample([50.0, 80.0])
    assert np.allclose(P, _copter_truth(tr, np.array([50.0, 80.0]))[0], atol=0.03)
    with pytest.raises(SourceError, match="gap"):
        read_truth(path, None, origin_from_first_fix=True, strict=True, window="all")
    # a longer limit accepts the gap
    assert _quiet_read(path, None, origin_from_first_fix=True, max_gap_s=12.0).covers(65.0)
    # the automatic window is the longer gap-free part (70.x s to the end), and a window
    # across the gap is refused naming the usable ones on either side
    auto = _quiet_read(path, None, origin_from_first_fix=True)
    assert auto.gaps == [] and auto.t0 == b and auto.t_end == tr.t_end
    with pytest.raises(SourceError, match=r"window 50:80 s spans a gap with no position from "
                                          r"59\.\d to 70\.\d s.*--eve-window 35\.\d+:(59|60)\.\d+ "
                                          r"\(sortie 1.*--eve-window 70\.\d+:126\.\d+ \(sortie 1"):
        read_truth(path, None, origin_from_first_fix=True, window="50:80")


def test_truncated_log_drops_the_last_record(tmp_path, recorded_tlog, scenario_frame):
    data = recorded_tlog("synthetic_turn").read_bytes()
    (tmp_path / "t.tlog").write_bytes(data[:-7])
    with pytest.warns(TelemetryWarning, match="truncated"):
        tr = read_truth(tmp_path / "t.tlog", scenario_frame)
    assert len(tr) == 920 and tr.t_end == pytest.approx(91.9)  # the last HIL_STATE_QUATERNION is gone


def test_corrupt_bytes_are_skipped_and_counted(tmp_path, recorded_tlog, scenario_frame):
    data = bytearray(recorded_tlog("synthetic_turn").read_bytes())
    rng = np.random.default_rng(9)
    for start in (50_000, 120_000, 200_000):
        data[start:start + 300] = rng.integers(0, 256, 300, dtype=np.uint8).tobytes()
    (tmp_path / "c.tlog").write_bytes(bytes(data))
    with pytest.warns(TelemetryWarning, match=r"skipped \d+ corrupt bytes.*first at byte"):
        tr = read_truth(tmp_path / "c.tlog", scenario_frame)
    assert 900 < len(tr) < 921 and tr.duration == pytest.approx(92.0)
    # whatever survived is the truth (CRC-checked), to the quantisation
    # float32 where LOCAL_POSITION_NED survived, else degE7 / cm/s
    Pt, Vt = _truth(trajectories.coordinated_turn(), tr.t)
    assert np.max(np.abs(tr.pos - Pt)) < HALF_DEG_E7_M + 1e-3
    assert np.max(np.abs(tr.vel - Vt)) < 0.005 + 1e-3


def test_a_bad_crc_never_becomes_a_wrong_position(tmp_path, recorded_tlog):
    src = recorded_tlog("ardupilot_copter")
    recs = walk(src.read_bytes())
    k = [i for i, r in enumerate(recs) if r[2] == apm.MAVLINK_MSG_ID_GLOBAL_POSITION_INT][40]
    rec = bytearray(recs[k][1])
    rec[8 + 10 + 5] ^= 0x10  # a bit of the latitude
    data = b"".join(r[1] for r in recs[:k]) + bytes(rec) + b"".join(r[1] for r in recs[k + 1:])
    (tmp_path / "crc.tlog").write_bytes(data)
    good = _quiet_read(src, None, origin_from_first_fix=True)
    with pytest.warns(TelemetryWarning, match="1 packet\\(s\\) with a bad CRC"):
        tr = read_truth(tmp_path / "crc.tlog", None, origin_from_first_fix=True)
    assert np.array_equal(np.delete(good.t, 40), tr.t)  # exactly that sample is gone
    # and the others are unchanged (up to the reconciliation, a fraction of a degE7 step)
    assert np.max(np.abs(np.delete(good.pos, 40, axis=0) - tr.pos)) < HALF_DEG_E7_M


def test_zero_velocities_fall_back_to_finite_differences(tmp_path, scenario_frame):
    frame = scenario_frame
    traj = trajectories.figure_eight()
    mav = apm.MAVLink(None, srcSystem=3, srcComponent=1)
    out = b""
    for k in range(61):
        t = 0.5 * k
        p, _ = traj.pos_vel(t)
        lat, lon, alt = frame.enu_to_geodetic(p)
        msg = apm.MAVLink_global_position_int_message(int(t * 1e3), int(round(float(lat) * 1e7)),
                                                      int(round(float(lon) * 1e7)), int(round(float(alt) * 1e3)),
                                                      0, 0, 0, 0, 65535)
        out += struct.pack(">Q", int(t * 1e6)) + bytes(msg.pack(mav))
        mav.seq = (mav.seq + 1) % 256
    (tmp_path / "z.tlog").write_bytes(out)
    with pytest.warns(TelemetryWarning, match="velocities are all zero"):
        tr = read_truth(tmp_path / "z.tlog", frame)
    _, Vt = _truth(traj, tr.t[5:-5])
    assert np.max(np.abs(tr.vel[5:-5] - Vt)) < 0.2  # finite differences at 2 Hz


def test_duplicate_time_stamps_are_dropped_with_a_warning(tmp_path, recorded_tlog, scenario_frame):
    recs = walk(recorded_tlog("synthetic_straight").read_bytes())
    data = b"".join(r[1] for r in recs[:3000]) + b"".join(r[1] for r in recs[2000:])  # replayed stretch
    (tmp_path / "d.tlog").write_bytes(data)
    with pytest.warns(TelemetryWarning, match="did not increase"):
        tr = read_truth(tmp_path / "d.tlog", scenario_frame)
    assert np.all(np.diff(tr.t) > 0) and len(tr) == 921


# ------------------------------------------------------------------ non-finite samples
def _local_log(path, frame, n=120, nan_at=(), field="x"):
    """A LOCAL_POSITION_NED-only log at 10 Hz (the float message, as PX4 sends before its
    EKF converges): the samples ``nan_at`` carry NaN in ``field``."""
    traj = trajectories.constant_velocity()
    mav = apm.MAVLink(None, srcSystem=1, srcComponent=1)
    out = b""
    for k in range(n):
        t = 0.1 * k
        p, v = traj.pos_vel(t)
        f = dict(x=p[1], y=p[0], z=-p[2], vx=v[1], vy=v[0], vz=-v[2])
        if k in nan_at:
            f[field] = float("nan")
        m = apm.MAVLink_local_position_ned_message(int(round(t * 1e3)), **f)
        out += struct.pack(">Q", int(t * 1e6)) + bytes(m.pack(mav))
    path.write_bytes(out)
    return path


@pytest.mark.parametrize("nan_at, field", [((0,), "x"), ((0, 1, 2, 60), "vz"), ((119,), "y")])
def test_non_finite_samples_are_dropped_with_one_warning(tmp_path, scenario_frame, nan_at, field):
    """A NaN sample (the first one included) is dropped like any bad sample: the track is
    the one of the log without those records, and one warning counts them."""
    bad = _local_log(tmp_path / "nan.tlog", scenario_frame, nan_at=nan_at, field=field)
    recs = walk(bad.read_bytes())
    clean = tmp_path / "clean.tlog"
    clean.write_bytes(b"".join(r[1] for k, r in enumerate(recs) if k not in nan_at))
    with pytest.warns(TelemetryWarning) as got:
        tr = read_truth(bad, scenario_frame, window="all")
    with pytest.warns(TelemetryWarning):
        ref = read_truth(clean, scenario_frame, window="all")
    assert np.array_equal(tr.t, ref.t) and np.array_equal(tr.pos, ref.pos)
    assert np.array_equal(tr.vel, ref.vel) and len(tr) == 120 - len(nan_at)
    lines = [str(w.message) for w in got if "not finite" in str(w.message)]
    assert len(lines) == 1, lines
    assert f"{len(nan_at)} of 120 LOCAL_POSITION_NED" in lines[0]
    assert f"first at t = {0.1 * nan_at[0]:.3f} s" in lines[0]


def test_a_nan_local_position_leaves_our_own_log_unchanged(tmp_path, recorded_tlog, scenario_frame):
    """In our own log (three position messages) a NaN LOCAL_POSITION_NED sample is dropped:
    the geodetic track is still refined by the float local positions at the other instants."""
    recs = walk(recorded_tlog("synthetic_straight").read_bytes())
    mav = apm.MAVLink(None)
    mav.robust_parsing = True
    k = next(i for i, r in enumerate(recs) if r[2] == apm.MAVLINK_MSG_ID_LOCAL_POSITION_NED)
    m = mav.decode(bytearray(recs[k][1][8:]))
    m.x = float("nan")
    enc = apm.MAVLink(None, srcSystem=m.get_srcSystem(), srcComponent=m.get_srcComponent())
    data = [r[1] for r in recs]
    data[k] = recs[k][1][:8] + bytes(m.pack(enc))
    (tmp_path / "n.tlog").write_bytes(b"".join(data))
    ref = _quiet_read(recorded_tlog("synthetic_straight"), scenario_frame)
    with pytest.warns(TelemetryWarning, match="1 of 921 LOCAL_POSITION_NED"):
        tr = read_truth(tmp_path / "n.tlog", scenario_frame)
    assert tr.message == ref.message == "HIL_STATE_QUATERNION+LOCAL_POSITION_NED"
    assert np.array_equal(tr.t, ref.t)
    i = int(np.argmin(np.abs(ref.t - m.time_boot_ms * 1e-3)))
    keep = np.arange(len(ref)) != i       # the instant without its float position
    assert np.max(np.abs(tr.pos[keep] - ref.pos[keep])) < 1e-6
    assert np.linalg.norm(tr.pos[i] - ref.pos[i]) < 0.02     # the degE7 fix there


@pytest.mark.parametrize("nan_at, match", [(range(120), "all 120 of its position samples"),
                                           (range(119), "only 1 usable")])
def test_nothing_usable_left_is_one_clear_error(tmp_path, scenario_frame, nan_at, match):
    bad = _local_log(tmp_path / "nan.tlog", scenario_frame, nan_at=set(nan_at))
    with pytest.raises(SourceError, match=match) as ei:
        read_truth(bad, scenario_frame, window="all")
    assert "not finite" in str(ei.value) or "non-finite" in str(ei.value)


@pytest.mark.parametrize("content, match", [
    (b"", "no MAVLink packet"),
    (bytes(range(256)) * 40, "no MAVLink packet"),
])
def test_not_a_telemetry_log(tmp_path, content, match):
    (tmp_path / "x.tlog").write_bytes(content)
    with pytest.raises(SourceError, match=match):
        read_truth(tmp_path / "x.tlog", None)


def test_missing_file_and_nonsense_source():
    with pytest.raises(SourceError, match="no such file"):
        read_truth("/nonexistent/flight.tlog", None)
    with pytest.raises(SourceError, match="connection string"):
        read_truth("banana", None)
