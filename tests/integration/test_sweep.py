"""Sweep machinery: executors agree, and a killed sweep resumes loss-free.

The machinery is tested with a deterministic fake run function (``sweep_helpers``)
so that these tests take seconds; ``test_real_sweep_pool_equals_dask`` runs the real
co-simulation on a tiny study.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from isjc_cosim.errors import InputError
from isjc_cosim.study import study_from_dict, run_sweep

import sweep_helpers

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
import sweep_helpers
from isjc_cosim.study import study_from_dict, run_sweep
st = study_from_dict({study!r}, source="tiny.toml")
run_sweep(st, {out!r}, sweep_helpers.slow_fake_run, workers=1, rebuild_every_s=0.0)
"""


def test_killed_sweep_resumes_to_the_uninterrupted_rows(tmp_path):
    data = {"study": {"name": "tiny", "seeds": 2, "slots": 4, "figures": []},
            "grid": {"allocation.mse_max": [8, 14, 20], "allocation.scheme": ["isjc", "separate"]}}
    out = tmp_path / "killed"
    code = _CHILD.format(study=data, out=str(out))
    # the child imports sweep_helpers as pytest's pythonpath lets this process do
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(Path(__file__).parent)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p])}
    proc = subprocess.Popen([sys.executable, "-c", code], env=env)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            if len(list((out / "runs").glob("*.parquet"))) >= 3:
                break
            if proc.poll() is not None:
                pytest.fail(f"sweep child exited early with {proc.returncode}")
            time.sleep(0.05)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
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
    from isjc_cosim.study import RunsFailed
    st = _study(seeds=1)
    with pytest.raises(RunsFailed, match="2 of 6 runs failed.*ValueError: boom") as exc:
        run_sweep(st, tmp_path / "o", sweep_helpers.flaky_run, workers=workers)
    assert len(exc.value.run_ids) == 2
    runs = pd.read_parquet(tmp_path / "o" / "runs.parquet")
    assert len(runs) == 4 and 14.0 not in set(runs["mse_max"])
    runs, _ = run_sweep(st, tmp_path / "o", sweep_helpers.fake_run, workers=1, resume=True)
    assert len(runs) == 6
