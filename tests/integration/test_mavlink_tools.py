"""Our .tlog files read by pymavlink's own tools: mavlogdump.py and mavtogpx.py.

Run as subprocesses (``python3 -m pymavlink.tools.*``), they must finish without error
and report the same positions as our reader.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys

import numpy as np
import pytest


HALF_DEG_E7_M = 0.5e-7 * np.pi / 180 * 6.40e6


def _run(*args, cwd=None):
    p = subprocess.run([sys.executable, "-m", *args], capture_output=True, text=True, timeout=60, cwd=cwd)
    assert p.returncode == 0, p.stderr
    assert "Traceback" not in p.stderr and "BAD_DATA" not in p.stdout
    return p.stdout


@pytest.mark.parametrize("name", ["synthetic_turn", "ardupilot_copter"])
def test_mavlogdump_reads_the_same_positions(name, recorded_tlog, recorded_track):
    path = recorded_tlog(name)
    out = _run("pymavlink.tools.mavlogdump", "--types", "GLOBAL_POSITION_INT", "--format", "json", str(path))
    rows = [json.loads(line) for line in out.splitlines() if line.startswith("{")]
    tr = recorded_track(name)
    assert len(rows) == len(tr)  # every position message, none invented
    d = np.array([[r["data"][k] for k in ("time_boot_ms", "lat", "lon", "alt")] for r in rows], dtype=float)
    enu = tr.frame.geodetic_to_enu(d[:, 1] * 1e-7, d[:, 2] * 1e-7, d[:, 3] * 1e-3)
    pos, _ = tr.sample(d[:, 0] * 1e-3)
    assert np.max(np.abs(enu[:, :2] - pos[:, :2])) < HALF_DEG_E7_M + 1e-4
    assert np.max(np.abs(enu[:, 2] - pos[:, 2])) < 0.5e-3 + 1e-4
    # the full dump (every message type) runs clean too
    full = _run("pymavlink.tools.mavlogdump", str(path))
    assert "HEARTBEAT" in full and "GLOBAL_POSITION_INT" in full


def test_mavtogpx_reads_the_same_positions(tmp_path, recorded_tlog, recorded_track):
    path = tmp_path / "turn.tlog"
    shutil.copy(recorded_tlog("synthetic_turn"), path)  # mavtogpx writes LOG.gpx beside LOG
    out = _run("pymavlink.tools.mavtogpx", str(path), "--type", "GLOBAL_POSITION_INT")
    tr = recorded_track("synthetic_turn")
    assert f"with {len(tr)} points" in out
    gpx = (tmp_path / "turn.tlog.gpx").read_text()
    pts = np.array([[float(a), float(b), float(c)] for a, b, c in re.findall(
        r'<trkpt lat="([-\d.]+)" lon="([-\d.]+)">\s*<ele>([-\d.]+)</ele>', gpx)])
    assert len(pts) == len(tr)
    enu = tr.frame.geodetic_to_enu(pts[:, 0], pts[:, 1], pts[:, 2])
    assert np.max(np.abs(enu[:, :2] - tr.pos[:, :2])) < HALF_DEG_E7_M + 1e-4
    assert np.max(np.abs(enu[:, 2] - tr.pos[:, 2])) < 0.5e-3 + 1e-4
