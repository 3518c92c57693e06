"""Placing a foreign track in the scenario, choosing its flying part, and checking it.

A recorded log of a real vehicle was flown somewhere else on Earth, starts on the
ground and may contain things no vehicle can do.  Three steps, applied by the reader
(:func:`~.reader.read_truth`) to the chosen vehicle's position samples:

**Window** (:func:`parse_window`, :func:`choose_window`).  Only samples inside
``[start, end]`` seconds of the source's clock are kept.  The automatic window
(``"auto"``) is the longest gap-free airborne part of any sortie: the sorties (takeoff
to landing) are found by :func:`~.sorties.find_sorties` from the best signal the source
carries (EXTENDED_SYS_STATE ``landed_state``, the HEARTBEAT armed flag, else height
above the log's home and horizontal speed).  ``"all"`` keeps every sample.  A window
without a flying sample, or across a gap, is an error naming the nearest usable ones.

**Anchor** (:class:`Anchor`, :func:`parse_anchor`).  Where the track goes:

- ``none``: geodetic positions as they are (ENU about the scenario origin);
- ``first-fix[:X,Y[,Z]]``: translate so that the window's first flying fix lies at the
  ENU point (X, Y, Z) of the scenario (default: the scenario's E-UAV start);
- ``LAT,LON[,ALT]``: that point of the log becomes the scenario origin (ALT default:
  the log's home altitude).

The translation is done in the log's own tangent plane (positions are decoded in a
frame under the first fix / the given point and then shifted), so distances and
headings of the recorded flight are kept exactly, whatever the distance travelled.

**Altitude** (:func:`parse_alt`).  ``anchor`` (default): as the anchor says (``none``:
MSL minus the origin's altitude; a point: above ALT or the log's home; ``first-fix``:
the first fix at Z).  ``home``: z = height above the log's home.  A number DZ [m]:
z = height above the log's home + DZ, so a copter at 20 m can be flown at the
scenario's E-UAV altitudes (``--eve-alt 100`` puts it at 120 m).

**Plausibility** (:func:`check_impossible`, :func:`check_jumps`).  Altitudes outside
[:data:`MIN_ALT_MSL_M`, :data:`MAX_ALT_MSL_M`] or speeds above :data:`MAX_SPEED_MPS`
are errors.  A step between two samples that contradicts the reported velocities
(trapezoid rule) by more than :func:`jump_tolerance_m` is a warning; when such jumps
make up :data:`INTERLEAVE_FRACTION` of the steps the positions are two tracks
interleaved under one system id, an error.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import SourceError
# the syntax of the placement keys is part of the scenario's definition (validated when a
# scenario is loaded, whatever the source); the reader uses the same parsers
from ..scenario import (MAX_ALT_MSL_M, MIN_ALT_MSL_M, Anchor, parse_alt,  # noqa: F401
                        parse_anchor, parse_window)
from .sorties import flying_mask, nearest_windows, usable_windows

#: MAV_MODE_FLAG_SAFETY_ARMED
ARMED_FLAG = 128

#: no MAVLink E-UAV flies supersonic [m/s]
MAX_SPEED_MPS = 340.0
#: a step may disagree with the velocities by this much before it is a jump [m]
#: (GPS/EKF resets of a few metres are normal)
JUMP_TOL_M = 10.0
#: jerk scale bounding the trapezoid rule's error between samples [m/s^3]
JUMP_JERK_MPS3 = 10.0
#: this share of jumping steps (and at least INTERLEAVE_MIN_JUMPS) = two interleaved tracks
INTERLEAVE_FRACTION, INTERLEAVE_MIN_JUMPS = 0.2, 4
#: the vehicle's clock going back by more than this is a reboot [s] (less: a duplicate
#: or a reordered packet, dropped)
REBOOT_BACKSTEP_S = 1.0
#: more reboots than this in one log: two vehicles' clocks interleaved under one sysid
MAX_REBOOTS = 3


#: mean Earth radius (IUGG) for great-circle distances [m]
EARTH_RADIUS_M = 6_371_008.8


def great_circle_m(lat1_deg, lon1_deg, lat2_deg, lon2_deg) -> float:
    """Great-circle distance on the mean sphere [m] (haversine)."""
    a1, b1, a2, b2 = (math.radians(float(v)) for v in (lat1_deg, lon1_deg, lat2_deg, lon2_deg))
    h = math.sin((a2 - a1) / 2) ** 2 + math.cos(a1) * math.cos(a2) * math.sin((b2 - b1) / 2) ** 2
    return 2.0 * EARTH_RADIUS_M * math.asin(min(1.0, math.sqrt(h)))


def jump_tolerance_m(h_s):
    """Allowed disagreement between a step and its trapezoid-rule velocity integral [m]."""
    h = np.asarray(h_s, dtype=float)
    return JUMP_TOL_M + h ** 3 * JUMP_JERK_MPS3 / 12.0


#: the reader's ``origin_from_first_fix``: the origin under the first fix, z above home
ORIGIN_AT_FIRST_FIX = Anchor("first-fix", target_enu=(0.0, 0.0, None))


# ------------------------------------------------------------------ the flying part
def choose_window(t, sorties, window, *, source: str,
                  max_gap_s: float = math.inf) -> tuple[np.ndarray, str | None]:
    """Boolean mask of the samples to keep, and a one-line note of what was skipped (None
    when the automatic window keeps everything).

    ``auto``: the longest gap-free airborne part of any sortie
    (:func:`~.sorties.usable_windows`).  ``START:END``: those samples, refused when they
    hold no flight or span a gap (naming the nearest usable windows).
    """
    t = np.asarray(t, dtype=float)
    span = f"its positions cover {t[0]:.1f}..{t[-1]:.1f} s"
    if window == "all":
        return np.ones(len(t), dtype=bool), None
    wins = usable_windows(sorties)
    if window == "auto":
        if not wins:
            raise SourceError(f"the vehicle never flies ({span}, always on the ground); give "
                              "--eve-window START:END or --eve-window all", source=source)
        a, b, _, _, s = max(wins, key=lambda w: (w[1] - w[0], -w[0]))
        keep = (t >= a) & (t <= b)
        if keep.all():
            return keep, None                     # flying all through: nothing to say
        i = np.nonzero(keep)[0]
        part = ("" if (a, b) == (s.takeoff_s, s.landing_s) else
                f", its longest gap-free part: {b - a:.1f} of {s.duration_s:.1f} s")
        which = (f"sortie {s.index} of {len(sorties)} (the longest gap-free one{part})"
                 if len(sorties) > 1 or part else "the flight")
        return keep, (f"{which}: {t[i[0]]:.1f}..{t[i[-1]]:.1f} s of the source's clock; "
                      f"skipped {t[i[0]] - t[0]:.1f} s before its takeoff and "
                      f"{t[-1] - t[i[-1]]:.1f} s after its landing")
    start, end = window
    keep = (t >= start - 1e-9) & (t <= end + 1e-9)
    shown = f"{start:g}:{end:g}".replace("-inf", "").replace("inf", "")
    near = f"; usable windows nearby: {nearest_windows(sorties, start, end)}"
    if keep.sum() < 2:
        raise SourceError(f"window {shown} s holds {int(keep.sum())} position sample(s); {span}"
                          + near, source=source)
    if not np.any(flying_mask(t[keep], sorties)):
        raise SourceError(f"no flight in window {shown} s (the vehicle is on the ground there); "
                          f"{span}" + near, source=source)
    i = np.nonzero(keep)[0]
    tk = t[i]
    long = np.nonzero(np.diff(tk) > max_gap_s)[0]
    if len(long):
        ga, gb = float(tk[long[0]]), float(tk[long[0] + 1])
        more = f" and {len(long) - 1} more" if len(long) > 1 else ""
        raise SourceError(f"window {shown} s spans a gap with no position from {ga:.1f} to "
                          f"{gb:.1f} s ({gb - ga:.1f} s){more}{near}", source=source)
    return keep, (f"window {t[i[0]]:.1f}..{t[i[-1]]:.1f} s of the source's clock; skipped "
                  f"{t[i[0]] - t[0]:.1f} s before and {t[-1] - t[i[-1]]:.1f} s after")


# ------------------------------------------------------------------ plausibility
def check_impossible(t, alt_msl_m, speed_mps, *, source: str, sysid: int) -> None:
    """SourceError for an altitude or a speed no vehicle has."""
    alt = np.asarray(alt_msl_m, dtype=float)
    bad = (alt < MIN_ALT_MSL_M) | (alt > MAX_ALT_MSL_M)
    if np.any(bad):
        i = int(np.argmax(bad))
        raise SourceError(f"sysid {sysid} reports an impossible altitude {alt[i] / 1e3:.3f} km MSL "
                          f"at t = {t[i]:.3f} s (allowed {MIN_ALT_MSL_M:g}..{MAX_ALT_MSL_M:g} m; "
                          f"{int(bad.sum())} such sample(s))", source=source)
    sp = np.asarray(speed_mps, dtype=float)
    bad = sp > MAX_SPEED_MPS
    if np.any(bad):
        i = int(np.argmax(bad))
        raise SourceError(f"sysid {sysid} reports an impossible speed {sp[i]:.1f} m/s at "
                          f"t = {t[i]:.3f} s (limit {MAX_SPEED_MPS:g} m/s; {int(bad.sum())} such "
                          "sample(s))", source=source)


def check_jumps(t, pos, vel, *, max_gap_s: float, source: str, sysid: int) -> str | None:
    """Steps that contradict the reported velocities: None, or a warning text.

    Raises SourceError when they are so many that the samples are two interleaved
    tracks under one system id.
    """
    t = np.asarray(t, dtype=float)
    if len(t) < 2:
        return None
    h = np.diff(t)
    step = np.diff(pos, axis=0)
    pred = h[:, None] * 0.5 * (vel[:-1] + vel[1:])
    miss = np.linalg.norm(step - pred, axis=1)
    checked = h <= max_gap_s
    jump = checked & (miss > jump_tolerance_m(h))
    n, n_checked = int(jump.sum()), int(checked.sum())
    if n == 0:
        return None
    i = int(np.argmax(np.where(jump, miss, -1.0)))
    first = float(t[int(np.argmax(jump))])
    text = (f"{n} of {n_checked} steps of sysid {sysid} jump against the reported velocity by "
            f"more than {JUMP_TOL_M:g} m (largest {miss[i]:.1f} m at t = {t[i]:.3f} s, first at "
            f"t = {first:.3f} s)")
    if n >= INTERLEAVE_MIN_JUMPS and n >= INTERLEAVE_FRACTION * n_checked:
        raise SourceError(text + ": two flights interleaved under one system id? Separate "
                                 "them (one sysid per vehicle) or cut the log", source=source)
    return text + "; a GPS glitch or a position reset"
