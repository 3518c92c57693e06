"""The worst-case search on a tiny budget: its files, its resume, its refusals, and the
best plan's score reproduced by ``isjc-cosim run``."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from tests.cli_helpers import run_main as _cli


def test_search_resumes_refuses_and_reproduces(tmp_path, capsys):
    out = tmp_path / "wc"
    common = ["worst-case", "--family", "turn", "--objective", "exits", "--slots", "6",
              "--workers", "1", "--no-progress", "--out", str(out)]
    rc, text, err = _cli(capsys, *common, "--budget", "2")
    assert rc == 0, err
    for name in ("best.waypoints", "candidates.parquet", "index.md", "index.html",
                 "figures/search.png", "figures/best_plan.svg", "best.json", "search.json"):
        assert (out / name).is_file(), name
    first = pd.read_parquet(out / "candidates.parquet")
    assert len(first) == 2 and first["score"].between(0, 1).all()
    env_g = 1.192 * 0.98
    assert first["intensity_g"].between(0, env_g).all()
    check = json.loads((out / "best.json").read_text())["check"]
    assert check["reached_all_in_run"] and check["max_bank_deg"] <= check["envelope_bank_deg"] + 3

    # a larger budget continues: the first candidates are kept, not run again
    rc, text, err = _cli(capsys, *common, "--budget", "3")
    assert rc == 0, err
    assert "1 new runs" in text
    # the page names the command that makes it, with the budget it now holds
    assert (f"isjc-cosim worst-case --family turn --tracker cv --objective exits --budget 3 "
            f"--slots 6 --seed 0 --workers 1 --out {out}") in (out / "index.md").read_text()
    more = pd.read_parquet(out / "candidates.parquet")
    assert len(more) == 3
    pd.testing.assert_frame_equal(more.iloc[:2].reset_index(drop=True), first)

    # other settings into the same folder: one error, nothing changed
    before = {p.name: p.stat().st_mtime_ns for p in out.iterdir()}
    rc, _, err = _cli(capsys, *[a if a != "exits" else "outage" for a in common], "--budget", "3")
    assert rc == 2 and "other settings (objective)" in err and len(err.strip().splitlines()) == 1
    assert {p.name: p.stat().st_mtime_ns for p in out.iterdir()} == before

    # the best plan's score, again by a plain run
    best = more.loc[more["score"].idxmax()]
    rc, _, err = _cli(capsys, "run", "--flightplan", str(out / "best.waypoints"), "--seed", "0",
                      "--slots", "6", "--no-figures", "--out", str(tmp_path / "again"))
    assert rc == 0, err
    summary = json.loads((tmp_path / "again" / "summary.json").read_text())
    assert 1.0 - summary["ball_coverage"] == pytest.approx(best["score"], abs=1e-12)
    assert summary["secrecy_outage_rate"] == best["secrecy_outage_rate"] or (
        pd.isna(best["secrecy_outage_rate"]) and summary["secrecy_outage_rate"] is None)


def test_bad_input_writes_nothing(tmp_path, capsys):
    out = tmp_path / "none"
    for bad in (["--budget", "0"], ["--budget", "2", "--slots", "1"],
                ["--budget", "2", "--workers", "0"]):
        rc, _, err = _cli(capsys, "worst-case", "--family", "weave", "--out", str(out), *bad)
        assert rc == 2 and len(err.strip().splitlines()) == 1, err
        assert not out.exists()
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("mine")
    rc, _, err = _cli(capsys, "worst-case", "--family", "weave", "--budget", "2", "--out",
                      str(tmp_path / "mine"))
    assert rc == 2 and "never replaced" in err
    assert [p.name for p in (tmp_path / "mine").iterdir()] == ["notes.txt"]
