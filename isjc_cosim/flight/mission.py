"""Flight plans: QGC WPL 110 missions and their execution.

A flight plan is a QGroundControl / Mission Planner ``.waypoints`` file (format
``QGC WPL 110``), read with pymavlink's :class:`pymavlink.mavwp.MAVWPLoader` after the
text has been checked line by line here (mavwp raises bare exceptions on some malformed
rows and silently accepts others), so every error names the file and the line.

Row layout (tab separated, 12 columns)::

    seq  current  frame  command  param1  param2  param3  param4  x(lat)  y(lon)  z(alt)  autocontinue

Row 0 is home (frame 0, altitude above MSL).  Supported commands:

* MAV_CMD_NAV_WAYPOINT (16): p1 hold [s] (loiter about the point), p2 acceptance [m];
* MAV_CMD_NAV_LOITER_UNLIM (17): p3 radius [m] (>= 0 clockwise, < 0 counter-clockwise),
  until the run's duration;
* MAV_CMD_NAV_LOITER_TURNS (18): p1 turns (> 0), p3 radius as above;
* MAV_CMD_NAV_LOITER_TIME (19): p1 time [s] (> 0), p3 radius as above;
* MAV_CMD_DO_JUMP (177): p1 target row, p2 repeat count (-1 = for ever);
* MAV_CMD_DO_CHANGE_SPEED (178): p1 type (0 air, 1 ground), p2 speed [m/s] (-1 no
  change, -2 back to cruise).

Frames of navigation rows: 0 global (altitude MSL), 3 global relative altitude
(altitude above home), 5/6 their ``_INT`` twins, 1 local NED and 4 local ENU (metres
from home, axes of the tangent plane at home).  Every position becomes local ENU about
the scenario origin (:class:`isjc_cosim.frames.LocalFrame`), z = metres above the
origin's ground level.  The defaults and the execution rules are documented in
``docs/calibration.md``.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
# the constants from the MAVLink 2 dialect the tlog reader loads anyway; mavwp (and with
# it mavutil, which loads pymavlink's largest dialect at import) only to read a plan
from pymavlink.dialects.v20 import ardupilotmega as _M

from ..errors import InputError
from ..frames import LocalFrame, ned_to_enu
from ..scenario import MAX_ALT_M, MAX_FLIGHT_S, MAX_RANGE_M, MAX_SPEED_MPS, MIN_SPEED_MPS

CMD_WAYPOINT = _M.MAV_CMD_NAV_WAYPOINT            # 16
CMD_LOITER_UNLIM = _M.MAV_CMD_NAV_LOITER_UNLIM    # 17
CMD_LOITER_TURNS = _M.MAV_CMD_NAV_LOITER_TURNS    # 18
CMD_LOITER_TIME = _M.MAV_CMD_NAV_LOITER_TIME      # 19
CMD_DO_JUMP = _M.MAV_CMD_DO_JUMP                  # 177
CMD_DO_CHANGE_SPEED = _M.MAV_CMD_DO_CHANGE_SPEED  # 178

COMMAND_NAMES = {
    CMD_WAYPOINT: "NAV_WAYPOINT", CMD_LOITER_UNLIM: "NAV_LOITER_UNLIM",
    CMD_LOITER_TURNS: "NAV_LOITER_TURNS", CMD_LOITER_TIME: "NAV_LOITER_TIME",
    CMD_DO_JUMP: "DO_JUMP", CMD_DO_CHANGE_SPEED: "DO_CHANGE_SPEED",
}
NAV_COMMANDS = (CMD_WAYPOINT, CMD_LOITER_UNLIM, CMD_LOITER_TURNS, CMD_LOITER_TIME)
LOITER_COMMANDS = (CMD_LOITER_UNLIM, CMD_LOITER_TURNS, CMD_LOITER_TIME)

FRAME_GLOBAL, FRAME_LOCAL_NED, FRAME_MISSION, FRAME_GLOBAL_REL = 0, 1, 2, 3
FRAME_LOCAL_ENU, FRAME_GLOBAL_INT, FRAME_GLOBAL_REL_INT = 4, 5, 6
NAV_FRAMES = {FRAME_GLOBAL: "global (MSL)", FRAME_GLOBAL_INT: "global (MSL)",
              FRAME_GLOBAL_REL: "global relative altitude", FRAME_GLOBAL_REL_INT:
              "global relative altitude", FRAME_LOCAL_NED: "local NED", FRAME_LOCAL_ENU: "local ENU"}

HEADER = "QGC WPL 110"
N_COLUMNS = 12
COLUMN_NAMES = ("seq", "current", "frame", "command", "param1", "param2", "param3", "param4",
                "x/latitude", "y/longitude", "z/altitude", "autocontinue")
_INT_COLUMNS = (0, 1, 2, 3, 11)

#: acceptance radius used when a NAV_WAYPOINT's param2 is 0 [m]
DEFAULT_ACCEPTANCE_M = 15.0
#: the same for a multirotor (ArduCopter's WPNAV_RADIUS default, 200 cm) [m]
COPTER_ACCEPTANCE_M = 2.0
#: circle radius of a multirotor's NAV_LOITER_TURNS with param3 = 0 (ArduCopter's
#: CIRCLE_RADIUS default, 1000 cm) [m]
COPTER_CIRCLE_RADIUS_M = 10.0
#: ground phases are refused, with the reason: a co-simulated E-UAV is airborne throughout
_GROUND_PHASES = {
    _M.MAV_CMD_NAV_TAKEOFF: "MAV_CMD_NAV_TAKEOFF): the flight starts airborne over the first "
    "navigation row; give a NAV_WAYPOINT at the take-off altitude instead",
    _M.MAV_CMD_NAV_LAND: "MAV_CMD_NAV_LAND): the flight ends airborne (a landed E-UAV leaves the "
    "scenario); end with a NAV_WAYPOINT or a loiter instead"}
#: loiter radius used when a loiter's param3 is 0, and for holds and the end-of-mission loiter [m]
DEFAULT_LOITER_RADIUS_M = 80.0
#: a loiter counts as "on the circle" within max(this, 10 % of the radius) of it [m]
LOITER_CAPTURE_M = 10.0
#: navigation rows farther than :data:`~isjc_cosim.scenario.MAX_RANGE_M` (100 km) from the
#: scenario origin, or higher than :data:`~isjc_cosim.scenario.MAX_ALT_M` above its ground
#: level, are refused; ground is the WGS-84 ellipsoid at the origin's altitude
#: most mission rows of a plan (home included); MAVLink counts items in a uint16, and no
#: autopilot stores more than a few thousand
MAX_ROWS = 10_000
#: largest plan file read [bytes] (10,000 rows of 12 columns with room for comments)
MAX_FILE_BYTES = 4 << 20
#: largest loiter radius, acceptance radius [m]
MAX_RADIUS_M = 10e3
#: largest hold or loiter time [s]: the longest flight
MAX_HOLD_S = MAX_FLIGHT_S
#: most loiter turns (one turn of the smallest circle takes > 10 s: more outlast any flight)
MAX_TURNS = 1000
#: largest DO_JUMP repeat count (ArduPilot stores it as int16)
MAX_REPEAT = 32767
#: most DO commands the sequencer executes in a row without a navigation row
MAX_DO_STEPS = 10_000


# --------------------------------------------------------------------------- the mission


@dataclass(frozen=True)
class MissionItem:
    """One row of a mission, decoded.  ``enu`` is set for navigation rows only."""

    index: int
    line: int
    command: int
    frame: int
    params: tuple
    xyz: tuple
    current: int = 0
    autocontinue: int = 1
    enu: np.ndarray | None = None

    @property
    def name(self) -> str:
        return COMMAND_NAMES.get(self.command, str(self.command))

    @property
    def is_nav(self) -> bool:
        return self.command in NAV_COMMANDS

    @property
    def is_loiter(self) -> bool:
        return self.command in LOITER_COMMANDS

    @property
    def capture_m(self) -> float:
        """A loiter is "on the circle" within this of its radius [m]."""
        return max(LOITER_CAPTURE_M, 0.1 * self.loiter_radius_m)

    @property
    def hold_s(self) -> float:
        """NAV_WAYPOINT hold time (param1) [s]."""
        return float(self.params[0]) if self.command == CMD_WAYPOINT else 0.0

    @property
    def acceptance_m(self) -> float:
        """NAV_WAYPOINT acceptance radius (param2; 0 -> :data:`DEFAULT_ACCEPTANCE_M`)."""
        if self.command == CMD_WAYPOINT and self.params[1] > 0:
            return float(self.params[1])
        return DEFAULT_ACCEPTANCE_M

    @property
    def loiter_radius_m(self) -> float:
        """|param3| of a loiter (0 -> :data:`DEFAULT_LOITER_RADIUS_M`)."""
        r = abs(self.params[2]) if self.command in LOITER_COMMANDS else 0.0
        return float(r) if r > 0 else DEFAULT_LOITER_RADIUS_M

    @property
    def loiter_cw(self) -> bool:
        """Clockwise seen from above: param3 >= 0 (MAVLink: negative radius = counter-cw)."""
        return not (self.command in LOITER_COMMANDS and self.params[2] < 0)


@dataclass(frozen=True)
class Mission:
    """A validated flight plan; ``items[i]`` is mission row ``i`` (row 0 = home)."""

    source: str
    home_enu: np.ndarray
    home_geodetic: tuple
    items: tuple

    @property
    def nav_items(self) -> list[MissionItem]:
        return [it for it in self.items[1:] if it.is_nav]

    def first_leg(self) -> tuple[np.ndarray, np.ndarray]:
        """ENU positions of the first two navigation rows (the second repeats the first
        when the mission has a single one): the flight begins heading to the first."""
        nav = self.nav_items
        return nav[0].enu.copy(), (nav[1] if len(nav) > 1 else nav[0]).enu.copy()


# --------------------------------------------------------------------------- writing


def plan_text(rows, frame: LocalFrame) -> str:
    """QGC WPL 110 text of a plan drawn in ENU: home (row 0, frame 0) at ``frame``'s
    origin, then one row per ``(command, frame, p1, p2, p3, p4, x, y, z)`` with x, y in
    metres about the origin and z the relative altitude (frame 3), or x = None for a DO
    row (frame 2, position fields 0).  What :func:`load_mission` reads back."""
    lat0, lon0, alt0 = frame.lat0_deg, frame.lon0_deg, frame.alt0_m
    lines = [HEADER,
             f"0\t1\t0\t16\t0.000000\t0.000000\t0.000000\t0.000000\t{lat0:.8f}\t{lon0:.8f}\t{alt0:.6f}\t1"]
    for seq, (cmd, fr, p1, p2, p3, p4, x, y, z) in enumerate(rows, start=1):
        if x is None:
            lat = lon = alt = 0.0
        else:
            lat, lon, _ = frame.enu_to_geodetic([x, y, 0.0])
            alt = z
        lines.append(f"{seq}\t0\t{fr}\t{cmd}\t{p1:.6f}\t{p2:.6f}\t{p3:.6f}\t{p4:.6f}\t"
                     f"{float(lat):.8f}\t{float(lon):.8f}\t{alt:.6f}\t1")
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- loading


def _err(path, line, msg):
    return InputError(msg, source=str(path), line=line)


def _read_rows(path: Path) -> list[tuple[int, list]]:
    """Check the text line by line; return (line number, 12 parsed values) per row."""
    try:
        size = path.stat().st_size
        if size > MAX_FILE_BYTES:
            raise _err(path, None, f"{size} bytes, more than a flight plan of {MAX_ROWS} rows "
                                   f"needs (limit {MAX_FILE_BYTES} bytes)")
        raw = path.read_bytes()
    except OSError as e:
        raise InputError(f"cannot read flight plan: {e.strerror or e}", source=str(path)) from None
    if raw.startswith(b"\xef\xbb\xbf"):
        raise _err(path, 1, "the file starts with a UTF-8 byte-order mark, which pymavlink's "
                            "reader refuses: save it without one")
    lines = raw.split(b"\n")
    if b"\0" in raw:
        raise _err(path, raw[:raw.index(b"\0")].count(b"\n") + 1,
                   "holds NUL bytes: a binary file, not a QGC WPL 110 .waypoints file")
    text_lines = []
    for n, b in enumerate(lines, start=1):
        try:
            text_lines.append(b.decode("utf-8").rstrip("\r"))
        except UnicodeDecodeError:
            raise _err(path, n, "not UTF-8 text (is this a QGC WPL 110 .waypoints file?)") from None
    if not text_lines or text_lines[0].strip() != HEADER:
        got = text_lines[0].strip()[:40] if text_lines else ""
        hint = " (QGC WPL 100 and .plan JSON are not supported)" if got else ""
        raise _err(path, 1, f"expected the header {HEADER!r}, got {got!r}{hint}")
    rows = []
    for n, line in enumerate(text_lines[1:], start=2):
        if line.startswith("#") or not line.strip():
            continue  # comments and blank lines, as mavwp skips them
        cols = line.split()
        if len(cols) != N_COLUMNS:
            raise _err(path, n, f"expected {N_COLUMNS} tab-separated columns, got {len(cols)}")
        vals = []
        for c, tok in enumerate(cols):
            try:
                v = int(tok) if c in _INT_COLUMNS else float(tok)
            except ValueError:
                kind = "an integer" if c in _INT_COLUMNS else "a number"
                raise _err(path, n, f"column {c + 1} ({COLUMN_NAMES[c]}) must be {kind}, "
                                    f"got {tok!r}") from None
            if c not in _INT_COLUMNS and math.isinf(v):
                raise _err(path, n, f"column {c + 1} ({COLUMN_NAMES[c]}) is infinite")
            vals.append(v)
        rows.append((n, vals))
        if len(rows) > MAX_ROWS:
            raise _err(path, n, f"more than {MAX_ROWS} mission rows (the row limit)")
    if not rows:
        raise _err(path, len(text_lines), "no mission rows (row 0, home, is required)")
    return rows


def _check_finite(path, line, name, value, what):
    if not math.isfinite(value):
        raise _err(path, line, f"{name}: {what} must be a finite number, got {value!r}")


def _check_row(path, line, idx, frame, cmd, p, xyz, current, autocont, n_rows,
               speeds=(MIN_SPEED_MPS, MAX_SPEED_MPS), aircraft=None, floor=MIN_SPEED_MPS):
    """Value checks of one row (command, frame, parameters); raises InputError."""
    if current not in (0, 1):
        raise _err(path, line, f"column 2 (current) must be 0 or 1, got {current}")
    if autocont not in (0, 1):
        raise _err(path, line, f"column 12 (autocontinue) must be 0 or 1, got {autocont}")
    if cmd in _GROUND_PHASES:
        raise _err(path, line, f"unsupported command {cmd} ({_GROUND_PHASES[cmd]}")
    if cmd not in COMMAND_NAMES:
        from pymavlink import mavutil      # the default dialect's names, as mavwp reads the plan
        names = mavutil.mavlink.enums["MAV_CMD"]
        name = names[cmd].name if cmd in names else "unknown"
        raise _err(path, line, f"unsupported command {cmd} ({name}); supported: " + ", ".join(
            f"{k} {v}" for k, v in COMMAND_NAMES.items()))
    name = COMMAND_NAMES[cmd]
    if cmd in NAV_COMMANDS:
        if frame not in NAV_FRAMES:
            raise _err(path, line, f"{name}: unsupported frame {frame}; supported: 0 global, "
                                   "3 global relative altitude, 5, 6, 1 local NED, 4 local ENU")
        for v, what in zip(xyz, ("x/latitude", "y/longitude", "z/altitude")):
            _check_finite(path, line, name, v, what)
        if frame in (FRAME_GLOBAL, FRAME_GLOBAL_INT, FRAME_GLOBAL_REL, FRAME_GLOBAL_REL_INT):
            if not -90.0 <= xyz[0] <= 90.0:
                raise _err(path, line, f"{name}: latitude {xyz[0]} is outside [-90, 90]")
            if not -180.0 <= xyz[1] <= 180.0:
                raise _err(path, line, f"{name}: longitude {xyz[1]} is outside [-180, 180]")
        else:   # metres from home: bounded before the conversion
            for v, what in zip(xyz, ("x", "y")):
                if abs(v) > MAX_RANGE_M:
                    raise _err(path, line, f"{name}: {what} = {v:g} m from home, beyond "
                                           f"{MAX_RANGE_M / 1e3:g} km")
        if abs(xyz[2]) > MAX_ALT_M + 10e3:   # any frame: no ground or home is that far off
            raise _err(path, line, f"{name}: altitude {xyz[2]:g} m is beyond the ceiling of "
                                   f"{MAX_ALT_M:g} m above ground")
    if cmd == CMD_WAYPOINT:
        _check_finite(path, line, name, p[0], "param1 (hold time)")
        _check_finite(path, line, name, p[1], "param2 (acceptance radius)")
        if p[0] < 0:
            raise _err(path, line, f"{name}: negative hold time {p[0]} s (param1)")
        if p[1] < 0:
            raise _err(path, line, f"{name}: negative acceptance radius {p[1]} m (param2)")
        if p[0] > MAX_HOLD_S:
            raise _err(path, line, f"{name}: hold time {p[0]:g} s is longer than the longest "
                                   f"flight ({MAX_HOLD_S:g} s) (param1)")
        if p[1] > MAX_RADIUS_M:
            raise _err(path, line, f"{name}: acceptance radius {p[1]:g} m is beyond "
                                   f"{MAX_RADIUS_M:g} m (param2)")
    elif cmd in LOITER_COMMANDS:
        _check_finite(path, line, name, p[2], "param3 (radius)")
        if abs(p[2]) > MAX_RADIUS_M:
            raise _err(path, line, f"{name}: loiter radius {abs(p[2]):g} m is beyond "
                                   f"{MAX_RADIUS_M:g} m (param3)")
        if cmd == CMD_LOITER_TURNS:
            _check_finite(path, line, name, p[0], "param1 (turns)")
            if p[0] <= 0:
                raise _err(path, line, f"{name}: number of turns must be > 0, got {p[0]} (param1)")
            if p[0] > MAX_TURNS:
                raise _err(path, line, f"{name}: {p[0]:g} turns, more than {MAX_TURNS} (param1)")
        if cmd == CMD_LOITER_TIME:
            _check_finite(path, line, name, p[0], "param1 (time)")
            if p[0] <= 0:
                raise _err(path, line, f"{name}: loiter time must be > 0 s, got {p[0]} (param1)")
            if p[0] > MAX_HOLD_S:
                raise _err(path, line, f"{name}: loiter time {p[0]:g} s is longer than the "
                                       f"longest flight ({MAX_HOLD_S:g} s) (param1)")
    elif cmd == CMD_DO_JUMP:
        _check_finite(path, line, name, p[0], "param1 (target row)")
        _check_finite(path, line, name, p[1], "param2 (repeat count)")
        if p[0] != int(p[0]) or not 1 <= p[0] < n_rows:
            raise _err(path, line, f"{name}: jump to row {p[0]:g}, which does not exist "
                                   f"(rows 1..{n_rows - 1})")
        if int(p[0]) == idx:
            raise _err(path, line, f"{name}: jumps to itself")
        if p[1] != int(p[1]) or not -1 <= p[1] <= MAX_REPEAT:
            raise _err(path, line, f"{name}: repeat count must be an integer in 0..{MAX_REPEAT} "
                                   f"(or -1 for ever), got {p[1]:g} (param2)")
    elif cmd == CMD_DO_CHANGE_SPEED:
        _check_finite(path, line, name, p[0], "param1 (speed type)")
        _check_finite(path, line, name, p[1], "param2 (speed)")
        if p[0] not in (0, 1):
            raise _err(path, line, f"{name}: speed type {p[0]:g} not supported (param1: "
                                   "0 airspeed or 1 ground speed)")
        if p[1] <= 0 and p[1] not in (-1, -2):
            raise _err(path, line, f"{name}: speed must be > 0 m/s (or -1 no change, -2 "
                                   f"default), got {p[1]:g} (param2)")
        lo, hi = max(floor, speeds[0]), min(MAX_SPEED_MPS, speeds[1])
        if p[1] > 0 and not lo <= p[1] <= hi:
            who = f"the {aircraft} envelope" if aircraft else "the airspeed envelope"
            raise _err(path, line, f"{name}: speed {p[1]:g} m/s is outside {who}, "
                                   f"{lo:g}..{hi:g} m/s (param2)")


def load_mission(path: str | os.PathLike, frame: LocalFrame, *,
                 airspeed_range_mps: tuple[float, float] | None = None,
                 aircraft: str | None = None, min_speed_mps: float = MIN_SPEED_MPS) -> Mission:
    """Read a QGC WPL 110 flight plan into local ENU about ``frame``'s origin, in time
    linear in its rows (at most :data:`MAX_ROWS`).

    Parameters
    ----------
    path : the ``.waypoints`` file.
    frame : the scenario's local tangent frame (ground level = its origin altitude).
    airspeed_range_mps : the aircraft's (min, max) airspeed; DO_CHANGE_SPEED outside it
        (or outside 5..100 m/s) is refused, not clamped.  ``aircraft`` names it in errors.
    min_speed_mps : the floor of that check (a multirotor flies slower than 5 m/s).

    Raises
    ------
    InputError
        naming the file and line: bad header, wrong column count, non-numeric field,
        unsupported command or frame, or an impossible value (latitude out of range,
        negative acceptance radius, turns or time <= 0, jump to a missing row, speed <= 0
        or outside the envelope, a radius, hold or repeat count beyond its limit, a
        navigation row at or below ground, above the ceiling or over 100 km away).
    """
    path = Path(path)
    rows = _read_rows(path)

    # the text is sound: now let pymavlink's own reader parse it
    from pymavlink import mavwp
    loader = mavwp.MAVWPLoader()
    try:
        count = loader.load(str(path))
    except Exception as e:  # mavwp raises MAVWPError, ValueError, ... -- all unexpected here
        raise InputError(f"pymavlink could not read the mission: {e}", source=str(path)) from None
    if count != len(rows):
        raise InputError(f"pymavlink read {count} rows, the text has {len(rows)}", source=str(path))
    wps = [loader.wp(i) for i in range(count)]

    # row 0: home
    line0, _ = rows[0]
    w0 = wps[0]
    if rows[0][1][0] != 0:
        raise _err(path, line0, f"the first row must be row 0 (home), got sequence {rows[0][1][0]}")
    if w0.command != CMD_WAYPOINT or w0.frame not in (FRAME_GLOBAL, FRAME_GLOBAL_INT):
        raise _err(path, line0, "row 0 (home) must be a NAV_WAYPOINT (16) in frame 0 "
                                f"(global, altitude MSL); got command {w0.command}, frame {w0.frame}")
    for v, what in zip((w0.x, w0.y, w0.z), ("latitude", "longitude", "altitude")):
        _check_finite(path, line0, "home", v, what)
    if not -90 <= w0.x <= 90 or not -180 <= w0.y <= 180:
        raise _err(path, line0, f"home latitude/longitude ({w0.x}, {w0.y}) out of range")
    if abs(w0.z - frame.alt0_m) > MAX_ALT_M:
        raise _err(path, line0, f"home altitude {w0.z:g} m MSL is more than {MAX_ALT_M:g} m from "
                                f"the scenario's ground level ({frame.alt0_m:g} m)")
    home_geo = (float(w0.x), float(w0.y), float(w0.z))
    home_enu = np.asarray(frame.geodetic_to_enu(*home_geo), dtype=float)
    if np.hypot(home_enu[0], home_enu[1]) > MAX_RANGE_M:
        raise _err(path, line0, f"home is {np.hypot(*home_enu[:2]) / 1e3:.0f} km from the scenario "
                                f"origin (limit {MAX_RANGE_M / 1e3:.0f} km): a plan for another place?")
    home_frame = LocalFrame(*home_geo)

    items = [MissionItem(0, line0, CMD_WAYPOINT, int(w0.frame), (w0.param1, w0.param2, w0.param3,
                         w0.param4), home_geo, int(w0.current), int(w0.autocontinue), home_enu)]
    n_rows = len(rows)
    for i, ((line, vals), w) in enumerate(zip(rows[1:], wps[1:]), start=1):
        if vals[0] != i:
            raise _err(path, line, f"sequence number {vals[0]}, expected {i} (rows must be "
                                   "numbered 0, 1, 2, ... in order)")
        p = (float(w.param1), float(w.param2), float(w.param3), float(w.param4))
        xyz = (float(w.x), float(w.y), float(w.z))
        cmd, fr = int(w.command), int(w.frame)
        _check_row(path, line, i, fr, cmd, p, xyz, int(w.current), int(w.autocontinue), n_rows,
                   airspeed_range_mps or (min_speed_mps, MAX_SPEED_MPS), aircraft, min_speed_mps)
        enu = None
        if cmd in NAV_COMMANDS:
            if fr in (FRAME_GLOBAL, FRAME_GLOBAL_INT):
                enu = frame.geodetic_to_enu(*xyz)
            elif fr in (FRAME_GLOBAL_REL, FRAME_GLOBAL_REL_INT):
                enu = frame.geodetic_to_enu(xyz[0], xyz[1], home_geo[2] + xyz[2])
            else:
                off = ned_to_enu(xyz) if fr == FRAME_LOCAL_NED else np.asarray(xyz, dtype=float)
                enu = frame.geodetic_to_enu(*home_frame.enu_to_geodetic(off))
            enu = np.asarray(enu, dtype=float)
            rng = float(np.hypot(enu[0], enu[1]))
            if not rng <= MAX_RANGE_M:
                raise _err(path, line, f"{COMMAND_NAMES[cmd]}: {rng / 1e3:.0f} km from the scenario "
                                       f"origin (limit {MAX_RANGE_M / 1e3:.0f} km)")
            # height above ground: the ellipsoid at the origin's altitude, not the tangent
            # plane (which falls d^2 / 2R below the ground, 125 m at 40 km)
            agl = float(frame.enu_to_geodetic(enu)[2]) - frame.alt0_m
            if not agl > 0.0:
                raise _err(path, line, f"{COMMAND_NAMES[cmd]}: at or below ground ({agl:.1f} m "
                                       "above the scenario's ground level)")
            if agl > MAX_ALT_M:
                raise _err(path, line, f"{COMMAND_NAMES[cmd]}: {agl:.0f} m above ground, beyond "
                                       f"the ceiling of {MAX_ALT_M:g} m")
        items.append(MissionItem(i, line, cmd, fr, p, xyz, int(w.current), int(w.autocontinue), enu))

    nav = [it for it in items[1:] if it.is_nav]
    if not nav:
        raise _err(path, rows[-1][0], "no navigation command after home (need a NAV_WAYPOINT "
                                      "or a loiter)")
    _check_do_loops(path, items)
    return Mission(str(path), home_enu, home_geo, tuple(items))


def _check_do_loops(path, items) -> None:
    """Refuse DO rows that jump round for ever, or could run more than
    :data:`MAX_DO_STEPS` DO commands in a row, without a navigation row; in O(rows).

    Finite DO_JUMPs run out (their counters are never reset), so what can loop for ever
    is the graph in which a DO row leads to its jump target only for repeat -1 and to
    the next row otherwise; a cycle of DO rows in it never lets go once entered.  With
    no such cycle, a run of DO commands is at most D + 1 rows between two firings of
    finite jumps that land on a DO row (D: the longest path of that graph), and those
    fire at most R times in all (R: the sum of their repeat counts), so the sequencer
    never executes more than (R + 1)(D + 1) of them in a row."""
    n = len(items)

    def succ(j: int) -> int:
        it = items[j]
        return int(it.params[0]) if it.command == CMD_DO_JUMP and int(it.params[1]) == -1 else j + 1

    state = [0] * n          # 0 unvisited, 1 on the current walk, 2 done
    depth = [0] * n          # DO rows from here to the next navigation row (or the end)
    for start in range(1, n):
        walk = []
        j = start
        while j < n and not items[j].is_nav and state[j] == 0:
            state[j] = 1
            walk.append(j)
            j = succ(j)
        if j < n and state[j] == 1:
            loop = walk[walk.index(j):]
            jump = max((k for k in loop if items[k].command == CMD_DO_JUMP))
            raise _err(path, items[jump].line, f"DO_JUMP: rows {min(loop)}..{max(loop)} loop for "
                                               "ever (repeat -1) without a navigation command")
        d = depth[j] if j < n and state[j] == 2 else 0
        for k in reversed(walk):
            d += 1
            depth[k] = d
            state[k] = 2
    fires = [it for it in items[1:] if it.command == CMD_DO_JUMP and int(it.params[1]) > 0
             and not items[int(it.params[0])].is_nav]
    bound = (sum(int(it.params[1]) for it in fires) + 1) * (max(depth) + 1)
    if bound > MAX_DO_STEPS:
        worst = max(fires, key=lambda it: it.params[1])
        raise _err(path, worst.line, f"DO_JUMP: DO rows could run up to {bound} DO commands in a "
                                     f"row without a navigation command (limit {MAX_DO_STEPS}): "
                                     "jump to a navigation row, or lower the repeat counts")


# --------------------------------------------------------------------------- execution


@dataclass
class NavTarget:
    """What guidance flies this step (contract: ``docs/contracts``, flight side).

    ``mode`` "track": follow the line ``prev_enu`` -> ``target_enu``; "loiter": circle
    ``target_enu`` (the centre) at ``loiter_radius_m``, clockwise seen from above if
    ``loiter_cw``.  ``altitude_m`` is the ENU z to hold now (on a track, interpolated
    along the leg from the leg's start altitude to the target's, as ArduPlane does).
    """

    mode: str
    prev_enu: np.ndarray
    target_enu: np.ndarray
    altitude_m: float
    airspeed_mps: float
    loiter_radius_m: float
    loiter_cw: bool
    acceptance_m: float
    index: int
    end_speed_mps: float = 0.0   #: multirotor: speed to arrive with (0: stop at the target)


@dataclass
class WaypointPass:
    """Passes of one mission row: every pass's miss distance and time."""

    index: int
    command: int
    misses_m: list = field(default_factory=list)
    times_s: list = field(default_factory=list)
    acceptance_m: float = DEFAULT_ACCEPTANCE_M

    @property
    def count(self) -> int:
        return len(self.times_s)

    @property
    def miss_m(self) -> float:
        """The worst pass's miss distance [m] (a test asserts it against acceptance_m)."""
        return max(self.misses_m)

    @property
    def t_s(self) -> float:
        """Time of the first pass [s]."""
        return self.times_s[0]


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _closest_on_segment(a, b, c) -> tuple[float, float]:
    """Fraction s in [0, 1] of the point of segment a->b closest to c, and that distance.

    In float arithmetic, term by term in the order of numpy's ``(c - a) @ (b - a)`` and
    ``norm`` of these short vectors (so the same bits), without their per-call cost."""
    a, b, c = _floats(a), _floats(b), _floats(c)
    if len(a) == 2:
        return _closest_xy(a[0], a[1], b[0], b[1], c[0], c[1])
    ab = [q - p for p, q in zip(a, b)]
    den = 0.0
    num = 0.0
    for p, v, w in zip(a, ab, c):
        den += v * v
        num += (w - p) * v
    s = 0.0 if den <= 0.0 else min(1.0, max(0.0, num / den))
    sq = 0.0
    for p, v, w in zip(a, ab, c):
        e = p + s * v - w
        sq += e * e
    return s, math.sqrt(sq)


def _closest_xy(ax, ay, bx, by, cx, cy) -> tuple[float, float]:
    """:func:`_closest_on_segment` in the plane."""
    abx, aby = bx - ax, by - ay
    den = abx * abx + aby * aby
    s = 0.0 if den <= 0.0 else min(1.0, max(0.0, ((cx - ax) * abx + (cy - ay) * aby) / den))
    ex, ey = ax + s * abx - cx, ay + s * aby - cy
    return s, math.sqrt(ex * ex + ey * ey)


def _floats(v) -> list:
    return v.tolist() if isinstance(v, np.ndarray) else [float(x) for x in v]


class MissionExecutor:
    """Sequencer of a :class:`Mission`: which leg or loiter to fly at each guidance step.

    Rules (``docs/calibration.md``):

    * NAV_WAYPOINT is reached when the horizontal distance falls within its acceptance
      radius, or when the aircraft crosses the plane through the waypoint perpendicular to
      the leg (ArduPlane's "past the finish line"); either way the pass, with its
      horizontal miss distance (closest approach, interpolated between steps), goes to
      :attr:`events`.  A hold time (param1) is flown as a loiter about the waypoint at
      :data:`DEFAULT_LOITER_RADIUS_M`, timed from the acceptance.  The next leg starts at
      the waypoint (after a hold: where the aircraft leaves the circle).
    * Loiters are commanded from the moment they become current; the aircraft is "on the
      circle" when its horizontal distance from the centre is within
      max(:data:`LOITER_CAPTURE_M`, 0.1 R) of R (or crosses R between steps).  Turns count
      the accumulated angle about the centre in the commanded direction from then on;
      time runs from then on; NAV_LOITER_UNLIM lasts until ``duration_s``.  The leg after a
      loiter starts where the aircraft left the circle.
    * DO_JUMP jumps ``repeat`` times (the loop body is flown repeat + 1 times; -1 = for
      ever); counters are not reset by outer loops (as in ArduPilot).
    * DO_CHANGE_SPEED sets the airspeed of the following legs (-2: back to cruise).
    * After the last row the aircraft keeps circling the last navigation position (the
      last loiter's circle, or :data:`DEFAULT_LOITER_RADIUS_M` clockwise) and
      :attr:`done` is True; :attr:`done` is also True once ``t_s >= duration_s``.
    """

    _MAX_DO_STEPS = MAX_DO_STEPS     # never reached: load_mission bounds DO runs below it

    def __init__(self, mission: Mission, *, cruise_speed_mps: float, duration_s: float | None = None,
                 copter: bool = False):
        if not cruise_speed_mps > 0:
            raise ValueError(f"cruise_speed_mps must be > 0, got {cruise_speed_mps}")
        self.mission = mission
        self.copter = bool(copter)
        self._dims = 3 if self.copter else 2     # a multirotor's passes are measured in 3-D
        self.cruise_speed_mps = float(cruise_speed_mps)
        self.duration_s = math.inf if duration_s is None else float(duration_s)
        self.airspeed_mps = self.cruise_speed_mps
        self.events: list[dict] = []
        self._passes: dict[int, WaypointPass] = {}
        self._jumps_left = {it.index: int(it.params[1]) for it in mission.items
                            if it.command == CMD_DO_JUMP}
        self._cursor = 1
        self._cur: MissionItem | None = None
        self._prev: np.ndarray | None = None
        self._last_pos: np.ndarray | None = None
        self._last_t: float | None = None
        self._xyz: list | None = None        # the position of this update, and the last, as floats
        self._last_xyz: list | None = None
        self.finished = False          # past the last row
        self._end_loiter: tuple | None = None
        self._trail: list | None = None
        self._reset_item_state()

    # -------------------------------------------------------------- public
    @property
    def done(self) -> bool:
        """Mission finished (now circling the last point) or the run's duration reached."""
        return self.finished or (self._last_t is not None and self._last_t >= self.duration_s)

    @property
    def current_index(self) -> int:
        return self._cur.index if self._cur is not None else -1

    def waypoint_passes(self) -> dict[int, WaypointPass]:
        """Mission row -> :class:`WaypointPass` for every navigation row reached so far."""
        return dict(self._passes)

    def update(self, t_s: float, pos_enu, vel_enu=None) -> NavTarget:
        """Advance the sequencer with the aircraft's state; return the target to fly."""
        pos = np.asarray(pos_enu, dtype=float).reshape(3)
        t = float(t_s)
        if self._last_pos is None:
            self._prev = pos.copy()
            self._last_pos, self._last_t = pos.copy(), t
            self._last_xyz = pos.tolist()
            self._advance(t, pos)
        self._xyz = pos.tolist()
        if self._trail is not None:
            self._follow_trail(t, pos)
        for _ in range(len(self.mission.items) + 2):
            if self.finished or not self._step(t, pos):
                break
        self._last_pos, self._last_t = pos.copy(), t
        self._last_xyz = self._xyz
        return self._target(pos)

    # -------------------------------------------------------------- internals
    def _reset_item_state(self):
        self._leg_min = (math.inf, math.nan)  # (horizontal distance, time)
        self._t_arrive: float | None = None    # loiter: on the circle since
        self._angle_prev = 0.0
        self._angle_done = 0.0
        self._hold_since: float | None = None  # waypoint hold: passed at

    def _event(self, kind: str, t: float, **kw):
        ev = {"kind": kind, "t_s": float(t)}
        if self._cur is not None:
            ev["index"] = self._cur.index
        ev.update(kw)
        self.events.append(ev)

    def _advance(self, t: float, pos: np.ndarray):
        """Move the cursor to the next navigation row, executing DO rows on the way."""
        for _ in range(self._MAX_DO_STEPS):
            if self._cursor >= len(self.mission.items):
                self._finish(t, pos)
                return
            it = self.mission.items[self._cursor]
            if it.command == CMD_DO_CHANGE_SPEED:
                sp = it.params[1]
                if sp == -2:
                    self.airspeed_mps = self.cruise_speed_mps
                elif sp > 0:
                    self.airspeed_mps = float(sp)
                self.events.append({"kind": "change_speed", "t_s": t, "index": it.index,
                                    "airspeed_mps": self.airspeed_mps})
                self._cursor += 1
            elif it.command == CMD_DO_JUMP:
                left = self._jumps_left[it.index]
                if left != 0:
                    if left > 0:
                        self._jumps_left[it.index] = left - 1
                    self.events.append({"kind": "jump", "t_s": t, "index": it.index,
                                        "to": int(it.params[0]), "left": self._jumps_left[it.index]})
                    self._cursor = int(it.params[0])
                else:
                    self._cursor += 1
            else:
                self._cur = it
                self._reset_item_state()
                self._event("start", t)
                return
        raise InputError(f"more than {self._MAX_DO_STEPS} DO commands in a row without a navigation "
                         "command (a DO_JUMP loop?)", source=self.mission.source,
                         line=self.mission.items[min(self._cursor, len(self.mission.items) - 1)].line)

    def _finish(self, t: float, pos: np.ndarray):
        last = self._cur if self._cur is not None else self.mission.nav_items[-1]
        if self.copter:    # ArduCopter holds position where its mission ends
            at = pos.copy() if last.command == CMD_LOITER_TURNS else last.enu.copy()
            self._end_loiter = (at, 0.0, True, last.index)
        elif last.command in LOITER_COMMANDS:
            self._end_loiter = (last.enu.copy(), last.loiter_radius_m, last.loiter_cw, last.index)
        else:
            self._end_loiter = (last.enu.copy(), DEFAULT_LOITER_RADIUS_M, True, last.index)
        self.finished = True
        self.events.append({"kind": "mission_complete", "t_s": t, "index": last.index})

    def _record_pass(self, it: MissionItem, miss: float, t: float, how: str, t_accept=None):
        acc = (self._copter_acceptance(it) if self.copter
               else it.capture_m if it.is_loiter else it.acceptance_m)
        wp = self._passes.setdefault(it.index, WaypointPass(it.index, it.command, acceptance_m=acc))
        wp.misses_m.append(float(miss))
        wp.times_s.append(float(t))
        self._event("pass", t, miss_m=float(miss), by=how, command=it.command,
                    t_accept_s=float(t if t_accept is None else t_accept))
        if it.command == CMD_WAYPOINT:
            # keep following the closest approach after the switch to the next leg
            self._trail = [it.enu[:self._dims].copy(), wp, len(wp.misses_m) - 1, self.events[-1]]

    def _follow_trail(self, t: float, pos: np.ndarray):
        """Refine the last waypoint pass: closest approach may come after the leg switch."""
        c, wp, k, ev = self._trail
        n = self._dims
        s, d = _closest_on_segment(self._last_xyz[:n], self._xyz[:n], c)
        if d < wp.misses_m[k]:
            tc = self._last_t + s * (t - self._last_t)
            wp.misses_m[k], wp.times_s[k] = d, tc
            ev["miss_m"], ev["t_s"] = d, tc
        if s < 1.0:   # the distance is growing again: the closest approach is behind us
            self._trail = None

    def _complete(self, t: float, pos: np.ndarray, next_prev: np.ndarray):
        self._event("done", t)
        self._prev = next_prev.copy()
        self._cursor = self._cur.index + 1
        self._advance(t, pos)

    def _step(self, t: float, pos: np.ndarray) -> bool:
        """Check the current row's completion; True if it completed (check the next)."""
        it = self._cur
        if self.copter and it.command != CMD_LOITER_TURNS:
            return self._step_copter(t, pos)
        if it.command == CMD_WAYPOINT and self._hold_since is None:
            c = it.enu
            (ax, ay, _), (bx, by, _) = self._last_xyz, self._xyz
            cx, cy = float(c[0]), float(c[1])
            s, d = _closest_xy(ax, ay, bx, by, cx, cy)
            if d < self._leg_min[0]:
                tc = self._last_t + s * (t - self._last_t)
                self._leg_min = (d, tc)
            px, py = float(self._prev[0]), float(self._prev[1])
            lx, ly = cx - px, cy - py
            L = float(np.hypot(lx, ly))     # numpy's (libm's) hypot, not math.hypot's rounding
            crossed = L > 1e-6 and ((bx - px) * lx + (by - py) * ly) / L >= L
            if self._leg_min[0] <= it.acceptance_m or crossed:
                how = "radius" if self._leg_min[0] <= it.acceptance_m else "plane"
                self._record_pass(it, self._leg_min[0], self._leg_min[1], how, t_accept=t)
                if it.hold_s > 0:
                    self._hold_since = t
                    return False
                self._complete(t, pos, c)
                return True
            return False
        if it.command == CMD_WAYPOINT:  # holding
            if t - self._hold_since >= it.hold_s:
                self._complete(t, pos, pos)
                return True
            return False

        return self._step_loiter(t, pos)

    def _step_loiter(self, t: float, pos: np.ndarray) -> bool:
        """A loiter circle: capture, then turns or time about the centre."""
        it = self._cur
        a, b = self._last_xyz, self._xyz
        c = (float(it.enu[0]), float(it.enu[1]))
        r = self._radius(it)
        d_now = float(np.hypot(b[0] - c[0], b[1] - c[1]))
        if self._t_arrive is None:
            # a multirotor flies onto its circle: captured within its acceptance radius
            tol = COPTER_ACCEPTANCE_M if self.copter else max(LOITER_CAPTURE_M, 0.1 * r)
            d_last = float(np.hypot(a[0] - c[0], a[1] - c[1]))
            if abs(d_now - r) <= tol or (d_last - r) * (d_now - r) < 0:
                self._t_arrive = t
                self._angle_prev = math.atan2(b[1] - c[1], b[0] - c[0])
                self._record_pass(it, abs(d_now - r), t, "circle")
            return False
        ang = math.atan2(b[1] - c[1], b[0] - c[0])
        dang = _wrap(ang - self._angle_prev)
        self._angle_prev = ang
        self._angle_done += -dang if it.loiter_cw else dang
        if it.command == CMD_LOITER_TURNS and self._angle_done >= 2 * math.pi * it.params[0]:
            self._event("loiter_turns_done", t, angle_rad=self._angle_done)
            self._complete(t, pos, pos)
            return True
        if it.command == CMD_LOITER_TIME and t - self._t_arrive >= it.params[0]:
            self._event("loiter_time_done", t, loitered_s=t - self._t_arrive)
            self._complete(t, pos, pos)
            return True
        return False  # NAV_LOITER_UNLIM: until the run's duration

    def _radius(self, it: MissionItem) -> float:
        """Loiter radius: param3, else the default (a multirotor's: ArduCopter's CIRCLE_RADIUS)."""
        if self.copter and not abs(it.params[2]) > 0:
            return COPTER_CIRCLE_RADIUS_M
        return it.loiter_radius_m

    # -------------------------------------------------------------- multirotor
    @staticmethod
    def _copter_acceptance(it: MissionItem) -> float:
        """NAV_WAYPOINT param2, else :data:`COPTER_ACCEPTANCE_M` (also for loiter points)."""
        if it.command == CMD_WAYPOINT and it.params[1] > 0:
            return float(it.params[1])
        return COPTER_ACCEPTANCE_M

    def _step_copter(self, t: float, pos: np.ndarray) -> bool:
        """A multirotor's waypoint or loiter point: reached within the acceptance radius in
        3-D (or past the plane through it perpendicular to the leg), then held there for
        the hold time (NAV_WAYPOINT param1), the loiter time, or for ever (UNLIM)."""
        it = self._cur
        if self._hold_since is None:
            c = it.enu
            s, d = _closest_on_segment(self._last_pos, pos, c)
            if d < self._leg_min[0]:
                self._leg_min = (d, self._last_t + s * (t - self._last_t))
            leg = c - self._prev
            L = float(np.linalg.norm(leg))
            crossed = L > 1e-6 and float((pos - self._prev) @ leg) / L >= L
            acc = self._copter_acceptance(it)
            if self._leg_min[0] <= acc or crossed:
                how = "radius" if self._leg_min[0] <= acc else "plane"
                self._record_pass(it, self._leg_min[0], self._leg_min[1], how, t_accept=t)
                if it.command == CMD_WAYPOINT and it.hold_s <= 0:
                    self._complete(t, pos, c)
                    return True
                self._hold_since = self._t_arrive = t
            return False
        if it.command == CMD_WAYPOINT and t - self._hold_since >= it.hold_s:
            self._complete(t, pos, it.enu)
            return True
        if it.command == CMD_LOITER_TIME and t - self._hold_since >= it.params[0]:
            self._event("loiter_time_done", t, loitered_s=t - self._hold_since)
            self._complete(t, pos, it.enu)
            return True
        return False   # NAV_LOITER_UNLIM: until the run's duration

    def _next_nav(self, it: MissionItem) -> MissionItem | None:
        """The navigation row flown after ``it`` (DO_JUMP counters read, not spent)."""
        items, k = self.mission.items, it.index + 1
        for _ in range(len(items) + 2):
            if k >= len(items):
                return None
            nxt = items[k]
            if nxt.is_nav:
                return nxt
            k = (int(nxt.params[0]) if nxt.command == CMD_DO_JUMP and self._jumps_left[nxt.index] != 0
                 else k + 1)
        return None

    def _end_speed(self, it: MissionItem) -> float:
        """Speed to arrive at ``it`` with: 0 where the vehicle stops there, else the cruise
        speed times the cosine of the turn onto the next leg (0 past 90 deg)."""
        if it.command != CMD_WAYPOINT or it.hold_s > 0:
            return 0.0
        nxt = self._next_nav(it)
        if nxt is None or nxt.command != CMD_WAYPOINT:
            return 0.0
        u, w = it.enu - self._prev, nxt.enu - it.enu
        nu, nw = float(np.linalg.norm(u)), float(np.linalg.norm(w))
        if nu < 1e-6 or nw < 1e-6:
            return 0.0
        return self.airspeed_mps * max(0.0, float(u @ w) / (nu * nw))

    def _target_copter(self, pos: np.ndarray) -> NavTarget:
        if self.finished:
            at, _, _, idx = self._end_loiter
            return NavTarget("hold", at.copy(), at.copy(), float(at[2]), self.airspeed_mps,
                             0.0, True, COPTER_ACCEPTANCE_M, idx)
        it = self._cur
        acc = self._copter_acceptance(it)
        if it.command == CMD_LOITER_TURNS:
            return NavTarget("loiter", self._prev.copy(), it.enu.copy(), float(it.enu[2]),
                             self.airspeed_mps, self._radius(it), bool(it.loiter_cw), acc, it.index)
        if self._hold_since is not None:
            return NavTarget("hold", it.enu.copy(), it.enu.copy(), float(it.enu[2]),
                             self.airspeed_mps, 0.0, True, acc, it.index)
        return NavTarget("track", self._prev.copy(), it.enu.copy(), float(it.enu[2]),
                         self.airspeed_mps, 0.0, True, acc, it.index, self._end_speed(it))

    def _target(self, pos: np.ndarray) -> NavTarget:
        if self.copter:
            return self._target_copter(pos)
        if self.finished:
            centre, r, cw, idx = self._end_loiter
            return NavTarget("loiter", centre.copy(), centre.copy(), float(centre[2]),
                             self.airspeed_mps, float(r), bool(cw), DEFAULT_ACCEPTANCE_M, idx)
        it = self._cur
        if it.command in LOITER_COMMANDS or self._hold_since is not None:
            hold = it.command == CMD_WAYPOINT
            r = DEFAULT_LOITER_RADIUS_M if hold else it.loiter_radius_m
            cw = True if hold else it.loiter_cw
            return NavTarget("loiter", self._prev.copy(), it.enu.copy(), float(it.enu[2]),
                             self.airspeed_mps, float(r), bool(cw), it.acceptance_m, it.index)
        p, c = self._prev, it.enu
        px, py, pz = p.tolist()
        cx, cy, cz = c.tolist()
        lx, ly = cx - px, cy - py
        L2 = lx * lx + ly * ly
        x, y, _ = self._xyz
        s = 1.0 if L2 <= 1e-12 else min(1.0, max(0.0, ((x - px) * lx + (y - py) * ly) / L2))
        alt = pz + s * (cz - pz)
        return NavTarget("track", p.copy(), c.copy(), alt, self.airspeed_mps,
                         DEFAULT_LOITER_RADIUS_M, True, it.acceptance_m, it.index)
