"""The numbers README.md and docs/testing.md quote are the committed pages' and tables'.

Each quoted result carries a reference (``tests/docnumbers.py``: an HTML comment naming
the page, study table or doc table and the quantity); here every reference is resolved
from the committed files and must give the quoted number at its printed precision, and
no result percentage of the README goes without one.  ``python tests/docnumbers.py``
prints what each reference resolves to.  The slow test re-runs docs/testing.md's own
command and checks its table.
"""

from __future__ import annotations

import re
import subprocess
import sys

import pytest

from tests import docnumbers as dn

#: README sections whose every percentage is a result (a setting is written "= 95 %")
RESULT_SECTIONS = ("## What maneuvers cost", "## A bound that keeps its promise",
                   "## Where the paper's claims hold")


def test_every_reference_gives_its_quoted_number():
    results = dn.check()
    assert len(results) >= 40, "the README and docs/testing.md lost their references"
    files = {r.file for r, _, _ in results}
    assert files == set(dn.DOCS)
    bad = [f"{r.file}:{r.line}: {problem}" for r, _, problem in results if problem]
    assert not bad, "stale numbers (python tests/docnumbers.py prints them all):\n" + \
        "\n".join(bad)


def _sections(text: str) -> str:
    out = []
    for head in RESULT_SECTIONS:
        start = text.index(head)
        end = text.find("\n## ", start + len(head))
        out.append(text[start:end if end > 0 else None])
    start = text.index("What the maneuvers cost, so far")
    out.append(text[start:text.index("\n## ", start)])
    return "\n".join(out)


def bare_percentages(text: str) -> list[str]:
    """Percentages written without a reference after the number (a setting, ``= 95 %``,
    is no result)."""
    return [m.group(0) for m in re.finditer(r"(?<![\w.])\d+(?:\.\d+)?\s*%", text)
            if not text[:m.start()].rstrip().endswith("=")]


def test_every_result_percentage_of_the_readme_carries_a_reference():
    text = _sections((dn.ROOT / "README.md").read_text(encoding="utf-8"))
    assert bare_percentages("held 38-40 % and 90.1<!-- = x --> %, coverage = 95 %") == \
        ["40 %"]
    assert not bare_percentages(text), f"result percentages without a reference: " \
        f"{bare_percentages(text)}"


def test_a_wrong_or_unresolvable_number_is_reported(tmp_path):
    T = 'doc=docs/testing.md "table=What the built-in trackers give"'
    cv = f'{T} "col=mean NEES" where=plan=s_turns,model=cv'
    right = dn.resolve({"doc": "docs/testing.md", "table": "What the built-in trackers give",
                        "col": "mean NEES", "where": "plan=s_turns,model=cv"})
    doc = tmp_path / "x.md"
    doc.write_text(f"NEES `12.5 in code` {right + 1:.1f}<!-- = {cv} --> and "
                   f"{right - 0.2:.1f}<!-- = {cv} -->-{right:.1f}<!-- = {cv} --> and "
                   f"7<!-- = {T} col=nothing -->\n", encoding="utf-8")
    got = dn.check([doc])
    assert [r.quoted for r, _, _ in got] == [f"{right + 1:.1f}", f"{right - 0.2:.1f}",
                                             f"{right:.1f}", "7"]
    assert [bool(p) for _, _, p in got] == [True, True, False, True]
    assert "no column 'nothing'" in got[3][2]


def _command_table() -> dict:
    """docs/testing.md's table, by (plan, model), as printed there."""
    text = (dn.ROOT / "docs" / "testing.md").read_text(encoding="utf-8")
    df = next(df for h, df in dn.md_tables(text) if h.startswith("What the built-in"))
    return {(r["plan"].strip("`"), r["model"].strip("`")): r for r in df.to_dict("records")}


@pytest.mark.slow
def test_the_testing_doc_table_is_its_command_output():
    text = (dn.ROOT / "docs" / "testing.md").read_text(encoding="utf-8")
    after = text[text.index("The table comes from this command:"):]
    cmd = re.search(r"```bash\n(.*?)```", after, re.S).group(1)
    p = subprocess.run(["bash", "-c", cmd.replace("python3", sys.executable, 1)],
                       capture_output=True, text=True, timeout=1200, cwd=dn.ROOT)
    assert p.returncode == 0, p.stderr
    table = _command_table()
    for line in p.stdout.strip().splitlines():
        m = re.match(r"(\S+) (\S+) (\S+) (\S+) (\{.*\}) (\S+) (\S+)$", line)
        assert m, line
        plan, model, nees, nis, status, outage, inside = m.groups()
        row = table[(plan, model)]
        status = eval(status, {})          # the command prints a dict literal
        for col, value in (("mean NEES", nees), ("mean NIS", nis), ("outage", outage),
                           ("inside ball", inside)):
            ref = dn.Reference("docs/testing.md", 0, row[col], {})
            assert ref.matches(float(value)), (plan, model, col, row[col], value)
        assert int(row["AN-only"]) == status.get("an_only", 0), (plan, model)
        assert f"held in {status.get('optimal', 0)} `optimal`" in row["C4"], (plan, model)
