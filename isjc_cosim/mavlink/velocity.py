"""Velocity you can trust: a source's reported velocity checked against its own positions.

A position message carries both a position and a velocity, and real firmware has not
always agreed with the MAVLink specification on the velocity's convention: ArduPilot
sent ``GLOBAL_POSITION_INT.vz`` positive *up* until early 2018 (Copter 3.6, Plane 3.9,
Rover 3.4 send it positive down, as the specification says).  A wrong sign is invisible
in the positions but flips the truth's vertical velocity in every climb and descent.

Each axis of the reported velocity is checked against the rate of change of the same
source's positions (over baselines of at least a second, against the trapezoid mean of
the velocities, :func:`axis_agreement`), and, for
GLOBAL_POSITION_INT, against the LOCAL_POSITION_NED velocity the vehicle sends beside it:

1. the data decide where the position moves enough on that axis (at least
   :data:`MIN_MOVING_STEPS` baselines faster than :data:`MOVING_RATE_MPS`): the reported
   sign when at least :data:`AGREE_FRACTION` of them agree with it, the opposite sign
   when that share agree with the flipped one, the position rate itself when neither;
2. otherwise the firmware decides (:func:`firmware_vz_up`: the autopilot's version from
   AUTOPILOT_VERSION or its STATUSTEXT banner), else the specification.

A source whose velocities are all zero while its positions move reports none: the
velocity is then the positions' rate of change.  What was decided is one line
(:func:`velocity_convention` returns it).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

#: a step's position rate above this is "moving" on that axis [m/s] (1 Hz fixes of mm
#: altitude and cm position resolve it; baro noise on the ground stays below it)
MOVING_RATE_MPS = 0.3
#: the data decide a convention from at least this many moving baselines
MIN_MOVING_STEPS = 5
#: ... when at least this share of them agree with it in sign
AGREE_FRACTION = 0.8

#: MAV_AUTOPILOT_ARDUPILOTMEGA
AUTOPILOT_ARDUPILOT = 3
#: the first ArduPilot releases that send GLOBAL_POSITION_INT.vz positive down, per
#: vehicle (the fix of February 2018 went into these)
ARDUPILOT_VZ_DOWN_SINCE = {"copter": (3, 6), "plane": (3, 9), "rover": (3, 4), "sub": (3, 6)}

_BANNER = re.compile(r"\b(?:Ardu|APM:?|APM)(Copter|Plane|Rover|rover2|Sub)\s*V?(\d+)\.(\d+)(?:\.(\d+))?",
                     re.IGNORECASE)
_VEHICLE_BY_MAV_TYPE = {1: "plane", 2: "copter", 3: "copter", 4: "copter", 10: "rover", 11: "rover",
                        12: "sub", 13: "copter", 14: "copter", 15: "copter", 19: "plane",
                        20: "plane", 21: "plane", 22: "plane", 23: "plane", 24: "plane",
                        25: "plane", 29: "copter"}


@dataclass(frozen=True)
class Firmware:
    """What the log says about the autopilot: ``vehicle`` (copter, plane, rover, sub or
    None), ``version`` (major, minor, patch) or None, and the text it came from."""

    autopilot: int | None = None
    vehicle: str | None = None
    version: tuple | None = None
    text: str = ""

    def __str__(self) -> str:
        if self.text:
            return self.text
        if self.version is not None:
            return f"Ardu{(self.vehicle or 'Pilot').capitalize()} V{'.'.join(map(str, self.version))}"
        return "unknown firmware"


def parse_banner(text: str) -> tuple[str, tuple] | None:
    """``"ArduCopter V3.5.7 (b11c6af3)"`` -> ("copter", (3, 5, 7)); None if not a banner."""
    m = _BANNER.search(text or "")
    if m is None:
        return None
    vehicle = m.group(1).lower().replace("rover2", "rover")
    return vehicle, (int(m.group(2)), int(m.group(3)), int(m.group(4) or 0))


def firmware_from(autopilot: int | None, mav_type: int | None, banners=(),
                  sw_version: int | None = None) -> Firmware:
    """The autopilot's identity from HEARTBEAT (``autopilot``, ``mav_type``), STATUSTEXT
    ``banners`` and AUTOPILOT_VERSION ``flight_sw_version`` (major << 24 | minor << 16 |
    patch << 8 | type)."""
    vehicle = _VEHICLE_BY_MAV_TYPE.get(mav_type) if mav_type is not None else None
    for text in banners:
        got = parse_banner(text)
        if got is not None:
            return Firmware(autopilot, got[0], got[1], text.split("(")[0].strip())
    if sw_version:
        v = ((sw_version >> 24) & 0xFF, (sw_version >> 16) & 0xFF, (sw_version >> 8) & 0xFF)
        return Firmware(autopilot, vehicle, v)
    return Firmware(autopilot, vehicle, None)


def firmware_vz_up(fw: Firmware) -> bool | None:
    """True when this firmware sends GLOBAL_POSITION_INT.vz positive up, False when
    positive down, None when the log does not say (not ArduPilot, or no version)."""
    if fw.autopilot not in (None, AUTOPILOT_ARDUPILOT) or fw.version is None:
        return None
    since = ARDUPILOT_VZ_DOWN_SINCE.get(fw.vehicle or "")
    if since is None:
        return None
    return tuple(fw.version[:2]) < since


#: positions are differenced over at least this baseline [s], so that their
#: quantisation (degE7 ~ 1.1 cm) stays far below MOVING_RATE_MPS at any message rate
BASELINE_S = 1.0


def _baselines(t, max_gap_s):
    """Index pairs (i, j) of consecutive samples at least BASELINE_S apart (or neighbours
    farther apart), skipping spans longer than ``max_gap_s``."""
    n = len(t)
    # every sample's partner at once; the walk from the first only follows them
    ends = np.maximum(np.arange(1, n + 1), np.searchsorted(t, t + BASELINE_S - 1e-9))
    wide = np.diff(t) > max_gap_s
    i, pairs = 0, []
    while i < n - 1:
        j = int(ends[i])
        if j >= n:
            break
        if j == i + 1 and wide[i]:
            i = j
            continue
        pairs.append((i, j))
        i = j
    return np.array(pairs, dtype=int).reshape(-1, 2)


def axis_agreement(t, p, v, *, max_gap_s: float) -> tuple[int, float, float]:
    """(moving baselines, share agreeing with ``v``'s sign, share agreeing with ``-v``'s)
    of one axis.  Over each baseline (:data:`BASELINE_S`) the position's rate dp/h is
    compared with the trapezoid mean of the velocities reported in it; a baseline moves
    when |dp/h| > MOVING_RATE_MPS, and agrees when the mean has the sign of dp and at
    least a third of its size (a velocity near zero while the position moves agrees
    with neither)."""
    t, p, v = (np.asarray(a, dtype=float) for a in (t, p, v))
    rate, mean = _rate_and_mean(t, p, v, max_gap_s)
    moving = np.abs(rate) > MOVING_RATE_MPS
    n = int(moving.sum())
    if n == 0:
        return 0, float("nan"), float("nan")
    r, m = rate[moving], mean[moving]
    big = np.abs(m) >= np.abs(r) / 3.0
    same = np.mean((np.sign(m) == np.sign(r)) & big)
    flip = np.mean((np.sign(-m) == np.sign(r)) & big)
    return n, float(same), float(flip)


def position_rate(t, pos) -> np.ndarray:
    """The positions' rate of change at each sample (second-order finite differences)."""
    return np.gradient(np.asarray(pos, dtype=float), np.asarray(t, dtype=float), axis=0)


_AXES = ("east", "north", "vertical")
_FIELDS = {"GLOBAL_POSITION_INT": ("vy", "vx", "vz"), "HIL_STATE_QUATERNION": ("vy", "vx", "vz"),
           "LOCAL_POSITION_NED": ("vy", "vx", "vz")}


def velocity_convention(t, pos, vel, kind: str, *, max_gap_s: float, firmware: Firmware | None = None,
                        local=None) -> tuple[np.ndarray, str | None, str | None, list]:
    """The velocities in the specification's convention, a one-line note of the
    convention found (None when the source follows the specification, or the data cannot
    say), a warning (None, or what contradicts the positions in both signs) and the axes
    whose velocity should be the positions' rate (:func:`position_rate`) instead: all
    three for a source reporting none, else those the warning names.  Those axes are not
    replaced here, so that position jumps can first be checked against what the source
    reported.

    ``pos``/``vel``: (n, 3) ENU as decoded by the specification (NED fields, vz down).
    ``local``: optional (t, vel (m, 3) ENU) of the vehicle's LOCAL_POSITION_NED, a second
    opinion on the vertical sign where the position rate cannot tell.
    """
    t, pos, vel = np.asarray(t, float), np.asarray(pos, float), np.array(vel, dtype=float)
    fields = _FIELDS.get(kind, ("vy", "vx", "vz"))
    fd = position_rate(t, pos)
    moving = np.median(np.linalg.norm(fd, axis=1)) > 0.5 if len(t) > 2 else False
    if np.all(vel == 0) and (moving or np.any(np.abs(np.diff(pos, axis=0)) > 1.0)):
        return vel, None, (f"{kind} velocities are all zero while the position moves (the "
                           "source reports none): using the positions' rate of change"), [0, 1, 2]
    notes, bad, replace = [], [], []
    horizontal = _horizontal_convention(t, pos, vel, max_gap_s)
    if horizontal is not None:
        (ox, oy), (sx, sy), text = horizontal
        vel[:, 0], vel[:, 1] = sx * vel[:, ox].copy(), sy * vel[:, oy].copy()
        notes.append(f"{kind} horizontal velocity is {text}: the positions' rate fits it "
                     "far better; put back to the specification")
    for k in range(3):
        n, same, flip = axis_agreement(t, pos[:, k], vel[:, k], max_gap_s=max_gap_s)
        field = f"{kind}.{fields[k]}"
        if n >= MIN_MOVING_STEPS and same >= AGREE_FRACTION:
            if k == 2 and firmware is not None and firmware_vz_up(firmware) and kind == "GLOBAL_POSITION_INT":
                notes.append(f"{field} follows the specification (positive down) in {same:.0%} "
                             f"of {n} climbing or sinking 1-s baselines, although {firmware} is "
                             "older than the fix: the data decide")
            continue
        if n >= MIN_MOVING_STEPS and flip >= AGREE_FRACTION:
            vel[:, k] = -vel[:, k]
            sense = "positive up" if k == 2 else "of the opposite sign"
            why = ""
            if k == 2 and firmware is not None and firmware_vz_up(firmware):
                why = f", as {firmware} sends it"
            notes.append(f"{field} is {sense}{why}: its sign agrees with the positions' rate "
                         f"in {flip:.0%} of {n} moving 1-s baselines (reported sign {same:.0%}); "
                         "flipped to the specification")
            continue
        if n >= MIN_MOVING_STEPS:
            replace.append(k)
            bad.append(f"{field} agrees with the positions' rate in neither sign ({same:.0%} / "
                       f"{flip:.0%} of {n} moving 1-s baselines): using the positions' rate of "
                       f"change on the {_AXES[k]} axis")
            continue
        if k != 2 or kind != "GLOBAL_POSITION_INT":
            continue
        # too little vertical motion for the data to decide: LOCAL_POSITION_NED, then firmware
        verdict = _vertical_from_local(t, vel[:, 2], local)
        if verdict is not None:
            if verdict:
                vel[:, 2] = -vel[:, 2]
                notes.append(f"{field} is positive up: opposite to the vehicle's "
                             "LOCAL_POSITION_NED vz; flipped to the specification")
            continue
        if firmware is not None and firmware_vz_up(firmware):
            vel[:, 2] = -vel[:, 2]
            notes.append(f"{field} taken as positive up, as {firmware} sends it (the positions "
                         f"climb or sink in only {n} 1-s baselines, too few to tell); flipped to the "
                         "specification")
    return vel, ("; ".join(notes) or None), ("; ".join(bad) or None), replace


def _rate_and_mean(t, p, v, max_gap_s):
    """Per baseline: the position's rate and the reported velocity's trapezoid mean."""
    pairs = _baselines(t, max_gap_s)
    area = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])
    i, j = pairs[:, 0], pairs[:, 1]
    h = t[j] - t[i]
    return (p[j] - p[i]) / h, (area[j] - area[i]) / h


def _horizontal_convention(t, pos, vel, max_gap_s):
    """None when the reported east/north velocity fits the positions' rate best as the
    specification says; else ((source of east, of north), (signs), description) of the
    swap and/or sign flips that fits it at least four times better (RMS over baselines)."""
    t = np.asarray(t, float)
    if len(_baselines(t, max_gap_s)) < MIN_MOVING_STEPS:
        return None
    rx, _ = _rate_and_mean(t, pos[:, 0], vel[:, 0], max_gap_s)
    ry, _ = _rate_and_mean(t, pos[:, 1], vel[:, 1], max_gap_s)
    if np.sum(np.hypot(rx, ry) > MOVING_RATE_MPS) < MIN_MOVING_STEPS:
        return None
    means = {k: _rate_and_mean(t, pos[:, 0], vel[:, k], max_gap_s)[1] for k in (0, 1)}
    fits = {}
    for order in ((0, 1), (1, 0)):
        for signs in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
            ex, ny = signs[0] * means[order[0]], signs[1] * means[order[1]]
            fits[(order, signs)] = float(np.sqrt(np.mean((rx - ex) ** 2 + (ry - ny) ** 2)))
    best = min(fits, key=fits.get)
    if best == ((0, 1), (1, 1)) or fits[best] * 4.0 > fits[((0, 1), (1, 1))]:
        return None
    names = {0: "vy", 1: "vx"}           # ENU east is the field vy, north vx
    (ox, oy), (sx, sy) = best
    text = (f"east = {'-' if sx < 0 else ''}{names[ox]}, north = {'-' if sy < 0 else ''}"
            f"{names[oy]}")
    return best[0], best[1], text


def _vertical_from_local(t, vz_enu, local) -> bool | None:
    """True when GLOBAL_POSITION_INT's vertical velocity has the opposite sign of the
    same instants' LOCAL_POSITION_NED one, False when the same, None when unknown."""
    if local is None or len(local[0]) == 0:
        return None
    lt, lv = np.asarray(local[0], float), np.asarray(local[1], float)
    j = np.clip(np.searchsorted(lt, t), 0, len(lt) - 1)
    j = np.where((j > 0) & (np.abs(lt[j - 1] - t) < np.abs(lt[j] - t)), j - 1, j)
    close = np.abs(lt[j] - t) < 0.05
    a, b = vz_enu[close], lv[j[close], 2]
    sel = np.abs(b) > MOVING_RATE_MPS
    if sel.sum() < MIN_MOVING_STEPS:
        return None
    same = np.mean(np.sign(a[sel]) == np.sign(b[sel]))
    if same >= AGREE_FRACTION:
        return False
    if same <= 1.0 - AGREE_FRACTION:
        return True
    return None
