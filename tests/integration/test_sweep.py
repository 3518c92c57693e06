"""Sweep machinery: executors agree, and a killed sweep resumes loss-free.

The machinery is tested with a deterministic fake run function (``sweep_helpers``)
so that these tests take seconds; ``test_real_sweep_pool_equals_dask`` runs the real
co-simulation on a tiny study.
"""

from __future__ import annotations

import contextlib
import json
import shutil
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from isjc_cosim.engine import staging as outputs
from isjc_cosim.errors import InputError
from isjc_cosim.results import read_run_file
from isjc_cosim.engine.store import Store
from isjc_cosim.engine.sweep import run_sweep
from isjc_cosim.study import study_from_dict
from tests.cli_helpers import child_env
from tests.integration import sweep_helpers

TIMING = ["wall_s", "median_solve_s", "p95_solve_s"]


def _study(seeds=2, slots=4):
    return study_from_dict({
        "study": {"name": "tiny", "seeds": seeds, "slots": slots, "figures": []},
        "grid": {"allocation.mse_max": [8, 14, 20], "allocation.scheme": ["isjc", "separate"]},
    }, source="tiny.toml")


def _same_rows(a: pd.DataFrame, b: pd.DataFrame, drop=()):
    key = ["run_id"] if "run_id" in a else None
    a = a.drop(columns=list(drop), errors="ignore")
    b = b.drop(columns=list(drop), errors="ignore")
    if key:
        a = a.sort_values(key + (["slot"] if "slot" in a else [])).reset_index(drop=True)
        b = b.sort_values(key + (["slot"] if "slot" in b else [])).reset_index(drop=True)
    pd.testing.assert_frame_equal(a, b)


def test_pool_and_dask_give_identical_rows(tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    st = _study()
    serial = run_sweep(st, tmp_path / "serial", sweep_helpers.fake_run, workers=1)
    pool = run_sweep(st, tmp_path / "pool", sweep_helpers.fake_run, workers=2)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster:
        dask = run_sweep(st, tmp_path / "dask", sweep_helpers.fake_run,
                         dask_address=cluster.scheduler_address)
    assert len(serial[0]) == 12 and serial[0]["run_id"].is_unique
    for other in (pool, dask):
        pd.testing.assert_frame_equal(serial[0], other[0])     # rows in grid order, not finish order
        pd.testing.assert_frame_equal(serial[1], other[1])
    on_disk = pd.read_parquet(tmp_path / "dask" / "runs.parquet")
    pd.testing.assert_frame_equal(on_disk, serial[0])
    assert {"run_id", "replicate", "seed", "flightplan", "scheme", "mse_max", "avg_scheduled",
            "secrecy_outage_rate", "anees", "wall_s"} <= set(on_disk.columns)


_CHILD = """
from tests.integration import sweep_helpers
from isjc_cosim.engine.sweep import run_sweep
from isjc_cosim.study import study_from_dict
st = study_from_dict({study!r}, source="tiny.toml")
run_sweep(st, {out!r}, sweep_helpers.{fn}, workers={workers}, resume={resume},
          rebuild_every_s=0.0)
"""


def _child(data, out, fn="slow_fake_run", workers=1, resume=False):
    """A sweep in a child process of its own process group (so a kill takes its pool too)."""
    code = _CHILD.format(study=data, out=str(out), fn=fn,
                         workers=workers, resume=resume)
    return subprocess.Popen([sys.executable, "-c", code], start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=child_env())


def _kill(proc):
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=30)


def _finish(proc, timeout=120):
    _, err = proc.communicate(timeout=timeout)
    assert proc.returncode == 0, err.decode()


def test_killed_sweep_resumes_to_the_uninterrupted_rows(tmp_path):
    data = {"study": {"name": "tiny", "seeds": 2, "slots": 4, "figures": []},
            "grid": {"allocation.mse_max": [8, 14, 20], "allocation.scheme": ["isjc", "separate"]}}
    out = tmp_path / "killed"
    proc = _child(data, out)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            if len(list((out / "runs").glob("*.parquet"))) >= 3:
                break
            if proc.poll() is not None:
                pytest.fail(f"sweep child exited early with {proc.returncode}")
            time.sleep(0.05)
    finally:
        _kill(proc)
    finished = list((out / "runs").glob("*.parquet"))
    assert 3 <= len(finished) < 12, "killed midway"
    # what the killed sweep left is readable, never corrupt
    partial = pd.read_parquet(out / "runs.parquet")
    assert partial["run_id"].is_unique and len(partial) <= len(finished)

    st = study_from_dict(data, source="tiny.toml")
    with pytest.raises(InputError, match="--resume"):
        run_sweep(st, out, sweep_helpers.fake_run, workers=1)
    calls = []

    def counting(spec):
        calls.append(spec.run_id)
        return sweep_helpers.fake_run(spec)

    resumed = run_sweep(st, out, counting, workers=1, resume=True)
    assert len(calls) == 12 - len(finished)                  # finished runs were skipped
    assert not set(calls) & {p.stem for p in finished}
    fresh = run_sweep(st, tmp_path / "fresh", sweep_helpers.fake_run, workers=2)
    pd.testing.assert_frame_equal(resumed[0], fresh[0])      # none missing, none twice
    pd.testing.assert_frame_equal(resumed[1], fresh[1])
    pd.testing.assert_frame_equal(pd.read_parquet(out / "slots.parquet"), fresh[1])
    assert not list(out.rglob("*.tmp")) and not list(out.rglob("*.part"))


def _tree(root: Path) -> dict:
    """Relative path -> bytes of every file (the marker's time stamp left out)."""
    return {p.relative_to(root).as_posix(): (b"" if p.name == outputs.MARKER else p.read_bytes())
            for p in sorted(root.rglob("*")) if p.is_file()}


def _wait_for(proc, seen, timeout=60.0):
    """Poll until ``seen()`` is true, the child has exited or ``timeout`` seconds passed."""
    deadline = time.monotonic() + timeout
    while not seen() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.005)


def test_kills_at_random_moments_resume_to_the_uninterrupted_rows(tmp_path):
    """4 runs on 2 cached flights; the sweep is killed (with its pool) while a flight is
    being cached, once a resumed child has cached one, then at seeded random moments, and
    resumed each time."""
    data = {"study": {"name": "tiny", "seeds": 2, "slots": 4, "figures": []},
            "grid": {"allocation.mse_max": [8, 14]}}
    ref = tmp_path / "ref"
    t0 = time.monotonic()
    _finish(_child(data, ref, "caching_run"))
    t_ref = time.monotonic() - t0
    out, rng = tmp_path / "killed", np.random.default_rng(20221)
    kills, part_left = 0, False
    for cycle in range(4):
        proc = _child(data, out, "caching_run", workers=1 + cycle % 2, resume=True)
        try:
            if cycle == 0:                                   # during flight caching
                _wait_for(proc, lambda: list(out.glob("flights/.*.part")))
            elif cycle == 1:
                # as soon as this child has cached a flight of its own.  A drawn moment
                # could come after it had finished (with two workers it can live less
                # than t_ref), leaving one kill only
                cached = set(out.glob("flights/*.tlog"))
                _wait_for(proc, lambda: set(out.glob("flights/*.tlog")) - cached)
            else:
                time.sleep(rng.uniform(0.3, 1.0) * t_ref)
        finally:
            done = proc.poll() is not None
            _kill(proc)
        if done:
            assert proc.returncode == 0, proc.stderr
            break
        kills += 1
        part_left |= bool(list(out.glob("flights/.*.part")))
        for p in out.glob("runs/*.parquet"):                 # every stored run is complete
            read_run_file(p)
        if (out / "runs.parquet").exists():
            assert pd.read_parquet(out / "runs.parquet")["run_id"].is_unique
    assert kills >= 2 and part_left, (kills, part_left)
    _finish(_child(data, out, "caching_run", workers=2, resume=True))
    for name in ("runs.parquet", "slots.parquet"):
        pd.testing.assert_frame_equal(pd.read_parquet(out / name), pd.read_parquet(ref / name))
    assert _tree(out) == _tree(ref)          # same files, same bytes: no leftovers, no extras


def test_resume_accepts_what_a_kill_before_study_json_left(tmp_path):
    """A sweep writes its marker first: a kill before study.json, or one during flight
    caching, leaves the marker, empty store folders and temporary files, which a resume
    cleans."""
    st = _study(seeds=1)
    out = tmp_path / "o"
    (out / "runs").mkdir(parents=True)
    outputs.write_marker(out, outputs.manifest("study", "sweep", study=st.name))
    (out / "flights").mkdir()
    tok = outputs.temp_prefix
    (out / "flights" / f"{tok('paper_intercept-0123456789abcdef.tlog')}k3j_x9q2.part").write_bytes(b"x")
    (out / f"{tok('study.json')}ab12cd34.tmp").write_text("{")
    (out / ".mynotes.20241231.tmp").write_text("mine")          # a user's, named like ours
    (out / "runs" / ".draft.backup01.tmp").write_text("mine too")
    with pytest.raises(InputError, match="not a study folder"):   # the user's files
        run_sweep(st, out, sweep_helpers.fake_run, workers=1, resume=True)
    (out / ".mynotes.20241231.tmp").unlink()
    (out / "runs" / ".draft.backup01.tmp").unlink()
    runs, _ = run_sweep(st, out, sweep_helpers.fake_run, workers=1, resume=True)
    assert len(runs) == 6
    assert not list(out.rglob("*.part")) and not list(out.rglob("*.tmp"))
    # with study.json in place, stale files of a killed resume are cleaned too, and a
    # user's file named like a temporary is kept
    (out / "runs" / f"{tok('0123456789abcdef.parquet')}zz99yy88.tmp").write_bytes(b"PAR1")
    (out / "runs" / ".draft.backup01.tmp").write_text("mine")
    (out / ".mynotes.20241231.tmp").write_text("mine")
    run_sweep(st, out, sweep_helpers.fake_run, workers=1, resume=True)
    assert sorted(p.name for p in out.rglob("*.tmp")) == [".draft.backup01.tmp",
                                                         ".mynotes.20241231.tmp"]
    assert json.loads((out / outputs.MARKER).read_text())["kind"] == "study"


def test_a_folder_without_the_marker_keeps_files_named_like_ours(tmp_path):
    """Only a folder a sweep marked holds our temporaries: a user's folder whose files
    merely look like them (and a store folder linked elsewhere) is refused, untouched."""
    st = _study(seeds=1)
    user = tmp_path / "user"
    user.mkdir()
    (user / ".notes.20261216.tmp").write_text("my notes")
    with pytest.raises(InputError, match="not a study folder"):
        run_sweep(st, user, sweep_helpers.fake_run, workers=1)
    assert (user / ".notes.20261216.tmp").read_text() == "my notes"
    out, ext = tmp_path / "o", tmp_path / "ext"
    run_sweep(st, out, sweep_helpers.fake_run, workers=1)
    ext.mkdir()
    (ext / ".draft.abcdefgh.part").write_text("keep")
    shutil.rmtree(out / "flights")
    (out / "flights").symlink_to(ext, target_is_directory=True)
    with pytest.raises(InputError, match="flights is a symbolic link"):
        run_sweep(st, out, sweep_helpers.fake_run, workers=1, resume=True)
    assert [p.name for p in ext.iterdir()] == [".draft.abcdefgh.part"]
    assert (ext / ".draft.abcdefgh.part").read_text() == "keep"


def test_a_second_sweep_into_a_running_folder_is_refused(tmp_path):
    st = _study(seeds=1)
    store = Store(tmp_path / "o")
    store.open(st, resume=False)
    try:
        with pytest.raises(InputError, match="being written by another isjc-cosim"):
            run_sweep(st, tmp_path / "o", sweep_helpers.fake_run, workers=1, resume=True)
    finally:
        store.close()
    assert len(run_sweep(st, tmp_path / "o", sweep_helpers.fake_run, workers=1,
                         resume=True)[0]) == 6


def test_store_refuses_another_study(tmp_path):
    run_sweep(_study(), tmp_path / "o", sweep_helpers.fake_run, workers=1)
    with pytest.raises(InputError, match="different study"):
        run_sweep(_study(seeds=3), tmp_path / "o", sweep_helpers.fake_run, workers=1, resume=True)
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "x.txt").write_text("mine")
    with pytest.raises(InputError, match="not a study folder"):
        run_sweep(_study(), tmp_path / "other", sweep_helpers.fake_run, workers=1)


def test_unreachable_dask_scheduler_is_one_clear_error(tmp_path):
    pytest.importorskip("dask.distributed")
    t0 = time.monotonic()
    with pytest.raises(InputError, match="Dask scheduler"):
        run_sweep(_study(seeds=1), tmp_path / "o", sweep_helpers.fake_run,
                  dask_address="tcp://127.0.0.1:9")
    assert time.monotonic() - t0 < 30
    assert not (tmp_path / "o").exists()                   # no empty study folder left


def test_a_cluster_without_workers_times_out_after_the_stated_wait(tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    with distributed.LocalCluster(n_workers=0, processes=False,
                                  dashboard_address=None) as cluster:
        t0 = time.monotonic()
        with pytest.raises(InputError, match="no Dask worker joined .* within 2 s"):
            run_sweep(_study(seeds=1), tmp_path / "o", sweep_helpers.fake_run,
                      dask_address=cluster.scheduler_address, dask_wait_s=2.0)
        assert 2.0 <= time.monotonic() - t0 < 20
    assert not (tmp_path / "o").exists()


_DASK_CHILD = """
import sys
from tests.integration import sweep_helpers
from isjc_cosim.engine.sweep import RunsFailed, run_sweep
from isjc_cosim.study import study_from_dict
st = study_from_dict({study!r}, source="tiny.toml")
try:
    run_sweep(st, {out!r}, sweep_helpers.slow_fake_run, dask_address={address!r})
except RunsFailed as exc:
    print(f"isjc-cosim: sweep incomplete: {{exc}}", file=sys.stderr)
    sys.exit(1)
"""


def test_a_lost_scheduler_is_one_line_and_the_folder_resumes(tmp_path):
    """Scheduler and worker in processes of their own; the scheduler is killed while
    runs are in flight."""
    pytest.importorskip("dask.distributed")
    import socket
    with socket.socket() as so:
        so.bind(("127.0.0.1", 0))
        port = so.getsockname()[1]
    address = f"tcp://127.0.0.1:{port}"
    quiet = dict(stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=child_env(),
                 start_new_session=True)
    sched = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host",
                              "127.0.0.1", "--port", str(port), "--no-dashboard"], **quiet)
    worker = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address,
                               "--nthreads", "1", "--no-dashboard"], **quiet)
    data = {"study": {"name": "tiny", "seeds": 2, "slots": 4, "figures": []},
            "grid": {"allocation.mse_max": [8, 14, 20], "allocation.scheme": ["isjc", "separate"]}}
    out = tmp_path / "o"
    try:
        child = subprocess.Popen([sys.executable, "-c", _DASK_CHILD.format(
            study=data, out=str(out), address=address)],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=child_env())
        deadline = time.monotonic() + 90
        while len(list((out / "runs").glob("*.parquet"))) < 2:
            assert child.poll() is None and time.monotonic() < deadline, child.stderr.read()
            time.sleep(0.05)
        _kill(sched)
        _, err = child.communicate(timeout=60)
    finally:
        for p in (sched, worker):
            _kill(p)
    assert child.returncode == 1, err
    lines = err.strip().splitlines()
    assert "Traceback" not in err and len(lines) == 1, err
    assert "lost the Dask scheduler" in lines[0] and "--resume" in lines[0], err
    st = study_from_dict(data, source="tiny.toml")
    resumed = run_sweep(st, out, sweep_helpers.fake_run, workers=1, resume=True)
    fresh = run_sweep(st, tmp_path / "fresh", sweep_helpers.fake_run, workers=1)
    pd.testing.assert_frame_equal(resumed[0], fresh[0])
    pd.testing.assert_frame_equal(resumed[1], fresh[1])


def test_study_figures_are_written_as_png_and_svg(tmp_path):
    import numpy as np
    from isjc_cosim import plots
    st = _study(seeds=2, slots=6)
    st.figures = ["fig4", "maneuvers"]
    runs, slots = run_sweep(st, tmp_path / "o", sweep_helpers.fake_run, workers=1)
    written = plots.study_figures(st, runs, slots, tmp_path / "o" / "figures")
    names = sorted(p.name for p in written)
    assert names == ["fig4.png", "fig4.svg", "maneuvers.png", "maneuvers.svg"]
    for p in written:
        head = p.read_bytes()[:64]
        assert head.startswith(b"\x89PNG") if p.suffix == ".png" else b"<svg" in p.read_bytes()[:2000]
    # projection points: the nearest track point of each user, by brute force
    rng = np.random.default_rng(0)
    users, track = rng.normal(size=(5, 3)) * 100, rng.normal(size=(40, 3)) * 100
    idx = plots.projection_points(users, track)
    for k, i in enumerate(idx):
        d = [np.linalg.norm(users[k] - p) for p in track]
        assert i == int(np.argmin(d))


@pytest.mark.parametrize("workers", [1, 2])
def test_a_failing_run_does_not_stop_the_others(tmp_path, workers):
    from isjc_cosim.engine.sweep import RunsFailed
    st = _study(seeds=1)
    with pytest.raises(RunsFailed, match="2 of 6 runs failed.*ValueError: boom") as exc:
        run_sweep(st, tmp_path / "o", sweep_helpers.flaky_run, workers=workers)
    assert len(exc.value.run_ids) == 2
    runs = pd.read_parquet(tmp_path / "o" / "runs.parquet")
    assert len(runs) == 4 and 14.0 not in set(runs["mse_max"])
    runs, _ = run_sweep(st, tmp_path / "o", sweep_helpers.fake_run, workers=1, resume=True)
    assert len(runs) == 6


def test_the_session_ends_while_the_folder_is_still_locked(tmp_path):
    """``on_end`` (where the command writes the session's timing) runs before the lock is
    released, for a finished and for a partly failed sweep: a second sweep of the folder
    is refused then, so it cannot read and rewrite ``timing.json`` between the two."""
    from isjc_cosim.engine.sweep import RunsFailed
    st = _study(seeds=1)
    seen = []

    def on_end(stored, interrupt):
        with pytest.raises(InputError, match="being written by another isjc-cosim"):
            Store(tmp_path / "o").open(st, resume=True)
        seen.append((stored, interrupt))

    with pytest.raises(RunsFailed):
        run_sweep(st, tmp_path / "o", sweep_helpers.flaky_run, workers=1, on_end=on_end)
    run_sweep(st, tmp_path / "o", sweep_helpers.fake_run, workers=1, resume=True, on_end=on_end)
    assert seen == [(4, None), (6, None)]
    assert not outputs.lock_path((tmp_path / "o").resolve()).exists()
