"""Sorties of a multi-flight log: takeoffs and landings against the flown truth, with the
barometer drifting on the ground; the automatic window and windows across gaps."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from isjc_cosim.errors import SourceError
from isjc_cosim.mavlink import TelemetryWarning, read_truth
from isjc_cosim.mavlink.sorties import LIFTOFF_HEIGHT_M, TAKEOFF_HEIGHT_M, find_sorties, window_text
from isjc_cosim.synthetic import telemetry as syn
from isjc_cosim.synthetic import trajectories as tj

BOOT = syn.VehicleLog().boot_offset_s
C = tj.CopterFlight
#: three sorties, the last the longest, each from its own spot; 40 s armed on the ground
#: before the first takeoff (arm_lead_s), while the barometer drifts up by 1.3 m
DAY = tj.SortieFlights((C(loops=1, ground_s=60.0, arm_lead_s=40.0, after_s=15.0),
                        C(loops=1, ground_s=20.0, after_s=10.0, height_m=30.0),
                        C(loops=2, ground_s=25.0, after_s=30.0)),
                       ((0.0, 0.0, 0.0), (30.0, 0.0, 0.0), (0.0, 30.0, 0.0)))


def drift(t):
    """1.3 m of barometer drift while armed before the first takeoff, then slow wander."""
    return 1.3 * min(1.0, max(0.0, (t - 20.0) / 40.0)) + 0.3 * math.sin(t / 37.0)


def _log(path, flight=DAY, **kw):
    syn.write_vehicle_log(path, [syn.VehicleLog(flight=flight, baro_drift_m=drift, **kw)],
                          rng=np.random.default_rng(11))
    return path


def _read(path, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TelemetryWarning)
        return read_truth(path, None, anchor="first-fix:0,0", **kw)


def _height(flight, t):
    return np.array([flight.pos_vel(x - BOOT)[0][2] for x in np.atleast_1d(t)])


@pytest.fixture(scope="module")
def day(tmp_path_factory):
    return _log(tmp_path_factory.mktemp("day") / "day.tlog")


@pytest.mark.parametrize("style", ["ardupilot", "px4"])
def test_every_sortie_is_found_between_its_takeoff_and_landing(tmp_path, day, style):
    tr = _read(day if style == "ardupilot" else _log(tmp_path / "day.tlog", style=style))
    truth = DAY.takeoffs_landings()
    assert len(tr.sorties) == len(truth)
    for s, (up, down), f in zip(tr.sorties, truth, DAY.flights):
        # inside the climb and the descent, never on the ground
        assert up < s.takeoff_s - BOOT < up + f.climb_s and down - f.climb_s < s.landing_s - BOOT < down
        assert _height(DAY, s.takeoff_s)[0] > 0.5 and _height(DAY, s.landing_s)[0] > 0.5
        # height above its ground level: the drift is followed, not taken for a climb
        assert s.height_m[0] > 0.5 and abs(s.height_m[1] - f.height_m) < 0.6
        assert s.gaps == () and s.ends == "landing" and s.starts == "takeoff"
    # the automatic window: the longest sortie, all of it airborne
    longest = max(tr.sorties, key=lambda s: s.duration_s)
    assert (tr.t0, tr.t_end) == (longest.takeoff_s, longest.landing_s)
    assert np.all(_height(DAY, tr.t) > 0.5)
    assert f"sortie {longest.index} of 3 (the longest gap-free one)" in tr.notes[0]


def test_each_sorties_window_is_exactly_its_samples(day):
    path = day
    every = _read(path, window="all")
    for s in every.sorties:
        tr = _read(path, window=s.window())
        assert (tr.t0, tr.t_end) == (s.takeoff_s, s.landing_s)
        inside = every.t[(every.t >= s.takeoff_s) & (every.t <= s.landing_s)]
        assert np.array_equal(tr.t, inside)


def test_the_longest_gap_free_part_is_chosen_and_a_window_across_a_gap_refused(tmp_path):
    # the long third sortie loses its link for 12 s in its middle: its parts are shorter
    # than the second sortie, which the automatic window then takes
    up, down = DAY.takeoffs_landings()[2]
    mid = 0.5 * (up + down)
    path = _log(tmp_path / "gap.tlog", silent=((mid - 6.0, mid + 6.0),))
    tr = _read(path)
    third = tr.sorties[2]
    assert len(third.gaps) == 1 and third.gaps[0][1] - third.gaps[0][0] > 12.0
    assert third.usable_s < tr.sorties[1].duration_s < third.duration_s
    assert (tr.t0, tr.t_end) == (tr.sorties[1].takeoff_s, tr.sorties[1].landing_s)
    a, b = third.gaps[0]
    with pytest.raises(SourceError) as err:
        read_truth(path, None, anchor="first-fix:0,0", window=f"{a - 20:.0f}:{b + 20:.0f}")
    msg = str(err.value)
    assert f"spans a gap with no position from {a:.1f} to {b:.1f} s" in msg
    # the nearest usable windows: both parts of the third sortie, pasteable as they are
    parts = [f"--eve-window {window_text(third.takeoff_s, a, third.edges[0], b)} (sortie 3",
             f"--eve-window {window_text(b, third.landing_s, a, third.edges[1])} (sortie 3"]
    assert all(p in msg for p in parts), msg
    for p in parts:
        tr = _read(path, window=p.split()[1])
        assert tr.gaps == [] and np.all(_height(DAY, tr.t) > 0.5)


def test_a_log_that_starts_and_ends_in_the_air():
    t = np.arange(0.0, 60.0, 0.5)
    alt = 300.0 + 40.0 + np.sin(t / 5.0)
    sorties, _ = find_sorties(t, alt, np.full(len(t), 15.0), home_alt_m=300.0)
    assert len(sorties) == 1
    s = sorties[0]
    assert (s.takeoff_s, s.landing_s, s.starts, s.ends) == (0.0, t[-1], "log start", "log end")
    assert s.ground_m == 300.0


def test_a_barometer_step_on_the_ground_is_no_sortie():
    t = np.arange(0.0, 120.0, 1.0)
    alt = 100.0 + np.where((t > 40) & (t < 50), TAKEOFF_HEIGHT_M - 0.2, 0.0)
    sorties, _ = find_sorties(t, alt, np.zeros(len(t)), home_alt_m=100.0)
    assert sorties == []
    # and a hop that climbs: one sortie, from the first sample above the liftoff height
    alt = 100.0 + np.clip(10.0 - np.abs(t - 60.0), 0.0, None)
    (s,), _ = find_sorties(t, alt, np.zeros(len(t)), home_alt_m=100.0)
    assert alt[t == s.takeoff_s] - 100.0 > LIFTOFF_HEIGHT_M >= alt[t == s.takeoff_s - 1] - 100.0


def test_disarmed_the_vehicle_does_not_fly():
    t = np.arange(0.0, 100.0, 1.0)
    alt = 100.0 + np.clip(20.0 - np.abs(t - 50.0), 0.0, None)        # carried up a hill
    sorties, signal = find_sorties(t, alt, np.zeros(len(t)), home_alt_m=100.0,
                                   armed=[(0.0, False), (80.0, True)])
    assert sorties == [] and "HEARTBEAT armed flag" in signal
