"""The .tlog writer (simulation-time stamps, byte-identical, atomic) and the framing reader."""

from __future__ import annotations

import struct
import time

import numpy as np
import pytest

from isjc_cosim.errors import SourceError
from isjc_cosim.mavlink import EPOCH_US, TelemetryRecorder
from isjc_cosim.mavlink.tlog import FrameStats, _umask, iter_tlog
from isjc_cosim.synthetic import telemetry as syn
from isjc_cosim.synthetic import trajectories


def walk(data: bytes):
    """Independent record walker for clean unsigned logs: [(offset, stamp_us, packet)]."""
    out, i = [], 0
    while i < len(data):
        stamp = struct.unpack(">Q", data[i:i + 8])[0]
        magic, n = data[i + 8], data[i + 9]
        size = 12 + n if magic == 0xFD else 8 + n
        out.append((i, stamp, data[i + 8:i + 8 + size]))
        i += 8 + size
    return out


def _states(seconds=5.0, rate=10.0):
    return trajectories.coordinated_turn().states(seconds, rate)


def test_same_flight_gives_identical_bytes(tmp_path, scenario_frame, recorded_tlog):
    a, b = tmp_path / "a.tlog", tmp_path / "b.tlog"
    syn.write_tlog(a, scenario_frame, trajectories.coordinated_turn().states(92.0, 10.0))
    syn.write_tlog(b, scenario_frame, trajectories.coordinated_turn().states(92.0, 10.0))
    assert a.read_bytes() == b.read_bytes()
    # and the committed test data is what tests/data/make_synthetic.py makes
    assert a.read_bytes() == recorded_tlog("synthetic_turn").read_bytes()


def test_records_are_stamped_with_simulation_time(tmp_path, scenario_frame):
    path = tmp_path / "t.tlog"
    states = _states(3.0, 20.0)
    syn.write_tlog(path, scenario_frame, states)
    recs = walk(path.read_bytes())
    stamps = [s for _, s, _ in recs]
    assert all(p[0] == 0xFD for _, _, p in recs)  # MAVLink 2 packets
    assert stamps == sorted(stamps)
    assert set(stamps) == {EPOCH_US + round(s.t_s * 1e6) for s in states}
    msgs = [m for _, m in iter_tlog(path)]
    assert len(msgs) == len(recs)
    for (_, stamp, _), m in zip(recs, msgs):
        if m.get_type() == "GLOBAL_POSITION_INT":
            assert stamp == EPOCH_US + m.time_boot_ms * 1000


def test_written_atomically(tmp_path, scenario_frame):
    path = tmp_path / "out" / "flight.tlog"
    rec = TelemetryRecorder(scenario_frame, tlog_path=path)
    for s in _states(1.0):
        rec.record(s)
    assert not path.exists() and len(list(path.parent.iterdir())) == 1  # only the temp file
    rec.close()
    assert path.exists() and list(path.parent.iterdir()) == [path]
    assert path.stat().st_mode & 0o444 == 0o444 & ~_umask()  # readable as any new file
    # an exception inside the with block leaves neither the file nor the temp file
    bad = tmp_path / "out" / "bad.tlog"
    with pytest.raises(RuntimeError):
        with TelemetryRecorder(scenario_frame, tlog_path=bad) as rec:
            rec.record(_states(1.0)[0])
            raise RuntimeError("flight failed")
    assert not bad.exists() and list(path.parent.iterdir()) == [path]


def test_time_must_not_go_back(tmp_path, scenario_frame):
    s = _states(1.0)
    with pytest.raises(SourceError, match="time order"):
        with TelemetryRecorder(scenario_frame, tlog_path=tmp_path / "x.tlog") as rec:
            rec.record(s[3])
            rec.record(s[2])
    assert not (tmp_path / "x.tlog").exists()



def test_a_refused_state_in_a_held_chunk_leaves_no_file(tmp_path, scenario_frame):
    """A file-only recorder encodes its states in chunks: a state the encoder refuses
    still fails the recording, when its chunk is encoded, and nothing is left on disk."""
    from dataclasses import replace

    from isjc_cosim.errors import InputError
    s = _states(2.0)
    bad = replace(s[5], pos_enu=np.array([np.nan, 0.0, 100.0]))
    with pytest.raises(InputError, match="finite pos_enu"):
        with TelemetryRecorder(scenario_frame, tlog_path=tmp_path / "x.tlog") as rec:
            for st in s[:5] + [bad] + s[6:]:
                rec.record(st)
    assert list(tmp_path.iterdir()) == []

def test_realtime_paces_to_the_wall_clock(tmp_path, scenario_frame):
    states = _states(2.0, 10.0)  # 2 s of flight at 10x: at least 0.2 s of wall time
    t0 = time.monotonic()
    syn.write_tlog(tmp_path / "rt.tlog", scenario_frame, states, realtime=10.0)
    assert time.monotonic() - t0 >= 0.2 - 1e-3
    # pacing does not change the bytes
    syn.write_tlog(tmp_path / "fast.tlog", scenario_frame, states)
    assert (tmp_path / "rt.tlog").read_bytes() == (tmp_path / "fast.tlog").read_bytes()


def test_framing_resynchronises_over_garbage(tmp_path, scenario_frame):
    path = tmp_path / "t.tlog"
    syn.write_tlog(path, scenario_frame, _states(2.0))
    data = path.read_bytes()
    recs = walk(data)
    cut = recs[40][0]
    garbage = bytes(np.random.default_rng(1).integers(0, 0xF0, 37, dtype=np.uint8))  # no magic bytes
    (tmp_path / "g.tlog").write_bytes(data[:cut] + garbage + data[cut:])
    st = FrameStats()
    n = sum(1 for _ in iter_tlog(tmp_path / "g.tlog", st))
    assert n == len(recs) and st.skipped_bytes == 37 and st.first_bad_offset == cut and st.truncated is None


def test_crc_failure_drops_exactly_that_packet(tmp_path, scenario_frame):
    path = tmp_path / "t.tlog"
    syn.write_tlog(path, scenario_frame, _states(2.0))
    data = bytearray(path.read_bytes())
    recs = walk(bytes(data))
    off, _, pkt = recs[25]
    data[off + 8 + 12] ^= 0x40  # one payload bit
    (tmp_path / "c.tlog").write_bytes(bytes(data))
    st = FrameStats()
    got = [m for _, m in iter_tlog(tmp_path / "c.tlog", st)]
    assert len(got) == len(recs) - 1 and st.bad_crc == 1
    assert st.skipped_bytes == 8 + len(pkt)


def test_truncated_last_record(tmp_path, scenario_frame):
    path = tmp_path / "t.tlog"
    syn.write_tlog(path, scenario_frame, _states(2.0))
    data = path.read_bytes()
    recs = walk(data)
    (tmp_path / "tr.tlog").write_bytes(data[:-5])
    st = FrameStats()
    n = sum(1 for _ in iter_tlog(tmp_path / "tr.tlog", st))
    assert n == len(recs) - 1 and st.truncated == recs[-1][0] and st.skipped_bytes == 0
