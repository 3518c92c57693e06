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

Problems in the source are never silent: recoverable ones (corrupt bytes, a truncated
last record, gaps longer than ``max_gap_s``, non-increasing time stamps) are issued as
:class:`TelemetryWarning` (Python ``warnings``) and listed in ``track.warnings``;
``strict=True`` turns them into SourceError.  A track refuses :meth:`TruthTrack.at`
inside a gap.  Unreadable sources raise :class:`~isjc_cosim.errors.SourceError`.

Command line: ``python3 -m isjc_cosim.mavlink.reader SOURCE`` prints a summary; exit
status 0 = clean, 1 = read with warnings, 2 = error (one line on stderr, no traceback).
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
import time
import warnings
from collections import defaultdict
from pathlib import Path

import numpy as np

from ..errors import InputError, SourceError
from ..frames import LocalFrame
from .encode import POSITION_MESSAGES, decode_position
from .live import is_connection_string, iter_live, open_input
from .tlog import FrameStats, iter_tlog
from .track import TruthTrack, reconcile_positions

log = logging.getLogger(__name__)

MAV_TYPE_GCS = 6
GCS_SYSID = 255
FAR_FROM_ORIGIN_M = 100e3


class TelemetryWarning(UserWarning):
    """A recoverable problem in a telemetry source (the track is still usable)."""


def _msg_time(msg) -> float:
    if msg.get_type() == "HIL_STATE_QUATERNION":
        return msg.time_usec * 1e-6
    return msg.time_boot_ms * 1e-3


class _Collector:
    """Sorts incoming messages by vehicle; keeps position messages for decoding."""

    def __init__(self):
        self.pos = defaultdict(list)          # (sysid, compid, type) -> [msg]
        self.heartbeat = defaultdict(set)     # sysid -> {MAV_TYPE}
        self.heard = defaultdict(lambda: defaultdict(int))  # sysid -> type -> count
        self.origin = {}                      # sysid -> GPS_GLOBAL_ORIGIN msg
        self.t_span = {}                      # sysid -> [t_min, t_max] of position stamps
        self.last_position_wall = None

    def add(self, msg, wall=None) -> None:
        kind = msg.get_type()
        sysid, compid = msg.get_srcSystem(), msg.get_srcComponent()
        self.heard[sysid][kind] += 1
        if kind == "HEARTBEAT":
            self.heartbeat[sysid].add(msg.type)
        elif kind == "GPS_GLOBAL_ORIGIN":
            self.origin[sysid] = msg
        elif kind in POSITION_MESSAGES:
            if kind != "LOCAL_POSITION_NED" and msg.lat == 0 and msg.lon == 0:
                return  # no fix yet
            self.pos[(sysid, compid, kind)].append(msg)
            t = _msg_time(msg)
            span = self.t_span.setdefault((sysid, kind), [t, t])
            span[0], span[1] = min(span[0], t), max(span[1], t)
            self.last_position_wall = wall

    def is_gcs(self, sysid: int) -> bool:
        types = self.heartbeat.get(sysid, set())
        return sysid == GCS_SYSID or (bool(types) and types <= {MAV_TYPE_GCS})

    def vehicles(self) -> list[int]:
        return sorted({k[0] for k in self.pos})

    def coverage(self, eve_sysid=None) -> float:
        """Longest span covered by a vehicle's best position message (live stop rule)."""
        ids = [eve_sysid] if eve_sysid is not None else [s for s in self.vehicles() if not self.is_gcs(s)]
        best = 0.0
        for s in ids:
            kind = next((k for k in POSITION_MESSAGES if (s, k) in self.t_span), None)
            if kind is not None:
                a, b = self.t_span[(s, kind)]
                best = max(best, b - a)
        return best

    def heard_summary(self) -> str:
        if not self.heard:
            return "nothing"
        parts = []
        for sysid in sorted(self.heard):
            kinds = self.heard[sysid]
            top = ", ".join(f"{k} x{n}" for k, n in sorted(kinds.items(), key=lambda kv: -kv[1])[:4])
            gcs = " (ground station)" if self.is_gcs(sysid) else ""
            parts.append(f"sysid {sysid}{gcs}: {top}")
        return "; ".join(parts)


def _choose_vehicle(col: _Collector, eve_sysid, source: str) -> int:
    found = col.vehicles()
    if eve_sysid is not None:
        if eve_sysid not in found:
            ids = ", ".join(map(str, found)) or "none"
            raise SourceError(f"system id {eve_sysid} sends no position message "
                              f"(system ids sending positions: {ids})", source=source)
        return int(eve_sysid)
    cands = [s for s in found if not col.is_gcs(s)]
    if not cands:
        raise SourceError("no position message (" + ", ".join(POSITION_MESSAGES)
                          + f") from any vehicle; heard {col.heard_summary()}", source=source)
    if len(cands) > 1:
        raise SourceError(f"several vehicles send positions (system ids {', '.join(map(str, cands))}); "
                          "choose one with --eve-sysid (eve_sysid=)", source=source)
    return cands[0]


#: jerk scale [m/s^3] bounding the trapezoid-rule error when geodetic positions are
#: reconciled with the velocities (a fixed wing rolling into a 2 g turn within ~1 s)
RECONCILE_JERK_MPS3 = 10.0

#: LOCAL_POSITION_NED must agree with the geodetic fixes this well to refine them
REFINE_POS_TOL_M, REFINE_VEL_TOL_MPS = 0.05, 0.02


def _refine_with_local(lpn_msgs, t, pos, vel, kind, origin_from_first_fix) -> str:
    """Replace degE7/mm, cm/s samples by the same instants' float LOCAL_POSITION_NED.

    Only when the vehicle's LOCAL_POSITION_NED evidently shares our origin: at every
    common time stamp it agrees with the geodetic fix within the geodetic fields'
    quantisation (``REFINE_*_TOL``).  Our own logs pass (their local origin is the
    scenario origin), so their positions are good to float32 rather than ~1 cm, and the
    Hermite velocities between 50 Hz samples do not amplify that quantisation.
    Modifies ``pos``/``vel`` in place; returns the message label.
    """
    if not lpn_msgs or origin_from_first_fix:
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


def _build_track(col: _Collector, sysid: int, frame: LocalFrame, *, source: str,
                 origin_from_first_fix: bool, max_gap_s: float, problems: list) -> TruthTrack:
    kind = next(k for k in POSITION_MESSAGES if any(key[0] == sysid and key[2] == k for key in col.pos))
    comps = {key[1]: len(v) for key, v in col.pos.items() if key[0] == sysid and key[2] == kind}
    compid = max(sorted(comps), key=lambda c: comps[c])
    if len(comps) > 1:
        log.info("%s: sysid %d sends %s from components %s; using compid %d",
                 source, sysid, kind, sorted(comps), compid)
    msgs = col.pos[(sysid, compid, kind)]
    local_origin = None
    if kind == "LOCAL_POSITION_NED":
        o = col.origin.get(sysid)
        if o is not None:
            local_origin = LocalFrame(o.latitude * 1e-7, o.longitude * 1e-7, o.altitude * 1e-3)
        elif not origin_from_first_fix:
            problems.append("LOCAL_POSITION_NED without GPS_GLOBAL_ORIGIN: assuming its origin is "
                            "the scenario origin")

    if origin_from_first_fix:
        m0 = msgs[0]
        if kind == "LOCAL_POSITION_NED":
            base = local_origin or frame
            lat0, lon0, _ = base.enu_to_geodetic(np.array([m0.y, m0.x, 0.0]))
            alt0 = base.alt0_m  # the local frame's own zero (the EKF origin, usually home)
            frame = LocalFrame(float(lat0), float(lon0), float(alt0))
            if local_origin is None:
                local_origin = base
        else:
            home = None
            for key, v in col.pos.items():  # home altitude from GLOBAL_POSITION_INT.relative_alt
                if key[0] == sysid and key[2] == "GLOBAL_POSITION_INT" and v:
                    home = (v[0].alt - v[0].relative_alt) * 1e-3
                    break
            frame = LocalFrame(m0.lat * 1e-7, m0.lon * 1e-7, home if home is not None else m0.alt * 1e-3)

    rows = []
    for m in msgs:
        r = decode_position(m, frame, local_origin=local_origin)
        if r is not None and math.isfinite(r[0]) and np.all(np.isfinite(r[1])) and np.all(np.isfinite(r[2])):
            rows.append(r)
    # time stamps must increase (a reboot or a duplicate otherwise)
    keep, dropped, first_drop = [], 0, None
    for r in rows:
        if keep and r[0] <= keep[-1][0]:
            dropped += 1
            first_drop = first_drop if first_drop is not None else r[0]
            continue
        keep.append(r)
    if dropped:
        problems.append(f"dropped {dropped} {kind} samples whose time stamp did not increase "
                        f"(first at t = {first_drop:.3f} s; duplicate or vehicle reboot)")
    if len(keep) < 2:
        raise SourceError(f"only {len(keep)} usable {kind} sample(s) from sysid {sysid}; "
                          "a track needs at least two", source=source)
    t = np.array([r[0] for r in keep])
    pos = np.array([r[1] for r in keep])
    vel = np.array([r[2] for r in keep])
    if kind != "LOCAL_POSITION_NED":
        kind = _refine_with_local(col.pos.get((sysid, compid, "LOCAL_POSITION_NED"), []),
                                  t, pos, vel, kind, origin_from_first_fix)

    # velocities: the reported ones, unless the source reports none (all zero while moving)
    fd = np.gradient(pos, t, axis=0)
    if np.all(vel == 0) and np.median(np.linalg.norm(fd, axis=1)) > 0.5:
        problems.append(f"{kind} velocities are all zero while the position moves; "
                        "using finite differences of the positions instead")
        vel = fd
    elif "+" not in kind and kind != "LOCAL_POSITION_NED":
        # degE7 / mm positions: reconcile with the cm/s velocities (track.reconcile_positions)
        q_n = 1e-7 * math.pi / 180.0 * 6.371e6
        q = np.array([q_n * math.cos(math.radians(frame.lat0_deg)), q_n, 1e-3])
        pos = reconcile_positions(t, pos, vel, q / math.sqrt(12.0), 0.01 / math.sqrt(12.0),
                                  RECONCILE_JERK_MPS3)

    dt = np.diff(t)
    gaps = [(float(t[i]), float(t[i + 1])) for i in np.nonzero(dt > max_gap_s)[0]]
    if gaps:
        listed = ", ".join(f"{a:.2f}..{b:.2f} s ({b - a:.2f} s)" for a, b in gaps[:5])
        more = f" and {len(gaps) - 5} more" if len(gaps) > 5 else ""
        problems.append(f"{len(gaps)} gap(s) longer than max_gap_s = {max_gap_s:g} s with no "
                        f"position: {listed}{more}; the track refuses instants inside them")

    d0 = float(np.linalg.norm(pos[0, :2]))
    if d0 > FAR_FROM_ORIGIN_M:
        problems.append(f"the first fix is {d0 / 1e3:.0f} km from the scenario origin "
                        f"({frame.lat0_deg:.4f}, {frame.lon0_deg:.4f}); use origin_from_first_fix "
                        "(--origin-from-first-fix) to centre the track")

    extras = [r[3] for r in keep]

    def _stack(key, width):
        if not any(key in e for e in extras):
            return None
        fill = np.full(width, np.nan) if width > 1 else np.nan
        return np.array([e.get(key, fill) for e in extras], dtype=float)

    return TruthTrack(t, pos, vel, frame, gaps=gaps, source=source, sysid=sysid, compid=compid,
                      message=kind, att=_stack("att", 3), rates=_stack("rates", 3),
                      accel=_stack("accel", 3), airspeed=_stack("airspeed", 1))


def read_truth(source, frame: LocalFrame | None = None, *, eve_sysid: int | None = None,
               origin_from_first_fix: bool = False, max_gap_s: float = 5.0,
               timeout_s: float = 10.0, duration_s: float | None = None,
               strict: bool = False, on_open=None) -> TruthTrack:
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
        Put the origin under the first fix: its latitude/longitude, and the source's
        home altitude (GLOBAL_POSITION_INT ``alt - relative_alt``) as z = 0, else the
        first fix's altitude.  ``track.frame`` is that frame.
    max_gap_s : float
        Longer spans without a position are warned about and refused by ``at()``.
    timeout_s : float
        Live sources: give up if no position arrives within it (SourceError), and stop
        once positions have stopped for this long.
    duration_s : float, optional
        Live sources: stop once the vehicle's track covers this many seconds.
    strict : bool
        Turn every :class:`TelemetryWarning` into a SourceError.
    on_open : callable, optional
        Called once a live source is open and listening (used by the CLI).
    """
    if frame is None:
        from ..scenario import Scenario
        g = Scenario().geometry
        frame = g.frame()
    if not (max_gap_s > 0 and timeout_s > 0):
        raise InputError("max_gap_s and timeout_s must be positive", key="max_gap_s")
    name = str(source)
    problems: list[str] = []
    col = _Collector()
    path = Path(name)
    if not is_connection_string(name) and path.is_file():
        if path.suffix.lower() in (".bin", ".px4log", ".ulg", ".log"):
            raise SourceError("DataFlash/ULog flight logs are not MAVLink telemetry; "
                              "give a telemetry log (.tlog) or a connection string", source=name)
        stats = FrameStats()
        for _stamp, msg in iter_tlog(path, stats):
            col.add(msg)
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
                   problems=problems, on_open=on_open)
    else:
        if path.suffix or "/" in name or "\\" in name:
            raise SourceError("no such file", source=name)
        raise SourceError("not a .tlog file or a pymavlink connection string "
                          "(udpin:HOST:PORT, tcp:HOST:PORT, /dev/ttyX[,BAUD])", source=name)

    sysid = _choose_vehicle(col, eve_sysid, name)
    track = _build_track(col, sysid, frame, source=name, origin_from_first_fix=origin_from_first_fix,
                         max_gap_s=max_gap_s, problems=problems)
    track.warnings = list(problems)
    for p in problems:
        if strict:
            raise SourceError(p, source=name)
        warnings.warn(f"{name}: {p}", TelemetryWarning, stacklevel=2)
    return track


def _read_live(name, col, *, eve_sysid, timeout_s, duration_s, problems, on_open):
    conn = open_input(name, timeout_s=timeout_s)
    try:
        if on_open is not None:
            on_open()
        start = time.monotonic()
        stats: dict = {}
        reason = {"why": "closed"}

        def stop() -> bool:
            now = time.monotonic()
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


# ------------------------------------------------------------------ command line
def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python3 -m isjc_cosim.mavlink.reader",
                                 description="Read E-UAV truth from a .tlog or a MAVLink connection "
                                             "and print a summary of the track.")
    ap.add_argument("source", help=".tlog file or pymavlink connection string (udpin:HOST:PORT, tcp:...)")
    ap.add_argument("--scenario", default=None, help="scenario TOML giving the origin (default: paper)")
    ap.add_argument("--eve-sysid", type=int, default=None, help="system id of the E-UAV")
    ap.add_argument("--origin-from-first-fix", action="store_true", help="origin under the first fix")
    ap.add_argument("--max-gap", type=float, default=5.0, help="longest gap without position [s]")
    ap.add_argument("--timeout", type=float, default=10.0, help="live: time-out for silence [s]")
    ap.add_argument("--duration", type=float, default=None, help="live: stop after this much track [s]")
    ap.add_argument("--strict", action="store_true", help="treat warnings as errors")
    ap.add_argument("--save-npz", default=None, help="store t, pos, vel in this .npz")
    return ap


def main(argv=None) -> int:
    prog = "isjc_cosim.mavlink.reader"
    args = build_parser().parse_args(argv)

    def _show(message, category, filename, lineno, file=None, line=None):
        print(f"{prog}: warning: {message}", file=sys.stderr)

    warnings.showwarning = _show
    try:
        from ..scenario import load_scenario
        g = load_scenario(args.scenario).geometry
        frame = g.frame()

        def _ready():
            print(f"listening on {args.source}", flush=True)

        track = read_truth(args.source, frame, eve_sysid=args.eve_sysid,
                           origin_from_first_fix=args.origin_from_first_fix, max_gap_s=args.max_gap,
                           timeout_s=args.timeout, duration_s=args.duration, strict=args.strict,
                           on_open=_ready)
        print(track.summary(), flush=True)
        if args.save_npz:
            track.save_npz(args.save_npz)
    except InputError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    return 1 if track.warnings else 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
