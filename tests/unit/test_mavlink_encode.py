"""Round trips TruthState -> MAVLink 2 bytes -> pymavlink's own parser -> back, per field.

Each field must come back within its quantisation (degE7, mm, cm/s, mG, float32),
and the NED (MAVLink) / ENU (ISJC) mapping must hold (north = ENU y, down = -ENU z).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common

from isjc_cosim.errors import InputError
from isjc_cosim.frames import LocalFrame
from isjc_cosim.mavlink.encode import (EPOCH_US, G0, TruthEncoder, decode_state, euler_to_quaternion,
                                       mav_type_id, quaternion_to_euler)
from isjc_cosim.truth import TruthState

R_EARTH_MAX = 6.40e6          # > any WGS-84 radius of curvature [m]
DEG_E7_M = 1e-7 * math.pi / 180 * R_EARTH_MAX   # metres per degE7 step, upper bound
F32 = 2.0 ** -23


def _random_state(rng, t):
    return TruthState(
        t_s=t, pos_enu=rng.uniform([-5e3, -5e3, 0.0], [5e3, 5e3, 3e3]),
        vel_enu=rng.uniform(-100, 100, 3), roll_rad=rng.uniform(-1.2, 1.2),
        pitch_rad=rng.uniform(-1.2, 1.2), yaw_rad=rng.uniform(-math.pi, math.pi),
        rates_rps=rng.uniform(-2, 2, 3), accel_body_mps2=rng.uniform(-30, 30, 3),
        airspeed_mps=rng.uniform(10, 90))


def _parse(packets):
    mav = common.MAVLink(None)
    out = []
    for p in packets:
        assert p[0] == common.PROTOCOL_MARKER_V2  # MAVLink 2 on the wire
        msgs = mav.parse_buffer(bytearray(p))
        assert msgs and len(msgs) == 1 and msgs[0].get_type() != "BAD_DATA"
        out.append(msgs[0])
    return {m.get_type(): m for m in out}, out


@pytest.fixture
def frame(scenario_frame):
    return scenario_frame


def test_fields_round_trip_within_quantisation(frame):
    rng = np.random.default_rng(11)
    enc = TruthEncoder(frame, sysid=7, compid=3)
    for k in range(200):
        s = _random_state(rng, 0.1 * k + rng.uniform(0, 0.05))
        m, _ = _parse(enc.encode(s))
        gpi, lpn, att, hil, gps = (m["GLOBAL_POSITION_INT"], m["LOCAL_POSITION_NED"], m["ATTITUDE"],
                                   m["HIL_STATE_QUATERNION"], m["GPS_RAW_INT"])
        assert gpi.get_srcSystem() == 7 and gpi.get_srcComponent() == 3
        # geodetic fields: back to ENU through the same frame, within half a quantum
        for msg in (gpi, hil, gps):
            p = frame.geodetic_to_enu(msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3)
            d = p - s.pos_enu
            assert abs(d[0]) <= 0.5 * DEG_E7_M + 1e-4 and abs(d[1]) <= 0.5 * DEG_E7_M + 1e-4
            assert abs(d[2]) <= 0.5e-3 + 1e-4
        # relative_alt is the altitude above the origin's, in mm
        assert abs(gpi.relative_alt - (gpi.alt - frame.alt0_m * 1e3)) <= 1
        # velocities: NED cm/s; north = ENU y, east = ENU x, down = -ENU z
        vn, ve, vu = s.vel_enu[1], s.vel_enu[0], s.vel_enu[2]
        for msg in (gpi, hil):
            assert abs(msg.vx / 100 - vn) <= 0.005 + 1e-9
            assert abs(msg.vy / 100 - ve) <= 0.005 + 1e-9
            assert abs(msg.vz / 100 + vu) <= 0.005 + 1e-9
        assert abs(gps.vel / 100 - math.hypot(vn, ve)) <= 0.005 + 1e-9
        assert abs(((gps.cog / 100 - math.degrees(math.atan2(ve, vn))) + 180) % 360 - 180) <= 0.006
        # LOCAL_POSITION_NED about the scenario origin: float32
        ned = np.array([s.pos_enu[1], s.pos_enu[0], -s.pos_enu[2]])
        assert np.allclose([lpn.x, lpn.y, lpn.z], ned, rtol=F32, atol=1e-6)
        assert np.allclose([lpn.vx, lpn.vy, lpn.vz], [vn, ve, -vu], rtol=F32, atol=1e-6)
        # attitude: float32; quaternion: unit norm, same Euler angles
        assert np.allclose([att.roll, att.pitch, att.yaw], [s.roll_rad, s.pitch_rad, s.yaw_rad],
                           rtol=F32, atol=1e-7)
        assert np.allclose([att.rollspeed, att.pitchspeed, att.yawspeed], s.rates_rps, rtol=F32, atol=1e-7)
        q = np.array(hil.attitude_quaternion)
        assert abs(np.linalg.norm(q) - 1) < 1e-6
        assert np.allclose(quaternion_to_euler(q), [s.roll_rad, s.pitch_rad, s.yaw_rad], atol=2e-6)
        assert abs(((gpi.hdg / 100 - math.degrees(s.yaw_rad)) + 180) % 360 - 180) <= 0.006
        # specific force in mG, airspeeds in cm/s (indicated <= true below the ISA datum)
        assert np.all(np.abs(np.array([hil.xacc, hil.yacc, hil.zacc]) * G0 / 1e3 - s.accel_body_mps2)
                      <= 0.5 * G0 / 1e3 + 1e-9)
        assert abs(hil.true_airspeed / 100 - s.airspeed_mps) <= 0.005 + 1e-9
        assert hil.ind_airspeed <= hil.true_airspeed
        # time stamps: simulation time is time since boot
        assert gpi.time_boot_ms == round(s.t_s * 1e3) and hil.time_usec == round(s.t_s * 1e6)
        # our decoder gives back the state within the same quantisation
        back = decode_state(hil, frame)
        assert np.all(np.abs(back.pos_enu - s.pos_enu) <= [0.5 * DEG_E7_M + 1e-4] * 2 + [6e-4])
        assert np.all(np.abs(back.vel_enu - s.vel_enu) <= 0.005 + 1e-9)
        assert abs(back.t_s - s.t_s) <= 0.5e-6
        assert np.allclose([back.roll_rad, back.pitch_rad, back.yaw_rad],
                           [s.roll_rad, s.pitch_rad, s.yaw_rad], atol=2e-6)


def test_heartbeat_system_time_and_origin_once_per_second(frame):
    enc = TruthEncoder(frame, mav_type="QUADROTOR")
    kinds = []
    for k in range(31):  # 0 .. 3.0 s at 10 Hz
        s = TruthState(t_s=k / 10, pos_enu=np.array([1.0, 2.0, 3.0]), vel_enu=np.zeros(3))
        m, msgs = _parse(enc.encode(s))
        kinds += [x.get_type() for x in msgs]
        if "SYSTEM_TIME" in m:
            assert m["SYSTEM_TIME"].time_unix_usec == EPOCH_US + round(k / 10 * 1e6)
            assert m["HEARTBEAT"].type == common.MAV_TYPE_QUADROTOR
            o = m["GPS_GLOBAL_ORIGIN"]
            assert (o.latitude, o.longitude, o.altitude) == (
                round(frame.lat0_deg * 1e7), round(frame.lon0_deg * 1e7), round(frame.alt0_m * 1e3))
    assert kinds.count("HEARTBEAT") == 4 and kinds.count("SYSTEM_TIME") == 4
    assert kinds.count("GLOBAL_POSITION_INT") == 31 and kinds.count("HIL_STATE_QUATERNION") == 31
    # unknown attitude: no ATTITUDE message, NaN quaternion, heading = course (unknown at rest)
    assert kinds.count("ATTITUDE") == 0
    assert m["GLOBAL_POSITION_INT"].hdg == 65535
    assert np.all(np.isnan(m["HIL_STATE_QUATERNION"].attitude_quaternion))


def test_sequence_numbers_and_default_fixed_wing(frame):
    enc = TruthEncoder(frame)
    packets = enc.encode(TruthState(t_s=0.0, pos_enu=np.zeros(3), vel_enu=np.array([20.0, 0, 0])))
    assert [p[4] for p in packets] == list(range(len(packets)))  # MAVLink 2 seq byte
    m, _ = _parse(packets)
    assert m["HEARTBEAT"].type == common.MAV_TYPE_FIXED_WING
    assert m["GLOBAL_POSITION_INT"].hdg == 9000  # moving east, attitude unknown: course 90 deg


@pytest.mark.parametrize("mav_type, firmware_mode", [("FIXED_WING", "AUTO"), ("QUADROTOR", "AUTO"),
                                                      ("HEXAROTOR", "AUTO")])
def test_heartbeat_is_an_ardupilot_vehicle_in_auto(frame, mav_type, firmware_mode):
    """pymavlink's mode_string_v10 (what MAVProxy and the reader print) names the mode from
    ArduPlane's or ArduCopter's table: AUTO, armed, custom mode flag set."""
    from pymavlink import mavutil

    enc = TruthEncoder(frame, mav_type=mav_type)
    m, _ = _parse(enc.encode(TruthState(t_s=0.0, pos_enu=np.zeros(3), vel_enu=np.zeros(3))))
    hb = m["HEARTBEAT"]
    assert hb.autopilot == common.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert hb.base_mode & common.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert hb.base_mode & common.MAV_MODE_FLAG_SAFETY_ARMED
    assert mavutil.mode_string_v10(hb) == firmware_mode
    # and the number is the firmware's own: ArduPlane AUTO = 10, ArduCopter AUTO = 3
    table = mavutil.mode_mapping_bynumber(hb.type)
    assert table[hb.custom_mode] == firmware_mode


def test_quaternion_euler_inverse():
    rng = np.random.default_rng(3)
    for _ in range(500):
        e = rng.uniform([-math.pi, -1.5, -math.pi], [math.pi, 1.5, math.pi])
        q = euler_to_quaternion(*e)
        assert abs(np.linalg.norm(q) - 1) < 1e-12
        assert np.allclose(quaternion_to_euler(q), e, atol=1e-9)


def test_bad_input_is_an_input_error(frame):
    enc = TruthEncoder(frame)
    with pytest.raises(InputError, match="vx"):
        enc.encode(TruthState(t_s=0.0, pos_enu=np.zeros(3), vel_enu=np.array([0.0, 400.0, 0.0])))
    with pytest.raises(InputError, match="t_s"):
        enc.encode(TruthState(t_s=-1.0, pos_enu=np.zeros(3), vel_enu=np.zeros(3)))
    with pytest.raises(InputError, match="pos_enu"):
        enc.encode(TruthState(t_s=0.0, pos_enu=np.array([np.nan, 0, 0]), vel_enu=np.zeros(3)))
    with pytest.raises(InputError, match="MAV_TYPE"):
        mav_type_id("HOVERBOARD")
    assert mav_type_id("MAV_TYPE_QUADROTOR") == mav_type_id("quadrotor") == 2
    with pytest.raises(InputError):
        TruthEncoder(LocalFrame(0, 0, 0), sysid=0)


def test_packets_are_the_bytes_pymavlink_packs(frame):
    """The encoder frames its packets itself; pymavlink's ``msg.pack`` of the same
    messages (its payload packing, zero truncation, header and CRC) gives the same bytes,
    over states with and without attitude, airspeed and acceleration, and with the
    sequence number wrapping past 255."""
    rng = np.random.default_rng(3)
    home = (frame.lat0_deg + 2e-3, frame.lon0_deg - 1e-3, frame.alt0_m + 12.0)
    ours, theirs = TruthEncoder(frame, home=home, sysid=7, compid=3), \
        TruthEncoder(frame, home=home, sysid=7, compid=3)
    n = 0
    for k in range(80):
        st = _random_state(rng, 0.45 * k)
        if k % 5 == 0:       # no attitude: no ATTITUDE message, NaN quaternion
            st = TruthState(t_s=st.t_s, pos_enu=st.pos_enu, vel_enu=st.vel_enu)
        elif k % 7 == 0:     # at rest: zero bytes at the end of payloads are cut
            st = TruthState(t_s=st.t_s, pos_enu=st.pos_enu, vel_enu=np.zeros(3),
                            roll_rad=0.0, pitch_rad=0.0, yaw_rad=0.0, rates_rps=np.zeros(3),
                            accel_body_mps2=np.zeros(3), airspeed_mps=0.0)
        got = ours.encode(st)
        want = [theirs.pack(msg) for msg in theirs.messages(st)]
        assert got == want
        n += len(got)
    assert n > 256


def test_crc_is_pymavlinks_x25():
    from pymavlink.generator.mavcrc import x25crc

    from isjc_cosim.mavlink.encode import x25_crc
    rng = np.random.default_rng(5)
    for size in (0, 1, 2, 3, 17, 64, 255, 280):
        for _ in range(20):
            data = rng.integers(0, 256, size, dtype=np.uint8).tobytes()
            assert x25_crc(data) == x25crc(data).crc
