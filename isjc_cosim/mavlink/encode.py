"""TruthState <-> MAVLink 2 messages (``common`` dialect), units and frames.

The ISJC side is ENU about the scenario origin; MAVLink is NED and geodetic
(docs/architecture.md).  One recorded state becomes (MAVLink ``common`` field units):

=======================  ==========================================================
HEARTBEAT                MAV_TYPE of the aircraft, autopilot ARDUPILOTMEGA and the
                         ArduPilot firmware's AUTO custom mode (:func:`ardupilot_mode`),
                         armed, once per second of simulation time
SYSTEM_TIME              ``time_unix_usec`` = :data:`EPOCH_US` + t, once per second
GPS_GLOBAL_ORIGIN        the scenario origin (degE7, mm), once per second: the origin
                         of LOCAL_POSITION_NED, so the log describes itself
GPS_RAW_INT              truth fix (fix_type 3D), so ground stations and ``mavtogpx``
                         see a GPS lock; lat/lon degE7, alt mm MSL, vel/cog cm/s, cdeg
HOME_POSITION            the plan's home (default: the scenario origin), once per second
GLOBAL_POSITION_INT      lat/lon degE7, alt mm MSL, ``relative_alt`` mm above home,
                         vx/vy/vz cm/s NED, hdg cdeg
LOCAL_POSITION_NED       x/y/z m, vx/vy/vz m/s NED about the scenario origin (float32)
ATTITUDE                 roll/pitch/yaw rad, body rates rad/s (only when known)
HIL_STATE_QUATERNION     the whole truth: quaternion, rates, lat/lon/alt, velocity,
                         airspeeds cm/s, specific force mG (``time_usec`` = t in us)
=======================  ==========================================================

Time stamps: ``time_boot_ms`` = round(1000 t_s) and ``time_usec`` = round(1e6 t_s):
simulation time is "time since boot".  We import ``pymavlink.dialects.v20.common``
directly and never set ``MAVLINK20`` or call ``mavutil.set_dialect`` (no global state).
"""

from __future__ import annotations

import binascii
import inspect
import math
import operator
import struct

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from ..errors import InputError
from ..frames import LocalFrame, enu_to_ned, ned_to_enu
from ..truth import TruthState

#: Fixed epoch of simulation time t = 0 (2022-05-22T00:00:00Z, the week of ICASSP 2022),
#: used for SYSTEM_TIME and the 8-byte .tlog record stamps, so that the same flight
#: always gives the same bytes.
EPOCH_US = 1_653_177_600 * 1_000_000

G0 = 9.80665  # standard gravity [m/s^2], 1 mG = G0 / 1000

_INT16 = 32767
_UINT16_MAX = 65535

#: the position-carrying messages the reader understands, best first
POSITION_MESSAGES = ("HIL_STATE_QUATERNION", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED")


def mav_type_id(mav_type: str | int) -> int:
    """``"FIXED_WING"`` / ``"MAV_TYPE_QUADROTOR"`` / 1 -> the MAV_TYPE enum value."""
    if isinstance(mav_type, (int, np.integer)):
        value = int(mav_type)
        if value not in mavlink2.enums["MAV_TYPE"]:
            raise InputError(f"unknown MAV_TYPE {value}", key="mav_type")
        return value
    name = str(mav_type).upper()
    if not name.startswith("MAV_TYPE_"):
        name = "MAV_TYPE_" + name
    value = getattr(mavlink2, name, None)
    if not isinstance(value, int) or name.endswith("_ENUM_END"):
        known = ", ".join(e.name[9:] for k, e in mavlink2.enums["MAV_TYPE"].items()
                          if not e.name.endswith("ENUM_END"))
        raise InputError(f"unknown MAV_TYPE '{mav_type}' (expected one of {known})", key="mav_type")
    return value


#: ArduPilot's AUTO custom mode by firmware: ArduCopter ``Mode::Number::AUTO`` = 3,
#: ArduPlane ``Mode::Number::AUTO`` = 10, Rover 10, ArduSub 3 (pymavlink's
#: ``mode_mapping_acm`` / ``_apm`` / ``_rover`` / ``_sub`` name them)
_AUTO_MODE = {"copter": 3, "plane": 10, "rover": 10, "sub": 3}


def _firmware(mav_type: int) -> str:
    """The ArduPilot firmware that flies a MAV_TYPE (as pymavlink's ``mode_mapping_bynumber``)."""
    m = mavlink2
    if mav_type in (m.MAV_TYPE_QUADROTOR, m.MAV_TYPE_HEXAROTOR, m.MAV_TYPE_OCTOROTOR,
                    m.MAV_TYPE_TRICOPTER, m.MAV_TYPE_COAXIAL, m.MAV_TYPE_HELICOPTER,
                    m.MAV_TYPE_DODECAROTOR, m.MAV_TYPE_DECAROTOR):
        return "copter"
    if mav_type in (m.MAV_TYPE_GROUND_ROVER, m.MAV_TYPE_SURFACE_BOAT):
        return "rover"
    if mav_type == m.MAV_TYPE_SUBMARINE:
        return "sub"
    return "plane"


def ardupilot_mode(mav_type: str | int) -> tuple[int, int]:
    """(base_mode, custom_mode) of an armed ArduPilot vehicle flying its mission in AUTO:
    the custom-mode flag set, so that ground stations (MAVProxy, QGC) name the mode."""
    m = mavlink2
    base = (m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | m.MAV_MODE_FLAG_SAFETY_ARMED
            | m.MAV_MODE_FLAG_STABILIZE_ENABLED | m.MAV_MODE_FLAG_GUIDED_ENABLED
            | m.MAV_MODE_FLAG_AUTO_ENABLED)
    return base, _AUTO_MODE[_firmware(mav_type_id(mav_type))]


def euler_to_quaternion(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Aerospace ZYX Euler angles [rad] -> unit quaternion (w, x, y, z), body to NED."""
    return np.array(_quaternion(roll, pitch, yaw))


def _quaternion(roll: float, pitch: float, yaw: float) -> list:
    """:func:`euler_to_quaternion` as a list of floats."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return [cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy]


def quaternion_to_euler(q) -> tuple[float, float, float]:
    """Unit quaternion (w, x, y, z) -> (roll, pitch, yaw) [rad], inverse of the above."""
    w, x, y, z = (float(v) for v in q)
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def isa_density(alt_msl_m: float) -> float:
    """ISA troposphere air density [kg/m^3] (for indicated airspeed from true airspeed)."""
    return 1.225 * (1.0 - 2.25577e-5 * alt_msl_m) ** 4.2559


def _round(x: float, what: str, lo: int, hi: int) -> int:
    v = int(round(float(x)))
    if not lo <= v <= hi:
        raise InputError(f"{what} = {x} does not fit the MAVLink field [{lo}, {hi}]", key=what)
    return v


def _cms(v_mps: float, what: str) -> int:
    return _round(100.0 * v_mps, what, -_INT16, _INT16)


def _nan0(x: float) -> float:
    return 0.0 if not math.isfinite(x) else float(x)


def _cdeg(angle_rad: float) -> int:
    """Heading/course in centi-degrees 0..35999, UINT16_MAX if unknown."""
    if not math.isfinite(angle_rad):
        return _UINT16_MAX
    return int(round(math.degrees(angle_rad) % 360.0 * 100.0)) % 36000


class TruthEncoder:
    """Turns :class:`TruthState` samples into MAVLink 2 packets (bytes).

    Parameters
    ----------
    frame : LocalFrame
        Scenario origin; ENU positions are converted to geodetic through it.
    sysid, compid : int
        MAVLink system and component id of the E-UAV.
    mav_type : str or int
        HEARTBEAT type (``"FIXED_WING"``, ``"QUADROTOR"``, ...).
    home : (lat, lon, alt MSL), optional
        The vehicle's home (a flight plan's row 0): HOME_POSITION, and the zero of
        ``relative_alt``, as an autopilot reports them.  Default: the scenario origin.
    """

    def __init__(self, frame: LocalFrame, *, sysid: int = 1, compid: int = 1,
                 mav_type: str | int = "FIXED_WING", home=None):
        self.frame = frame
        home = (frame.lat0_deg, frame.lon0_deg, frame.alt0_m) if home is None else home
        self.home = tuple(float(v) for v in home)
        if len(self.home) != 3 or not all(map(math.isfinite, self.home)):
            raise InputError(f"home must be three finite numbers (lat, lon, alt), got {home!r}",
                             key="home")
        self.mav_type = mav_type_id(mav_type)
        self._base_mode, self._custom_mode = ardupilot_mode(self.mav_type)
        if not (1 <= int(sysid) <= 255 and 0 <= int(compid) <= 255):
            raise InputError(f"MAVLink ids out of range (sysid {sysid}, compid {compid})", key="sysid")
        self.mav = mavlink2.MAVLink(None, srcSystem=int(sysid), srcComponent=int(compid))
        self._last_second: int | None = None
        # the once-a-second messages' fixed fields
        self._origin = (int(round(frame.lat0_deg * 1e7)), int(round(frame.lon0_deg * 1e7)),
                        int(round(frame.alt0_m * 1e3)))
        h_lat, h_lon, h_alt = self.home
        h_enu = frame.geodetic_to_enu(h_lat, h_lon, h_alt)
        self._home_fields = (int(round(h_lat * 1e7)), int(round(h_lon * 1e7)), int(round(h_alt * 1e3)),
                             float(h_enu[1]), float(h_enu[0]), float(-h_enu[2]), [1.0, 0.0, 0.0, 0.0],
                             0.0, 0.0, 0.0)

    def messages(self, state: TruthState) -> list:
        """The MAVLink messages of one state (HEARTBEAT / SYSTEM_TIME once per second)."""
        return [cls(*args) for cls, args in self._contents(state)]

    def _contents(self, state: TruthState) -> list:
        """(pymavlink message class, its constructor's arguments) for each message of one
        state: what :meth:`messages` builds and :meth:`encode` packs."""
        m = mavlink2
        t = float(state.t_s)
        if not math.isfinite(t) or t < 0 or t * 1000 > 2**32 - 1:
            raise InputError(f"simulation time t_s = {t} must be in [0, 49 days)", key="t_s")
        t_ms, t_us = int(round(t * 1e3)), int(round(t * 1e6))
        pos = np.asarray(state.pos_enu, dtype=float)
        vel = np.asarray(state.vel_enu, dtype=float)
        if pos.shape != (3,) or vel.shape != (3,):
            raise InputError(f"state at t = {t} s needs finite pos_enu and vel_enu (3,)", key="pos_enu")
        pe, pn, pu = pos.tolist()          # NED is (north, east, -up) of ENU
        ve, vn, vu = vel.tolist()
        if not all(map(math.isfinite, (pe, pn, pu, ve, vn, vu))):
            raise InputError(f"state at t = {t} s needs finite pos_enu and vel_enu (3,)", key="pos_enu")
        lat, lon, alt = self.frame.enu_to_geodetic(pos)
        lat_e7 = _round(float(lat) * 1e7, "lat", -900_000_000, 900_000_000)
        lon_e7 = _round(float(lon) * 1e7, "lon", -1_800_000_000, 1_800_000_000)
        alt_mm = _round(float(alt) * 1e3, "alt", -2**31, 2**31 - 1)
        rel_mm = _round((float(alt) - self.home[2]) * 1e3, "relative_alt", -2**31, 2**31 - 1)
        pd, vd = -pu, -vu
        vn_c, ve_c, vd_c = _cms(vn, "vx"), _cms(ve, "vy"), _cms(vd, "vz")
        roll, pitch, yaw = float(state.roll_rad), float(state.pitch_rad), float(state.yaw_rad)
        att_known = math.isfinite(roll) and math.isfinite(pitch) and math.isfinite(yaw)
        rates = np.asarray(state.rates_rps, dtype=float).tolist()
        gspeed = math.hypot(vn, ve)
        course = math.atan2(ve, vn) if gspeed > 0 else float("nan")

        out = []
        second = int(t)
        if second != self._last_second:
            self._last_second = second
            out.append((m.MAVLink_heartbeat_message, (
                self.mav_type, m.MAV_AUTOPILOT_ARDUPILOTMEGA, self._base_mode,
                self._custom_mode, m.MAV_STATE_ACTIVE, 3)))
            out.append((m.MAVLink_system_time_message, (EPOCH_US + t_us, t_ms)))
            out.append((m.MAVLink_gps_global_origin_message, self._origin + (t_us,)))
            out.append((m.MAVLink_home_position_message, self._home_fields + (t_us,)))
        out.append((m.MAVLink_gps_raw_int_message, (
            t_us, m.GPS_FIX_TYPE_3D_FIX, lat_e7, lon_e7, alt_mm, 100, 100,
            _round(100 * gspeed, "vel", 0, _UINT16_MAX - 1), _cdeg(course), 255)))
        out.append((m.MAVLink_global_position_int_message, (
            t_ms, lat_e7, lon_e7, alt_mm, rel_mm, vn_c, ve_c, vd_c,
            _cdeg(yaw if att_known else course))))
        out.append((m.MAVLink_local_position_ned_message, (t_ms, pn, pe, pd, vn, ve, vd)))
        if att_known:
            out.append((m.MAVLink_attitude_message, (t_ms, roll, pitch, yaw, *rates)))
        quat = _quaternion(roll, pitch, yaw) if att_known else [math.nan] * 4
        tas = float(state.airspeed_mps)
        tas_c = _round(100 * tas, "true_airspeed", 0, _UINT16_MAX) if math.isfinite(tas) else 0
        ias_c = (_round(100 * tas * math.sqrt(isa_density(float(alt)) / 1.225), "ind_airspeed", 0, _UINT16_MAX)
                 if math.isfinite(tas) else 0)
        acc = [_round(_nan0(a) / G0 * 1e3, "acc", -_INT16, _INT16)
               for a in np.asarray(state.accel_body_mps2, dtype=float).tolist()]
        out.append((m.MAVLink_hil_state_quaternion_message, (
            t_us, quat, *rates, lat_e7, lon_e7, alt_mm, vn_c, ve_c, vd_c, ias_c, tas_c, *acc)))
        return out

    def pack(self, msg) -> bytes:
        """One pymavlink message -> MAVLink 2 packet bytes (sequence number advances)."""
        buf = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        return bytes(buf)

    def encode(self, state: TruthState) -> list[bytes]:
        """One state -> its packets, in order: the bytes pymavlink's ``msg.pack`` gives
        for :meth:`messages`, framed here without building the message objects."""
        mav = self.mav
        src, comp, seq = mav.srcSystem, mav.srcComponent, mav.seq
        out = []
        for cls, args in self._contents(state):
            out.append(_frame(cls, args, seq, src, comp))
            seq = (seq + 1) % 256
        mav.seq = seq
        return out


# ------------------------------------------------------------------ framing
#: MAVLink 2 header after the magic byte: len, incompat, compat, seq, sysid, compid, msgid (24 bit)
_HEADER = struct.Struct("<BBBBBBHB")
_CRC = struct.Struct("<H")
#: bit reversal of a byte: the X.25 CRC (reflected CCITT polynomial) is the mirror image
#: of binascii's non-reflected CRC-CCITT of the mirrored bytes
_REV8 = bytes(int(f"{i:08b}"[::-1], 2) for i in range(256))


def x25_crc(data: bytes) -> int:
    """MAVLink's CRC-16/MCRF4XX (X.25, init 0xFFFF) of ``data``, as pymavlink's
    :class:`~pymavlink.generator.mavcrc.x25crc` computes it, in C through binascii."""
    r = binascii.crc_hqx(data.translate(_REV8), 0xFFFF)
    return (_REV8[r & 0xFF] << 8) | _REV8[r >> 8]


class _Layout:
    """The wire layout of one pymavlink message class, read off its own definition:
    constructor arguments (defaults for the extension fields) -> payload bytes."""

    def __init__(self, cls):
        params = list(inspect.signature(cls.__init__).parameters.values())[1:]
        if [p.name for p in params] != list(cls.fieldnames):
            raise TypeError(f"{cls.__name__}: constructor arguments are not its fields")
        self.defaults = tuple(p.default for p in params)
        where = {name: i for i, name in enumerate(cls.fieldnames)}
        self.order = [(where[name], n) for name, n in zip(cls.ordered_fieldnames, cls.array_lengths)]
        self.plain = all(n == 0 for _, n in self.order)
        index = [i for i, _ in self.order]
        self.wire = (operator.itemgetter(*index) if len(index) > 1
                     else lambda args, i=index[0]: (args[i],))
        self.struct = cls.unpacker
        self.msgid, self.crc_extra = cls.id, bytes([cls.crc_extra])

    def payload(self, args) -> bytes:
        if len(args) < len(self.defaults):
            args = tuple(args) + self.defaults[len(args):]
        if self.plain:
            return self.struct.pack(*self.wire(args))
        flat = []
        for i, n in self.order:
            if n:
                flat.extend(args[i][:n])
            else:
                flat.append(args[i])
        return self.struct.pack(*flat)


_LAYOUTS: dict = {}


def _frame(cls, args, seq: int, sysid: int, compid: int) -> bytes:
    """A MAVLink 2 packet of ``cls(*args)``, unsigned, with its payload's trailing zero
    bytes cut (at least one byte kept), as pymavlink's ``MAVLink_message._pack`` frames it."""
    lay = _LAYOUTS.get(cls)
    if lay is None:
        lay = _LAYOUTS[cls] = _Layout(cls)
    payload = lay.payload(args).rstrip(b"\0") or b"\0"
    body = _HEADER.pack(len(payload), 0, 0, seq, sysid, compid, lay.msgid & 0xFFFF,
                        lay.msgid >> 16) + payload
    r = binascii.crc_hqx((body + lay.crc_extra).translate(_REV8), 0xFFFF)   # x25_crc inline
    return b"\xfd" + body + bytes((_REV8[r >> 8], _REV8[r & 0xFF]))


# ------------------------------------------------------------------ decoding
def _geodetic_fix(frame: LocalFrame, msg) -> tuple[np.ndarray, np.ndarray]:
    """ENU position and velocity of a message with lat/lon degE7, alt mm, vx/vy/vz cm/s NED."""
    pos = frame.geodetic_to_enu(msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3)
    vel = ned_to_enu(np.array([msg.vx, msg.vy, msg.vz], dtype=float) * 1e-2)
    return pos, vel


def decode_position(msg, frame: LocalFrame, *, local_origin: LocalFrame | None = None):
    """A position message -> (t_s, pos_enu, vel_enu, extras dict) in ``frame``.

    ``HIL_STATE_QUATERNION`` and ``GLOBAL_POSITION_INT`` are geodetic (alt MSL);
    ``LOCAL_POSITION_NED`` is about ``local_origin`` (GPS_GLOBAL_ORIGIN if the source sent
    one, else assumed to be ``frame``'s origin).  Returns None for a message that
    carries no fix (lat = lon = 0).
    """
    kind = msg.get_type()
    extras: dict = {}
    if kind == "HIL_STATE_QUATERNION":
        if msg.lat == 0 and msg.lon == 0:
            return None
        t = msg.time_usec * 1e-6
        pos, vel = _geodetic_fix(frame, msg)
        q = np.asarray(msg.attitude_quaternion, dtype=float)
        if np.all(np.isfinite(q)) and np.linalg.norm(q) > 0.5:
            extras["att"] = np.array(quaternion_to_euler(q / np.linalg.norm(q)))
            extras["rates"] = np.array([msg.rollspeed, msg.pitchspeed, msg.yawspeed], dtype=float)
        extras["accel"] = np.array([msg.xacc, msg.yacc, msg.zacc], dtype=float) * (G0 / 1e3)
        extras["airspeed"] = msg.true_airspeed * 1e-2 if msg.true_airspeed else float("nan")
    elif kind == "GLOBAL_POSITION_INT":
        if msg.lat == 0 and msg.lon == 0:
            return None
        t = msg.time_boot_ms * 1e-3
        pos, vel = _geodetic_fix(frame, msg)
        extras["home_alt"] = (msg.alt - msg.relative_alt) * 1e-3
    elif kind == "LOCAL_POSITION_NED":
        t = msg.time_boot_ms * 1e-3
        ned = np.array([msg.x, msg.y, msg.z], dtype=float)
        pos = ned_to_enu(ned)
        if local_origin is not None:
            pos = frame.geodetic_to_enu(*local_origin.enu_to_geodetic(pos))
        vel = ned_to_enu(np.array([msg.vx, msg.vy, msg.vz], dtype=float))
    else:
        raise ValueError(f"not a position message: {kind}")
    return float(t), np.asarray(pos, dtype=float), np.asarray(vel, dtype=float), extras


def decode_state(msg, frame: LocalFrame) -> TruthState:
    """One position message -> :class:`TruthState` (NaN where the message is silent)."""
    r = decode_position(msg, frame)
    if r is None:
        raise ValueError("message carries no position fix")
    t, pos, vel, ex = r
    lat, lon, alt = frame.enu_to_geodetic(pos)
    att = ex.get("att", np.full(3, np.nan))
    return TruthState(t_s=t, pos_enu=pos, vel_enu=vel, lat_deg=float(lat), lon_deg=float(lon),
                      alt_msl_m=float(alt), roll_rad=float(att[0]), pitch_rad=float(att[1]),
                      yaw_rad=float(att[2]), rates_rps=ex.get("rates", np.full(3, np.nan)),
                      accel_body_mps2=ex.get("accel", np.full(3, np.nan)),
                      airspeed_mps=float(ex.get("airspeed", np.nan)))
