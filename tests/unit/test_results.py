"""Result records: the contract's columns, the summary's definitions, atomic writing."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from isjc_cosim import results
from isjc_cosim.engine import staging as outputs


def _rows(n, rng, scheme="isjc"):
    rows = []
    for i in range(n):
        k = int(rng.integers(0, 5))
        secure = int(rng.integers(0, k + 1))
        rows.append({c: float(rng.normal()) for c in results.SLOT_COLUMNS} | {
            "scheme": scheme, "mse_max": 14.0, "seed": 3, "flightplan": "straight",
            "slot": i + 1, "n_scheduled": k, "n_secure_true": secure,
            "n_leaking": int(rng.integers(0, k - secure + 1)),
            "scheduled": results.format_scheduled(rng.choice(10, k, replace=False)),
            "status": "optimal", "nees": float(rng.chisquare(6)), "solve_s": float(rng.random())})
    return rows


def test_slot_table_has_exactly_the_contract_columns():
    df = results.slots_frame(_rows(4, np.random.default_rng(0)))
    assert tuple(df.columns) == results.SLOT_COLUMNS + results.SECRECY_COLUMNS
    assert tuple(results.slots_frame([{c: r[c] for c in results.SLOT_COLUMNS}
                                      for r in _rows(2, np.random.default_rng(0))]).columns) \
        == results.SLOT_COLUMNS
    assert df["slot"].dtype == np.int64 and pd.api.types.is_string_dtype(df["scheduled"])
    bad = _rows(1, np.random.default_rng(0))
    bad[0].pop("nis")
    with pytest.raises(ValueError, match="nis"):
        results.slots_frame(bad)
    bad = _rows(1, np.random.default_rng(0))
    bad[0]["extra"] = 1
    with pytest.raises(ValueError, match="extra"):
        results.slots_frame(bad)


def test_scheduled_text_round_trip():
    for users in ([], [0], [9, 3, 0]):
        text = results.format_scheduled(users)
        assert results.parse_scheduled(text) == sorted(users)
    assert results.format_scheduled([0, 3, 6]) == "1,4,7"


def test_summary_definitions():
    rng = np.random.default_rng(1)
    df = results.slots_frame(_rows(50, rng))
    leak = df["n_leaking"].to_numpy()
    s = results.summarise(df, wall_s=2.5)
    assert tuple(s) == results.SUMMARY_KEYS
    assert s["slots"] == 50 and s["wall_s"] == 2.5
    # independent per-slot loop for the RMSE definitions
    se = [(r.est_x - r.true_x) ** 2 + (r.est_y - r.true_y) ** 2 + (r.est_z - r.true_z) ** 2
          for r in df.itertuples()]
    assert s["pos_rmse_m"] == pytest.approx(np.sqrt(np.mean(se)), rel=1e-12)
    assert s["secrecy_outage_rate"] == pytest.approx(leak.sum() / df["n_scheduled"].sum())
    # leakage alone is the outage; a user short of R_min is insecure service, not outage
    insecure = 1 - s["avg_secure_true"] / s["avg_scheduled"]
    assert leak.sum() < (df["n_scheduled"] - df["n_secure_true"]).sum()
    assert s["secrecy_outage_rate"] < insecure
    assert 0 <= s["secrecy_outage_rate"] <= 1
    assert s["avg_secure_true"] <= s["avg_scheduled"]
    assert s["median_solve_s"] <= s["p95_solve_s"] <= df["solve_s"].max()
    # NEES drawn chi2(6): the normalised average is 1 within its 99.9 % band
    from scipy.stats import chi2
    lo, hi = chi2.ppf([0.0005, 0.9995], 6 * 50) / (6 * 50)
    assert lo < s["anees"] < hi


def test_summary_without_scheduled_users_has_nan_outage():
    rows = _rows(3, np.random.default_rng(2))
    for r in rows:
        r.update(n_scheduled=0, n_secure_true=0, n_leaking=0, scheduled="",
                 solve_s=float("nan"))
    s = results.summarise(results.slots_frame(rows))
    assert np.isnan(s["secrecy_outage_rate"]) and np.isnan(s["median_solve_s"])


def test_parquet_with_metadata_round_trip(tmp_path):
    df = results.slots_frame(_rows(3, np.random.default_rng(3)))
    meta = {"run_id": "abc", "summary": {"x": float("nan"), "y": 1.0}}
    results.write_parquet(tmp_path / "r.parquet", df, metadata=meta)
    back, m = results.read_run_file(tmp_path / "r.parquet")
    pd.testing.assert_frame_equal(back, df)
    assert m == {"run_id": "abc", "summary": {"x": None, "y": 1.0}}
    assert [p.name for p in tmp_path.iterdir()] == ["r.parquet"]


def test_failed_write_keeps_the_old_file(tmp_path, monkeypatch):
    path = tmp_path / "t.parquet"
    old = pd.DataFrame({"a": [1, 2]})
    results.write_parquet(path, old)

    def broken(table, where, **kw):
        with open(where, "wb") as fh:
            fh.write(b"PAR1 partial")
        raise OSError("disk full")

    monkeypatch.setattr(pq, "write_table", broken)
    with pytest.raises(OSError):
        results.write_parquet(path, pd.DataFrame({"a": [3]}))
    monkeypatch.undo()
    pd.testing.assert_frame_equal(pd.read_parquet(path), old)
    assert [p.name for p in tmp_path.iterdir()] == ["t.parquet"]


def test_staged_dir_is_all_or_nothing(tmp_path):
    final = tmp_path / "run"
    with outputs.staged_dir(final) as st:
        (st / "a.txt").write_text("1")
    assert (final / "a.txt").read_text() == "1"
    with pytest.raises(RuntimeError):
        with outputs.staged_dir(final) as st:
            (st / "a.txt").write_text("2")
            (st / "b.txt").write_text("half")
            raise RuntimeError("bad input midway")
    assert (final / "a.txt").read_text() == "1" and not (final / "b.txt").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]
    with outputs.staged_dir(final) as st:
        (st / "c.txt").write_text("3")
    assert sorted(p.name for p in final.iterdir()) == [outputs.MARKER, "c.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_json_writes_nan_as_null(tmp_path):
    results.write_json(tmp_path / "s.json", {"a": float("nan"), "b": np.int64(3)})
    assert json.loads((tmp_path / "s.json").read_text()) == {"a": None, "b": 3}


def test_the_terminal_summary_says_why_an_outage_rate_is_undefined(tmp_path):
    """A run that scheduled nobody has no secrecy outage rate (it is per scheduled user):
    the terminal line says so instead of printing nan, and a defined rate prints as a
    number."""
    from isjc_cosim.app.run import format_summary
    s = {"scheme": "isjc", "mse_max": 8.0, "slots": 4, "wall_s": 1.0, "avg_scheduled": 0.0,
         "avg_secure_true": 0.0, "secrecy_outage_rate": float("nan"), "pos_rmse_m": 1.0,
         "vel_rmse_mps": 1.0, "anees": 1.0, "median_solve_s": 0.1, "p95_solve_s": 0.2,
         "deadline_misses": 0}
    text = format_summary(s, tmp_path)
    assert "nan" not in text and "n/a (no user scheduled" in text
    assert "secrecy outage rate 0.250" in format_summary({**s, "secrecy_outage_rate": 0.25},
                                                          tmp_path)
