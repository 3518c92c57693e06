"""CI runs the very commands README.md gives a new user, word for word."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _readme_commands() -> list[str]:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text.split("## On a fresh machine", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"^(python3 -m pip install .+)$", section, re.M)


def test_ci_runs_the_readmes_two_commands_in_a_fresh_venv():
    readme = _readme_commands()
    assert len(readme) == 2 and "pytest" in readme[1]
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    lines = [ln.strip() for ln in ci.splitlines() if not ln.lstrip().startswith("#")]
    # each README command is a line of its own, run as written (only a stop on failure added)
    for cmd in readme:
        assert cmd in lines or f"{cmd} || exit 1" in lines, cmd
    venv = next(i for i, ln in enumerate(lines) if "python3 -m venv" in ln)
    first = next(i for i, ln in enumerate(lines) if ln.startswith(readme[0]))
    assert venv < first                       # inside the venv, which inherits nothing
    assert not any("--system-site-packages" in ln for ln in lines[:first])
