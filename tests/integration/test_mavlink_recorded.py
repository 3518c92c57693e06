"""The JSBSim-flown recordings shipped with the package (isjc_cosim/data/recorded/).

They are the truth the flight produced, carried through MAVLink: flying the plan again
gives the same bytes, and the track read back equals the flight's own states within
the float32 quantisation of LOCAL_POSITION_NED / ATTITUDE.
"""

from __future__ import annotations

import numpy as np
import pytest

from isjc_cosim.resources import FLIGHTPLAN_DIR, library_names
from isjc_cosim.testing import RECORDED_PLANS

PLANS = RECORDED_PLANS


def test_one_recording_per_library_plan():
    assert PLANS == tuple(library_names(FLIGHTPLAN_DIR, ".waypoints")) and len(PLANS) == 12


@pytest.mark.parametrize("plan", PLANS)
def test_recording_is_92_s_at_10_hz_and_kinematically_consistent(plan, recorded_track, recorded_tlog):
    tr = recorded_track(plan)
    assert recorded_tlog(plan).stat().st_size < 1_000_000
    assert len(tr) == 921 and tr.t0 == 0.0 and tr.duration == pytest.approx(92.0)
    assert np.allclose(np.diff(tr.t), 0.1, atol=1e-9) and tr.gaps == []
    # the reported velocities are the derivative of the reported positions: central
    # differences over 0.2 s differ by h^2/6 |jerk| (a few cm/s in the turns)
    fd = (tr.pos[2:] - tr.pos[:-2]) / (tr.t[2:] - tr.t[:-2])[:, None]
    assert np.max(np.abs(fd - tr.vel[1:-1])) < 0.1
    # and the interpolated track between samples stays consistent
    ts = np.linspace(0.05, 91.95, 777)
    h = 1e-3
    P, V = tr.sample(ts)
    fd2 = (tr.sample(ts + h)[0] - tr.sample(ts - h)[0]) / (2 * h)
    assert np.max(np.abs(fd2 - V)) < 1e-3


def _maker(recorded_tlog):
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "make_recorded", recorded_tlog("s_turns").parent / "make_recorded.py")
    make = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(make)
    return make


def test_a_fresh_flight_round_trips_through_its_tlog(tmp_path, recorded_tlog, scenario_frame):
    fly_mod = pytest.importorskip("isjc_cosim.flight.fly")
    from isjc_cosim.mavlink import read_truth
    from isjc_cosim.scenario import Scenario

    path = _maker(recorded_tlog).record("s_turns", tmp_path)
    states = list(fly_mod.fly("s_turns", scenario=Scenario(), duration_s=92.0, rate_hz=10.0))
    tr = read_truth(path, scenario_frame)
    P = np.array([s.pos_enu for s in states])
    V = np.array([s.vel_enu for s in states])
    assert np.allclose([s.t_s for s in states], tr.t, rtol=0, atol=0.5e-6)  # time_usec
    assert np.max(np.abs(P - tr.pos)) < 2.0 ** -23 * np.max(np.abs(P)) * 2  # float32
    assert np.max(np.abs(V - tr.vel)) < 2.0 ** -23 * np.max(np.abs(V)) * 2
    att = np.array([[s.roll_rad, s.pitch_rad, s.yaw_rad] for s in states])
    got = np.array([[x.roll_rad, x.pitch_rad, x.yaw_rad] for x in tr.states()])
    assert np.max(np.abs((att - got + np.pi) % (2 * np.pi) - np.pi)) < 1e-6


# A change of the flight side shows in any plan: three in the default suite, all with -m slow.
_CURRENT = [p if p in ("straight", "s_turns", "paper_intercept", "hover_dash") else
            pytest.param(p, marks=pytest.mark.slow) for p in PLANS]


@pytest.mark.parametrize("plan", _CURRENT)
def test_recorded_data_is_current(plan, tmp_path, recorded_tlog):
    """Fails when the flight side changed since the recordings were made: regenerate them."""
    pytest.importorskip("isjc_cosim.flight.fly")
    path = _maker(recorded_tlog).record(plan, tmp_path)
    assert path.read_bytes() == recorded_tlog(plan).read_bytes(), \
        f"{plan}.tlog is stale: run python3 isjc_cosim/data/recorded/make_recorded.py"
