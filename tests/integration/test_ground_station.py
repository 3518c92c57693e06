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


def test_mavproxy_reports_our_live_position(tmp_path, free_udp_port, recorded_tlog):
    exe = shutil.which("mavproxy.py")
    if exe is None:
        pytest.skip("mavproxy.py is not on PATH")
    plan = recorded_tlog("synthetic_turn").parent / "hexagon_loiter.waypoints"
    conn = f"127.0.0.1:{free_udp_port}"
    gcs = subprocess.Popen([sys.executable, exe, "--master", f"udpin:{conn}",
                            "--state-basedir", str(tmp_path / "mavproxy")],
                           stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                           text=True, bufsize=1, cwd=tmp_path)
    lines: queue.Queue = queue.Queue()
    threading.Thread(target=lambda: [lines.put(x) for x in gcs.stdout], daemon=True).start()
    out = tmp_path / "live.tlog"
    flyer = None
    try:
        flyer = subprocess.Popen([sys.executable, "-m", "isjc_cosim.cli", "fly", str(plan),
                                  "--out", str(out), "--duration", "12", "--realtime",
                                  "--mavlink-out", f"udpout:{conn}"],
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        start, seen, reports = time.monotonic(), [], {}

        def wait_for(pattern: str) -> str:
            while time.monotonic() - start < DEADLINE_S:
                try:
                    line = lines.get(timeout=0.5)
                except queue.Empty:
                    continue
                seen.append(line)
                if re.search(pattern, line):
                    return line
            raise AssertionError(f"MAVProxy never printed {pattern!r}; it printed: {''.join(seen)[-2000:]}")

        wait_for(r"Detected vehicle 1:1")
        time.sleep(2.0)
        for msg in ("GLOBAL_POSITION_INT", "HOME_POSITION"):
            gcs.stdin.write(f"status {msg}\n")
            gcs.stdin.flush()
            reports[msg] = _fields(wait_for(rf"{msg} \{{"))
        gcs.stdin.write("exit\n")
        gcs.stdin.flush()
        assert flyer.wait(timeout=DEADLINE_S) == 0, flyer.stderr.read()
    finally:
        for p in (gcs, flyer):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait(timeout=10)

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
