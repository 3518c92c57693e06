"""The command line: bad input is one line and exit status 2, a real sweep end to end."""

from __future__ import annotations


import pandas as pd
import pytest


from tests.cli_helpers import cli as _cli, one_line_error as _one_line_error


def test_bad_study_key_is_one_clear_error(tmp_path):
    study = tmp_path / "bad.toml"
    study.write_text('[study]\nseeds = 2\n[grid]\n"allocation.mse_mx" = [5, 8]\n')
    p = _cli("sweep", str(study), "--out", str(tmp_path / "o"))
    _one_line_error(p, "bad.toml", "allocation.mse_mx")
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("args, needles", [
    (["run", "--mse-max", "-1"], ["allocation.mse_max"]),
    (["run", "--flightplan", "no_such_plan"], ["no_such_plan", "library plans"]),
    (["run", "missing.toml"], ["missing.toml"]),
    (["sweep", "no_such_study"], ["no such study"]),
])
def test_bad_run_input(tmp_path, args, needles):
    p = _cli(*args, "--out", str(tmp_path / "o"), cwd=tmp_path)
    _one_line_error(p, *needles)
    assert not (tmp_path / "o").exists()


def test_real_sweep_pool_equals_dask(tmp_path):
    """A real 2-run sweep (3 slots) on the local pool and on a local two-worker Dask
    cluster (worker processes, as on separate machines): the same rows."""
    distributed = pytest.importorskip("dask.distributed")
    from isjc_cosim.engine.sweep import run_sweep
    from isjc_cosim.study import study_from_dict
    data = {"study": {"name": "mini", "seeds": 1, "slots": 3, "figures": ["fig4"]},
            "grid": {"allocation.scheme": ["isjc", "separate"]}}
    study = tmp_path / "mini.toml"
    study.write_text('[study]\nname = "mini"\nseeds = 1\nslots = 3\nfigures = ["fig4"]\n'
                     '[grid]\n"allocation.scheme" = ["isjc", "separate"]\n')
    p = _cli("sweep", str(study), "--out", str(tmp_path / "pool"), "--workers", "2")
    assert p.returncode == 0, p.stderr
    assert "avg_scheduled" in p.stdout
    pool = pd.read_parquet(tmp_path / "pool" / "runs.parquet")
    assert len(pool) == 2 and sorted(pool["scheme"]) == ["isjc", "separate"]
    assert (tmp_path / "pool" / "figures" / "fig4.png").exists()
    assert len(list((tmp_path / "pool" / "flights").glob("*.tlog"))) == 1   # shared flight
    st = study_from_dict(data, source=str(study))
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        runs, slots = run_sweep(st, tmp_path / "dask", dask_address=cluster.scheduler_address)
    timing = ["wall_s", "median_solve_s", "p95_solve_s"]
    pd.testing.assert_frame_equal(pool.drop(columns=timing), runs.drop(columns=timing))
    pool_slots = pd.read_parquet(tmp_path / "pool" / "slots.parquet")
    pd.testing.assert_frame_equal(pool_slots.drop(columns=["solve_s"]),
                                  slots.drop(columns=["solve_s"]))
