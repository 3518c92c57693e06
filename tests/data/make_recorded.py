"""Regenerate the JSBSim-flown telemetry logs in tests/data/ from the library plans.

    python3 tests/data/make_recorded.py [OUT_DIR]

Each plan is flown by ``isjc_cosim.flight.fly.fly`` in the default scenario (paper
geometry, no wind, no turbulence), 92 s at 10 Hz, and recorded with
:class:`isjc_cosim.mavlink.TelemetryRecorder` (the same bytes as ``isjc-cosim fly PLAN
--out FILE``).  Lockstep and unseeded-noise-free, so the files are byte-identical on
every run with the same JSBSim and aircraft.
"""

from __future__ import annotations

import sys
from pathlib import Path

from isjc_cosim.flight.fly import fly
from isjc_cosim.mavlink import TelemetryRecorder
from isjc_cosim.scenario import Scenario

HERE = Path(__file__).resolve().parent
PLANS = ("straight", "s_turns", "paper_intercept")
DURATION_S, RATE_HZ = 92.0, 10.0


def record(plan: str, out: Path, scenario: Scenario | None = None) -> Path:
    sc = scenario or Scenario()
    path = out / f"{plan}.tlog"
    with TelemetryRecorder(sc.geometry.frame(), tlog_path=path) as rec:
        for state in fly(plan, scenario=sc, duration_s=DURATION_S, rate_hz=RATE_HZ):
            rec.record(state)
    return path


def main(out: Path = HERE) -> None:
    for plan in PLANS:
        path = record(plan, out)
        print(f"{path.name:24s} {path.stat().st_size:8d} bytes")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else HERE)
