"""The reader decodes a .tlog lazily -- records counted from their headers, only the
event messages decoded one by one and the position messages as arrays -- and gives the
same truth as decoding every record with pymavlink and collecting message by message
(the path a live source takes), on every recorded log the package ships and on the
shapes of real vehicles' logs in tests/data."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from isjc_cosim.mavlink import reader
from isjc_cosim.mavlink.tlog import new_parser
from isjc_cosim.resources import RECORDED_DIR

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
    ref, ref_warned = _read(path, scenario_frame, **kw)
    _same(fast, ref)
    assert fast_warned == ref_warned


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
    monkeypatch.setattr(reader, "MAX_POSITION_SAMPLES", 1000)
    path = recorded_tlog("straight")
    with pytest.raises(reader.SourceError, match="more than 1,000 position samples") as ei:
        reader.read_truth(path, scenario_frame)
    assert str(path) in str(ei.value)
