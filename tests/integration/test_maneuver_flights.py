"""Every generated family flown in JSBSim over the 92 slots: its rows reached, its peak
lateral (speed: longitudinal) acceleration at the intensity asked for, inside the bank
limit.  The default suite flies one orbit (tests/unit/test_maneuvers.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from isjc_cosim.flight import maneuvers as m
from isjc_cosim.flight.fly import Flight
from isjc_cosim.scenario import Scenario

G0 = 9.80665
#: flown peak over G: the weave and turn within 10 %, the jink's roll overshoot (the
#: roll loop answering heading steps) up to 15 % over, measured in docs/calibration.md
BAND = {"weave": (0.9, 1.05), "turn": (0.95, 1.06), "jink": (1.0, 1.15), "speed": (0.9, 1.05)}
#: closest approach allowed: the mission's acceptance radius; the weave's L1 cuts its
#: dense 25 m polyline by up to ~23 m at 1 g (its 5 m radius is for sequencing)
MISS_M = {"weave": 25.0}


@pytest.mark.slow
@pytest.mark.parametrize("family", m.FAMILIES)
def test_flown_peak_tracks_the_intensity(family):
    levels = (0.025, 0.05, 0.1) if family == "speed" else (0.25, 0.5, 1.0)
    lo, hi = BAND[family]
    for g in levels:
        sc = Scenario().replace(**{"eve.family": family, "eve.intensity_g": g})
        fl = Flight(m.scenario_plan(sc), scenario=sc, duration_s=92.0)
        st = list(fl.states())
        t = np.array([s.t_s for s in st])
        v = np.array([s.vel_enu for s in st])[:, :2]
        a = np.gradient(v, t, axis=0)
        u = v / np.linalg.norm(v, axis=1, keepdims=True)
        along = np.abs((u * a).sum(1)) / G0
        across = np.abs(u[:, 0] * a[:, 1] - u[:, 1] * a[:, 0]) / G0
        peak = along.max() if family == "speed" else across.max()
        assert lo * g <= peak <= hi * g, (family, g, peak)
        assert max(abs(s.roll_rad) for s in st) <= math.radians(50.0 + 3.0)
        passes = fl.executor.waypoint_passes()
        assert passes and not [i for i, p in passes.items()
                               if p.miss_m > MISS_M.get(family, fl.mission.items[i].acceptance_m)]
