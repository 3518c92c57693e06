"""Fuzz: telemetry logs, mutated from a recorded flight.

Truncations, bit flips, garbage, cut-outs, zeroed stretches, random files, impossible
tlog stamps and packets re-encoded (with a good CRC) with impossible times.  Every case
either reads into a track whose slot grid is bounded (a span needing more than the
largest slot count is refused before the loop) and which runs 3 slots, or is refused
with one error naming the file.  A few go through ``isjc-cosim run --eve-source``.
Classes: 3 (decoding) and 5 (work), under "tlog".
"""

from __future__ import annotations

import random
import warnings

import numpy as np
import pytest

from tests.fuzz.fuzz_harness import expect_clean, run_cli
from tests.fuzz.tlog_mutations import mutate, records, retime
from isjc_cosim.engine.sources import read_source
from isjc_cosim.cosim import simulate, slot_times
from isjc_cosim.errors import InputError
from isjc_cosim.scenario import MAX_SLOTS, Scenario

SC = Scenario()


@pytest.fixture(scope="module")
def base_tlog(recorded_tlog) -> bytes:
    """The first ~12 s of a recorded straight flight (whole records): short to read,
    long enough for 3 slots."""
    data = recorded_tlog("straight").read_bytes()
    off, n = records(data)[640]
    return data[:off]


def check_tlog(path, *, run_slots: bool) -> object:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        track = expect_clean(lambda: read_source(path, SC), "tlog", str(path))
    if isinstance(track, InputError):
        return track
    times = expect_clean(lambda: slot_times(track, SC.system.slot_s, None), "tlog", str(path))
    if isinstance(times, InputError):
        assert "largest run" in str(times) or "2 slots" in str(times), str(times)
        return times
    assert 2 <= len(times) <= MAX_SLOTS
    if run_slots and len(times) >= 3:
        out = expect_clean(lambda: simulate(SC, track, n_slots=3), "tlog", str(path))
        if not isinstance(out, InputError):
            assert len(out[0]) == 3 and np.isfinite(out[0]["true_x"]).all()
    return track


def _cases(n: int, seed: int):
    rng = random.Random(seed)
    return [rng.randrange(2**32) for _ in range(n)]


def _one(tmp_path, data, case_seed, run_slots):
    what, buf = mutate(data, random.Random(case_seed))
    p = tmp_path / f"m{case_seed}.tlog"
    p.write_bytes(buf)
    check_tlog(p, run_slots=run_slots)


@pytest.mark.parametrize("case_seed", _cases(16, 3))
def test_fuzz_tlog_mutations(tmp_path, base_tlog, case_seed):
    _one(tmp_path, base_tlog, case_seed, run_slots=case_seed % 4 == 0)


@pytest.mark.slow
@pytest.mark.parametrize("case_seed", _cases(600, 4))
def test_fuzz_tlog_mutations_long(tmp_path, base_tlog, case_seed):
    _one(tmp_path, base_tlog, case_seed, run_slots=True)


@pytest.mark.parametrize("kind, field, value", [
    ("HIL_STATE_QUATERNION", "time_usec", 2**62),
    ("HIL_STATE_QUATERNION", "time_usec", 2**64 - 1),
    ("GLOBAL_POSITION_INT", "time_boot_ms", 2**32 - 1),
    ("LOCAL_POSITION_NED", "time_boot_ms", 2**32 - 1),
    ("GLOBAL_POSITION_INT", "alt", 2**31 - 1),
    ("GLOBAL_POSITION_INT", "lat", 2**31 - 1),
])
def test_impossible_values_in_valid_packets(tmp_path, base_tlog, kind, field, value):
    """Class 5: a packet with a good CRC and an impossible time (or position) must not
    turn into unbounded work; it is read with warnings, or refused naming the file."""
    p = tmp_path / "t.tlog"
    p.write_bytes(retime(base_tlog, kind, field, value))
    check_tlog(p, run_slots=True)


def test_tlogs_through_the_cli(tmp_path, capsys, base_tlog):
    """A last sample stamped 2^62 us: the automatic window keeps the gap-free flight before
    it and says what it skipped; the whole log (``--eve-window all``) without --slots is
    refused before the slot loop.  A truncated log runs 3 slots with no traceback."""
    data = base_tlog
    huge = tmp_path / "huge.tlog"
    huge.write_bytes(retime(data, "HIL_STATE_QUATERNION", "time_usec", 2**62))
    rc, err = run_cli(["run", "--eve-source", str(huge), "--eve-window", "all", "--out",
                       str(tmp_path / "o1"), "--no-progress", "--no-figures"], capsys, "tlog",
                      str(huge))
    assert rc == 2 and "largest run" in err, err
    rc, err = run_cli(["run", "--eve-source", str(huge), "--out", str(tmp_path / "o0"),
                       "--no-progress", "--no-figures"], capsys, "tlog", str(huge))
    assert rc == 0 and "its longest gap-free part" in err, err
    kept = float(err.split("gap-free part: ")[1].split(" of")[0])
    assert 0 < kept < 1e3, err                    # the outlier's span is not in the window
    cut = tmp_path / "cut.tlog"
    cut.write_bytes(data[:len(data) * 2 // 3 + 5])
    rc, err = run_cli(["run", "--eve-source", str(cut), "--slots", "3", "--out",
                       str(tmp_path / "o2"), "--no-progress"], capsys, "tlog", str(cut))
    assert rc == 0, err


@pytest.mark.slow
def test_bit_flipped_tlog_through_the_cli(tmp_path, capsys, base_tlog):
    data = base_tlog
    flip = bytearray(data)
    rng = random.Random(1)
    for _ in range(64):
        flip[rng.randrange(len(flip))] ^= 1 << rng.randrange(8)
    fl = tmp_path / "flip.tlog"
    fl.write_bytes(bytes(flip))
    run_cli(["run", "--eve-source", str(fl), "--slots", "3", "--out", str(tmp_path / "o3"),
             "--no-progress"], capsys, "tlog", str(fl))
