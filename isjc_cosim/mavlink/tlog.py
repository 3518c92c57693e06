"""``.tlog`` files: writing the truth telemetry (TelemetryRecorder) and framing records.

A ``.tlog`` record is an 8-byte big-endian microsecond time stamp followed by one raw
MAVLink packet.  We stamp records with SIMULATION time,
``EPOCH_US + round(1e6 t_s)``, so the same flight always gives a byte-identical file.
"""

from __future__ import annotations

import contextlib
import io
import os
import struct
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink_read
from pymavlink.generator.mavcrc import x25crc

from ..errors import SourceError
from ..frames import LocalFrame
from ..tempfiles import temp_prefix
from ..truth import TruthState
from .encode import EPOCH_US, TruthEncoder

_STAMP = struct.Struct(">Q")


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
        packets = self.encoder.encode(state)
        if self.speed > 0:
            now = time.monotonic()
            if self._t_first is None:
                self._t_first, self._wall_first = t, now
            wait = self._wall_first + (t - self._t_first) / self.speed - now
            if wait > 0:
                time.sleep(wait)
        stamp = _STAMP.pack(EPOCH_US + int(round(t * 1e6)))
        for buf in packets:
            if self._file is not None:
                self._file.write(stamp + buf)
            if self._link is not None:
                self._link.write(buf)
        self._t_last = t
        self.count += 1

    def close(self) -> None:
        """Finish: flush and rename the .tlog into place, close the live link."""
        if self._file is not None:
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
_MAGICS = (bytes([mavlink_read.PROTOCOL_MARKER_V2]), bytes([mavlink_read.PROTOCOL_MARKER_V1]))


def iter_tlog(path, stats: FrameStats | None = None):
    """Yield ``(stamp_us, message)`` from a .tlog, skipping what is not a valid record.

    A record is accepted when a MAVLink magic byte follows the 8 stamp bytes, the packet
    fits the file and its CRC checks (CRC_EXTRA of the message id).  Anything else is
    skipped until the next valid record (resynchronisation: a scan for the next magic
    byte); the counts go to ``stats``.  A record cut off by the end of the file is
    reported in ``stats.truncated`` and dropped.  The file is streamed in blocks of
    :data:`_CHUNK` bytes: memory stays bounded for a file of any size.
    """
    stats = stats if stats is not None else FrameStats()
    try:
        fh = open(path, "rb")
    except OSError as exc:
        raise SourceError(f"cannot read: {exc.strerror}", source=str(path)) from None
    with fh:
        yield from _frames(fh, stats, str(path))


def _frames(fh, stats: FrameStats, name: str):
    mav = new_parser()
    data, base, i, eof = b"", 0, 0, False
    bad_start = None                  # absolute offset where a corrupt stretch began
    # next offset of each magic byte in the window at or after the last search (-1:
    # none left; -2: not searched): bytes.find per magic is a memchr, and the cache keeps
    # a window where one magic is frequent and the other absent linear
    found = [-2, -2]

    def _next_magic(start: int) -> int:
        best = -1
        for k, magic in enumerate(_MAGICS):
            at = found[k]
            if at == -2 or -1 < at < start:
                at = found[k] = data.find(magic, start)
            if at != -1 and (best == -1 or at < best):
                best = at
        return best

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

    def _tail(at: int) -> None:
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
            found[:] = [-2, -2]
            continue
        # Away from the end of the file the window holds _LOOKAHEAD bytes past i, so
        # none of the end-of-data tests below can fire before the file really ends.
        n = len(data)
        if i >= n:
            break
        if i + 8 >= n:
            _tail(i)
            break
        length = _packet_length(data, i + 8)
        if length is None:
            _bad(i)
            j = _next_magic(i + 9)          # the next offset whose byte 8 is a magic
            i = j - 8 if j != -1 else n - 8
            continue
        if length < 0 or i + 8 + length > n:
            _tail(i)  # cut off by the end of the file
            break
        pkt = data[i + 8:i + 8 + length]
        msgid = _msgid(pkt)
        cls = mavlink_read.mavlink_map.get(msgid)
        if cls is None:
            # cannot check its CRC; accept its length only if another record follows
            nxt = i + 8 + length
            if nxt == n or (nxt + 8 < n and _packet_length(data, nxt + 8) is not None):
                _good(i)
                stats.unknown_ids[msgid] = stats.unknown_ids.get(msgid, 0) + 1
                i = nxt
                continue
            _bad(i)
            i += 1
            continue
        if not _crc_ok(pkt, cls.crc_extra):
            if bad_start is None:  # a record where one was due, not a stray magic byte
                stats.bad_crc += 1
            _bad(i)
            i += 1
            continue
        try:
            msg = mav.decode(bytearray(pkt))
        except Exception:  # noqa: BLE001 - a CRC-valid packet the dialect cannot unpack
            _bad(i)
            i += 1
            continue
        _good(i)
        stats.n_packets += 1
        yield _STAMP.unpack_from(data, i)[0], msg
        i += 8 + length
