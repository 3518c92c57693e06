"""Every dotted ``isjc_cosim...`` path the docs name (docs/*.md, README.md) resolves to a
module, a class, a function or a field, so that docs/model.md's map from equation to
function and docs/architecture.md's module names follow the code when it moves."""

from __future__ import annotations

import dataclasses
import importlib
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PATH = re.compile(r"`~?(isjc_cosim(?:\.[A-Za-z_][A-Za-z0-9_]*)+)")


def _resolves(path: str) -> bool:
    parts = path.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
            break
        except ImportError:
            continue
    for name in parts[i:]:
        if hasattr(obj, name):
            obj = getattr(obj, name)
        elif dataclasses.is_dataclass(obj) and name in {f.name for f in dataclasses.fields(obj)}:
            return True            # a field without a class-level default
        else:
            return False
    return True


def test_every_documented_path_resolves():
    docs = sorted((ROOT / "docs").glob("*.md")) + [ROOT / "README.md"]
    named = {(p.relative_to(ROOT).as_posix(), m) for p in docs
             for m in PATH.findall(p.read_text(encoding="utf-8"))}
    assert len(named) > 50          # the equation map alone names more
    missing = sorted(f"{doc}: {path}" for doc, path in named if not _resolves(path))
    assert not missing, "\n".join(missing)
