"""The truth reader: any MAVLink source -> :class:`~.track.TruthTrack` in local ENU.

``read_truth(source, frame)`` takes a ``.tlog`` path or a pymavlink connection string
(``udpin:HOST:PORT``, ``tcp:HOST:PORT``, a serial device ``/dev/ttyUSB0[,BAUD]``).

Which messages: of the vehicle's position messages the best one present is used,
HIL_STATE_QUATERNION > GLOBAL_POSITION_INT > LOCAL_POSITION_NED (ours carry all three;
ArduPilot/PX4 logs usually only GLOBAL_POSITION_INT).  Sample times are the vehicle's
own stamps (``time_usec`` / ``time_boot_ms``), not arrival times, so network jitter
does not bend the track.

Which vehicle: the system ids that send positions, less ground stations (sysid 255
or a HEARTBEAT of MAV_TYPE_GCS).  Several left -> SourceError asking for ``eve_sysid``.

Which part and where: the samples of one boot of the vehicle's clock, the flying part
of them (``window``), placed in the scenario by ``anchor`` / ``alt``
(:mod:`~.placement`); what was kept and how it was placed is in ``track.notes``.
Impossible altitudes or speeds and two flights interleaved under one system id are
errors; a position jump against the reported velocity is a warning.

Problems in the source are never silent: recoverable ones (corrupt bytes, a truncated
last record, gaps longer than ``max_gap_s``, non-increasing time stamps, samples whose
position or velocity is NaN or inf, dropped and counted) are issued as
:class:`TelemetryWarning` (Python ``warnings``) and listed in ``track.warnings``;
``strict=True`` turns them into SourceError.  A track refuses :meth:`TruthTrack.at`
inside a gap.  Unreadable sources raise :class:`~isjc_cosim.errors.SourceError`.

Command line: ``isjc-cosim inspect SOURCE`` prints a summary (:mod:`isjc_cosim.app.inspect`).
"""

from __future__ import annotations

import logging
import math
import time
import warnings
from itertools import repeat
from pathlib import Path

import numpy as np

from ..arguments import check_sysid
from ..errors import InputError, SourceError
from ..frames import LocalFrame, ecef_to_geodetic, geodetic_to_ecef
from .encode import G0, POSITION_MESSAGES
from .live import check_wait, is_connection_string, iter_live, open_input
from .placement import (MAX_REBOOTS, ORIGIN_AT_FIRST_FIX, REBOOT_BACKSTEP_S, Anchor,
                        check_impossible, check_jumps, choose_window,
                        great_circle_m, parse_alt, parse_anchor, parse_window)
from .collect import _choose_vehicle, _Collector
from .tlog import FrameStats, iter_blocks
from .sorties import find_sorties, flying_mask
from .track import TruthTrack, reconcile_positions
from .velocity import position_rate, velocity_convention

log = logging.getLogger(__name__)


class TelemetryWarning(UserWarning):
    """A recoverable problem in a telemetry source (the track is still usable)."""


#: a first fix farther than this from the scenario origin is warned about (run refuses)
FAR_FROM_ORIGIN_M = 10e3


#: jerk scale [m/s^3] bounding the trapezoid-rule error when geodetic positions are
#: reconciled with the velocities (a fixed wing rolling into a 2 g turn within ~1 s)
RECONCILE_JERK_MPS3 = 10.0

#: LOCAL_POSITION_NED must agree with the geodetic fixes this well to refine them
REFINE_POS_TOL_M, REFINE_VEL_TOL_MPS = 0.05, 0.02


def _refine_with_local(lpn, t, pos, vel, kind, placed) -> str:
    """Replace degE7/mm, cm/s samples by the same instants' float LOCAL_POSITION_NED.

    Only when the vehicle's LOCAL_POSITION_NED (``lpn``: its rows, or None) evidently
    shares our origin: at every common time stamp it agrees with the geodetic fix within
    the geodetic fields' quantisation (``REFINE_*_TOL``).  Our own logs pass (their local
    origin is the scenario origin), so their positions are good to float32 rather than
    ~1 cm, and the Hermite velocities between 50 Hz samples do not amplify that
    quantisation.  Of several messages with one stamp the last counts.  Modifies
    ``pos``/``vel`` in place; returns the message label.
    """
    if lpn is None or placed:
        return kind
    ms = lpn["time_boot_ms"].astype(np.int64)
    stamps, from_end = np.unique(ms[::-1], return_index=True)
    last = len(ms) - 1 - from_end                # the last message of each stamp
    want = np.rint(t * 1e3).astype(np.int64)     # round(t * 1e3): halves to even
    j = np.minimum(np.searchsorted(stamps, want), len(stamps) - 1)
    hit = np.flatnonzero(stamps[j] == want)
    m = lpn[last[j[hit]]]
    near = np.abs(m["time_boot_ms"].astype(float) * 1e-3 - t[hit]) < 5e-4
    idx, m = hit[near], m[near]
    if len(idx) < max(2, len(t) // 2):
        return kind
    lp, lv = _ned_columns(m, "x", "y", "z"), _ned_columns(m, "vx", "vy", "vz")
    if (np.max(np.abs(lp - pos[idx])) < REFINE_POS_TOL_M
            and np.max(np.abs(lv - vel[idx])) < REFINE_VEL_TOL_MPS):
        pos[idx], vel[idx] = lp, lv
        return f"{kind}+LOCAL_POSITION_NED"
    log.info("LOCAL_POSITION_NED does not share the scenario origin; not used")
    return kind


def _ned_columns(rows, north, east, down, scale=None) -> np.ndarray:
    """(len(rows), 3) ENU of the NED fields ``north``, ``east``, ``down`` of ``rows``
    (times ``scale``), as :func:`~isjc_cosim.frames.ned_to_enu` of each sample."""
    v = np.column_stack([rows[north], rows[east], rows[down]]).astype(float)
    if scale is not None:
        v = v * scale
    return np.column_stack([v[:, 1], v[:, 0], -v[:, 2]])


def _times(rows, kind) -> np.ndarray:
    """The vehicle's time stamp of each sample [s]."""
    if kind == "HIL_STATE_QUATERNION":
        return rows["time_usec"].astype(float) * 1e-6
    return rows["time_boot_ms"].astype(float) * 1e-3


def _speeds_h(rows, kind) -> np.ndarray:
    """The horizontal speed of each sample [m/s], as ``math.hypot`` gives it (numpy's
    hypot differs from it in the last bit now and then)."""
    h = np.fromiter(map(math.hypot, rows["vx"].tolist(), rows["vy"].tolist()), dtype=float,
                    count=len(rows))
    return h if kind == "LOCAL_POSITION_NED" else h * 1e-2


def _clock_keys(rows, t, kind) -> list:
    """The columns that tell a repeated sample from a new one at the same stamp."""
    if kind == "LOCAL_POSITION_NED":
        def r3(col):
            return np.fromiter(map(round, rows[col].tolist(), repeat(3)), dtype=float,
                               count=len(rows))
        return [rows["time_boot_ms"].astype(np.int64), r3("x"), r3("y")]
    return [t, rows["lat"].astype(np.int64), rows["lon"].astype(np.int64)]


def _first_seen(keys) -> np.ndarray:
    """True where no earlier sample has the same key (all columns equal)."""
    n = len(keys[0])
    order = np.lexsort(keys[::-1])
    same = np.ones(max(n - 1, 0), dtype=bool)
    for k in keys:
        ks = k[order]
        same &= ks[1:] == ks[:-1]
    starts = np.flatnonzero(np.concatenate([[True], ~same]))
    out = np.zeros(n, dtype=bool)
    out[np.minimum.reduceat(order, starts)] = True
    return out


def _one_clock(rows, t, speed, kind, problems, source, sysid) -> np.ndarray:
    """The indices of the samples of one boot of the vehicle, in increasing time.

    A stamp that does not increase is dropped when it repeats a sample already seen
    in its boot (a duplicate or a replayed stretch) or steps back by less than
    REBOOT_BACKSTEP_S (a reordered packet); a larger step back to a new sample is a
    reboot, which starts a new boot segment.  The segment with most moving samples is
    used (the others are reported); more than MAX_REBOOTS reboots is two clocks
    interleaved, an error.  Each segment is found at once: the running maximum of its
    stamps is the last kept one, and a reboot is the first big step back to a key not
    seen since the segment began.
    """
    n = len(t)
    segs, backs, dropped, first_drop = [], [], 0, None
    keys = None
    s = 0
    while s < n:
        last = np.maximum.accumulate(t[s:])[:-1]
        up = t[s + 1:] > last
        back = ~up & (last - t[s + 1:] > REBOOT_BACKSTEP_S)
        end = n
        if back.any():
            if keys is None:
                keys = _clock_keys(rows, t, kind)
            new = _first_seen([k[s:] for k in keys])[1:]
            reboot = np.flatnonzero(back & new)
            if len(reboot):
                end = s + 1 + int(reboot[0])
                backs.append((float(last[reboot[0]]), float(t[end])))
        inside = up[:end - s - 1]
        segs.append(np.concatenate([[s], s + 1 + np.flatnonzero(inside)]))
        lost = np.flatnonzero(~inside)
        if len(lost):
            dropped += len(lost)
            first_drop = float(t[s + 1 + lost[0]]) if first_drop is None else first_drop
        if len(backs) > MAX_REBOOTS:
            backs += [None] * _more_reboots(t, keys, end)
            break
        s = end
    if dropped:
        problems.append(f"dropped {dropped} {kind} samples whose time stamp did not increase "
                        f"(first at t = {first_drop:.3f} s; duplicate, replayed or reordered)")
    if len(backs) > MAX_REBOOTS:
        raise SourceError(f"the clock of sysid {sysid} goes back {len(backs)} times (first "
                          f"{backs[0][0]:.1f} -> {backs[0][1]:.1f} s): two flights interleaved under "
                          "one system id? Separate them (one sysid per vehicle) or cut the log",
                          source=source)
    if len(segs) == 1:
        return segs[0]
    moving = [int(np.count_nonzero(speed[seg] > 2.0)) + 1e-3 * len(seg) for seg in segs]
    best = max(range(len(segs)), key=lambda k: moving[k])
    used = segs[best]
    steps = ", ".join(f"{a:.1f} -> {b:.1f} s" for a, b in backs)
    problems.append(f"the clock of sysid {sysid} went back ({steps}: a reboot); using boot "
                    f"{best + 1} of {len(segs)} ({t[used[0]]:.1f}..{t[used[-1]]:.1f} s, "
                    f"{len(used)} samples), dropped {sum(map(len, segs)) - len(used)} samples of "
                    "the other boot(s)")
    return used


def _more_reboots(t, keys, s) -> int:
    """The reboots after the one that starts at sample ``s`` (one at a time: only the
    error naming their count needs them)."""
    key = list(zip(*(k.tolist() for k in keys)))
    t = t.tolist()
    count, last, seen = 0, t[s], {key[s]}
    for i in range(s + 1, len(t)):
        if t[i] > last:
            last = t[i]
        elif key[i] not in seen and last - t[i] > REBOOT_BACKSTEP_S:
            count, last, seen = count + 1, t[i], set()
        seen.add(key[i])
    return count


def _rowwise(x, m) -> np.ndarray:
    """``x @ m`` for each row of ``x`` (n, 3) as a product of one (3,) vector: numpy's
    matrix product rounds differently from its vector product, and a sample's ENU must
    not depend on how many were converted with it."""
    return np.matmul(x[:, None, :], m)[:, 0, :]


def _geodetic_to_enu(frame: LocalFrame, lat, lon, alt) -> np.ndarray:
    """(n, 3) :meth:`LocalFrame.geodetic_to_enu` of each sample, as of one."""
    return _rowwise(geodetic_to_ecef(lat, lon, alt) - frame._o, frame._r.T)


def _enu_to_geodetic(frame: LocalFrame, enu):
    """:meth:`LocalFrame.enu_to_geodetic` of each row of ``enu`` (n, 3), as of one."""
    return ecef_to_geodetic(_rowwise(enu, frame._r) + frame._o)


def _geodetic(rows, t, kind, base: LocalFrame, local_origin) -> np.ndarray:
    """(n, 4): t, lat, lon, alt MSL of each sample (LOCAL_POSITION_NED through its origin)."""
    if kind == "LOCAL_POSITION_NED":
        lat, lon, alt = _enu_to_geodetic(local_origin or base, _ned_columns(rows, "x", "y", "z"))
    else:
        lat, lon, alt = (rows[f].astype(float) * s for f, s in
                         (("lat", 1e-7), ("lon", 1e-7), ("alt", 1e-3)))
    return np.column_stack([t, lat, lon, alt])


def _table(col, key):
    """The rows of stream ``key`` (:meth:`_Stream.table`), or None if it has none."""
    return col.pos[key].table()[0] if key in col.pos and col.pos[key] else None


def _home_alt(col, sysid, kind, local_origin, local_base, geo) -> tuple[float, str]:
    """The log's home altitude [m MSL] and where it came from."""
    if sysid in col.home:
        return col.home[sysid].altitude * 1e-3, "HOME_POSITION"
    for key, v in col.pos.items():
        if key[0] == sysid and key[2] == "GLOBAL_POSITION_INT" and v:
            first = v.table()[0][0]
            return (int(first["alt"]) - int(first["relative_alt"])) * 1e-3, \
                "GLOBAL_POSITION_INT relative_alt"
    if kind == "LOCAL_POSITION_NED":  # its z = 0 (the EKF origin, usually home)
        return local_base.alt0_m, ("GPS_GLOBAL_ORIGIN" if local_origin is not None
                                   else "the assumed local origin")
    return float(geo[0, 3]), "the first fix"


def _events(evs, lo, hi):
    return [(c, v) for q, c, v in evs if lo <= q <= hi]


def _placement(anchor: Anchor, alt_mode, frame: LocalFrame, start_enu, first_geo, home_alt):
    """(decoding frame, ENU offset (3,), output frame) for an anchor and altitude mode."""
    lat0, lon0, alt0 = (float(v) for v in first_geo)
    if anchor.mode == "none":
        dec, off = frame, np.zeros(3)
        if great_circle_m(lat0, lon0, frame.lat0_deg, frame.lon0_deg) > FAR_FROM_ORIGIN_M:
            # far away the scenario's axes are tilted against the vehicle's NED: work in
            # the vehicle's own plane and convert at the end (_to_frame)
            dec = LocalFrame(lat0, lon0, frame.alt0_m)
    elif anchor.mode == "point":
        plat, plon, palt = anchor.point
        dec, off = LocalFrame(plat, plon, home_alt if palt is None else palt), np.zeros(3)
    else:
        target = anchor.target_enu if anchor.target_enu is not None else start_enu
        if target is None:
            raise InputError("first-fix needs an ENU target point (first-fix:X,Y[,Z]) or a "
                             "scenario whose E-UAV start it can use", key="anchor")
        dec = LocalFrame(lat0, lon0, home_alt)
        p0 = dec.geodetic_to_enu(lat0, lon0, alt0)
        off = np.array([target[0] - p0[0], target[1] - p0[1], 0.0])
        if alt_mode == "anchor" and len(target) > 2 and target[2] is not None:
            off[2] = target[2] - p0[2]
    if alt_mode != "anchor":
        z_home = float(dec.geodetic_to_enu(lat0, lon0, home_alt)[2])
        off[2] = -z_home + (0.0 if alt_mode == "home" else float(alt_mode))
    out = frame if anchor.mode == "none" or np.any(np.abs(off) >= 1e-9) else dec
    return dec, off, out


def _to_frame(pos, vel, src: LocalFrame, dst: LocalFrame):
    """Positions and velocities from ``src``'s ENU to ``dst``'s (exact, any distance)."""
    p = dst.geodetic_to_enu(*src.enu_to_geodetic(pos))
    v = vel @ src._r @ dst._r.T   # ENU -> ECEF -> ENU rotations (orthonormal)
    return p, v


def _position_stream(col: _Collector, sysid: int, anchor: Anchor, *, source: str,
                     problems: list):
    """Step 1: the vehicle's best position message and its busiest component.

    Returns (kind, compid, rows, seq, local_origin): the stream's rows and arrival
    numbers (:meth:`_Stream.table`); LOCAL_POSITION_NED's origin is the vehicle's
    GPS_GLOBAL_ORIGIN when it sends one (else None: the scenario origin).
    """
    kind = next(k for k in POSITION_MESSAGES if any(key[0] == sysid and key[2] == k for key in col.pos))
    comps = {key[1]: len(v) for key, v in col.pos.items() if key[0] == sysid and key[2] == kind}
    compid = max(sorted(comps), key=lambda c: comps[c])
    if len(comps) > 1:
        log.info("%s: sysid %d sends %s from components %s; using compid %d",
                 source, sysid, kind, sorted(comps), compid)
    rows, seq = col.pos[(sysid, compid, kind)].table()
    local_origin = None
    if kind == "LOCAL_POSITION_NED":
        o = col.origin.get(sysid)
        if o is not None:
            local_origin = LocalFrame(o.latitude * 1e-7, o.longitude * 1e-7, o.altitude * 1e-3)
        elif anchor.mode == "none":
            problems.append("LOCAL_POSITION_NED without GPS_GLOBAL_ORIGIN: assuming its origin is "
                            "the scenario origin")
    return kind, compid, rows, seq, local_origin


def _flying_part(col: _Collector, sysid: int, rows, seq, kind, frame: LocalFrame, local_origin, *,
                 window, source: str, problems: list, notes: list, max_gap_s: float):
    """Steps 2-3: one boot of the vehicle's clock, impossible values refused, the flying part.

    Returns (rows, t, geo, flying, keep_w, home_alt, home_from, sorties): the kept rows,
    their times, (t, lat, lon, alt) rows and flying flags, the window mask over the
    boot's samples, the home altitude with where it came from, and the boot's sorties.
    """
    t = _times(rows, kind)
    speeds = _speeds_h(rows, kind)
    used = _one_clock(rows, t, speeds, kind, problems, source, sysid)
    if len(used) < len(rows):
        rows, seq, t, speeds = rows[used], seq[used], t[used], speeds[used]
    geo = _geodetic(rows, t, kind, frame, local_origin)
    vd = rows["vz"].astype(float) * (1.0 if kind == "LOCAL_POSITION_NED" else 1e-2)
    check_impossible(geo[:, 0], geo[:, 3], np.hypot(speeds, vd), source=source, sysid=sysid)
    if len(rows) > 2 and not speeds.any():   # no velocity reported: the positions' rate
        near = LocalFrame(float(geo[0, 1]), float(geo[0, 2]), float(geo[0, 3]))
        enu = near.geodetic_to_enu(geo[:, 1], geo[:, 2], geo[:, 3])
        speeds = np.linalg.norm(position_rate(geo[:, 0], np.asarray(enu))[:, :2], axis=1)
    home_alt, home_from = _home_alt(col, sysid, kind, local_origin, local_origin or frame, geo)
    lo, hi = int(seq[0]), int(seq[-1])
    sorties, signal = find_sorties(geo[:, 0], geo[:, 3], speeds, home_alt_m=home_alt,
                                   landed=_events(col.landed[sysid], lo, hi),
                                   armed=_events(col.armed[sysid], lo, hi), max_gap_s=max_gap_s)
    keep_w, note = choose_window(geo[:, 0], sorties, window, source=source, max_gap_s=max_gap_s)
    if note:
        notes.append(note + (f" (sorties by {signal})" if window == "auto" else ""))
    flying = flying_mask(geo[:, 0], sorties)
    if keep_w.all():
        return rows, t, geo, flying, keep_w, home_alt, home_from, sorties
    return (rows[keep_w], t[keep_w], geo[keep_w], flying[keep_w], keep_w, home_alt, home_from,
            sorties)


def _decode(rows, t, kind, dec: LocalFrame, frame: LocalFrame, local_origin, off, *,
            sysid: int, source: str):
    """Step 5: (t, pos, vel, extras) of the finite samples in the decoding frame, shifted
    by the placement offset (:func:`~.encode.decode_position` of each sample, all at
    once); fewer than two is an error.  ``extras``: the (n, 3) attitude, rates and
    acceleration and the (n,) airspeed, each None where the message has none."""
    extras = dict.fromkeys(("att", "rates", "accel", "airspeed"))
    if kind == "LOCAL_POSITION_NED":
        pos = _ned_columns(rows, "x", "y", "z")
        origin = (local_origin or frame) if dec is not frame else local_origin
        if origin is not None:
            pos = _geodetic_to_enu(dec, *_enu_to_geodetic(origin, pos))
        vel = _ned_columns(rows, "vx", "vy", "vz")
    else:
        pos = _geodetic_to_enu(dec, *(rows[f].astype(float) * s for f, s in
                                      (("lat", 1e-7), ("lon", 1e-7), ("alt", 1e-3))))
        vel = _ned_columns(rows, "vx", "vy", "vz", 1e-2)
        if kind == "HIL_STATE_QUATERNION":
            extras.update(_hil_extras(rows))
    ok = np.isfinite(t) & np.isfinite(pos).all(axis=1) & np.isfinite(vel).all(axis=1)
    if np.count_nonzero(ok) < 2:
        raise SourceError(f"only {np.count_nonzero(ok)} usable {kind} sample(s) from sysid "
                          f"{sysid}; a track needs at least two", source=source)
    good = extras.pop("good", None)
    if not ok.all():
        extras = {k: None if v is None else v[ok] for k, v in extras.items()}
        t, pos, vel, good = t[ok], pos[ok], vel[ok], None if good is None else good[ok]
    if good is not None and not good.any():
        extras["att"] = extras["rates"] = None      # no kept sample has an attitude
    return t, pos + off, vel, extras


def _hil_extras(rows) -> dict:
    """HIL_STATE_QUATERNION's attitude (where its quaternion is finite and not near zero)
    and rates (NaN elsewhere; ``good`` says where), acceleration and true airspeed, as
    :func:`~.encode.decode_position` and :func:`~.encode.quaternion_to_euler` give them
    (the same sums in the same order, the angles by ``math``)."""
    q = rows["attitude_quaternion"].astype(float)
    with np.errstate(invalid="ignore", over="ignore"):
        norm = np.sqrt(((q[:, 0] * q[:, 0] + q[:, 1] * q[:, 1]) + q[:, 2] * q[:, 2])
                       + q[:, 3] * q[:, 3])               # np.linalg.norm of one: its dot
        good = np.isfinite(q).all(axis=1) & (norm > 0.5)
    w, x, y, z = (q[good] / norm[good, None]).T
    att = np.full((len(rows), 3), np.nan)
    rates = np.full((len(rows), 3), np.nan)
    n = int(np.count_nonzero(good))

    def by_math(fn, *cols):
        return np.fromiter(map(fn, *(c.tolist() for c in cols)), dtype=float, count=n)

    att[good, 0] = by_math(math.atan2, 2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    att[good, 1] = by_math(math.asin, np.clip(2 * (w * y - z * x), -1.0, 1.0))
    att[good, 2] = by_math(math.atan2, 2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    rates[good] = np.column_stack([rows["rollspeed"], rows["pitchspeed"],
                                   rows["yawspeed"]]).astype(float)[good]
    accel = np.column_stack([rows["xacc"], rows["yacc"], rows["zacc"]]).astype(float) * (G0 / 1e3)
    tas = rows["true_airspeed"].astype(float)
    airspeed = np.where(tas != 0, tas * 1e-2, np.nan)
    return {"att": att, "rates": rates, "accel": accel, "airspeed": airspeed, "good": good}


def _velocities(t, pos, vel, kind, dec: LocalFrame, *, max_gap_s: float, source: str,
                sysid: int, problems: list, notes: list, firmware=None, local=None):
    """Step 7: the reported velocities checked against the positions' rate of change
    (and LOCAL_POSITION_NED) and put in the specification's convention
    (:func:`~.velocity.velocity_convention`; a source reporting none gets the rate);
    position jumps against them are reported, and quantised geodetic positions are
    reconciled with them.  Returns (pos, vel)."""
    reported = bool(np.any(vel != 0))
    vel, note, bad, rate_axes = velocity_convention(t, pos, vel, kind.split("+")[0],
                                                    max_gap_s=max_gap_s, firmware=firmware,
                                                    local=local)
    if note:
        notes.append(note)
    if bad:
        problems.append(bad)
    if reported:      # a source reporting no velocity cannot contradict its steps
        jumps = check_jumps(t, pos, vel, max_gap_s=max_gap_s, source=source, sysid=sysid)
        if jumps:
            problems.append(jumps)
    if rate_axes:
        vel = vel.copy()
        vel[:, rate_axes] = position_rate(t, pos)[:, rate_axes]
    elif "+" not in kind and kind != "LOCAL_POSITION_NED":
        # degE7 / mm positions: reconcile with the cm/s velocities (track.reconcile_positions)
        q_n = 1e-7 * math.pi / 180.0 * 6.371e6
        q = np.array([q_n * math.cos(math.radians(dec.lat0_deg)), q_n, 1e-3])
        pos = reconcile_positions(t, pos, vel, q / math.sqrt(12.0), 0.01 / math.sqrt(12.0),
                                  RECONCILE_JERK_MPS3)
    return pos, vel


def _local_velocity(lpn):
    """(t, ENU velocity) of a vehicle's LOCAL_POSITION_NED rows (a second opinion on the
    vertical sign), or None."""
    if lpn is None:
        return None
    t = lpn["time_boot_ms"].astype(float) * 1e-3
    v = _ned_columns(lpn, "vx", "vy", "vz")
    order = np.argsort(t, kind="stable")
    return t[order], v[order]


def _gaps(t, max_gap_s: float, problems: list) -> list:
    """Step 9: the spans longer than ``max_gap_s`` without a position (reported)."""
    dt = np.diff(t)
    gaps = [(float(t[i]), float(t[i + 1])) for i in np.nonzero(dt > max_gap_s)[0]]
    if gaps:
        listed = ", ".join(f"{a:.2f}..{b:.2f} s ({b - a:.2f} s)" for a, b in gaps[:5])
        more = f" and {len(gaps) - 5} more" if len(gaps) > 5 else ""
        problems.append(f"{len(gaps)} gap(s) longer than max_gap_s = {max_gap_s:g} s with no "
                        f"position: {listed}{more}; the track refuses instants inside them")
    return gaps


def _check_distance(first_geo, frame: LocalFrame, anchor: Anchor, *, refuse_far_m, far_hint,
                    source: str, problems: list) -> None:
    """Step 10: an unplaced first fix far from the scenario origin is refused or reported."""
    d0 = great_circle_m(first_geo[1], first_geo[2], frame.lat0_deg, frame.lon0_deg)
    if anchor.mode == "none" and refuse_far_m is not None and d0 > refuse_far_m:
        raise SourceError(f"the first fix is {d0 / 1e3:,.0f} km from the scenario origin (more than "
                          f"{refuse_far_m / 1e3:g} km); {far_hint}", source=source)
    if anchor.mode == "none" and d0 > FAR_FROM_ORIGIN_M:
        problems.append(f"the first fix is {d0 / 1e3:.0f} km from the scenario origin "
                        f"({frame.lat0_deg:.4f}, {frame.lon0_deg:.4f}); place the track with an "
                        "anchor (--anchor first-fix, --origin-from-first-fix)")


def _build_track(col: _Collector, sysid: int, frame: LocalFrame, *, source: str,
                 anchor: Anchor, alt_mode, window, start_enu, max_gap_s: float,
                 problems: list, notes: list, refuse_far_m=None, far_hint="") -> TruthTrack:
    """The vehicle's track in ``frame``, step by step (each a function above), on the
    arrays of its samples."""
    kind, compid, rows, seq, local_origin = _position_stream(col, sysid, anchor, source=source,
                                                             problems=problems)
    dropped = col.nonfinite_note(sysid)
    if dropped:
        if len(rows) < 2:
            raise SourceError(f"only {len(rows)} usable {kind} sample(s) from sysid {sysid}, a "
                              f"track needs at least two; {dropped}", source=source)
        problems.append(dropped)
    rows, t, geo, flying, keep_w, home_alt, home_from, sorties = _flying_part(
        col, sysid, rows, seq, kind, frame, local_origin, window=window, source=source,
        problems=problems, notes=notes, max_gap_s=max_gap_s)
    # step 4: where the track goes
    i0 = int(np.argmax(flying)) if np.any(flying) else 0
    dec, off, out_frame = _placement(anchor, alt_mode, frame, start_enu, geo[i0, 1:], home_alt)
    if anchor.mode != "none":
        notes.append(f"placed by anchor {anchor} (altitude {alt_mode}; home {home_alt:.1f} m "
                     f"MSL from {home_from}): first flying fix at t = {geo[i0, 0]:.1f} s "
                     f"({geo[i0, 1]:.7f}, {geo[i0, 2]:.7f}) -> ENU "
                     f"{np.array2string(dec.geodetic_to_enu(*geo[i0, 1:]) + off, precision=2)} m")
    t, pos, vel, extras = _decode(rows, t, kind, dec, frame, local_origin, off, sysid=sysid,
                                  source=source)
    del rows
    lpn = _table(col, (sysid, compid, "LOCAL_POSITION_NED"))
    if kind != "LOCAL_POSITION_NED":             # step 6: float local positions if ours
        kind = _refine_with_local(lpn, t, pos, vel, kind, dec is not frame)
    local = None if kind.startswith("LOCAL") else _local_velocity(lpn)
    pos, vel = _velocities(t, pos, vel, kind, dec, max_gap_s=max_gap_s, source=source,
                           sysid=sysid, problems=problems, notes=notes,
                           firmware=col.firmware(sysid), local=local)
    if anchor.mode == "none" and dec is not frame:   # step 8: back into the scenario's axes
        pos, vel = _to_frame(pos, vel, dec, frame)
    gaps = _gaps(t, max_gap_s, problems)
    _check_distance(geo[0], frame, anchor, refuse_far_m=refuse_far_m, far_hint=far_hint,
                    source=source, problems=problems)
    return TruthTrack(t, pos, vel, out_frame, gaps=gaps, source=source, sysid=sysid, compid=compid,
                      message=kind, att=extras["att"], rates=extras["rates"],
                      accel=extras["accel"], airspeed=extras["airspeed"],
                      notes=list(notes), placed=anchor.mode != "none" or not bool(np.all(keep_w)),
                      sorties=sorties)


def read_truth(source, frame: LocalFrame | None = None, *, eve_sysid: int | None = None,
               origin_from_first_fix: bool = False, anchor="none", alt="anchor",
               window="auto", start_enu=None, max_gap_s: float = 5.0,
               timeout_s: float = 10.0, duration_s: float | None = None,
               strict: bool = False, on_open=None, refuse_far_m: float | None = None,
               far_hint: str = "place it with an anchor", on_progress=None) -> TruthTrack:
    """Read the E-UAV's truth from a .tlog or a live MAVLink source.

    Parameters
    ----------
    source : str or path
        ``.tlog`` file, or a pymavlink connection string (``udpin:127.0.0.1:14550``,
        ``tcp:127.0.0.1:5760``, ``/dev/ttyUSB0,57600``).
    frame : LocalFrame
        Scenario origin the ENU coordinates refer to (None: the default scenario's).
    eve_sysid : int, optional
        The E-UAV's system id where several vehicles send positions.
    origin_from_first_fix : bool
        Put the origin under the first flying fix: its latitude/longitude, and the
        source's home altitude (HOME_POSITION, else GLOBAL_POSITION_INT ``alt -
        relative_alt``, else the first fix's altitude) as z = 0; ``track.frame`` is that
        frame.  The same as ``anchor="first-fix:0,0"``.
    anchor : str or Anchor
        ``none`` | ``first-fix[:X,Y[,Z]]`` | ``LAT,LON[,ALT]``: where the track is placed
        (:mod:`~.placement`).  ``first-fix`` without a point goes to ``start_enu``.
    alt : str or float
        ``anchor`` | ``home`` | a height offset [m] added to the height above home.
    window : str or tuple
        ``auto`` (the longest airborne gap-free sortie, :mod:`~.sorties`) | ``all`` |
        ``(start, end)`` / ``"START:END"`` seconds of the source's clock (refused when it
        holds no flight or spans a gap, naming the nearest usable windows).  What was
        skipped is in ``track.notes``; every sortie of the boot in ``track.sorties``.
    start_enu : (3,), optional
        The scenario's E-UAV start, target of ``anchor="first-fix"``.
    max_gap_s : float
        Longer spans without a position are warned about and refused by ``at()``.
    timeout_s : float
        Live sources: give up if no position arrives within it (SourceError), and stop
        once positions have stopped for this long.
    duration_s : float, optional
        Live sources: stop once the vehicle's track covers this many seconds.
    strict : bool
        Turn every :class:`TelemetryWarning` into a SourceError (a position jump against
        the reported velocity among them).  Impossible altitudes or speeds, and two
        tracks interleaved under one system id, are errors in any case.
    on_open : callable, optional
        Called once a live source is open and listening (used by the CLI).
    on_progress : callable, optional
        Live sources: called about every :data:`PROGRESS_EVERY_S` seconds with the
        seconds of track received so far.
    refuse_far_m : float, optional
        Without an anchor, a first fix farther than this from the scenario origin is a
        SourceError (naming the distance and ``far_hint``) instead of a warning.
    """
    if frame is None:
        from ..scenario import Scenario
        g = Scenario().geometry
        frame = g.frame()
    max_gap_s = check_wait(max_gap_s, "max_gap_s")
    timeout_s = check_wait(timeout_s, "timeout_s")
    duration_s = check_wait(duration_s, "duration_s", optional=True)
    name = str(source)
    check_sysid(eve_sysid, "eve_sysid")
    anchor = ORIGIN_AT_FIRST_FIX if origin_from_first_fix else parse_anchor(anchor, "anchor")
    alt = parse_alt(alt, "alt")
    window = parse_window(window, "window")
    problems: list[str] = []
    notes: list[str] = []
    col = _Collector(name)
    path = Path(name)
    if not is_connection_string(name) and path.is_file():
        if path.suffix.lower() in (".bin", ".px4log", ".ulg", ".log"):
            raise SourceError("DataFlash/ULog flight logs are not MAVLink telemetry; "
                              "give a telemetry log (.tlog) or a connection string", source=name)
        stats = FrameStats()
        for block in iter_blocks(path, stats):
            col.add_block(block)
        if stats.n_packets == 0:
            raise SourceError("no MAVLink packet found (not a .tlog telemetry log?)", source=name)
        if stats.skipped_bytes:
            crc = f", {stats.bad_crc} packet(s) with a bad CRC" if stats.bad_crc else ""
            problems.append(f"skipped {stats.skipped_bytes} corrupt bytes{crc}, first at byte "
                            f"{stats.first_bad_offset}; {stats.n_packets} good packets kept")
        if stats.truncated is not None:
            problems.append(f"the last record (at byte {stats.truncated}) is truncated; dropped it")
        if stats.unknown_ids:
            log.info("%s: %d packets of message ids unknown to the dialect skipped: %s", name,
                     sum(stats.unknown_ids.values()), sorted(stats.unknown_ids))
    elif is_connection_string(name):
        _read_live(name, col, eve_sysid=eve_sysid, timeout_s=timeout_s, duration_s=duration_s,
                   problems=problems, on_open=on_open, on_progress=on_progress)
    else:
        if path.suffix or "/" in name or "\\" in name:
            raise SourceError("no such file", source=name)
        raise SourceError("not a .tlog file or a pymavlink connection string "
                          "(udpin:HOST:PORT, tcp:HOST:PORT, /dev/ttyX[,BAUD])", source=name)

    sysid = _choose_vehicle(col, eve_sysid, name)
    track = _build_track(col, sysid, frame, source=name, anchor=anchor, alt_mode=alt,
                         window=window, start_enu=start_enu, max_gap_s=max_gap_s,
                         problems=problems, notes=notes, refuse_far_m=refuse_far_m,
                         far_hint=far_hint)
    track.warnings = list(problems)
    for p in problems:
        if strict:
            raise SourceError(p, source=name)
        warnings.warn(f"{name}: {p}", TelemetryWarning, stacklevel=2)
    return track


#: seconds between two progress calls of a live read
PROGRESS_EVERY_S = 5.0


def _read_live(name, col, *, eve_sysid, timeout_s, duration_s, problems, on_open,
               on_progress=None):
    conn = open_input(name, timeout_s=timeout_s)
    try:
        if on_open is not None:
            on_open()
        start = time.monotonic()
        stats: dict = {}
        reason = {"why": "closed"}
        shown = [start]

        def stop() -> bool:
            now = time.monotonic()
            if on_progress is not None and now - shown[0] >= PROGRESS_EVERY_S:
                shown[0] = now
                on_progress(col.coverage(eve_sysid))
            if col.last_position_wall is None:
                if now - start > timeout_s:
                    reason["why"] = "silent"
                    return True
                return False
            if now - col.last_position_wall > timeout_s:
                reason["why"] = "quiet"
                return True
            if duration_s is not None and col.coverage(eve_sysid) >= duration_s:
                reason["why"] = "covered"
                return True
            return False

        for wall, msg in iter_live(conn, stop=stop, stats=stats):
            col.add(msg, wall)
        if col.last_position_wall is None:
            heard = "nothing" if not stats.get("bytes") else col.heard_summary()
            raise SourceError(f"no position message within {timeout_s:g} s (heard {heard})", source=name)
        if stats.get("bad"):
            problems.append(f"skipped {stats['bad']} corrupt stretch(es) of data (bad CRC or no packet)")
    finally:
        try:
            conn.close()
        except Exception:  # noqa: BLE001
            pass
