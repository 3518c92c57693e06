"""``isjc-cosim report``: every number of a results page equals the value computed from the
study's own tables, and the page regenerates byte for byte.

The tiny study: two plans (``straight`` and ``s_turns``) x 2 seeds, 8 slots each.  The
expected values are computed here directly from ``runs.parquet`` / ``slots.parquet`` with
plain pandas, not with the report's functions.
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from isjc_cosim.cli import main

TINY = """
[study]
name = "tiny_report"
seed = 5
seeds = 2
figures = ["maneuvers"]
[base]
"system.n_slots" = 8
[grid]
"eve.flightplan" = ["straight", "s_turns"]
"""


@pytest.fixture(scope="module")
def page(tmp_path_factory):
    """The tiny study swept as a user would, from its folder, by the file's name."""
    root = tmp_path_factory.mktemp("report")
    (root / "tiny.toml").write_text(TINY, encoding="utf-8")
    study = root / "study"
    cwd = os.getcwd()
    os.chdir(root)
    try:
        assert main(["sweep", "tiny.toml", "--out", "study", "--no-progress"]) == 0
    finally:
        os.chdir(cwd)
    assert main(["report", str(study), "--out", str(root / "page")]) == 0
    return root, study, root / "page"


def _tables(md: str) -> list[pd.DataFrame]:
    """The Markdown tables of the page, as strings."""
    out, rows = [], []
    for line in md.splitlines() + [""]:
        if line.startswith("|"):
            rows.append([c.strip() for c in line.strip("|").split("|")])
        elif rows:
            out.append(pd.DataFrame(rows[2:], columns=rows[0]))
            rows = []
    return out


def _fmt(x: float, digits: int) -> str:
    return "–" if not np.isfinite(x) else f"{x:.{digits}f}"


def _ci_digits(values, default: int) -> int:
    """Two significant figures of the 95 % Student-t half-width over a row's runs, at most
    ``default`` decimals (the page's stated precision rule)."""
    from scipy import stats
    v = pd.Series(values).dropna().to_numpy(float)
    hw = stats.t.ppf(0.975, len(v) - 1) * v.std(ddof=1) / len(v) ** 0.5 if len(v) > 1 else 0.0
    return default if not hw > 0 else min(default, max(0, 1 - math.floor(math.log10(hw))))


def _turn_mask(g: pd.DataFrame) -> np.ndarray:
    v = g[["true_vx", "true_vy"]].to_numpy(float)
    t = g["t_s"].to_numpy(float)
    a = np.hypot(*np.diff(v, axis=0).T) / np.diff(t)
    return np.r_[a[:1], a] > 2.0


def test_every_table_number_comes_from_the_study_tables(page):
    _, study, pdir = page
    runs = pd.read_parquet(study / "runs.parquet")
    slots = pd.read_parquet(study / "slots.parquet")
    config, cost = _tables((pdir / "index.md").read_text(encoding="utf-8"))
    assert list(config["flightplan"]) == ["s_turns", "straight"]
    for _, row in config.iterrows():
        r = runs[runs["flightplan"] == row["flightplan"]]
        s = slots[slots["flightplan"] == row["flightplan"]]
        assert int(row["runs"]) == len(r) == 2
        digits = {c: _ci_digits(r[c], d) for c, d in
                  (("avg_scheduled", 3), ("avg_secure_true", 3), ("secrecy_outage_rate", 4),
                   ("anees", 2))}
        assert row["served"] == _fmt(r["avg_scheduled"].mean(), digits["avg_scheduled"])
        assert row["secure"] == _fmt(r["avg_secure_true"].mean(), digits["avg_secure_true"])
        assert row["outage"] == _fmt(r["secrecy_outage_rate"].dropna().mean()
                                     if r["secrecy_outage_rate"].notna().any() else math.nan,
                                     digits["secrecy_outage_rate"])
        assert row["ANEES"] == _fmt(r["anees"].mean(), digits["anees"])
        pos, vel, turn = [], [], []
        for _, g in s.groupby("run_id"):
            g = g.sort_values("slot")
            pos.append(((g[["est_x", "est_y", "est_z"]].to_numpy()
                         - g[["true_x", "true_y", "true_z"]].to_numpy()) ** 2).sum(1))
            vel.append(((g[["est_vx", "est_vy", "est_vz"]].to_numpy()
                         - g[["true_vx", "true_vy", "true_vz"]].to_numpy()) ** 2).sum(1))
            turn.append(_turn_mask(g))
        pos, vel, turn = map(np.concatenate, (pos, vel, turn))
        for name, e in (("pos", pos), ("vel", vel)):
            for part, m in (("turn", turn), ("straight", ~turn)):
                want = math.sqrt(e[m].mean()) if m.any() else math.nan
                assert row[f"{name} RMSE {part}"] == _fmt(want, 2)
        inside = s["inside_bound"].dropna().astype(bool)
        assert row["outside ball"] == _fmt(1.0 - inside.mean(), 3)
        assert row["AN power"] == _fmt(s["p_an_w"].mean(), 3)
        assert row["sensing SNR"] == _fmt(s["sensing_snr_db"].mean(), 1)
        leak = s["max_true_leakage"].dropna()
        assert row["max leakage"] == _fmt(leak.max() if len(leak) else math.nan, 4)
    # the mismatch cost: straight minus s_turns, paired by replicate, 95 % t interval
    ref = runs[runs["flightplan"] == "straight"].set_index("replicate")
    alt = runs[runs["flightplan"] == "s_turns"].set_index("replicate")
    d = (ref["avg_secure_true"] - alt["avg_secure_true"]).to_numpy()
    from scipy import stats
    half = stats.t.ppf(0.975, len(d) - 1) * d.std(ddof=1) / math.sqrt(len(d))
    row = cost.iloc[0]
    assert row["flightplan"] == "s_turns" and int(row["pairs"]) == 2
    assert row["secure loss"] == _fmt(d.mean(), 3)
    assert row["95 % half-width"] == _fmt(half, 3)
    assert row["served loss"] == _fmt((ref["avg_scheduled"] - alt["avg_scheduled"]).mean(), 3)


def test_the_page_regenerates_byte_for_byte_and_stands_alone(page):
    root, study, pdir = page
    again = root / "again"
    assert main(["report", str(study), "--out", str(again)]) == 0
    for rel in ("figures/maneuvers.png", "figures/maneuvers.svg",
                "figures/plans.png", "figures/plans.svg"):
        assert (pdir / rel).read_bytes() == (again / rel).read_bytes(), rel

    def strip(text: str) -> str:       # the lines that carry times or the page's own name
        return "\n".join(l for l in text.splitlines()
                         if not l.startswith(("Run time", "isjc-cosim report", "<p>Run time"))
                         and "isjc-cosim report" not in l)
    for name in ("index.md", "index.html"):
        assert strip((pdir / name).read_text("utf-8")) == strip((again / name).read_text("utf-8"))
    html = (pdir / "index.html").read_text("utf-8")
    assert html.count("data:image/png;base64,") == 2 and "src=\"figures/" not in html


def _paragraphs(md: str) -> list[str]:
    return [b for b in md.split("\n\n") if b.strip()]


def test_the_page_opens_with_the_answer_and_names_the_study_as_given(page):
    """The per-plan bars come right after the headline, captioned with what they draw; the
    reproduction command names the study file as the user typed it."""
    root, study, pdir = page
    md = (pdir / "index.md").read_text(encoding="utf-8")
    blocks = _paragraphs(md)
    assert blocks[0].startswith("# Study `tiny_report`")
    assert blocks[2].startswith("![") and "(figures/plans.png)" in blocks[2]
    caption = blocks[3]
    assert caption.startswith("Per plan (all 2)") and "side by side" in caption
    assert json.loads((study / "study.json").read_text())["sweep_argument"] == "tiny.toml"
    assert f"isjc-cosim sweep tiny.toml --out {study}\n" in md
    # a sweep given no --workers is repeated without one
    assert "--workers" not in md.split("isjc-cosim report")[0].split("isjc-cosim sweep")[1]


def test_a_one_plan_study_reads_as_one_plan(page, tmp_path):
    """The tiny study cut to one plan (its tables and definition, as a one-plan sweep
    writes them): no range of one item, no "from X on a to Y on a"."""
    _, study, _ = page
    one = tmp_path / "one"
    shutil.copytree(study, one, ignore=shutil.ignore_patterns("runs", "flights", "figures"))
    for name in ("runs.parquet", "slots.parquet"):
        df = pd.read_parquet(one / name)
        df[df["flightplan"] == "s_turns"].to_parquet(one / name)
    d = json.loads((one / "study.json").read_text())
    d["axes"] = {"eve.flightplan": ["s_turns"]}
    (one / "study.json").write_text(json.dumps(d))
    assert main(["report", str(one), "--out", str(tmp_path / "page")]) == 0
    md = (tmp_path / "page" / "index.md").read_text(encoding="utf-8")
    head = _paragraphs(md)[1]
    assert "`s_turns`" in head
    assert not re.search(r"from [-\d.]+[^()]*? on `s_turns` to [-\d.]+[^()]*? on `s_turns`", md)
    assert not re.search(r"\b(\d+(?:\.\d+)?)-\1 m\b", md)
    assert "(all 1)" not in md and _paragraphs(md)[3].startswith("On `s_turns`: ")
    html_text = (tmp_path / "page" / "index.html").read_text(encoding="utf-8")
    assert "`" not in re.sub(r"<pre>.*?</pre>", "", html_text, flags=re.S)


def test_report_refuses_a_folder_that_is_not_a_study(tmp_path, capsys):
    (tmp_path / "notes.txt").write_text("mine", encoding="utf-8")
    assert main(["report", str(tmp_path), "--out", str(tmp_path / "page")]) == 2
    err = capsys.readouterr().err
    assert "not a finished study folder" in err and err.count("\n") == 1
    assert (tmp_path / "notes.txt").read_text(encoding="utf-8") == "mine"
    assert not (tmp_path / "page").exists()


REGIMES = """
[study]
name = "tiny_regimes"
seed = 9
seeds = 2
[base]
"eve.flightplan" = "paper_intercept"
"system.n_slots" = 14
[grid]
"sensing.paper_scale" = [2e-6, 2e-4]
"allocation.mse_max" = [5.0, 14.0, 26.0]
"allocation.scheme" = ["isjc", "separate"]
"""


def test_regimes_page_reports_each_claim_from_the_paired_runs(tmp_path):
    """A grid over paper_scale x MSE_max x scheme gets the claims table, the per-regime
    table and the map; each regime's advantage equals the paired mean computed here."""
    (tmp_path / "r.toml").write_text(REGIMES, encoding="utf-8")
    study = tmp_path / "study"
    # in this process: a process pool forked late in the suite can inherit a held lock
    assert main(["sweep", str(tmp_path / "r.toml"), "--out", str(study), "--no-progress",
                 "--workers", "1"]) == 0
    assert main(["report", str(study), "--out", str(tmp_path / "page")]) == 0
    md = (tmp_path / "page" / "index.md").read_text(encoding="utf-8")
    assert (tmp_path / "page" / "figures" / "regimes.png").is_file()
    tables = _tables(md)
    claims = tables[0].set_index("claim")
    assert len(claims) == 4
    assert all(v in ("reproduced", "not reproduced", "not testable")
               or v.startswith(("reproduced only in", "reproduced except in"))
               for v in claims["verdict"])
    # the claims render as emphasis in the HTML, never as literal asterisks
    html_text = (tmp_path / "page" / "index.html").read_text(encoding="utf-8")
    headline = re.search(r"<h1>.*?</h1>\n<p>(.*?)</p>", html_text, re.S).group(1)
    assert "<em>" in headline and "*" not in headline
    runs = pd.read_parquet(study / "runs.parquet")
    per = tables[1].set_index("paper_scale")
    for scale, g in runs.groupby("paper_scale"):
        w = g.pivot_table(index=["replicate", "mse_max"], columns="scheme",
                          values="avg_scheduled")
        d = (w["isjc"] - w["separate"]).groupby(level="replicate").mean()
        assert per.loc[f"{scale:g}", "advantage"] == f"{d.mean():+.3f}"
