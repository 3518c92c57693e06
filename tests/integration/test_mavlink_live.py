"""Live MAVLink over loopback UDP: what a streaming recorder sends is what the tlog holds.

The sender streams ``udpout:127.0.0.1:PORT`` (paced to the wall clock, sped up) while
writing a .tlog; the reader runs in another process on ``udpin:127.0.0.1:PORT``.  The
port is chosen free at run time; every step is bounded in time.
"""

from __future__ import annotations

import shutil
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

from isjc_cosim.mavlink import TelemetryRecorder, read_truth
from isjc_cosim.synthetic import trajectories


def _start_reader(port, out_npz, *extra):
    cmd = [sys.executable, "-m", "isjc_cosim.cli", "inspect", f"udpin:127.0.0.1:{port}",
           "--timeout", "3", "--save-npz", str(out_npz), *extra]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = proc.stdout.readline()  # "listening on ..." once the socket is bound
    assert line.startswith("listening on"), (line, proc.stderr.read() if proc.poll() is not None else "")
    return proc


def _compare(npz, tlog, frame):
    got = np.load(npz)
    ref = read_truth(tlog, frame)
    assert np.array_equal(got["t"], ref.t)
    assert np.allclose(got["pos"], ref.pos, atol=1e-9) and np.allclose(got["vel"], ref.vel, atol=1e-9)
    return ref


def test_udp_stream_equals_the_tlog(tmp_path, scenario_frame, free_udp_port):
    port = free_udp_port
    npz, tlog = tmp_path / "live.npz", tmp_path / "sent.tlog"
    states = trajectories.coordinated_turn().states(10.0, 10.0)
    proc = _start_reader(port, npz, "--duration", "10")
    try:
        with TelemetryRecorder(scenario_frame, tlog_path=tlog, mavlink_out=f"udpout:127.0.0.1:{port}",
                               realtime=10.0) as rec:
            for s in states:
                rec.record(s)
        out, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err
    assert "duration 10.000 s" in out
    ref = _compare(npz, tlog, scenario_frame)
    assert len(ref) == len(states)


@pytest.mark.skipif(shutil.which("isjc-cosim") is None, reason="isjc-cosim not installed")
def test_fly_mavlink_out_equals_its_tlog(tmp_path, scenario_frame, free_udp_port):
    """The real command: ``isjc-cosim fly --mavlink-out`` in one process, the reader in another."""
    port = free_udp_port
    npz, tlog = tmp_path / "live.npz", tmp_path / "fly.tlog"
    proc = _start_reader(port, npz, "--duration", "3")
    try:
        t0 = time.monotonic()
        fly = subprocess.run(["isjc-cosim", "fly", "s_turns", "--out", str(tlog), "--duration", "3",
                              "--mavlink-out", f"udpout:127.0.0.1:{port}", "--realtime"],
                             capture_output=True, text=True, timeout=120)
        assert fly.returncode == 0, fly.stderr
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err
    ref = _compare(npz, tlog, scenario_frame)
    assert len(ref) == 31 and ref.duration == 3.0
    assert time.monotonic() - t0 >= 3.0  # --realtime paced the 3 s flight to the wall clock


def test_tcp_source_with_corrupt_bytes(recorded_tlog, scenario_frame):
    """``tcp:HOST:PORT``: a server streams a tlog's packets with garbage spliced in; the
    reader skips the garbage (counted in a warning), ends at the peer's close, and gets
    exactly the tlog's track back (CRC-checked)."""
    import threading
    import warnings

    from isjc_cosim.mavlink import TelemetryWarning
    from isjc_cosim.mavlink.tlog import iter_tlog

    path = recorded_tlog("ardupilot_copter")
    packets = [bytes(m.get_msgbuf()) for _, m in iter_tlog(path)]
    srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)
    srv.settimeout(10)
    port = srv.getsockname()[1]
    garbage = bytes(range(0, 250, 3)) * 3

    def serve():
        conn, _ = srv.accept()
        with conn:
            for k, p in enumerate(packets):
                conn.sendall(p + (garbage if k % 100 == 50 else b""))
        srv.close()

    th = threading.Thread(target=serve, daemon=True)
    th.start()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        tr = read_truth(f"tcp:127.0.0.1:{port}", None, origin_from_first_fix=True, timeout_s=5)
    th.join(timeout=10)
    msgs = [str(w.message) for w in caught if issubclass(w.category, TelemetryWarning)]
    assert len(msgs) == 1 and "corrupt" in msgs[0]
    ref = read_truth(path, None, origin_from_first_fix=True)
    assert np.array_equal(tr.t, ref.t) and np.allclose(tr.pos, ref.pos, atol=1e-9)
