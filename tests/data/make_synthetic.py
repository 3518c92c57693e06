"""Regenerate the synthetic telemetry logs in tests/data/ (deterministic, no JSBSim).

    python3 tests/data/make_synthetic.py

- synthetic_straight.tlog   our recorder, constant velocity, 10 Hz, 92 s
- synthetic_turn.tlog       our recorder, level coordinated turn (R 150 m, 20 m/s), 10 Hz, 92 s
- ardupilot_copter.tlog     ArduPilot-multicopter style: GLOBAL_POSITION_INT only at
                            irregular 1-4 Hz, figure eight about CMAC, with SYS_STATUS,
                            VFR_HUD, RC_CHANNELS and a ground-station HEARTBEAT (sysid 255)
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from isjc_cosim.frames import LocalFrame
from isjc_cosim.mavlink import synthetic as syn
from isjc_cosim.scenario import Scenario

HERE = Path(__file__).resolve().parent
SEED = 2026


def scenario_frame() -> LocalFrame:
    return Scenario().geometry.frame()


def main(out: Path = HERE) -> None:
    frame = scenario_frame()
    syn.write_tlog(out / "synthetic_straight.tlog", frame, syn.constant_velocity().states(92.0, 10.0))
    syn.write_tlog(out / "synthetic_turn.tlog", frame, syn.coordinated_turn().states(92.0, 10.0))
    syn.write_ardupilot_style(out / "ardupilot_copter.tlog", rng=np.random.default_rng(SEED))
    for f in sorted(out.glob("*.tlog")):
        print(f"{f.name:28s} {f.stat().st_size:8d} bytes")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else HERE)
