"""constraints.txt pins what the published pages were made with.

Every dependency the project declares is pinned, and every package version a page names
(its Software line, and the sweep's own record beside committed tables) is the pinned one,
so ``pip install -c constraints.txt`` installs what made the pages.
"""

from __future__ import annotations

import json
import re
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _norm(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def _pins() -> dict[str, str]:
    out = {}
    for line in (ROOT / "constraints.txt").read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            name, _, ver = line.partition("==")
            assert ver, f"constraints.txt: {line!r} is not NAME==VERSION"
            out[_norm(name)] = ver
    return out


def _requirement_name(req: str) -> str:
    return _norm(re.match(r"[A-Za-z0-9_.-]+", req).group(0))


def test_every_declared_dependency_is_pinned():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    reqs = list(project["dependencies"])
    for extra in project.get("optional-dependencies", {}).values():
        reqs += extra
    pins = _pins()
    missing = sorted({_requirement_name(r) for r in reqs} - set(pins))
    assert not missing, f"constraints.txt lacks {missing}"


def test_pages_name_the_pinned_versions():
    pins = _pins()
    named = []
    for page in sorted((ROOT / "docs" / "results").glob("*/index.md")):
        m = re.search(r"^Software[^:]*: (.+)\.$", page.read_text(encoding="utf-8"), re.M)
        assert m, page
        for item in m.group(1).split(", "):
            name, _, ver = item.partition(" ")
            named.append((page.parent.name, _norm(name), ver))
    for timing in sorted((ROOT / "docs" / "results" / "studies").glob("*/timing.json")):
        for sess in json.loads(timing.read_text())["sessions"]:
            named += [(timing.parent.name, _norm(k), v) for k, v in sess["software"].items()]
    checked = [(page, n, v) for page, n, v in named if n in pins]
    assert len(checked) >= 9
    wrong = [(page, n, v, pins[n]) for page, n, v in checked if v != pins[n]]
    assert not wrong, wrong
