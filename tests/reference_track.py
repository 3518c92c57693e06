"""The track build as the reader did it before it worked on arrays: one message-like
record per position sample, decoded and converted one at a time.

Kept as the reference the array build is checked against (bit for bit, in
tests/integration/test_tlog_lazy_decode.py) and timed against (benchmarks/tlog_reading.py).
:func:`per_sample` swaps it in for the reader's own build; everything before the build
(framing, collection) and after it (velocities, gaps, placement) is the reader's.
"""

from __future__ import annotations

import contextlib
import math
from collections import namedtuple
from itertools import repeat

import numpy as np

from isjc_cosim.errors import SourceError
from isjc_cosim.frames import LocalFrame
from isjc_cosim.mavlink import reader
from isjc_cosim.mavlink.encode import POSITION_MESSAGES, decode_position
from isjc_cosim.mavlink.placement import (MAX_REBOOTS, REBOOT_BACKSTEP_S, Anchor, check_impossible,
                                         choose_window)
from isjc_cosim.mavlink.collect import _POSITION_CLASSES, _Collector, _msg_time
from isjc_cosim.mavlink.reader import (REFINE_POS_TOL_M, REFINE_VEL_TOL_MPS, TruthTrack,
                                       _check_distance, _gaps, _placement, _to_frame,
                                       _velocities, log)
from isjc_cosim.mavlink.sorties import find_sorties, flying_mask
from isjc_cosim.mavlink.tlog import wire_dtype
from isjc_cosim.mavlink.velocity import position_rate


@contextlib.contextmanager
def per_sample():
    """Within it, :func:`~isjc_cosim.mavlink.reader.read_truth` builds tracks sample by
    sample (this module's ``_build_track``)."""
    saved = reader._build_track
    reader._build_track = _build_track
    try:
        yield
    finally:
        reader._build_track = saved


def _sample_class(kind: str, names):
    """A compact message-like record of one position message: its fields, as pymavlink
    gives them (Python ints and floats), and the methods the reader asks of a message."""
    base = namedtuple(f"{kind.title().replace('_', '')}Sample",
                      [*names, "src_system", "src_component", "isjc_seq"])

    class Sample(base):
        __slots__ = ()

        def get_type(self):
            return kind

        def get_srcSystem(self):
            return self.src_system

        def get_srcComponent(self):
            return self.src_component

        @property
        def _isjc_seq(self):
            return self.isjc_seq

    return Sample


_SAMPLES = {k: _sample_class(k, wire_dtype(c).names) for k, c in _POSITION_CLASSES.items()}

def _refine_with_local(lpn_msgs, t, pos, vel, kind, placed) -> str:
    """Replace degE7/mm, cm/s samples by the same instants' float LOCAL_POSITION_NED.

    Only when the vehicle's LOCAL_POSITION_NED evidently shares our origin: at every
    common time stamp it agrees with the geodetic fix within the geodetic fields'
    quantisation (``REFINE_*_TOL``).  Our own logs pass (their local origin is the
    scenario origin), so their positions are good to float32 rather than ~1 cm, and the
    Hermite velocities between 50 Hz samples do not amplify that quantisation.
    Modifies ``pos``/``vel`` in place; returns the message label.
    """
    if not lpn_msgs or placed:
        return kind
    by_ms = {m.time_boot_ms: m for m in lpn_msgs}
    idx, lp, lv = [], [], []
    for i, ti in enumerate(t):
        m = by_ms.get(int(round(ti * 1e3)))
        if m is not None and abs(m.time_boot_ms * 1e-3 - ti) < 5e-4:
            idx.append(i)
            lp.append((m.y, m.x, -m.z))
            lv.append((m.vy, m.vx, -m.vz))
    if len(idx) < max(2, len(t) // 2):
        return kind
    lp, lv = np.array(lp, dtype=float), np.array(lv, dtype=float)
    if (np.max(np.abs(lp - pos[idx])) < REFINE_POS_TOL_M
            and np.max(np.abs(lv - vel[idx])) < REFINE_VEL_TOL_MPS):
        pos[idx], vel[idx] = lp, lv
        return f"{kind}+LOCAL_POSITION_NED"
    log.info("LOCAL_POSITION_NED does not share the scenario origin; not used")
    return kind


def _one_clock(msgs, kind, problems, source, sysid) -> list:
    """The samples of one boot of the vehicle, in increasing time.

    A stamp that does not increase is dropped when it repeats a sample already seen
    (a duplicate or a replayed stretch) or steps back by less than REBOOT_BACKSTEP_S (a
    reordered packet); a larger step back to a new sample is a reboot, which starts a
    new boot segment.  The segment with most moving samples is used (the others are
    reported); more than MAX_REBOOTS reboots is two clocks interleaved, an error.
    """
    def key(m):
        if kind == "LOCAL_POSITION_NED":
            return (m.time_boot_ms, round(m.x, 3), round(m.y, 3))
        return (_msg_time(m), m.lat, m.lon)

    segs, dropped, first_drop, backs = [[msgs[0]]], 0, None, []
    seen = {key(msgs[0])}
    for m in msgs[1:]:
        t, last = _msg_time(m), _msg_time(segs[-1][-1])
        k = key(m)
        if t > last:
            segs[-1].append(m)
        elif k not in seen and last - t > REBOOT_BACKSTEP_S:
            backs.append((last, t))
            segs.append([m])
            seen = set()
        else:
            dropped += 1
            first_drop = t if first_drop is None else first_drop
        seen.add(k)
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

    def moving(seg):
        return sum(1 for m in seg if _speed_h(m) > 2.0) + 1e-3 * len(seg)

    best = max(range(len(segs)), key=lambda k: moving(segs[k]))
    used = segs[best]
    steps = ", ".join(f"{a:.1f} -> {b:.1f} s" for a, b in backs)
    problems.append(f"the clock of sysid {sysid} went back ({steps}: a reboot); using boot "
                    f"{best + 1} of {len(segs)} ({_msg_time(used[0]):.1f}..{_msg_time(used[-1]):.1f} s, "
                    f"{len(used)} samples), dropped {sum(map(len, segs)) - len(used)} samples of "
                    "the other boot(s)")
    return used


def _speed_h(m) -> float:
    if m.get_type() == "LOCAL_POSITION_NED":
        return math.hypot(m.vx, m.vy)
    return math.hypot(m.vx, m.vy) * 1e-2


def _geodetic(msgs, kind, base: LocalFrame, local_origin) -> np.ndarray:
    """(n, 4): t, lat, lon, alt MSL of each sample (LOCAL_POSITION_NED through its origin)."""
    out = np.empty((len(msgs), 4))
    for i, m in enumerate(msgs):
        if kind == "LOCAL_POSITION_NED":
            lat, lon, alt = (local_origin or base).enu_to_geodetic(np.array([m.y, m.x, -m.z]))
            out[i] = (_msg_time(m), lat, lon, alt)
        else:
            out[i] = (_msg_time(m), m.lat * 1e-7, m.lon * 1e-7, m.alt * 1e-3)
    return out


def _records(col, key) -> list:
    """The samples of stream ``key`` as message-like records (pymavlink's field values),
    made once per reading."""
    stream = col.pos[key]
    if not hasattr(stream, "records"):
        rows, seq = stream.table()
        cols = [rows[f].tolist() for f in rows.dtype.names]
        stream.records = list(map(_SAMPLES[key[2]]._make,
                                  zip(*cols, repeat(key[0]), repeat(key[1]), seq.tolist())))
    return stream.records


def _messages(col, key) -> list:
    return _records(col, key) if key in col.pos else []


def _home_alt(col, sysid, kind, local_origin, local_base, geo) -> tuple[float, str]:
    """The log's home altitude [m MSL] and where it came from."""
    if sysid in col.home:
        return col.home[sysid].altitude * 1e-3, "HOME_POSITION"
    for key, v in col.pos.items():
        if key[0] == sysid and key[2] == "GLOBAL_POSITION_INT" and v:
            first = _records(col, key)[0]
            return (first.alt - first.relative_alt) * 1e-3, "GLOBAL_POSITION_INT relative_alt"
    if kind == "LOCAL_POSITION_NED":  # its z = 0 (the EKF origin, usually home)
        return local_base.alt0_m, ("GPS_GLOBAL_ORIGIN" if local_origin is not None
                                   else "the assumed local origin")
    return float(geo[0, 3]), "the first fix"


def _events(evs, lo, hi):
    return [(c, v) for q, c, v in evs if lo <= q <= hi]

def _position_stream(col: _Collector, sysid: int, anchor: Anchor, *, source: str,
                     problems: list):
    """Step 1: the vehicle's best position message and its busiest component.

    Returns (kind, compid, msgs, local_origin): LOCAL_POSITION_NED's origin is the
    vehicle's GPS_GLOBAL_ORIGIN when it sends one (else None: the scenario origin).
    """
    kind = next(k for k in POSITION_MESSAGES if any(key[0] == sysid and key[2] == k for key in col.pos))
    comps = {key[1]: len(v) for key, v in col.pos.items() if key[0] == sysid and key[2] == kind}
    compid = max(sorted(comps), key=lambda c: comps[c])
    if len(comps) > 1:
        log.info("%s: sysid %d sends %s from components %s; using compid %d",
                 source, sysid, kind, sorted(comps), compid)
    msgs = _records(col, (sysid, compid, kind))
    local_origin = None
    if kind == "LOCAL_POSITION_NED":
        o = col.origin.get(sysid)
        if o is not None:
            local_origin = LocalFrame(o.latitude * 1e-7, o.longitude * 1e-7, o.altitude * 1e-3)
        elif anchor.mode == "none":
            problems.append("LOCAL_POSITION_NED without GPS_GLOBAL_ORIGIN: assuming its origin is "
                            "the scenario origin")
    return kind, compid, msgs, local_origin


def _flying_part(col: _Collector, sysid: int, msgs, kind, frame: LocalFrame, local_origin, *,
                 window, source: str, problems: list, notes: list, max_gap_s: float):
    """Steps 2-3: one boot of the vehicle's clock, impossible values refused, the flying part.

    Returns (msgs, geo, flying, keep_w, home_alt, home_from, sorties): the kept messages,
    their (t, lat, lon, alt) rows and flying flags, the window mask over the boot's
    samples, the home altitude with where it came from, and the boot's sorties.
    """
    msgs = _one_clock(msgs, kind, problems, source, sysid)
    geo = _geodetic(msgs, kind, frame, local_origin)
    speeds = np.array([_speed_h(m) for m in msgs])
    vd = np.array([m.vz * (1.0 if kind == "LOCAL_POSITION_NED" else 1e-2) for m in msgs], float)
    check_impossible(geo[:, 0], geo[:, 3], np.hypot(speeds, vd), source=source, sysid=sysid)
    if len(msgs) > 2 and not speeds.any():   # no velocity reported: the positions' rate
        near = LocalFrame(float(geo[0, 1]), float(geo[0, 2]), float(geo[0, 3]))
        enu = near.geodetic_to_enu(geo[:, 1], geo[:, 2], geo[:, 3])
        speeds = np.linalg.norm(position_rate(geo[:, 0], np.asarray(enu))[:, :2], axis=1)
    home_alt, home_from = _home_alt(col, sysid, kind, local_origin, local_origin or frame, geo)
    lo, hi = msgs[0]._isjc_seq, msgs[-1]._isjc_seq
    sorties, signal = find_sorties(geo[:, 0], geo[:, 3], speeds, home_alt_m=home_alt,
                                   landed=_events(col.landed[sysid], lo, hi),
                                   armed=_events(col.armed[sysid], lo, hi), max_gap_s=max_gap_s)
    keep_w, note = choose_window(geo[:, 0], sorties, window, source=source, max_gap_s=max_gap_s)
    if note:
        notes.append(note + (f" (sorties by {signal})" if window == "auto" else ""))
    flying = flying_mask(geo[:, 0], sorties)
    msgs = [m for m, k in zip(msgs, keep_w) if k]
    return msgs, geo[keep_w], flying[keep_w], keep_w, home_alt, home_from, sorties


def _decode(msgs, kind, dec: LocalFrame, frame: LocalFrame, local_origin, off, *,
            sysid: int, source: str):
    """Step 5: (t, pos, vel, extras) of the finite samples in the decoding frame, shifted
    by the placement offset; fewer than two is an error."""
    local_base = local_origin or frame
    rows = []
    for m in msgs:
        r = decode_position(m, dec, local_origin=local_base if dec is not frame else local_origin)
        if r is not None and math.isfinite(r[0]) and np.all(np.isfinite(r[1])) and np.all(np.isfinite(r[2])):
            rows.append((r[0], r[1] + off, r[2], r[3]))
    if len(rows) < 2:
        raise SourceError(f"only {len(rows)} usable {kind} sample(s) from sysid {sysid}; "
                          "a track needs at least two", source=source)
    t = np.array([r[0] for r in rows])
    pos = np.array([r[1] for r in rows])
    vel = np.array([r[2] for r in rows])
    return t, pos, vel, [r[3] for r in rows]


def _local_velocity(msgs):
    """(t, ENU velocity) of a vehicle's LOCAL_POSITION_NED messages (a second opinion on
    the vertical sign), or None."""
    if not msgs:
        return None
    t = np.array([m.time_boot_ms * 1e-3 for m in msgs])
    v = np.array([(m.vy, m.vx, -m.vz) for m in msgs], dtype=float)
    order = np.argsort(t, kind="stable")
    return t[order], v[order]


def _stack(extras: list, key: str, width: int):
    """The per-sample attitude / rates / acceleration / airspeed, or None if none has it."""
    if not any(key in e for e in extras):
        return None
    fill = np.full(width, np.nan) if width > 1 else np.nan
    return np.array([e.get(key, fill) for e in extras], dtype=float)


def _build_track(col: _Collector, sysid: int, frame: LocalFrame, *, source: str,
                 anchor: Anchor, alt_mode, window, start_enu, max_gap_s: float,
                 problems: list, notes: list, refuse_far_m=None, far_hint="") -> TruthTrack:
    """The vehicle's track in ``frame``, step by step (each a function above)."""
    kind, compid, msgs, local_origin = _position_stream(col, sysid, anchor, source=source,
                                                        problems=problems)
    dropped = col.nonfinite_note(sysid)
    if dropped:
        if len(msgs) < 2:
            raise SourceError(f"only {len(msgs)} usable {kind} sample(s) from sysid {sysid}, a "
                              f"track needs at least two; {dropped}", source=source)
        problems.append(dropped)
    msgs, geo, flying, keep_w, home_alt, home_from, sorties = _flying_part(
        col, sysid, msgs, kind, frame, local_origin, window=window, source=source,
        problems=problems, notes=notes, max_gap_s=max_gap_s)
    # step 4: where the track goes
    i0 = int(np.argmax(flying)) if np.any(flying) else 0
    dec, off, out_frame = _placement(anchor, alt_mode, frame, start_enu, geo[i0, 1:], home_alt)
    if anchor.mode != "none":
        notes.append(f"placed by anchor {anchor} (altitude {alt_mode}; home {home_alt:.1f} m "
                     f"MSL from {home_from}): first flying fix at t = {geo[i0, 0]:.1f} s "
                     f"({geo[i0, 1]:.7f}, {geo[i0, 2]:.7f}) -> ENU "
                     f"{np.array2string(dec.geodetic_to_enu(*geo[i0, 1:]) + off, precision=2)} m")
    t, pos, vel, extras = _decode(msgs, kind, dec, frame, local_origin, off, sysid=sysid,
                                  source=source)
    if kind != "LOCAL_POSITION_NED":             # step 6: float local positions if ours
        kind = _refine_with_local(_messages(col, (sysid, compid, "LOCAL_POSITION_NED")),
                                  t, pos, vel, kind, dec is not frame)
    local = None if kind.startswith("LOCAL") else _local_velocity(
        _messages(col, (sysid, compid, "LOCAL_POSITION_NED")))
    pos, vel = _velocities(t, pos, vel, kind, dec, max_gap_s=max_gap_s, source=source,
                           sysid=sysid, problems=problems, notes=notes,
                           firmware=col.firmware(sysid), local=local)
    if anchor.mode == "none" and dec is not frame:   # step 8: back into the scenario's axes
        pos, vel = _to_frame(pos, vel, dec, frame)
    gaps = _gaps(t, max_gap_s, problems)
    _check_distance(geo[0], frame, anchor, refuse_far_m=refuse_far_m, far_hint=far_hint,
                    source=source, problems=problems)
    return TruthTrack(t, pos, vel, out_frame, gaps=gaps, source=source, sysid=sysid, compid=compid,
                      message=kind, att=_stack(extras, "att", 3), rates=_stack(extras, "rates", 3),
                      accel=_stack(extras, "accel", 3), airspeed=_stack(extras, "airspeed", 1),
                      notes=list(notes), placed=anchor.mode != "none" or not bool(np.all(keep_w)),
                      sorties=sorties)


