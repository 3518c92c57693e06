"""What a MAVLink source says, collected: the position messages of every vehicle as
arrays in their wire layout, and the events (heartbeats, status texts, versions) decoded.

:class:`_Collector` takes a ``.tlog``'s decoded blocks (:func:`~.tlog.iter_blocks`, the
position records gathered without a Python object per message) or a live link's messages
one by one; :mod:`.reader` chooses the vehicle and builds its track from what it holds.
"""

from __future__ import annotations

import math
from collections import defaultdict

import numpy as np

from ..errors import SourceError
from .encode import POSITION_MESSAGES
from .placement import ARMED_FLAG
from .tlog import mavlink_read, new_parser, rows_at, wire_dtype
from .velocity import Firmware, firmware_from, parse_banner

MAV_TYPE_GCS = 6
GCS_SYSID = 255


def _msg_time(msg) -> float:
    if msg.get_type() == "HIL_STATE_QUATERNION":
        return msg.time_usec * 1e-6
    return msg.time_boot_ms * 1e-3


#: the messages :class:`_Collector` decodes one by one (all rare: events and origins)
_EVENTS = ("HEARTBEAT", "STATUSTEXT", "AUTOPILOT_VERSION", "EXTENDED_SYS_STATE",
           "GPS_GLOBAL_ORIGIN", "HOME_POSITION")
_CLASSES = mavlink_read.mavlink_map
_MSGNAME = {i: c.msgname for i, c in _CLASSES.items()}
_POSITION_CLASSES = {k: _CLASSES[getattr(mavlink_read, f"MAVLINK_MSG_ID_{k}")]
                     for k in POSITION_MESSAGES}
_TABLE_IDS = np.array(sorted(_CLASSES), dtype=np.int64)


def _time_field(cls):
    """(offset in the payload, bytes, scale to seconds) of the stamp :meth:`_Collector.add`
    dates a vehicle's clock by, or None: HIL_STATE_QUATERNION's time_usec, else any
    time_boot_ms."""
    name = ("time_usec" if cls.msgname == "HIL_STATE_QUATERNION"
            else "time_boot_ms" if "time_boot_ms" in cls.fieldnames else None)
    if name is None:
        return None
    dt, off = wire_dtype(cls).fields[name]
    return off, dt.itemsize, 1e-6 if name == "time_usec" else 1e-3


_TIMES = [_time_field(_CLASSES[i]) for i in _TABLE_IDS.tolist()]
_TIME_OFF = np.array([-1 if t is None else t[0] for t in _TIMES], dtype=np.int64)
_TIME_SIZE = np.array([0 if t is None else t[1] for t in _TIMES], dtype=np.int64)
_TIME_SCALE = np.array([0.0 if t is None else t[2] for t in _TIMES])
_EVENT = np.array([_CLASSES[i].msgname in _EVENTS for i in _TABLE_IDS.tolist()])
_EVENT_IDS = {name: getattr(mavlink_read, f"MAVLINK_MSG_ID_{name}") for name in _EVENTS}


def _field_values(block, idx, off, size) -> np.ndarray:
    """The unsigned little-endian integers of ``size`` (4 or 8) bytes at payload offset
    ``off`` of records ``idx`` (zero past a truncated MAVLink 2 payload), as float."""
    if not len(idx):
        return np.zeros(0)
    buf = np.frombuffer(block.data, dtype=np.uint8)
    start = block.off[idx] + 8 + block.hdr[idx] + off
    col = np.arange(8)
    raw = rows_at(buf, start, 8)
    raw *= (col < size[:, None]) & (off[:, None] + col < block.plen[idx][:, None])
    return raw.view("<u8").reshape(len(idx)).astype(float)


class _Stream:
    """The samples of one (sysid, compid, position message): one structured array in the
    message's wire layout (28 to 64 bytes a sample) and their arrival numbers, appended a
    window at a time (a .tlog) or a decoded message at a time (a live source)."""

    def __init__(self):
        self.objs: list = []            # decoded messages not yet in the table
        self.chunks: list = []          # (rows, seq) arrays
        self.count = 0

    def add_rows(self, rows, seq) -> None:
        self.chunks.append((rows, seq))
        self.count += len(rows)

    def __len__(self) -> int:
        return len(self.objs) + self.count

    def __bool__(self) -> bool:
        return len(self) > 0

    def table(self):
        """(rows, seq) of every sample in arrival order: the payload fields as a
        structured array (the values pymavlink gives) and the arrival numbers."""
        if self.objs:
            objs, self.objs = self.objs, []
            dt = wire_dtype(_POSITION_CLASSES[objs[0].get_type()])
            rows = np.empty(len(objs), dtype=dt)
            for f in dt.names:
                rows[f] = [getattr(m, f) for m in objs]
            self.add_rows(rows, np.array([m._isjc_seq for m in objs], dtype=np.int64))
        if len(self.chunks) > 1:
            self.chunks = [(np.concatenate([c[0] for c in self.chunks]),
                            np.concatenate([c[1] for c in self.chunks]))]
        return self.chunks[0]


#: position samples one reading keeps, all vehicles and messages together: memory stays
#: bounded (about 40 to 80 bytes each, a few hundred MB at most) whatever the source's
#: size; 5 million are 9 hours of our own logs at 50 Hz (three position messages a
#: sample), far beyond the longest run (``scenario.MAX_FLIGHT_S``)
MAX_POSITION_SAMPLES = 5_000_000


class _Collector:
    """Sorts incoming messages by vehicle; keeps position messages for decoding.

    A .tlog arrives as windows of undecoded records (:meth:`add_block`), a live source
    as decoded messages (:meth:`add`); both give the same collection.

    HEARTBEAT (armed flag) and EXTENDED_SYS_STATE (landed state) carry no time stamp:
    they are stamped with the vehicle's clock as last seen before them (any message of
    that sysid with ``time_boot_ms`` / ``time_usec``), and with their arrival number
    ``seq`` so that a reboot's events stay with its own boot.
    """

    def __init__(self, source: str | None = None):
        self.source = source
        self.n_pos = 0                        # position samples kept, all streams
        self.pos = defaultdict(_Stream)       # (sysid, compid, type) -> its samples
        self.heartbeat = defaultdict(set)     # sysid -> {MAV_TYPE}
        self.heard = defaultdict(lambda: defaultdict(int))  # sysid -> type -> count
        self.origin = {}                      # sysid -> GPS_GLOBAL_ORIGIN msg
        self.home = {}                        # sysid -> first HOME_POSITION msg
        self.armed = defaultdict(list)        # sysid -> [(seq, clock, armed)]
        self.landed = defaultdict(list)       # sysid -> [(seq, clock, landed_state)]
        self.autopilot = {}                   # sysid -> (MAV_AUTOPILOT, MAV_TYPE)
        self.banners = defaultdict(list)      # sysid -> STATUSTEXT lines naming firmware
        self.sw_version = {}                  # sysid -> AUTOPILOT_VERSION.flight_sw_version
        self.clock = {}                       # sysid -> latest vehicle time seen [s]
        self.t_span = {}                      # sysid -> [t_min, t_max] of position stamps
        self.last_position_wall = None
        self.nonfinite = {}                   # (sysid, kind) -> [samples dropped, first t]
        self.n = 0
        self._mav = new_parser()

    def add(self, msg, wall=None) -> None:
        """One decoded message (a live source)."""
        kind = msg.get_type()
        sysid, compid = msg.get_srcSystem(), msg.get_srcComponent()
        self.heard[sysid][kind] += 1
        self.n += 1
        seq = self.n
        if kind == "HIL_STATE_QUATERNION":
            self.clock[sysid] = msg.time_usec * 1e-6
        elif hasattr(msg, "time_boot_ms"):
            self.clock[sysid] = msg.time_boot_ms * 1e-3
        self._event(msg, kind, sysid, compid, seq, wall)

    def add_block(self, block) -> None:
        """The records of one window of a .tlog (:class:`~.tlog.RecordBlock`), as
        :meth:`add` of each would take them: every record is counted from its header,
        the time stamp that dates a HEARTBEAT or EXTENDED_SYS_STATE is read from the
        payload of the vehicle's last timed record before it, the few event messages
        are decoded one by one, and the position messages as arrays
        (:meth:`~.tlog.RecordBlock.fields`); nothing else is decoded."""
        n0, m = self.n, len(block)
        self.n += m
        ids, sys = block.msgid, block.sysid
        key = sys * (1 << 24) + ids
        uniq, first, counts = np.unique(key, return_index=True, return_counts=True)
        for u in np.argsort(first, kind="stable"):     # first heard first, as add() counts
            s, i = divmod(int(uniq[u]), 1 << 24)
            self.heard[s][_MSGNAME[i]] += int(counts[u])
        slot = np.searchsorted(_TABLE_IDS, ids)
        timed = np.flatnonzero(_TIME_OFF[slot] >= 0)
        t_timed = _field_values(block, timed, _TIME_OFF[slot[timed]], _TIME_SIZE[slot[timed]])
        t_timed = t_timed * _TIME_SCALE[slot[timed]]
        events = np.flatnonzero(_EVENT[slot])
        if len(events):
            self._add_events(block, events, n0, timed, t_timed)
        if len(timed):
            ts = sys[timed]
            for s in np.unique(ts).tolist():
                self.clock[s] = float(t_timed[np.flatnonzero(ts == s)[-1]])
        for kind, cls in _POSITION_CLASSES.items():
            idx = np.flatnonzero(ids == cls.id)
            if len(idx):
                self._add_positions(block, kind, cls, idx, n0)

    def _add_events(self, block, events, n0, timed, t_timed) -> None:
        """A window's event messages, as :meth:`_event` takes them in order: HEARTBEAT and
        EXTENDED_SYS_STATE read as arrays and dated by the vehicle's clock before each;
        of the origins, versions and banners only those that are kept are decoded."""
        ids, sys = block.msgid[events], block.sysid[events]
        clock = np.empty(len(events))
        for s in np.unique(sys).tolist():
            mine = np.flatnonzero(sys == s)
            at = timed[block.sysid[timed] == s]
            k = np.searchsorted(at, events[mine]) - 1
            tv = t_timed[block.sysid[timed] == s]
            clock[mine] = np.where(k >= 0, tv[np.maximum(k, 0)] if len(tv) else 0.0,
                                   self.clock.get(s, -math.inf))
        seq = (n0 + events + 1).tolist()
        for name in _EVENTS:
            cls = _CLASSES[_EVENT_IDS[name]]
            here = np.flatnonzero(ids == cls.id)
            if not len(here):
                continue
            who = sys[here].tolist()
            if name in ("HEARTBEAT", "EXTENDED_SYS_STATE"):
                rows = block.fields(events[here], cls)
                cl = clock[here].tolist()
                if name == "HEARTBEAT":
                    for s, q, c, typ, ap, mode in zip(who, [seq[i] for i in here], cl,
                                                      rows["type"].tolist(),
                                                      rows["autopilot"].tolist(),
                                                      rows["base_mode"].tolist()):
                        self.heartbeat[s].add(typ)
                        if typ != MAV_TYPE_GCS:
                            self.armed[s].append((q, c, bool(mode & ARMED_FLAG)))
                            self.autopilot.setdefault(s, (int(ap), int(typ)))
                else:
                    for s, q, c, st in zip(who, [seq[i] for i in here], cl,
                                           rows["landed_state"].tolist()):
                        self.landed[s].append((q, c, int(st)))
                continue
            chosen = list(zip(here.tolist(), who))
            if name == "HOME_POSITION":           # the first one of a vehicle is kept
                chosen = [(i, s) for s, i in {s: i for i, s in reversed(chosen)}.items()
                          if s not in self.home]
            elif name != "STATUSTEXT":            # the last one is kept
                chosen = [(i, s) for s, i in {s: i for i, s in chosen}.items()]
            for i, s in sorted(chosen):
                if name == "STATUSTEXT" and len(self.banners[s]) >= 8:
                    continue
                j = int(events[i])
                self._event(block.decode(j, self._mav), name, s, int(block.compid[j]),
                            seq[i], None)

    def _add_positions(self, block, kind, cls, idx, n0) -> None:
        """A window's position messages of one kind as arrays: no-fix samples skipped,
        non-finite ones counted, the rest stored per (sysid, compid)."""
        arr = block.fields(idx, cls)
        t = (arr["time_usec"] * 1e-6 if kind == "HIL_STATE_QUATERNION"
             else arr["time_boot_ms"] * 1e-3)
        keep = np.ones(len(idx), dtype=bool)
        if kind != "LOCAL_POSITION_NED":
            keep &= ~((arr["lat"] == 0) & (arr["lon"] == 0))      # no fix yet
        finite = np.ones(len(idx), dtype=bool)
        for f in _FLOAT_FIELDS.get(kind, ()):
            finite &= np.isfinite(arr[f])
        sys, comp = block.sysid[idx], block.compid[idx]
        for s in np.unique(sys[keep & ~finite]).tolist():
            mine = np.flatnonzero(keep & ~finite & (sys == s))
            bad = self.nonfinite.setdefault((s, kind), [0, float(t[mine[0]])])
            bad[0] += len(mine)
        keep &= finite
        if keep.any():
            self._count_positions(int(keep.sum()), float(t[keep][-1]), int(sys[keep][-1]))
        seq = n0 + idx + 1
        pairs = np.unique(sys[keep] * 256 + comp[keep])
        for pc in pairs.tolist():
            s, c = divmod(pc, 256)
            mine = np.flatnonzero(keep & (sys == s) & (comp == c))
            self.pos[(s, c, kind)].add_rows(arr[mine], seq[mine])
            span = self.t_span.setdefault((s, kind), [float(t[mine[0]])] * 2)
            span[0], span[1] = min(span[0], float(t[mine].min())), max(span[1], float(t[mine].max()))

    def _count_positions(self, n: int, t: float, sysid: int) -> None:
        """Memory stays bounded: more than :data:`MAX_POSITION_SAMPLES` kept is an error."""
        self.n_pos += n
        if self.n_pos > MAX_POSITION_SAMPLES:
            raise SourceError(f"more than {MAX_POSITION_SAMPLES:,} position samples (the limit "
                              f"was passed at t = {t:.1f} s of sysid {sysid}): longer than any "
                              "run reads -- cut the log to the flight you need",
                              source=self.source)

    def _event(self, msg, kind, sysid, compid, seq, wall) -> None:
        if kind == "HEARTBEAT":
            self.heartbeat[sysid].add(msg.type)
            if msg.type != MAV_TYPE_GCS:
                self.armed[sysid].append((seq, self.clock.get(sysid, -math.inf),
                                          bool(msg.base_mode & ARMED_FLAG)))
                self.autopilot.setdefault(sysid, (int(msg.autopilot), int(msg.type)))
        elif kind == "STATUSTEXT":
            if len(self.banners[sysid]) < 8 and parse_banner(msg.text) is not None:
                self.banners[sysid].append(str(msg.text))
        elif kind == "AUTOPILOT_VERSION":
            self.sw_version[sysid] = int(msg.flight_sw_version)
        elif kind == "EXTENDED_SYS_STATE":
            self.landed[sysid].append((seq, self.clock.get(sysid, -math.inf), int(msg.landed_state)))
        elif kind == "GPS_GLOBAL_ORIGIN":
            self.origin[sysid] = msg
        elif kind == "HOME_POSITION":
            self.home.setdefault(sysid, msg)
        elif kind in POSITION_MESSAGES:
            if kind != "LOCAL_POSITION_NED" and msg.lat == 0 and msg.lon == 0:
                return  # no fix yet
            if not _finite_sample(msg, kind):
                # a bad sample, dropped and counted (the track is reported, never
                # computed on NaN: one such fix would place the whole log at NaN)
                bad = self.nonfinite.setdefault((sysid, kind), [0, _msg_time(msg)])
                bad[0] += 1
                return
            msg._isjc_seq = seq
            self._count_positions(1, _msg_time(msg), sysid)
            self.pos[(sysid, compid, kind)].objs.append(msg)
            t = _msg_time(msg)
            span = self.t_span.setdefault((sysid, kind), [t, t])
            span[0], span[1] = min(span[0], t), max(span[1], t)
            self.last_position_wall = wall

    def nonfinite_note(self, sysid: int) -> str | None:
        """One line counting the position samples of ``sysid`` dropped as not finite."""
        parts = [f"{n} of {n + sum(len(v) for k, v in self.pos.items() if k[0] == sysid and k[2] == kind)}"
                 f" {kind} (first at t = {t0:.3f} s)"
                 for (s, kind), (n, t0) in sorted(self.nonfinite.items()) if s == sysid]
        if not parts:
            return None
        return (f"dropped the samples of sysid {sysid} whose position or velocity is not finite "
                f"(NaN or inf): {', '.join(parts)}")

    def firmware(self, sysid: int) -> Firmware:
        """What the vehicle's HEARTBEAT, STATUSTEXT and AUTOPILOT_VERSION say of its firmware."""
        autopilot, mav_type = self.autopilot.get(sysid, (None, None))
        return firmware_from(autopilot, mav_type, self.banners.get(sysid, ()),
                             self.sw_version.get(sysid))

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


#: the fields of each position message that the track is computed from; only the float
#: ones (LOCAL_POSITION_NED) can hold NaN or inf
_FLOAT_FIELDS = {"LOCAL_POSITION_NED": ("x", "y", "z", "vx", "vy", "vz")}


def _finite_sample(msg, kind: str) -> bool:
    return all(math.isfinite(getattr(msg, f)) for f in _FLOAT_FIELDS.get(kind, ()))


def _choose_vehicle(col: _Collector, eve_sysid, source: str) -> int:
    found = col.vehicles()
    wanted = [eve_sysid] if eve_sysid is not None else sorted({s for s, _ in col.nonfinite})
    for s in wanted:
        if s not in found and col.nonfinite_note(s) and not col.is_gcs(s):
            n = sum(v[0] for k, v in col.nonfinite.items() if k[0] == s)
            raise SourceError(f"no usable position from sysid {s}: all {n} of its position "
                              "samples have a non-finite position or velocity (NaN or inf)",
                              source=source)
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
