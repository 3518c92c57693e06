"""A real ground station (MAVProxy, headless) receives our live ``--mavlink-out`` stream.

Loopback only and bounded in time: ``fly --realtime --mavlink-out udpout:...`` streams a
plan whose home lies 20 m above the scenario origin; MAVProxy listens with ``--master
udpin:...`` and is asked ``status GLOBAL_POSITION_INT`` / ``status HOME_POSITION`` on its
command line.  What it reports must be the truth recorded in the same run's ``--out``
tlog: the position at its time stamp, ``relative_alt`` above the plan's home, and that
home.
"""

from __future__ import annotations

import queue
import re
import shutil
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from isjc_cosim.mavlink import read_truth

pytest.importorskip("MAVProxy", reason="MAVProxy is in the test extra (pip install -e .[test])")

DEADLINE_S = 60.0


def _fields(line: str) -> dict:
    body = line[line.index("{") + 1:line.rindex("}")]
    out = {}
    for part in body.split(", "):
        k, _, v = part.partition(" : ")
        out[k.strip()] = v.strip()
    return out


class _GroundStation:
    """MAVProxy, headless, listening on the loopback; :meth:`wait_for` reads its output."""

    def __init__(self, tmp_path, conn: str):
        exe = shutil.which("mavproxy.py")
        if exe is None:
            pytest.skip("mavproxy.py is not on PATH")
        self.proc = subprocess.Popen([sys.executable, exe, "--master", f"udpin:{conn}",
                                      "--state-basedir", str(tmp_path / "mavproxy")],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True, bufsize=1, cwd=tmp_path)
        self.lines: queue.Queue = queue.Queue()
        threading.Thread(target=lambda: [self.lines.put(x) for x in self.proc.stdout],
                         daemon=True).start()
        self.start, self.seen = time.monotonic(), []

    def wait_for(self, pattern: str) -> str:
        while time.monotonic() - self.start < DEADLINE_S:
            try:
                line = self.lines.get(timeout=0.5)
            except queue.Empty:
                continue
            self.seen.append(line)
            if re.search(pattern, line):
                return line
        raise AssertionError(f"MAVProxy never printed {pattern!r}; it printed: {''.join(self.seen)[-2000:]}")

    def send(self, command: str):
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()


def _fly(plan, out, conn, seconds, *extra):
    return subprocess.Popen([sys.executable, "-m", "isjc_cosim.cli", "fly", str(plan), "--out", str(out),
                             "--duration", str(seconds), "--realtime", "--mavlink-out", f"udpout:{conn}",
                             *extra], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _stop(*procs):
    for p in procs:
        if p is not None and p.poll() is None:
            p.kill()
            p.wait(timeout=10)


def test_mavproxy_reports_our_live_position(tmp_path, free_udp_port, recorded_tlog):
    plan = recorded_tlog("synthetic_turn").parent / "hexagon_loiter.waypoints"
    conn = f"127.0.0.1:{free_udp_port}"
    gs = _GroundStation(tmp_path, conn)
    gcs, wait_for = gs.proc, gs.wait_for
    out = tmp_path / "live.tlog"
    flyer = None
    try:
        flyer = _fly(plan, out, conn, 12)
        reports = {}
        wait_for(r"Detected vehicle 1:1")
        time.sleep(2.0)
        for msg in ("GLOBAL_POSITION_INT", "HOME_POSITION"):
            gs.send(f"status {msg}")
            reports[msg] = _fields(wait_for(rf"{msg} \{{"))
        gs.send("exit")
        assert flyer.wait(timeout=DEADLINE_S) == 0, flyer.stderr.read()
    finally:
        _stop(gcs, flyer)

    gpi, home = reports["GLOBAL_POSITION_INT"], reports["HOME_POSITION"]
    plan_home = next(ln.split("\t") for ln in plan.read_text().splitlines()[1:] if ln.startswith("0\t"))
    h_lat, h_lon, h_alt = (float(v) for v in plan_home[8:11])
    # the home MAVProxy holds is the plan's, not the scenario origin (20 m lower)
    assert abs(int(home["latitude"]) - round(h_lat * 1e7)) <= 1
    assert abs(int(home["longitude"]) - round(h_lon * 1e7)) <= 1
    assert abs(int(home["altitude"]) - round(h_alt * 1e3)) <= 1
    # the position it reports is the truth at that instant (the tlog of the same run)
    tr = read_truth(out, None)
    t = int(gpi["time_boot_ms"]) * 1e-3
    assert tr.t0 <= t <= tr.t_end
    lat, lon, alt = tr.frame.enu_to_geodetic(tr.at(t).pos_enu)
    m_per_e7 = 1e-7 * np.pi / 180 * 6.371e6
    assert abs(int(gpi["lat"]) - float(lat) * 1e7) * m_per_e7 < 0.05
    assert abs(int(gpi["lon"]) - float(lon) * 1e7) * m_per_e7 * np.cos(np.radians(float(lat))) < 0.05
    assert abs(int(gpi["alt"]) * 1e-3 - float(alt)) < 0.01
    # a ground station shows the height above the plan's home
    assert abs(int(gpi["relative_alt"]) * 1e-3 - (float(alt) - h_alt)) < 0.01


# the mode tables themselves are checked for both airframes in test_mavlink_encode.py
@pytest.mark.parametrize("plan, aircraft, mav_type", [
    pytest.param("straight", "aerosonde", 1, marks=pytest.mark.slow), ("hover_dash", "quad", 2)])
def test_mavproxy_names_the_mode_of_both_airframes(tmp_path, free_udp_port, plan, aircraft, mav_type):
    """Our HEARTBEAT is an ArduPilot vehicle's: MAVProxy decodes its custom mode with
    ArduPlane's or ArduCopter's table and names it AUTO (a GENERIC autopilot with custom
    mode 0 reads as Mode(0x...))."""
    conn = f"127.0.0.1:{free_udp_port}"
    gs = _GroundStation(tmp_path, conn)
    flyer = None
    try:
        flyer = _fly(plan, tmp_path / "live.tlog", conn, 6, "--aircraft", aircraft)
        gs.wait_for(r"Detected vehicle 1:1")
        assert "AUTO" in gs.wait_for(r"Mode \S+")
        gs.send("status HEARTBEAT")
        hb = _fields(gs.wait_for(r"HEARTBEAT \{"))
        gs.send("exit")
        assert flyer.wait(timeout=DEADLINE_S) == 0, flyer.stderr.read()
    finally:
        _stop(gs.proc, flyer)
    assert int(hb["type"]) == mav_type and int(hb["autopilot"]) == 3     # MAV_AUTOPILOT_ARDUPILOTMEGA
    assert not any("Mode(0x" in ln for ln in gs.seen)
