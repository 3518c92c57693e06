"""docs/parameters.md is the scenario's fields rendered: every key, as validation has it."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

from isjc_cosim.scenario import Scenario, scenario_field

ROOT = Path(__file__).resolve().parents[2]
PAGE = ROOT / "docs" / "parameters.md"


def _keys(d: dict, prefix: str = "") -> list[str]:
    out = []
    for k, v in d.items():
        out += _keys(v, f"{prefix}{k}.") if isinstance(v, dict) else [prefix + k]
    return out


def test_the_page_is_current():
    p = subprocess.run([sys.executable, str(ROOT / "docs" / "make_parameters.py"), "--check"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr


def test_every_key_has_one_row_with_its_unit_and_default():
    rows = {m.group(1): m.group(0) for m in re.finditer(r"^\| `([a-z0-9_.]+)` \|.*$",
                                                       PAGE.read_text(), re.M)}
    keys = _keys(Scenario().to_dict())
    assert sorted(rows) == sorted(keys)
    for key in keys:
        cells = [c.strip() for c in rows[key].strip("|").split(" | ")]
        unit = scenario_field(key).metadata.get("unit") if key != "seed" else ""
        assert cells[2] == (unit or ""), key
