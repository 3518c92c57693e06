"""Start-up of ``isjc-cosim run``: a run without figures never imports matplotlib or
scipy.stats (about 2 s of every run's start-up), and ``--no-figures`` writes no
``figures/`` folder while everything else a run writes is there."""

from __future__ import annotations

import json
import subprocess
import sys

from isjc_cosim.resources import RECORDED_DIR

PROG = """
import json, sys
from isjc_cosim.cli import main
rc = main(["run", "--eve-source", sys.argv[1], "--slots", "3", "--no-progress",
           "--no-figures", "--out", sys.argv[2]])
print(json.dumps({"rc": rc, "loaded": sorted(m for m in ("matplotlib", "matplotlib.pyplot",
                  "scipy.stats", "isjc_cosim.plots") if m in sys.modules)}))
"""


def test_run_without_figures_imports_no_plotting_or_statistics(tmp_path):
    out = tmp_path / "run"
    res = subprocess.run([sys.executable, "-c", PROG, str(RECORDED_DIR / "straight.tlog"),
                          str(out)], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    got = json.loads(res.stdout.strip().splitlines()[-1])
    assert got == {"rc": 0, "loaded": []}
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == [
        "slots.parquet", "summary.json", "telemetry.tlog"]
    assert json.loads((out / "summary.json").read_text())["slots"] == 3
