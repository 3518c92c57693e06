"""``.tlog`` files: writing the truth telemetry (TelemetryRecorder) and framing records.

A ``.tlog`` record is an 8-byte big-endian microsecond time stamp followed by one raw
MAVLink packet.  We stamp records with SIMULATION time,
``EPOCH_US + round(1e6 t_s)``, so the same flight always gives a byte-identical file.
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import struct
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink_read
from pymavlink.generator.mavcrc import mcrf4xx, x25crc

from ..errors import SourceError
from ..frames import LocalFrame
from ..tempfiles import temp_prefix
from ..truth import TruthState
from .encode import EPOCH_US, TruthEncoder

_STAMP = struct.Struct(">Q")
#: states a file-only :class:`TelemetryRecorder` holds before encoding them
CHUNK_STATES = 64


class TelemetryRecorder:
    """Records :class:`TruthState` samples as MAVLink 2 to a .tlog and/or a live link.

    Parameters
    ----------
    frame : LocalFrame
        Scenario origin (ENU -> geodetic, LOCAL_POSITION_NED origin, relative_alt zero).
    tlog_path : path, optional
        Output ``.tlog``; written to a temporary file beside it and renamed on
        :meth:`close` (never half written; deleted if the ``with`` block raises).
    mavlink_out : str, optional
        Any pymavlink connection string to stream to, e.g. ``udpout:127.0.0.1:14550``.
    realtime : bool or float
        Pace :meth:`record` to the wall clock (True = 1x; a number = that speed-up).
    sysid, compid, mav_type
        Identity of the E-UAV in the messages (see :class:`~.encode.TruthEncoder`).
    home : (lat, lon, alt MSL), optional
        The flight plan's home: HOME_POSITION and the zero of ``relative_alt``
        (default: the scenario origin).

    The caller chooses the rate by how often it calls :meth:`record` (10 Hz default
    in the flight, up to 50 Hz); HEARTBEAT, SYSTEM_TIME, GPS_GLOBAL_ORIGIN and
    HOME_POSITION go out once per second.

    Written to a file only (no live link, no pacing), the states are encoded
    :data:`CHUNK_STATES` at a time (the same bytes; a lockstep flight that alternates
    with the encoder at every sample runs slower): a state the encoder refuses is then
    reported by the :meth:`record` or :meth:`close` that encodes its chunk, and a
    recorded state's arrays must not be changed in place before :meth:`close`.
    """

    def __init__(self, frame: LocalFrame, *, tlog_path=None, mavlink_out: str | None = None,
                 realtime: bool | float = False, sysid: int = 1, compid: int = 1,
                 mav_type: str | int = "FIXED_WING", home=None):
        self.encoder = TruthEncoder(frame, sysid=sysid, compid=compid, mav_type=mav_type,
                                    home=home)
        self.tlog_path = Path(tlog_path) if tlog_path is not None else None
        self.speed = float(realtime) if realtime not in (False, None) else 0.0
        if realtime is True:
            self.speed = 1.0
        if self.speed < 0:
            raise SourceError(f"realtime speed-up must be positive, got {realtime}")
        self.count = 0
        self._pending: list = []
        self._t_first = None
        self._wall_first = None
        self._t_last = None
        self._tmp = None
        self._file = None
        self._link = None
        try:
            if self.tlog_path is not None:
                self.tlog_path.parent.mkdir(parents=True, exist_ok=True)
                fd, tmp = tempfile.mkstemp(prefix=temp_prefix(self.tlog_path.name), suffix=".part",
                                           dir=self.tlog_path.parent)
                self._tmp = Path(tmp)
                self._file = os.fdopen(fd, "wb")
            if mavlink_out:
                self._link = open_output(mavlink_out)
        except BaseException:
            self.abort()
            raise

    def record(self, state: TruthState) -> None:
        """Encode one state and write it (tlog stamped with its simulation time)."""
        t = float(state.t_s)
        if self._t_last is not None and t < self._t_last:
            raise SourceError(f"states must come in time order (t = {t} s after {self._t_last} s)")
        if self._file is not None and self._link is None and self.speed == 0:
            self._pending.append(state)
            if len(self._pending) >= CHUNK_STATES:
                self._encode_pending()
            self._t_last = t
            self.count += 1
            return
        packets = self.encoder.encode(state)
        if self.speed > 0:
            now = time.monotonic()
            if self._t_first is None:
                self._t_first, self._wall_first = t, now
            wait = self._wall_first + (t - self._t_first) / self.speed - now
            if wait > 0:
                time.sleep(wait)
        if self._file is not None and packets:   # one write per state, each packet after its stamp
            stamp = _STAMP.pack(EPOCH_US + int(round(t * 1e6)))
            self._file.write(stamp + stamp.join(packets))
        if self._link is not None:
            for buf in packets:
                self._link.write(buf)
        self._t_last = t
        self.count += 1

    def _encode_pending(self) -> None:
        """Encode and write the states held back (one write for them all)."""
        out = []
        for state in self._pending:
            packets = self.encoder.encode(state)
            if packets:          # each packet after its record stamp
                stamp = _STAMP.pack(EPOCH_US + int(round(float(state.t_s) * 1e6)))
                out.append(stamp + stamp.join(packets))
        self._pending.clear()
        self._file.write(b"".join(out))

    def close(self) -> None:
        """Finish: flush and rename the .tlog into place, close the live link."""
        if self._file is not None:
            try:
                self._encode_pending()
            except BaseException:
                self.abort()
                raise
            self._file.flush()
            os.fsync(self._file.fileno())
            self._file.close()
            self._file = None
            os.chmod(self._tmp, 0o666 & ~_umask())  # mkstemp made it 0600
            os.replace(self._tmp, self.tlog_path)
            self._tmp = None
        self._close_link()

    def abort(self) -> None:
        """Drop everything written so far (the temporary .tlog is deleted)."""
        if self._file is not None:
            self._file.close()
            self._file = None
        if self._tmp is not None:
            self._tmp.unlink(missing_ok=True)
            self._tmp = None
        self._close_link()

    def _close_link(self):
        if self._link is not None:
            try:
                self._link.close()
            finally:
                self._link = None

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.close()
        else:
            self.abort()
        return False

    def __del__(self):  # a recorder dropped without close() leaves no stray temp file
        try:
            if self._tmp is not None:
                self.abort()
        except Exception:
            pass


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def open_output(conn: str):
    """A pymavlink connection used only as a byte transport for outgoing packets."""
    from pymavlink import mavutil     # only for a live link: it loads its dialect at import
    try:
        with contextlib.redirect_stdout(io.StringIO()):  # mavutil prints retry chatter
            return mavutil.mavlink_connection(conn, input=False, retries=0)
    except Exception as exc:  # noqa: BLE001 - pymavlink raises many kinds
        raise SourceError(f"cannot open MAVLink output: {exc}", source=conn) from None


# ------------------------------------------------------------------ reading records
@dataclass
class FrameStats:
    """What the framing found besides good packets (for the reader's warnings)."""

    n_packets: int = 0
    skipped_bytes: int = 0          # bytes that were no valid record (resynchronised over)
    bad_crc: int = 0                # complete packets whose CRC failed (dropped)
    unknown_ids: dict = field(default_factory=dict)  # msgid -> count (not in the dialect)
    truncated: int | None = None    # byte offset of a truncated last record, if any
    first_bad_offset: int | None = None


def new_parser():
    """A MAVLink parser (v1 and v2 frames, ardupilotmega = common + ArduPilot messages)."""
    mav = mavlink_read.MAVLink(None)
    mav.robust_parsing = True
    return mav


def _packet_length(data: bytes, i: int) -> int | None:
    """Length of the MAVLink packet starting at data[i], or None if no magic byte."""
    magic = data[i]
    if magic == mavlink_read.PROTOCOL_MARKER_V2:
        if i + 3 > len(data):
            return -1
        signed = data[i + 2] & mavlink_read.MAVLINK_IFLAG_SIGNED
        return 12 + data[i + 1] + (13 if signed else 0)
    if magic == mavlink_read.PROTOCOL_MARKER_V1:
        if i + 2 > len(data):
            return -1
        return 8 + data[i + 1]
    return None


def _crc_ok(pkt: bytes, crc_extra: int) -> bool:
    v2 = pkt[0] == mavlink_read.PROTOCOL_MARKER_V2
    hdr = 10 if v2 else 6
    n = pkt[1]
    crc = x25crc(pkt[1:hdr + n])
    crc.accumulate(bytes([crc_extra]))
    return crc.crc == int.from_bytes(pkt[hdr + n:hdr + n + 2], "little")


def _msgid(pkt: bytes) -> int:
    if pkt[0] == mavlink_read.PROTOCOL_MARKER_V2:
        return pkt[7] | (pkt[8] << 8) | (pkt[9] << 16)
    return pkt[5]


#: Bytes read at a time: the reader holds at most this plus :data:`_LOOKAHEAD`, whatever
#: the file's size.
_CHUNK = 1 << 22
#: Bytes a framing decision looks ahead of a record's start: its stamp, the longest
#: MAVLink 2 packet (280) and the next record's stamp and first three bytes.
_LOOKAHEAD = 8 + 280 + 8 + 9


def iter_tlog(path, stats: FrameStats | None = None):
    """Yield ``(stamp_us, message)`` from a .tlog, skipping what is not a valid record.

    A record is accepted when a MAVLink magic byte follows the 8 stamp bytes, the packet
    fits the file and its CRC checks (CRC_EXTRA of the message id).  Anything else is
    skipped until the next valid record (resynchronisation: a scan for the next magic
    byte); the counts go to ``stats``.  A record cut off by the end of the file is
    reported in ``stats.truncated`` and dropped.  The file is streamed in blocks of
    :data:`_CHUNK` bytes: memory stays bounded for a file of any size.  Every record is
    decoded; :func:`iter_blocks` gives the same records undecoded.
    """
    mav = new_parser()
    stats = stats if stats is not None else FrameStats()
    for block in iter_blocks(path, stats):
        for j in range(len(block)):
            try:
                msg = block.decode(j, mav)
            except Exception:  # noqa: BLE001 - a CRC-valid packet the dialect cannot unpack
                stats.n_packets -= 1
                continue
            yield block.stamp(j), msg


def iter_blocks(path, stats: FrameStats | None = None):
    """Yield the accepted records of a .tlog as :class:`RecordBlock` s, one per window of
    the file, undecoded: the framing of :func:`iter_tlog` (the same records, the same
    ``stats``), with the candidate records of a window found and CRC-checked as arrays,
    so a reader decodes only the messages it needs (:meth:`RecordBlock.decode`,
    :meth:`RecordBlock.fields`)."""
    stats = stats if stats is not None else FrameStats()
    try:
        fh = open(path, "rb")
    except OSError as exc:
        raise SourceError(f"cannot read: {exc.strerror}", source=str(path)) from None
    with fh:
        yield from _frames(fh, stats, str(path))


# ------------------------------------------------------------------ message tables
_V2, _V1 = mavlink_read.PROTOCOL_MARKER_V2, mavlink_read.PROTOCOL_MARKER_V1
#: the dialect's message ids, sorted, and their CRC_EXTRA
_IDS = np.array(sorted(mavlink_read.mavlink_map), dtype=np.int64)
_EXTRA = np.array([mavlink_read.mavlink_map[i].crc_extra for i in _IDS], dtype=np.int64)
_NP = {"Q": "<u8", "q": "<i8", "I": "<u4", "i": "<i4", "H": "<u2", "h": "<i2", "B": "u1",
       "b": "i1", "f": "<f4", "d": "<f8", "c": "S1", "s": "S", "?": "u1"}


def wire_dtype(cls) -> np.dtype:
    """The numpy dtype of a message class's payload in wire order (its struct format)."""
    codes = re.findall(r"(\d*)([a-zA-Z?])", cls.unpacker.format.lstrip("<"))
    names, lengths = cls.ordered_fieldnames, cls.array_lengths
    fields, k = [], 0
    for name, n_arr in zip(names, lengths):
        count, code = codes[k]
        k += 1
        if code == "s":
            fields.append((name, f"S{count or 1}"))
        elif n_arr:
            fields.append((name, _NP[code], (n_arr,)))
        else:
            fields.append((name, _NP[code]))
    dt = np.dtype(fields)
    assert dt.itemsize == cls.unpacker.size, cls.msgname
    return dt


class RecordBlock:
    """The accepted records of one window of a .tlog: arrays over its records (in file
    order) of their offset in ``data`` (the record's stamp), message id, system and
    component id, header length and payload length."""

    def __init__(self, data: bytes, off, msgid, sysid, compid, hdr, plen):
        self.data, self.off, self.msgid = data, off, msgid
        self.sysid, self.compid, self.hdr, self.plen = sysid, compid, hdr, plen

    def __len__(self) -> int:
        return len(self.off)

    def stamp(self, j: int) -> int:
        return _STAMP.unpack_from(self.data, int(self.off[j]))[0]

    def packet(self, j: int) -> bytes:
        a = int(self.off[j]) + 8
        signed = self.hdr[j] == 10 and self.data[a + 2] & mavlink_read.MAVLINK_IFLAG_SIGNED
        return self.data[a:a + int(self.hdr[j]) + int(self.plen[j]) + 2 + (13 if signed else 0)]

    def decode(self, j: int, mav):
        """Record ``j`` as a pymavlink message."""
        return mav.decode(bytearray(self.packet(j)))

    def fields(self, idx, cls) -> np.ndarray:
        """The payloads of records ``idx`` (all of message class ``cls``) as a structured
        array in wire order, zero-padded as pymavlink pads a truncated MAVLink 2 payload."""
        dt = wire_dtype(cls)
        idx = np.asarray(idx)
        buf = np.frombuffer(self.data, dtype=np.uint8)
        start = self.off[idx] + 8 + self.hdr[idx]
        out = rows_at(buf, start, dt.itemsize)
        short = np.flatnonzero(self.plen[idx] < dt.itemsize)
        if len(short):
            out[short] *= np.arange(dt.itemsize) < self.plen[idx][short, None]
        return out.view(dt).reshape(len(idx))


def _crc_tables():
    """CRC-16/MCRF4XX (MAVLink's X.25) a byte at a time, ``crc -> (crc >> 8) ^ T1[(crc ^
    b) & 0xFF]`` (pymavlink's ``x25crc.accumulate``, as a table), and two bytes at a
    time: the 16-bit state is all consumed by two bytes, so ``crc -> T2[crc ^ (b0 | b1
    << 8)]``."""
    x = np.arange(256, dtype=np.int64)
    tmp = (x ^ (x << 4)) & 0xFF
    t1 = ((tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF
    c = np.arange(1 << 16, dtype=np.int64)
    for _ in range(2):
        c = (c >> 8) ^ t1[c & 0xFF]
    return t1.astype(np.uint16), c.astype(np.uint16)


_CRC1, _CRC2 = _crc_tables()


def rows_at(buf: np.ndarray, start: np.ndarray, width: int) -> np.ndarray:
    """(n, width) bytes of ``buf`` from each of ``start`` (zero past its end), copied
    row by row from a sliding view: no index array per byte."""
    if width and len(start) and len(buf) >= width and start.max() <= len(buf) - width:
        return np.lib.stride_tricks.sliding_window_view(buf, width)[start]
    out = np.zeros((len(start), width), dtype=np.uint8)
    if width == 0 or not len(start):
        return out
    inside = start <= len(buf) - width
    if len(buf) >= width:
        out[inside] = np.lib.stride_tricks.sliding_window_view(buf, width)[start[inside]]
    for r in np.flatnonzero(~inside).tolist():         # the last few bytes of the buffer
        tail = buf[start[r]:]
        out[r, :len(tail)] = tail
    return out


#: packets of one length from which :func:`_x25` runs the tables over them together, and
#: how many at a time: a batch's bytes and their transpose stay in a core's cache (1 MiB
#: of L2 here), 0.87x the time of the whole group at once on a dense log
_CRC_TOGETHER = 512
_CRC_BATCH = 16384


def _x25(data: bytes, start: np.ndarray, length: np.ndarray, extra: np.ndarray) -> np.ndarray:
    """CRC-16/MCRF4XX of ``data[start:start+length]`` and then the byte ``extra``, for many
    packets: the lengths many share by the tables, two bytes of each per numpy step; the
    rest (stray magic bytes, rare messages) one by one by the C CRC pymavlink uses."""
    crc = np.empty(len(start), dtype=np.int64)
    counts = np.bincount(length) if len(length) else np.zeros(0, dtype=np.int64)
    buf = np.frombuffer(data, dtype=np.uint8)
    alone = np.ones(len(start), dtype=bool)
    for size in np.flatnonzero(counts >= _CRC_TOGETHER).tolist():
        group = np.flatnonzero(length == size)
        alone[group] = False
        for a in range(0, len(group), _CRC_BATCH):
            mine = group[a:a + _CRC_BATCH]
            b = rows_at(buf, start[mine], size)
            c = np.full(len(mine), 0xFFFF, dtype=np.uint16)
            tmp = np.empty_like(c)
            words = np.ascontiguousarray(b[:, :size - size % 2]).view("<u2")
            for w in np.ascontiguousarray(words.T):      # the k-th word of every packet
                np.take(_CRC2, np.bitwise_xor(c, w, out=tmp), out=c)
            if size % 2:
                c = (c >> 8) ^ _CRC1[(c ^ b[:, -1]) & 0xFF]
            crc[mine] = c
    rest = np.flatnonzero(alone)
    cuts = map(slice, start[rest].tolist(), (start[rest] + length[rest]).tolist())
    crc[rest] = np.fromiter(map(mcrf4xx, map(data.__getitem__, cuts)), dtype=np.int64,
                            count=len(rest))
    tmp = extra ^ (crc & 0xFF)
    tmp = (tmp ^ (tmp << 4)) & 0xFF
    return ((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF


#: bytes searched for magic bytes at a time (the search's temporaries stay small)
_SEARCH = 1 << 20


def _magic_offsets(buf: np.ndarray) -> np.ndarray:
    """The offsets ``c`` whose byte ``c + 8`` is a MAVLink magic byte (0xFD or 0xFE)."""
    parts = [np.flatnonzero((buf[a:a + _SEARCH] - np.uint8(_V2)) < 2) + (a - 8)
             for a in range(8, len(buf), _SEARCH)]
    return np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)


class _Window:
    """The candidate records of a window: every offset whose byte 8 is a magic byte, with
    its packet length, whether it is a complete valid record (known id and good CRC, or
    an unknown id followed by another record), and the index of the candidate its
    record is followed by when that one is valid too (-1 else: the walk stops there).

    Only the candidates some candidate's record ends at get their CRC here: a stray
    magic byte inside a payload is never the walk's next record, and in a dense log
    strays are a quarter of the candidates and over half of the bytes to check (a
    pattern of floats can repeat one every sample).  The walk lands on another
    candidate only when it resynchronises after a bad stretch; ``pending`` marks them,
    and :meth:`settle` checks one when the walk gets there."""

    def __init__(self, data: bytes, limit: int):
        n = len(data)
        self.buf = buf = np.frombuffer(data, dtype=np.uint8)
        c = _magic_offsets(buf)
        self.off = c
        v2 = buf[c + 8] == _V2
        room = n - (c + 8)
        plen = np.where(room >= 2, buf[np.minimum(c + 9, n - 1)], 0).astype(np.int64)
        flags = np.where(room >= 3, buf[np.minimum(c + 10, n - 1)], 0)
        signed = v2 & ((flags & mavlink_read.MAVLINK_IFLAG_SIGNED) != 0)
        length = np.where(v2, 12 + plen + np.where(signed, 13, 0), 8 + plen)
        length = np.where(v2 & (room < 3) | ~v2 & (room < 2), -1, length)
        self.length = length
        fits = (length > 0) & (c + 8 + length <= n)
        self.fits = fits
        hdr = np.where(v2, 10, 6)
        safe = lambda k: np.minimum(k, n - 1)   # noqa: E731 - masked out where unfit
        mid_v2 = (buf[safe(c + 15)].astype(np.int64) | buf[safe(c + 16)].astype(np.int64) << 8
                  | buf[safe(c + 17)].astype(np.int64) << 16)
        msgid = np.where(v2, mid_v2, buf[safe(c + 13)].astype(np.int64))
        pos = np.searchsorted(_IDS, msgid)
        known = fits & (pos < len(_IDS)) & (_IDS[np.minimum(pos, len(_IDS) - 1)] == msgid)
        self.known = known
        self.msgid, self.hdr, self.plen = msgid, hdr, plen
        self.sysid = np.where(v2, buf[safe(c + 13)], buf[safe(c + 11)]).astype(np.int64)
        self.compid = np.where(v2, buf[safe(c + 14)], buf[safe(c + 12)]).astype(np.int64)
        self.data, self.pos = data, pos
        nxt = c + 8 + length
        j = np.searchsorted(c, nxt)
        jj = np.minimum(j, max(len(c) - 1, 0))
        lands = (j < len(c)) & (c[jj] == nxt) & (nxt <= limit)
        self.jj, self.lands = jj, lands
        ends_here = np.zeros(len(c), dtype=bool)
        ends_here[jj[lands & fits]] = True
        check = known & (c <= limit)
        self.pending = check & ~ends_here
        self._batch = 64
        crc_ok = np.zeros(len(c), dtype=bool)
        now = np.flatnonzero(check & ends_here)
        crc_ok[now] = self._crc_good(now)
        self.crc_ok = crc_ok
        follows = (nxt == n) | ((nxt + 8 < n) & ((buf[safe(nxt + 8)] - np.uint8(_V2)) < 2))
        self.unknown_ok = fits & ~known & follows
        valid = (known & crc_ok) | self.unknown_ok
        self.valid = valid
        chain = valid & lands
        chain &= valid[jj] if len(c) else chain
        self.next_np = np.where(chain, jj, -1)
        self.kind = np.where(known & crc_ok, 1, np.where(self.unknown_ok, 2, 0))
        #: the candidates some valid candidate chains to, in order (see :meth:`run`)
        self.targets = np.flatnonzero(np.bincount(self.next_np[chain], minlength=len(c)) > 0)

    def _crc_good(self, k: np.ndarray) -> np.ndarray:
        """Whether the CRC of each of candidates ``k`` (known ids) is good."""
        c, hdr, plen, buf = self.off[k], self.hdr[k], self.plen[k], self.buf
        got = _x25(self.data, c + 9, hdr - 1 + plen, _EXTRA[self.pos[k]])
        at = c + 8 + hdr + plen
        return got == (buf[at].astype(np.int64) | buf[at + 1].astype(np.int64) << 8)

    def settle(self, k: int) -> np.ndarray:
        """Check the CRCs left pending at candidate ``k`` and the pending ones after it
        (a walk that resynchronises steps through the candidates in order; the batch
        doubles with each call, so random bytes cost a few numpy passes, not one per
        candidate): kind, validity and the chain to the record after each good one
        (that one is never pending: a record ends at it).  Returns those settled."""
        k = np.flatnonzero(self.pending[k:k + self._batch]) + k
        self._batch = min(self._batch * 2, 1 << 16)
        self.pending[k] = False
        good = k[self._crc_good(k)]
        self.crc_ok[good] = self.valid[good] = True
        self.kind[good] = 1
        j = self.jj[good]
        chain = self.lands[good] & self.valid[j]
        self.next_np[good[chain]] = j[chain]
        return k

    def run(self, k: int, taken: list, parts: list) -> int:
        """Append to ``taken`` (single candidates) and ``parts`` (arrays of them) the run
        of valid records that starts at candidate ``k`` (each followed directly by the
        next), and return its last candidate.

        A run is followed in Python for a few records, then in spans of the sorted
        chain targets: within a span the run is those targets for as long as each is
        the successor of the one before (a target of a stray magic byte breaks the
        agreement, and the walk goes on from the true successor)."""
        nxt = self.next_np
        for _ in range(8):
            taken.append(k)
            if nxt[k] < 0:
                return k
            k = int(nxt[k])
        span = 64
        while True:
            taken.append(k)
            if nxt[k] < 0:
                return k
            p = int(np.searchsorted(self.targets, k, side="right"))
            cand = self.targets[p:p + span]
            prev = np.concatenate(([k], cand[:-1]))
            bad = np.flatnonzero(self.next_np[prev] != cand)
            f = int(bad[0]) if len(bad) else len(cand)
            if f:
                parts.append(cand[:f - 1])
                k = int(cand[f - 1])
            else:
                k = int(nxt[k])
                span = 64
                continue
            span = min(span * 2, 1 << 14) if f == len(cand) else 64


def _frames(fh, stats: FrameStats, name: str):
    data, base, i, eof = b"", 0, 0, False
    bad_start = None                  # absolute offset where a corrupt stretch began

    def _bad(at):
        nonlocal bad_start
        if bad_start is None:
            bad_start = base + at
        if stats.first_bad_offset is None:
            stats.first_bad_offset = base + at

    def _good(at):
        nonlocal bad_start
        if bad_start is not None:
            stats.skipped_bytes += base + at - bad_start
            bad_start = None

    def _tail(at: int, n: int) -> None:
        """The data ends inside a record at ``at``: truncated after good records,
        otherwise the end of a corrupt stretch."""
        nonlocal bad_start
        if bad_start is None:
            stats.truncated = base + at
        else:
            stats.skipped_bytes += base + n - bad_start
            bad_start = None

    while True:
        if not eof and len(data) - i < _LOOKAHEAD:
            try:
                chunk = fh.read(_CHUNK)
            except OSError as exc:
                raise SourceError(f"cannot read: {exc.strerror}", source=name) from None
            data, base, i, eof = data[i:] + chunk, base + i, 0, not chunk
            continue
        # Away from the end of the file the window holds _LOOKAHEAD bytes past a
        # position the walk handles, so no end-of-data test can fire before the file
        # really ends; positions past ``limit`` wait for the next window.
        n = len(data)
        limit = n if eof else n - _LOOKAHEAD
        w = _Window(data, limit)
        offs, n_c = w.off, len(w.off)
        # the walk's per-candidate facts, as numpy arrays while the walk rarely leaves its
        # runs, as lists once it steps through many bad candidates (random bytes)
        facts = (offs, w.length, w.fits, w.known, w.kind, w.pending)
        steps, kp = 0, -1
        taken: list[int] = []
        parts: list = []
        ended = False
        while i <= limit:
            if i >= n:
                ended = True
                break
            if i + 8 >= n:
                _tail(i, n)
                ended = True
                break
            steps += 1
            if steps == 256:
                facts = tuple(a.tolist() for a in facts)
            offl, length, fits, known, kind, pending = facts
            if kp < 0:
                kp = int(np.searchsorted(offs, i))   # the first candidate at or after i
            if kp == n_c or offl[kp] != i:            # no magic byte at i + 8
                _bad(i)
                i = int(offl[kp]) if kp < n_c else n - 8
                continue
            k, kp = kp, -1
            if length[k] < 0 or not fits[k]:
                _tail(i, n)  # cut off by the end of the file
                ended = True
                break
            if pending[k]:                            # landed on after a resync
                done = w.settle(k)
                if kind is not w.kind:                # the facts are lists by now
                    for j in done.tolist():
                        kind[j], pending[j] = int(w.kind[j]), False
            if kind[k] == 0:                          # a bad CRC, or an unknown id alone
                if known[k] and bad_start is None:    # a record where one was due
                    stats.bad_crc += 1
                _bad(i)
                # the next byte holds no magic unless it is the next candidate: go there
                kp = k + 1
                i = int(offl[kp]) if kp < n_c else n - 8
                continue
            _good(i)
            k = w.run(k, taken, parts)                # a run of valid records back to back
            i = int(offl[k]) + 8 + int(length[k])
        t = np.sort(np.concatenate([np.array(taken, dtype=np.int64), *parts]))
        if len(t):
            for m in w.msgid[t[~w.known[t]]].tolist():
                stats.unknown_ids[m] = stats.unknown_ids.get(m, 0) + 1
            t = t[w.known[t]]
            stats.n_packets += len(t)
            if len(t):
                yield RecordBlock(data, w.off[t], w.msgid[t], w.sysid[t], w.compid[t],
                                  w.hdr[t], w.plen[t])
        if ended or (eof and i >= n):
            break
        if eof and i > limit:
            break
