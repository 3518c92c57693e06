"""A day's log of several sorties, used as a researcher would: ``inspect`` lists the
sorties, ``run --eve-window auto`` starts airborne, the Python API reads it as the CLI
does, and ``replay`` into a live ``run`` gives the file's slots."""

from __future__ import annotations

import os
import math
import re
import threading
import time
import warnings

import numpy as np
import pandas as pd
import pytest

from isjc_cosim.cli import main
from isjc_cosim.synthetic import telemetry as syn
from isjc_cosim.synthetic import trajectories as tj

BOOT = syn.VehicleLog().boot_offset_s
C = tj.CopterFlight
DAY = tj.SortieFlights((C(loops=1, ground_s=60.0, arm_lead_s=40.0, after_s=15.0),
                        C(loops=1, ground_s=20.0, after_s=10.0, height_m=30.0),
                        C(loops=2, ground_s=25.0, after_s=30.0)))


@pytest.fixture(scope="module")
def day_log(tmp_path_factory):
    """Old ArduCopter (vz positive up), 1-4 Hz, 1.3 m of baro drift while armed on the
    ground, 6,074 km from the scenario origin."""
    path = tmp_path_factory.mktemp("day") / "day.tlog"
    syn.write_vehicle_log(path, [syn.VehicleLog(
        flight=DAY, vz_up=True, banner="ArduCopter V3.5.7 (b11c6af3)",
        baro_drift_m=lambda t: 1.3 * min(1.0, max(0.0, (t - 20.0) / 40.0)))],
        rng=np.random.default_rng(21))
    return path


def _sorties(path):
    from isjc_cosim.mavlink import read_truth
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return read_truth(path, None, anchor="first-fix:0,0").sorties


def test_inspect_lists_every_sortie_with_its_window(day_log, capsys):
    assert main(["inspect", str(day_log)]) == 0      # a readable (if far) log: exit 0
    out = capsys.readouterr().out
    windows = re.findall(r"--eve-window (\d+\.\d+:\d+\.\d+)", out)
    assert windows == [s.window() for s in _sorties(day_log)] and len(windows) == 3
    assert "sorties  3" in out and "vz is positive up, as ArduCopter V3.5.7" in out
    for (up, down), w in zip(DAY.takeoffs_landings(), windows):
        a, b = map(float, w.split(":"))
        assert up < a - BOOT < b - BOOT < down
    with pytest.raises(SystemExit):
        main(["inspect", "--help"])
    h = capsys.readouterr().out
    assert "exit status:" in h and "\n  0  the source was read" in h


def test_the_api_reads_the_log_as_the_cli_does(day_log, tmp_path):
    """Also: ``run --eve-anchor ... --eve-window auto`` on a multi-sortie log starts
    airborne."""
    import isjc_cosim as ic
    from isjc_cosim.errors import SourceError

    # without an anchor: refused, naming the distance, as run refuses it
    # (tests/integration/test_eve_sources.py)
    with pytest.raises(SourceError, match="6,074 km"):
        ic.simulate(ic.load_scenario(), day_log, n_slots=3)
    with pytest.raises(SourceError, match="6,074 km"):
        ic.read_truth(day_log)
    # every eve.* placement key from a scenario file: the same slots by both
    toml = tmp_path / "sc.toml"
    toml.write_text('[eve]\nanchor = "first-fix:100,-50"\nalt = "40"\nwindow = "auto"\n'
                    "strict = false\n")
    assert main(["run", str(toml), "--eve-source", str(day_log), "--slots", "3", "--out",
                 str(tmp_path / "o"), "--no-progress"]) == 0
    by_cli = pd.read_parquet(tmp_path / "o" / "slots.parquet")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        by_api = ic.simulate(ic.load_scenario(toml), day_log, n_slots=3).slots
    cols = [c for c in by_cli.columns if c not in ("solve_s", "flightplan")]
    pd.testing.assert_frame_equal(by_cli[cols], by_api[cols])
    assert np.allclose(by_api[["true_x", "true_y"]].iloc[0], [100.0, -50.0], atol=0.05)
    # the automatic window starts airborne: slot 1 in the longest sortie's climb
    t1 = float(by_cli["t_s"].iloc[0])
    up, _ = DAY.takeoffs_landings()[2]
    assert up < t1 - BOOT < up + DAY.flights[2].climb_s and DAY.pos_vel(t1 - BOOT)[0][2] > 1.0
    assert t1 == _sorties(day_log)[2].takeoff_s
    # a track read without its refusal is refused by simulate in its turn
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        far = ic.read_truth(day_log, refuse_far_m=None)
    with pytest.raises(SourceError, match="km from the scenario origin"):
        ic.simulate(ic.load_scenario(), far, n_slots=3)


def _udp_bound(port: int) -> bool:
    """Whether a socket of this machine is bound to UDP ``port``, read from the kernel's
    table: probing by binding the port ourselves could take it before the live run does."""
    want = f":{port:04X}"
    for table in ("/proc/net/udp", "/proc/net/udp6"):
        try:
            with open(table, encoding="ascii") as f:
                next(f)
                if any(line.split()[1].endswith(want) for line in f):
                    return True
        except OSError:
            continue
    return False


def _wait_bound(port, alive, timeout_s=30.0):
    """Until the live run has bound its UDP port."""
    if not os.path.exists("/proc/net/udp"):
        pytest.skip("needs the kernel's UDP table (/proc/net/udp) to see the live run listen")
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        assert alive(), "the live run ended before it listened"
        if _udp_bound(port):
            return
        time.sleep(0.02)
    raise AssertionError("the live run never listened")


def _live(target, port):
    """``target()`` (a live reader) in a thread, started once it listens on ``port``."""
    out = []
    th = threading.Thread(target=lambda: out.append(target()), daemon=True)
    th.start()
    _wait_bound(port, th.is_alive)
    return th, out


def test_replay_into_a_live_reader_gives_the_file_truth(day_log, free_udp_port, capsys):
    """The live run's truth, without the run: a reader on the port gets the window's
    track as the file gives it (same stamps, the fields' quantisation)."""
    from isjc_cosim.mavlink import read_truth
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ref = read_truth(day_log, None, anchor="first-fix", start_enu=(0.0, 0.0, 100.0))
    th, got = _live(lambda: read_truth(f"udpin:127.0.0.1:{free_udp_port}", None,
                                       anchor="first-fix", start_enu=(0.0, 0.0, 100.0),
                                       # stops on the last sample (the one before it
                                       # is >= 0.25 s earlier)
                                       duration_s=ref.duration - 1e-3, timeout_s=10.0),
                        free_udp_port)
    assert main(["replay", str(day_log), "--mavlink-out", f"udpout:127.0.0.1:{free_udp_port}",
                 "--speed", "200", "--eve-window", "auto"]) == 0
    th.join(timeout=30)
    assert not th.is_alive() and len(got) == 1
    tr = got[0]
    assert "at 200x" in capsys.readouterr().out
    assert len(tr) == len(ref) and np.max(np.abs(tr.t - ref.t)) < 1e-9
    assert np.max(np.abs(tr.pos - ref.pos)) < 0.02 and np.max(np.abs(tr.vel - ref.vel)) < 0.02


@pytest.mark.slow
def test_replay_into_a_live_run_gives_the_file_slots(day_log, tmp_path, free_udp_port, capsys):
    """The whole way: ``replay`` into ``run --eve-source udpin:...`` against ``run
    --eve-source LOG`` (two runs with their figures: slow on a loaded machine)."""
    n = 9
    # MSE_max large enough for the copter's slots to serve users (from slot 7 on here):
    # the decisions compared below are then not all "AN only"
    opts = ["--eve-anchor", "first-fix", "--slots", str(n), "--mse-max", "2000", "--no-progress"]
    assert main(["run", "--eve-source", str(day_log), "--eve-window", "auto", *opts,
                 "--out", str(tmp_path / "file")]) == 0
    # the automatic window starts airborne: slot 1 in the longest sortie's climb
    a = pd.read_parquet(tmp_path / "file" / "slots.parquet")
    t1 = float(a["t_s"].iloc[0])
    up, _ = DAY.takeoffs_landings()[2]
    assert up < t1 - BOOT < up + DAY.flights[2].climb_s and DAY.pos_vel(t1 - BOOT)[0][2] > 1.0
    assert "sortie 3 of 3" in capsys.readouterr().err
    # the live run listens in a thread of this process (as a second process would: it
    # knows nothing of the log but what arrives on the port)
    rc = []
    live = threading.Thread(target=lambda: rc.append(main(
        ["run", "--eve-source", f"udpin:127.0.0.1:{free_udp_port}", *opts, "--out",
         str(tmp_path / "live")])), daemon=True)
    live.start()
    _wait_bound(free_udp_port, live.is_alive)
    # the longest sortie (143 s of the log's clock) at 100x: under 2 s
    assert main(["replay", str(day_log), "--mavlink-out", f"udpout:127.0.0.1:{free_udp_port}",
                 "--speed", "100", "--eve-window", "auto"]) == 0
    live.join(timeout=60)
    assert not live.is_alive() and rc == [0], capsys.readouterr().err
    assert re.search(r"replayed \d+ samples of sysid 1, .* at 100x in [\d.]+ s",
                     capsys.readouterr().out)
    b = pd.read_parquet(tmp_path / "live" / "slots.parquet")
    # slot instants come from the vehicle's own stamps, which the replay carries (ms in
    # the log, us in HIL_STATE_QUATERNION: equal but for the float rounding of 1e-3 vs
    # 1e-6 units); the truth re-sent in the same integer fields agrees within their
    # quantisation (degE7 ~ 1.1 cm, 1 cm/s) and so do the tracker's estimates and every
    # decision
    assert len(a) == len(b) == n and np.max(np.abs(a["t_s"] - b["t_s"])) < 1e-9
    for c in ("x", "y", "z"):
        assert np.max(np.abs(a[f"true_{c}"] - b[f"true_{c}"])) < 0.02
        assert np.max(np.abs(a[f"true_v{c}"] - b[f"true_v{c}"])) < 0.02
        assert np.max(np.abs(a[f"est_{c}"] - b[f"est_{c}"])) < 0.05
    for c in ("n_scheduled", "scheduled", "status", "n_secure_true"):
        assert a[c].tolist() == b[c].tolist(), c
    assert a["n_scheduled"].max() > 0
    assert not math.isnan(a["nees"].iloc[-1])
