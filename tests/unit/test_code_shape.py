"""The package's import graph: no import cycle, no library module importing the commands.

``benchmarks/code_shape.py`` prints the graph and exits 1 on either; a cycle hidden in a
function-level import counts too (the script reads every import statement), and so does a
package whose ``__init__`` imports a submodule that imports back (importing ``pkg.sub``
runs ``pkg/__init__.py`` first).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "code_shape.py"


def test_no_import_cycle_and_no_upward_arrow():
    p = subprocess.run([sys.executable, str(SCRIPT), "--top", "1"], capture_output=True,
                       text=True, timeout=120)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "import cycles (0):" in p.stdout and "upward arrows library -> app (0):" in p.stdout


def test_the_rule_sees_each_upward_arrow():
    """library -> engine, library -> app and engine -> app are arrows; the reverse are not."""
    import importlib.util
    spec = importlib.util.spec_from_file_location("code_shape", SCRIPT)
    shape = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(shape)
    graph = {"isjc_cosim.results": {"isjc_cosim.engine.store"},
             "isjc_cosim.plots": {"isjc_cosim.app.report"},
             "isjc_cosim.engine.sweep": {"isjc_cosim.cli", "isjc_cosim.results"},
             "isjc_cosim.app.run": {"isjc_cosim.engine.flights", "isjc_cosim.cosim"},
             "isjc_cosim.api": {"isjc_cosim.engine.sweep"}}
    assert shape.upward_arrows(graph) == [("isjc_cosim.engine.sweep", "isjc_cosim.cli"),
                                          ("isjc_cosim.plots", "isjc_cosim.app.report"),
                                          ("isjc_cosim.results", "isjc_cosim.engine.store")]
