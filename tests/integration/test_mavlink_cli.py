"""``isjc-cosim inspect``: a summary on success; damaged or unreachable sources give
one clear line on stderr, a non-zero exit status, no traceback, well within 30 s."""

from __future__ import annotations

import socket
import time

import numpy as np
import pytest

from tests.cli_helpers import cli


def _run(*args, timeout=30):
    """``isjc-cosim inspect ARGS`` and its wall time."""
    t0 = time.monotonic()
    p = cli("inspect", *map(str, args), timeout=timeout)
    return p, time.monotonic() - t0


def _one_line(p, status, *words):
    lines = p.stderr.strip().splitlines()
    assert p.returncode == status, p.stderr
    assert len(lines) == 1, p.stderr
    assert "Traceback" not in p.stderr + p.stdout
    for w in words:
        assert w in lines[0], lines[0]
    return lines[0]


def _closed_tcp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()  # bound, never listened, closed: connections are refused
    return port


def test_summary_of_a_good_log(recorded_tlog):
    p, _ = _run(recorded_tlog("synthetic_turn"))
    assert p.returncode == 0 and p.stderr == ""
    assert "duration 92.000 s" in p.stdout and "samples  921" in p.stdout


def test_corrupt_log(tmp_path, recorded_tlog):
    data = bytearray(recorded_tlog("synthetic_turn").read_bytes())
    data[100_000:100_400] = np.random.default_rng(2).integers(0, 256, 400, dtype=np.uint8).tobytes()
    (tmp_path / "c.tlog").write_bytes(bytes(data))
    p, dt = _run(tmp_path / "c.tlog")
    _one_line(p, 0, "warning", "c.tlog", "corrupt bytes")   # read, with a warning: exit 0
    assert "samples" in p.stdout and dt < 30
    p, dt = _run(tmp_path / "c.tlog", "--strict")
    _one_line(p, 2, "error", "c.tlog", "corrupt bytes")
    assert p.stdout == ""


def test_truncated_log(tmp_path, recorded_tlog):
    data = recorded_tlog("ardupilot_copter").read_bytes()
    (tmp_path / "t.tlog").write_bytes(data[:-3])
    p, _ = _run(tmp_path / "t.tlog", "--origin-from-first-fix")
    _one_line(p, 0, "warning", "t.tlog", "truncated")


def test_a_log_truncated_to_nothing_useful(tmp_path, recorded_tlog):
    (tmp_path / "t.tlog").write_bytes(recorded_tlog("synthetic_turn").read_bytes()[:300])
    p, _ = _run(tmp_path / "t.tlog")
    _one_line(p, 2, "error", "t.tlog")


@pytest.mark.parametrize("content", [b"", b"this is not a telemetry log\n" * 100])
def test_not_a_log(tmp_path, content):
    (tmp_path / "x.tlog").write_bytes(content)
    p, _ = _run(tmp_path / "x.tlog")
    _one_line(p, 2, "error", "x.tlog", "no MAVLink packet")


def test_unreachable_tcp(tmp_path):
    port = _closed_tcp_port()
    p, dt = _run(f"tcp:127.0.0.1:{port}", "--timeout", "2")
    _one_line(p, 2, "error", f"tcp:127.0.0.1:{port}", "cannot connect")
    assert dt < 30


def test_silent_udp_source(free_udp_port):
    port = free_udp_port
    p, dt = _run(f"udpin:127.0.0.1:{port}", "--timeout", "1")
    _one_line(p, 2, "error", "no position message within 1 s")
    assert dt < 30


def test_missing_file_and_bad_scenario(tmp_path):
    p, _ = _run(tmp_path / "nope.tlog")
    _one_line(p, 2, "error", "no such file")


@pytest.mark.parametrize("command, option, value", [
    ("inspect", "--anchor", "bogus"), ("inspect", "--window", "5:x"), ("inspect", "--alt", "zz"),
    ("inspect", "--window", "nan:5"), ("inspect", "--window", ""), ("inspect", "--anchor", " "),
    ("inspect", "--alt", ""), ("inspect", "--eve-sysid", "0"), ("inspect", "--eve-sysid", "256"),
    ("replay", "--eve-sysid", "-1"), ("run", "--eve-sysid", "300"),
    ("replay", "--max-gap", "-1")])
def test_a_bad_value_is_named_by_the_option_typed(capsys, recorded_tlog, command, option, value):
    """inspect and replay name their own options in an error (not run's ``--eve-...``
    names, nor the reader's keyword), with exit 2 before anything is read or sent."""
    from tests.cli_helpers import run_main
    extra = ["--mavlink-out", "udpout:127.0.0.1:9"] if command == "replay" else []
    source = [recorded_tlog("straight")]
    if command == "run":
        source = ["--eve-source", source[0], "--slots", "2"]
    rc, _, err = run_main(capsys, command, *source, *extra, option, value)
    assert rc == 2 and f"key '{option}'" in err and "Traceback" not in err, err


def test_inspect_places_the_track_by_the_scenarios_eve_keys(capsys, recorded_tlog, tmp_path):
    """Without --window, inspect reads the scenario's ``eve.window`` (as run does), and a
    blank key is an error naming it, not the default."""
    from tests.cli_helpers import run_main
    sc = tmp_path / "sc.toml"
    sc.write_text('[eve]\nwindow = "20:40"\n')
    rc, out, err = run_main(capsys, "inspect", recorded_tlog("straight"), "--scenario", sc)
    assert rc == 0, err
    assert "20.000 .. 40.000 s (duration 20.000 s)" in out
    rc, out, _ = run_main(capsys, "inspect", recorded_tlog("straight"), "--scenario", sc,
                          "--window", "all")
    assert rc == 0 and "0.000 .. 92.000 s" in out
    sc.write_text('[eve]\nwindow = ""\n')
    rc, _, err = run_main(capsys, "inspect", recorded_tlog("straight"), "--scenario", sc)
    assert rc == 2 and "key 'eve.window'" in err and "Traceback" not in err, err
