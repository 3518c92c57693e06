"""Fuzz: what a hostile user or a hostile machine does to outputs, processes and sources.

Classes (tallied under their names in the fuzz summary):

* ``ownership`` -- files named like our temporaries, links inside a result, results of
  another kind, the installed package, copied run files, edited inputs, repeated grid
  values: each refused (one InputError naming the file or key) with nothing touched.
* ``writers`` -- two writers of one output; a writer killed by ``kill -9`` (its lock is
  taken over).
* ``signals`` -- SIGTERM to a two-worker sweep, SIGKILL of it, Ctrl-C to its process
  group: no process left within 10 s, no worker traceback, and a resume stores every
  run exactly once.
* ``sources`` -- a live stream that never ends (read to the stated duration), waits of
  inf, nan, zero or negative seconds, empty and all-interface listening hosts.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from tests.fuzz.fuzz_harness import count
from isjc_cosim.engine import staging
from isjc_cosim.engine.store import Store
from isjc_cosim.engine.sweep import run_sweep
from isjc_cosim.errors import InputError
from isjc_cosim.mavlink import TelemetryRecorder, read_truth
from isjc_cosim.mavlink.live import check_wait, listening_address
from isjc_cosim.study import study_from_dict
from isjc_cosim.synthetic import trajectories

from tests.cli_helpers import child_env
from tests.integration import sweep_helpers

STUDY = {"study": {"name": "tiny", "seeds": 2, "slots": 4, "figures": []},
         "grid": {"allocation.mse_max": [8, 14, 20], "allocation.scheme": ["isjc", "separate"]}}


def _refused(fn, match: str, klass: str = "ownership"):
    with pytest.raises(InputError, match=match) as info:
        fn()
    assert "\n" not in str(info.value)
    count(klass, "refused")
    return info.value


# --------------------------------------------------------------------------- ownership

def test_links_inside_a_study_are_never_written_through(tmp_path):
    st = study_from_dict(dict(STUDY, study={**STUDY["study"], "figures": ["fig4"]}),
                         source="tiny.toml")
    out, theirs = tmp_path / "o", tmp_path / "paperfigs"
    run_sweep(st, out, sweep_helpers.fake_run, workers=1)
    theirs.mkdir()
    (theirs / "fig4.png").write_bytes(b"my figure")
    figs = out / "figures"
    assert not figs.exists()              # the figures come from the command, after the runs
    figs.symlink_to(theirs, target_is_directory=True)
    _refused(lambda: run_sweep(st, out, sweep_helpers.fake_run, workers=1, resume=True),
             "figures is a symbolic link")
    figs.unlink()
    figs.mkdir()
    (figs / "fig4.png").symlink_to(theirs / "fig4.png")
    _refused(lambda: run_sweep(st, out, sweep_helpers.fake_run, workers=1, resume=True),
             "figures/fig4.png is a symbolic link")
    (figs / "fig4.png").unlink()
    (out / "runs.parquet").unlink()
    (out / "runs.parquet").symlink_to(theirs / "fig4.png")
    _refused(lambda: run_sweep(st, out, sweep_helpers.fake_run, workers=1, resume=True),
             "runs.parquet is a symbolic link")
    # and the figure writer itself refuses a link, whoever calls it
    import matplotlib.pyplot as plt
    from isjc_cosim import plots
    (figs / "fig4.png").symlink_to(theirs / "fig4.png")
    _refused(lambda: plots.save(plt.figure(), figs, "fig4"), "symbolic link")
    assert (theirs / "fig4.png").read_bytes() == b"my figure"
    assert [p.name for p in theirs.iterdir()] == ["fig4.png"]


def test_each_command_replaces_only_its_own_kind(tmp_path):
    page, run = tmp_path / "page", tmp_path / "run"
    for folder, command in ((page, "report"), (run, "run")):
        with staging.staged_result(folder, command=command) as stage:
            (stage / "index.md").write_text("x")
    _refused(lambda: staging.check_result_dir(run, kind="page"), "holds a run's result")
    _refused(lambda: staging.check_result_dir(page, kind="run"), "holds a results page")
    study = tmp_path / "study"
    run_sweep(study_from_dict(STUDY, source="tiny.toml"), study, sweep_helpers.fake_run,
              workers=1)
    for kind in ("run", "page"):
        _refused(lambda: staging.check_result_dir(study, kind=kind), "results of a study")
    # a page written before pages had a kind of their own is still a page
    mark = json.loads((page / staging.MARKER).read_text())
    mark["kind"] = "run"
    (page / staging.MARKER).write_text(json.dumps(mark))
    assert staging.check_result_dir(page, kind="page")[1] == "replace"


def test_the_installed_package_is_never_an_output(tmp_path):
    pkg = Path(staging.__file__).resolve().parent.parent
    shipped = pkg / "data" / "recorded" / "straight.tlog"
    before = shipped.read_bytes()
    _refused(lambda: staging.check_tlog_target(shipped), "inside the installed")
    _refused(lambda: staging.check_result_dir(pkg / "data" / "run"), "inside the installed")
    _refused(lambda: Store(pkg / "data" / "study").check(), "inside the installed")
    _refused(lambda: staging.check_file_target(pkg / "x.npz", suffix=".npz",
                                               option="--save-npz", ours=staging.npz_is_ours),
             "inside the installed")
    assert shipped.read_bytes() == before


def test_save_npz_follows_the_output_policy(tmp_path):
    arrays = {"t": np.arange(3.0)}
    mine, target = tmp_path / "mine.npz", tmp_path / "system.conf"
    target.write_text("do not touch")
    mine.write_bytes(b"PK not numpy")
    _refused(lambda: staging.write_npz(mine, arrays), "not a .npz written by isjc-cosim")
    link = tmp_path / "link.npz"
    link.symlink_to(target)
    _refused(lambda: staging.write_npz(link, arrays), "symbolic link")
    (tmp_path / "d.npz").mkdir()
    _refused(lambda: staging.write_npz(tmp_path / "d.npz", arrays), "existing folder")
    _refused(lambda: staging.write_npz(tmp_path / "plain", arrays), "ending in .npz")
    ours = tmp_path / "ours.npz"
    staging.write_npz(ours, arrays)
    staging.write_npz(ours, {"t": np.arange(5.0)})      # ours: replaced
    assert np.load(ours)["t"].size == 5
    assert target.read_text() == "do not touch" and mine.read_bytes() == b"PK not numpy"
    count("ownership", "accepted")


def test_a_copied_run_file_is_refused_naming_it(tmp_path):
    st = study_from_dict(STUDY, source="tiny.toml")
    out = tmp_path / "o"
    run_sweep(st, out, sweep_helpers.fake_run, workers=1)
    files = sorted((out / "runs").glob("*.parquet"))
    a, b = files[0], files[1]
    b.write_bytes(a.read_bytes())
    err = _refused(lambda: run_sweep(st, out, sweep_helpers.fake_run, workers=1, resume=True),
                   "a copied or foreign file")
    assert err.source == str(b)
    stray = out / "runs" / "0123456789abcdef.parquet"
    b.unlink()
    stray.write_bytes(a.read_bytes())
    _refused(lambda: run_sweep(st, out, sweep_helpers.fake_run, workers=1, resume=True),
             "not a run of this study")
    stray.unlink()
    runs, _ = run_sweep(st, out, sweep_helpers.fake_run, workers=1, resume=True)
    assert runs["run_id"].is_unique and len(runs) == 12


def test_an_edited_plan_is_refused_on_resume_naming_it(tmp_path, recorded_tlog):
    from isjc_cosim.resources import resolve_flightplan
    plan = tmp_path / "mine.waypoints"
    plan.write_bytes(resolve_flightplan("s_turns").read_bytes())
    data = {"study": {"name": "p", "seeds": 1, "slots": 4, "figures": []},
            "grid": {"eve.flightplan": [str(plan)], "allocation.mse_max": [8, 14]}}
    st = study_from_dict(data, source="p.toml")
    out = tmp_path / "o"
    run_sweep(st, out, sweep_helpers.fake_run, workers=1)
    recorded = json.loads((out / "study.json").read_text())["inputs"]
    assert str(plan.resolve()) in recorded
    plan.write_text(plan.read_text().replace("\t0\t", "\t0 \t", 1) + "\n")
    err = _refused(lambda: run_sweep(st, out, sweep_helpers.fake_run, workers=1, resume=True),
                   "changed since the study")
    assert err.source == str(plan.resolve())


@pytest.mark.parametrize("grid, head, match", [
    ({"allocation.mse_max": [8, 8.0]}, {}, "are the same value"),
    ({"eve.flightplan": ["s_turns", "s_turns.waypoints"]}, {}, "are the same value"),
    ({"system.n_slots": [4, 6, 8]}, {"slots": 4}, "study.slots sets every run"),
    ({"eve.flightplan": ["/nonexistent/plan.waypoints"]}, {}, "no such flight plan"),
])
def test_grids_that_would_mislabel_runs_are_refused(grid, head, match):
    data = {"study": {"name": "g", **head}, "grid": grid}
    err = _refused(lambda: study_from_dict(data, source="g.toml"), match)
    assert err.key.startswith("grid.")


# --------------------------------------------------------------------------- writers

_HOLDER = """
import sys, time
from pathlib import Path
from isjc_cosim.engine import staging
with staging.out_lock(Path(sys.argv[1])):
    print("locked", flush=True)
    time.sleep(60)
"""


def test_one_writer_per_output_and_a_dead_holder_is_taken_over(tmp_path):
    target = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-c", _HOLDER, str(target)],
                            stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "locked"
        err = _refused(lambda: staging.out_lock(target).__enter__(), "being written by "
                       "another isjc-cosim", "writers")
        assert f"pid {proc.pid}" in str(err)
        _refused(lambda: staging.check_result_dir(target) and
                 staging.staged_result(target).__enter__(), "being written", "writers")
    finally:
        proc.kill()                       # kill -9: its lock file stays behind
        proc.wait(10)
    assert staging.lock_path(target).exists()
    with staging.staged_result(target) as stage:     # taken over
        (stage / "a.txt").write_text("x")
    assert not staging.lock_path(target).exists() and (target / "a.txt").exists()
    count("writers", "taken over")


# --------------------------------------------------------------------------- signals

_SWEEP = textwrap.dedent("""
    import signal
    import sys
    from tests.integration import sweep_helpers
    from isjc_cosim import cli
    # Ctrl-C as a terminal delivers it: a suite started in the background (nohup, `&` in a
    # script) hands its children SIGINT ignored, and Python then keeps ignoring it
    signal.signal(signal.SIGINT, signal.default_int_handler)
    from isjc_cosim.engine.sweep import run_sweep
    from isjc_cosim.study import study_from_dict
    cli._install_signal_handlers()
    try:
        run_sweep(study_from_dict({study!r}, source="tiny.toml"), {out!r},
                  sweep_helpers.slow_fake_run, workers=2, rebuild_every_s=0.0)
    except KeyboardInterrupt as exc:
        sys.exit(128 + getattr(exc, "signum", 2))
""")


def _tree(pid: int) -> set[int]:
    """``pid`` and its descendants (Linux /proc)."""
    kids: dict[int, list[int]] = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            kids.setdefault(ppid, []).append(int(d.name))
    out, todo = set(), [pid]
    while todo:
        p = todo.pop()
        out.add(p)
        todo += kids.get(p, [])
    return out


def _alive(pids) -> set[int]:
    out = set()
    for p in pids:
        try:
            state = Path(f"/proc/{p}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if state != "Z":
            out.add(p)
    return out


def _signal_sweep(argv, out: Path, *, stored: int, send, how: str, settle_s: float = 0.0,
                  timeout_s: float = 30.0) -> tuple[int, str, float]:
    """Start the sweep ``argv`` (two workers, into ``out``), wait for ``stored`` run files
    (and ``settle_s``), call ``send(pid)``; once no process of the sweep is left (10 s at
    most, else the test fails), its (exit status, stderr, seconds from the signal to its
    exit)."""
    proc = subprocess.Popen(argv, start_new_session=True, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, env=child_env())
    try:
        deadline = time.monotonic() + 60
        while (len(list((out / "runs").glob("*.parquet"))) < stored
               and time.monotonic() < deadline and proc.poll() is None):
            time.sleep(0.05)
        time.sleep(settle_s)
        tree = _tree(proc.pid)
        assert len(tree) >= 3, tree       # the sweep and its two workers
        t0 = time.monotonic()
        send(proc.pid)
        _, err = proc.communicate(timeout=timeout_s)
        waited = time.monotonic() - t0
        end = time.monotonic() + 10
        while _alive(tree) and time.monotonic() < end:
            time.sleep(0.1)
        assert not _alive(tree), f"left after {how}: {_alive(tree)}"
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
    return proc.returncode, err.decode(), waited


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("how", ["SIGTERM", "SIGKILL", "SIGINT to the group"])
def test_a_signalled_sweep_leaves_no_process_and_resumes_each_run_once(how, tmp_path):
    out = tmp_path / "o"

    def send(pid):
        if how == "SIGINT to the group":  # Ctrl-C: the terminal signals every process
            os.killpg(pid, signal.SIGINT)
        else:
            os.kill(pid, getattr(signal, how))

    rc, err, _ = _signal_sweep([sys.executable, "-c", _SWEEP.format(study=STUDY, out=str(out))],
                               out, stored=1, send=send, how=how)
    want = {"SIGTERM": 128 + signal.SIGTERM, "SIGKILL": -signal.SIGKILL,
            "SIGINT to the group": 128 + signal.SIGINT}[how]
    assert rc == want, err
    assert "Traceback" not in err, err
    st = study_from_dict(STUDY, source="tiny.toml")
    runs, _ = run_sweep(st, out, sweep_helpers.fake_run, workers=2, resume=True)
    ref, _ = run_sweep(st, tmp_path / "ref", sweep_helpers.fake_run, workers=1)
    assert runs["run_id"].is_unique and len(runs) == 12
    pd.testing.assert_frame_equal(runs, ref)
    count("signals", "clean")


_CLI_SWEEP = textwrap.dedent("""
    import sys
    from tests.integration import sweep_helpers
    from isjc_cosim import cli
    from isjc_cosim.engine import flights
    flights.run_spec = sweep_helpers.stuck_run
    sys.exit(cli.main(["sweep", {toml!r}, "--out", {out!r}, "--workers", "2"]))
""")

_TINY_TOML = """[study]
name = "tiny"
seeds = 2
slots = 4
figures = []
[grid]
"allocation.mse_max" = [8, 14, 20]
"allocation.scheme" = ["isjc", "separate"]
"""


def _sessions(out: Path) -> list[dict]:
    return json.loads((out / "timing.json").read_text())["sessions"]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("how", ["SIGINT to the pid", "SIGTERM",
                                 pytest.param("SIGHUP", marks=pytest.mark.slow)])
def test_a_signal_to_the_sweep_alone_stops_runs_in_flight_and_keeps_its_timing(
        how, tmp_path, monkeypatch):
    """The signal reaches the sweep's process only (``kill PID``, not the terminal's
    group), while both workers are a minute into a run, and SIGINT is one the sweep
    was started ignoring (a job a script put in the background): it exits within a few
    seconds with 128 + the signal, leaves no process, records its session's timing
    (runs stored, wall time, the signal), and a resume stores each run once."""
    toml = tmp_path / "tiny.toml"
    toml.write_text(_TINY_TOML)
    out = tmp_path / "o"
    code = _CLI_SWEEP.format(toml=str(toml), out=str(out))
    sig = signal.SIGINT if how == "SIGINT to the pid" else getattr(signal, how)
    argv = ([sys.executable, "-c", code] if sig != signal.SIGINT else
            ["sh", "-c", 'trap "" INT; exec "$0" -c "$1"', sys.executable, code])
    rc, err, waited = _signal_sweep(argv, out, stored=8, settle_s=0.3, timeout_s=15,
                                    send=lambda pid: os.kill(pid, sig), how=how)
    assert rc == 128 + sig, err
    assert waited < 10, waited
    assert "Traceback" not in err, err
    first, = _sessions(out)
    assert first["interrupted"] == signal.Signals(sig).name
    assert first["runs_stored"] == 8 and 0 < first["wall_s"]
    monkeypatch.setattr(sweep_helpers, "stuck_run", sweep_helpers.fake_run)
    from isjc_cosim import cli
    from isjc_cosim.engine import flights
    monkeypatch.setattr(flights, "run_spec", sweep_helpers.fake_run)
    assert cli.main(["sweep", str(toml), "--out", str(out), "--resume", "--workers", "1"]) == 0
    runs = pd.read_parquet(out / "runs.parquet")
    assert runs["run_id"].is_unique and len(runs) == 12
    again = _sessions(out)
    assert again[0] == first and again[1]["runs_stored"] == 12
    assert "interrupted" not in again[1]
    count("signals", "timing kept")


_CLI_SWEEP_SIGNAL_IN_FORK = textwrap.dedent("""
    import os, signal, sys
    from tests.integration import sweep_helpers
    from isjc_cosim import cli
    from isjc_cosim.engine import flights
    flights.run_spec = sweep_helpers.fake_run
    sent = []
    def during_fork():      # the parent's side of forking a pool worker
        if not sent:
            sent.append(1)
            os.kill(os.getpid(), signal.SIGTERM)
    os.register_at_fork(after_in_parent=during_fork)
    sys.exit(cli.main(["sweep", {toml!r}, "--out", {out!r}, "--workers", "2"]))
""")


@pytest.mark.skipif(not hasattr(signal, "pthread_sigmask"), reason="needs signal masks")
def test_a_signal_that_lands_while_the_workers_fork_still_stops_the_sweep(tmp_path):
    """SIGTERM delivered inside the fork of a pool worker (multiprocessing's at-fork
    callbacks, where a raised exception is printed and dropped) still stops the sweep
    with 143 instead of letting it run on to its end."""
    toml = tmp_path / "tiny.toml"
    toml.write_text(_TINY_TOML)
    out = tmp_path / "o"
    code = _CLI_SWEEP_SIGNAL_IN_FORK.format(toml=str(toml), out=str(out))
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=child_env(), timeout=120)
    assert res.returncode == 128 + signal.SIGTERM, res.stderr
    assert "Exception ignored" not in res.stderr, res.stderr
    count("signals", "clean")


# --------------------------------------------------------------------------- sources

@pytest.mark.parametrize("value", [float("inf"), float("nan"), 0.0, -5.0, "10", True, 1e9])
def test_every_wait_is_finite_and_positive(value):
    _refused(lambda: check_wait(value, "--timeout"), "--timeout", "sources")
    _refused(lambda: read_truth("udpin:127.0.0.1:9", None, timeout_s=value), "timeout_s",
             "sources")
    _refused(lambda: read_truth("udpin:127.0.0.1:9", None, duration_s=value), "duration_s",
             "sources")


def test_listening_hosts_default_to_loopback(capsys):
    assert listening_address("udpin::14550") == "udpin:127.0.0.1:14550"
    assert listening_address("udpin:14550") == "udpin:127.0.0.1:14550"
    assert listening_address("tcpin::5760") == "tcpin:127.0.0.1:5760"
    assert capsys.readouterr().err == ""
    assert listening_address("udpin:0.0.0.0:14550") == "udpin:0.0.0.0:14550"
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "every network interface" in err
    assert listening_address("udpout:10.0.0.1:14550") == "udpout:10.0.0.1:14550"
    count("sources", "loopback")


def test_an_unending_stream_is_read_to_the_stated_duration(scenario_frame, free_udp_port):
    """A sender that never stops: the read ends once the track covers the duration."""
    stop = threading.Event()
    states = trajectories.coordinated_turn().states(600.0, 10.0)

    def send():
        with TelemetryRecorder(scenario_frame, mavlink_out=f"udpout:127.0.0.1:{free_udp_port}",
                               realtime=20.0) as rec:
            for s in states:
                if stop.is_set():
                    break
                rec.record(s)

    th = threading.Thread(target=send, daemon=True)
    th.start()
    seen = []
    try:
        t0 = time.monotonic()
        tr = read_truth(f"udpin::{free_udp_port}", scenario_frame, timeout_s=5,
                        duration_s=3.0, on_progress=seen.append)
        wall = time.monotonic() - t0
    finally:
        stop.set()
        th.join(10)
    assert 3.0 <= tr.duration < 4.0 and wall < 30
    count("sources", "bounded")


# --------------------------------------------------------------------------- plausibility

def _track(pos, frame, *, from_s=0.0):
    """A hovering truth at ``pos`` from ``from_s`` on (at a plausible point before)."""
    from isjc_cosim.mavlink.track import TruthTrack
    t = np.arange(0.0, 6.0, 0.5)
    at = np.where((t >= from_s)[:, None], np.asarray(pos, float), [200.0, 0.0, 120.0])
    return TruthTrack(t, at, np.zeros_like(at), frame, source="synthetic")


@pytest.mark.parametrize("where, match", [
    ("iuav", "inside the I-UAV's keep-out radius"),
    ("far", "off the scenario"),
    ("underground", "below the ground"),
])
def test_implausible_truth_is_refused_naming_the_slot(where, match, scenario_frame):
    import isjc_cosim as ic
    sc = ic.Scenario()
    pos = {"iuav": sc.geometry.iuav_enu, "far": [11.79e6, 0.0, 120.0],
           "underground": [200.0, 0.0, -4900.0]}[where]
    # from slot 2 on: a first position off the scenario is refused before, as unplaced
    err = _refused(lambda: ic.simulate(sc, _track(pos, scenario_frame, from_s=1.0),
                                       n_slots=3), match, "plausibility")
    assert "in slot 2" in str(err)


def test_a_landed_dip_is_warned_not_refused(scenario_frame):
    from isjc_cosim.plausibility import PlausibilityWarning, check_truth
    import isjc_cosim as ic
    with pytest.warns(PlausibilityWarning, match="slot 2"):
        check_truth(ic.Scenario(), np.array([[200.0, 0, 1.0], [200.0, 0, -2.0]]), "x.tlog")
    count("plausibility", "warned")


def test_a_hangup_ignored_at_start_stays_ignored():
    """Started under ``nohup`` (SIGHUP ignored), a command keeps ignoring the hangup, so
    a sweep outlives its terminal; SIGTERM is still routed to the clean stop."""
    prog = textwrap.dedent("""
        import signal
        from isjc_cosim import cli
        signal.signal(signal.SIGHUP, signal.SIG_IGN)
        cli._install_signal_handlers()
        print(signal.getsignal(signal.SIGHUP) is signal.SIG_IGN,
              signal.getsignal(signal.SIGTERM) is cli._on_signal)
    """)
    out = subprocess.run([sys.executable, "-c", prog], capture_output=True, text=True,
                         env=child_env(), timeout=120, check=True).stdout.split()
    assert out == ["True", "True"]
