"""Fuzz: the streaming tlog reader against a whole-file reference framer.

The reader (:func:`isjc_cosim.mavlink.tlog.iter_tlog`) holds a bounded window of the
file and jumps over corrupt stretches to the next magic byte.  The reference here reads
the whole file and steps one byte at a time (the definition of resynchronisation).  On
mutated recordings, with windows small enough that every boundary case falls inside a
record, both must yield the same records and the same counts of skipped bytes, bad CRCs
and truncation; a sparse file of any size is read in bounded memory.
"""

from __future__ import annotations

import random
import tracemalloc

import pytest

from tests.fuzz.fuzz_harness import count
from tests.fuzz.tlog_mutations import mutate, records
from isjc_cosim.errors import SourceError
from isjc_cosim.mavlink import tlog
from isjc_cosim.mavlink.tlog import (FrameStats, _STAMP, _crc_ok, _msgid, _packet_length,
                                     mavlink_read, new_parser)


def record_at(data: bytes, i: int, mav):
    """What the whole file holds at offset ``i``: ("end",) when no complete record fits
    before its end, ("none",) for no record, ("crc",) for a packet whose CRC fails,
    ("unknown", msgid, size) or ("good", message, size)."""
    n = len(data)
    if i + 8 >= n:
        return ("end",)
    length = _packet_length(data, i + 8)
    if length is None:
        return ("none",)
    if length < 0 or i + 8 + length > n:
        return ("end",)
    pkt = data[i + 8:i + 8 + length]
    cls = mavlink_read.mavlink_map.get(_msgid(pkt))
    if cls is None:
        after = i + 8 + length
        followed = after == n or (after + 8 < n and _packet_length(data, after + 8) is not None)
        return ("unknown", _msgid(pkt), 8 + length) if followed else ("none",)
    if not _crc_ok(pkt, cls.crc_extra):
        return ("crc",)
    try:
        return ("good", mav.decode(bytearray(pkt)), 8 + length)
    except Exception:  # noqa: BLE001
        return ("none",)


def reference_frames(data: bytes) -> tuple[list, FrameStats]:
    """(stamp, msgid, seq) of every record accepted and the stats, one byte at a time."""
    stats, mav, out = FrameStats(), new_parser(), []
    i, corrupt_from = 0, None
    while True:
        what = record_at(data, i, mav)
        if what[0] == "end":
            break
        if what[0] in ("none", "crc"):
            stats.bad_crc += what[0] == "crc" and corrupt_from is None
            corrupt_from = i if corrupt_from is None else corrupt_from
            if stats.first_bad_offset is None:
                stats.first_bad_offset = i
            i += 1
            continue
        if corrupt_from is not None:
            stats.skipped_bytes += i - corrupt_from
            corrupt_from = None
        if what[0] == "unknown":
            stats.unknown_ids[what[1]] = stats.unknown_ids.get(what[1], 0) + 1
        else:
            stats.n_packets += 1
            out.append((_STAMP.unpack_from(data, i)[0], what[1].get_msgId(), what[1].get_seq()))
        i += what[2]
    if corrupt_from is not None:
        stats.skipped_bytes += len(data) - corrupt_from
    elif i < len(data):
        stats.truncated = i
    return out, stats


def streamed(path, chunk: int, monkeypatch) -> tuple[list, FrameStats]:
    monkeypatch.setattr(tlog, "_CHUNK", chunk)
    stats = FrameStats()
    got = [(s, m.get_msgId(), m.get_seq()) for s, m in tlog.iter_tlog(path, stats)]
    return got, stats


@pytest.fixture(scope="module")
def short_tlog(recorded_tlog) -> bytes:
    data = recorded_tlog("straight").read_bytes()
    off, _ = records(data)[300]
    return data[:off]


@pytest.mark.parametrize("seed", range(12))
def test_streaming_matches_the_whole_file_reference(seed, short_tlog, tmp_path, monkeypatch):
    rng = random.Random(seed)
    what, data = mutate(short_tlog, rng)
    if seed % 3 == 0:               # and a second corruption on top
        what2, data = mutate(data, rng)
        what += "; " + what2
    path = tmp_path / "m.tlog"
    path.write_bytes(data)
    want, ref = reference_frames(data)
    for chunk in (1 << 22, 4096, 333):
        got, stats = streamed(path, chunk, monkeypatch)
        assert got == want, (what, chunk)
        for field in ("n_packets", "skipped_bytes", "bad_crc", "truncated",
                      "first_bad_offset", "unknown_ids"):
            assert getattr(stats, field) == getattr(ref, field), (what, chunk, field)
    count("stream", "matched")


def test_a_sparse_file_is_read_in_bounded_memory(tmp_path):
    """64 MB of zeros (sparse: no disk used) hold no packet; the reader's peak Python
    allocation stays near one window, far below the file's size."""
    path = tmp_path / "sparse.tlog"
    with open(path, "wb") as fh:
        fh.truncate(64 << 20)
    tracemalloc.start()
    stats = FrameStats()
    assert list(tlog.iter_tlog(path, stats)) == []
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert stats.n_packets == 0 and stats.skipped_bytes == 64 << 20
    assert peak < 4 * tlog._CHUNK, peak
    count("stream", "bounded")


def test_an_unreadable_file_is_one_source_error(tmp_path):
    with pytest.raises(SourceError, match="cannot read"):
        list(tlog.iter_tlog(tmp_path / "missing.tlog"))
    count("stream", "refused")
