"""The reader decodes a .tlog lazily -- records counted from their headers, only the
event messages decoded one by one and the position messages as arrays -- and builds the
track on the arrays of its samples, and gives the same truth, bit for bit, as decoding
every record with pymavlink, collecting message by message (the path a live source
takes) and building the track one sample at a time (:mod:`tests.reference_track`): on
every recorded log the package ships, on the shapes of real vehicles' logs in
tests/data, and on logs with several boots, replays, sorties and windows."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from isjc_cosim.mavlink import collect, reader
from isjc_cosim.mavlink.encode import POSITION_MESSAGES
from isjc_cosim.mavlink.tlog import mavlink_read, new_parser
from isjc_cosim.resources import RECORDED_DIR

from tests.reference_track import per_sample

SHIPPED = sorted(p.stem for p in RECORDED_DIR.glob("*.tlog"))
REAL_SHAPES = {"ardupilot_copter": {"origin_from_first_fix": True},
               "copter_far": {"anchor": "first-fix:0,0"}, "px4_copter": {"anchor": "first-fix:0,0"},
               "copter_reboot": {"anchor": "first-fix:0,0"}, "two_copters": {"eve_sysid": 1,
                                                                             "anchor": "first-fix:0,0"}}


def _message_by_message(self, block):
    mav = new_parser()
    for j in range(len(block)):
        self.add(block.decode(j, mav))


def _read(path, frame, **kw):
    with warnings.catch_warnings(record=True) as got:
        warnings.simplefilter("always")
        tr = reader.read_truth(path, frame, **kw)
    return tr, [str(w.message) for w in got]


def _same(a, b):
    for name in ("t", "pos", "vel", "att", "rates", "accel", "airspeed"):
        x, y = getattr(a, name), getattr(b, name)
        assert (x is None) == (y is None), name
        if x is not None:
            assert np.array_equal(x, y, equal_nan=True), name
    assert (a.message, a.sysid, a.compid, a.notes, a.warnings, a.gaps) == \
        (b.message, b.sysid, b.compid, b.notes, b.warnings, b.gaps)
    assert [vars(s) for s in a.sorties] == [vars(s) for s in b.sorties]


@pytest.mark.parametrize("name", SHIPPED + sorted(REAL_SHAPES))
def test_lazy_decoding_gives_the_truth_of_decoding_every_message(name, recorded_tlog,
                                                                 scenario_frame, monkeypatch):
    path = recorded_tlog(name)
    kw = REAL_SHAPES.get(name, {})
    fast, fast_warned = _read(path, scenario_frame, **kw)
    monkeypatch.setattr(reader._Collector, "add_block", _message_by_message)
    with per_sample():
        ref, ref_warned = _read(path, scenario_frame, **kw)
    _same(fast, ref)
    assert fast_warned == ref_warned


def _joined(tmp_path, *parts, name="joined.tlog"):
    """One log of the recordings ``parts`` back to back: each restarts the clock."""
    path = tmp_path / name
    path.write_bytes(b"".join(p.read_bytes() for p in parts))
    return path


def _only(tmp_path, src, kinds, name):
    """``src`` with only the records of message ids ``kinds`` kept (and every event)."""
    from tests.unit.test_mavlink_reader import _filtered
    drop = {getattr(mavlink_read, f"MAVLINK_MSG_ID_{k}") for k in POSITION_MESSAGES} - set(
        getattr(mavlink_read, f"MAVLINK_MSG_ID_{k}") for k in kinds)
    return _filtered(src, tmp_path / name, drop)


#: (logs joined, message streams kept, read_truth keywords) of the shapes below
SHAPES = {
    "a replayed log": (["straight"] * 3, None, {}),
    "two boots": (["straight", "orbit"], None, {}),
    "more reboots than a boot allows": (["straight", "orbit", "figure8", "racetrack", "s_turns",
                                         "hover_dash", "speed_change", "stop_and_go"], None, {}),
    "global positions of two boots": (["s_turns", "straight"], ["GLOBAL_POSITION_INT"], {}),
    "local positions of a replay": (["orbit", "orbit", "figure8"], ["LOCAL_POSITION_NED"], {}),
    "a window of the clock": (["racetrack"], None, {"window": "20:60"}),
    "every sample, placed": (["climbing_spiral"], None, {"window": "all",
                                                          "anchor": "first-fix:10,20,30"}),
    "a reboot of a real vehicle, at home": (["copter_reboot"], None, {"anchor": "first-fix:0,0",
                                                                      "alt": "home"}),
}


@pytest.mark.parametrize("shape", sorted(SHAPES))
def test_the_array_build_gives_the_per_sample_truth(shape, tmp_path, recorded_tlog, scenario_frame):
    names, kinds, kw = SHAPES[shape]
    path = _joined(tmp_path, *(recorded_tlog(n) for n in names))
    if kinds is not None:
        path = _only(tmp_path, path, kinds, "only.tlog")
    try:
        fast, fast_warned = _read(path, scenario_frame, **kw)
    except reader.SourceError as exc:
        with per_sample(), pytest.raises(reader.SourceError) as ref:
            _read(path, scenario_frame, **kw)
        assert str(ref.value) == str(exc)
        return
    with per_sample():
        ref, ref_warned = _read(path, scenario_frame, **kw)
    _same(fast, ref)
    assert fast_warned == ref_warned


def test_a_multi_sortie_day_gives_the_per_sample_truth(tmp_path, scenario_frame):
    """Three sorties of a PX4-style log (landed states, a drifting barometer), read
    whole and by each sortie's window."""
    from tests.unit.test_mavlink_sorties import _log
    path = _log(tmp_path / "day.tlog", style="px4")
    fast, _ = _read(path, scenario_frame, anchor="first-fix:0,0")
    assert len(fast.sorties) == 3
    for window in ["auto", "all", *(s.window() for s in fast.sorties)]:
        a, a_warned = _read(path, scenario_frame, anchor="first-fix:0,0", window=window)
        with per_sample():
            b, b_warned = _read(path, scenario_frame, anchor="first-fix:0,0", window=window)
        _same(a, b)
        assert a_warned == b_warned


def test_the_collection_keeps_a_few_bytes_a_position_sample(recorded_tlog):
    """Memory in proportion to the positions alone: the payload arrays kept, not a
    message object each (about 4 kB a sample when every record is decoded)."""
    import tracemalloc

    from isjc_cosim.mavlink.tlog import iter_blocks
    path = recorded_tlog("straight")

    def collect():
        col = reader._Collector(str(path))
        for block in iter_blocks(path):
            col.add_block(block)
        return col

    collect()                       # once before: the one-time caches are not the samples'
    tracemalloc.start()
    base = tracemalloc.get_traced_memory()[0]
    col = collect()
    kept = tracemalloc.get_traced_memory()[0] - base
    tracemalloc.stop()
    assert col.n_pos == 3 * 921                   # three position messages a sample
    # 28 to 64 payload bytes and an 8-byte arrival number a sample, and the event lists
    assert kept / col.n_pos < 100, kept / col.n_pos


def test_more_positions_than_the_limit_is_one_error(recorded_tlog, scenario_frame, monkeypatch):
    monkeypatch.setattr(collect, "MAX_POSITION_SAMPLES", 1000)
    path = recorded_tlog("straight")
    with pytest.raises(reader.SourceError, match="more than 1,000 position samples") as ei:
        reader.read_truth(path, scenario_frame)
    assert str(path) in str(ei.value)
