"""Each published page with committed study tables is exactly what `report` draws from them.

A page under ``docs/results/NAME/`` whose study tables are committed in
``docs/results/studies/NAME/`` is regenerated here with the command the page itself names,
into a scratch folder, and compared byte for byte: ``index.md`` always, and the figures
and the HTML (which embeds them) where this environment's matplotlib is the one the
sweep recorded (a figure's bytes depend on matplotlib's version; the numbers do not).
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from tests.cli_helpers import cli

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "docs" / "results"
STUDIES = sorted(p for p in (RESULTS / "studies").glob("*") if p.is_dir())


def _page_files(page: Path) -> dict[str, bytes]:
    return {str(p.relative_to(page)): p.read_bytes() for p in sorted(page.rglob("*"))
            if p.is_file() and p.name != ".isjc-result.json"}


def test_committed_tables_exist_for_a_page():
    assert STUDIES, "no committed study tables under docs/results/studies/"
    for study in STUDIES:
        assert (RESULTS / study.name / "index.md").is_file(), study.name
        for name in ("runs.parquet", "slots.parquet", "study.json", "timing.json"):
            assert (study / name).is_file(), f"{study.name}/{name}"


#: the pages whose regeneration takes longest (10-30 s each); the default suite regenerates
#: the others, which draw the same figure kinds (trackers, dose, regime map, Fig. 4), and
#: ``-m slow`` these as well
HEAVY = {"maneuvers", "maneuver_trackers", "coverage", "regimes"}


@pytest.mark.parametrize("study", [pytest.param(s, marks=pytest.mark.slow) if s.name in HEAVY
                                   else s for s in STUDIES], ids=[s.name for s in STUDIES])
def test_page_equals_its_regeneration_from_the_committed_tables(study, tmp_path):
    page = RESULTS / study.name
    md = (page / "index.md").read_text(encoding="utf-8")
    rel_study, rel_page = (str(p.relative_to(ROOT)) for p in (study, page))
    # the page names the command that made it, and it is this one
    assert f"isjc-cosim report {rel_study} --out {rel_page}" in md
    work = tmp_path / "checkout"
    (work / rel_study).parent.mkdir(parents=True)
    (work / rel_study).symlink_to(study, target_is_directory=True)
    p = cli("report", rel_study, "--out", rel_page, cwd=work, timeout=600)
    assert p.returncode == 0, p.stderr
    got, want = _page_files(work / rel_page), _page_files(page)
    assert sorted(got) == sorted(want)
    assert got["index.md"] == want["index.md"]
    recorded = {s.get("software", {}).get("matplotlib") for s in
                json.loads((study / "timing.json").read_text())["sessions"]}
    from importlib.metadata import version
    if recorded != {version("matplotlib")}:
        pytest.skip(f"figures drawn by matplotlib {recorded}, this is {version('matplotlib')}: "
                    "index.md matched; the figures' bytes are matplotlib's")
    for name in want:
        assert got[name] == want[name], name


def test_every_page_names_the_software_its_sweep_ran_under():
    for page in sorted(p for p in RESULTS.glob("*/index.md")):
        line = re.search(r"^Software[^:]*: (.+)$", page.read_text(encoding="utf-8"), re.M)
        assert line and "numpy" in line.group(1), page
        assert "the environment that drew this page" not in line.group(1), page
