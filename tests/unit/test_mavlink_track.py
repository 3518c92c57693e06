"""TruthTrack: cubic Hermite interpolation, consistency of position and velocity, spans."""

from __future__ import annotations

import numpy as np
import pytest

from isjc_cosim.errors import SourceError
from isjc_cosim.mavlink import TruthTrack


def _cubic(t):
    c = np.array([[1.0, -2.0, 3.0], [4.0, 0.5, -1.0], [-0.3, 0.2, 0.1], [0.02, -0.01, 0.005]])
    p = c[0] + c[1] * t[:, None] + c[2] * t[:, None] ** 2 + c[3] * t[:, None] ** 3
    v = c[1] + 2 * c[2] * t[:, None] + 3 * c[3] * t[:, None] ** 2
    return p, v


def _track(frame, t, p, v, **kw):
    return TruthTrack(t, p, v, frame, **kw)


def test_hermite_reproduces_cubics_on_irregular_samples(scenario_frame):
    rng = np.random.default_rng(5)
    t = np.cumsum(rng.uniform(0.25, 1.0, 40))
    p, v = _cubic(t)
    tr = _track(scenario_frame, t, p, v)
    ts = np.linspace(t[0], t[-1], 2001)
    P, V = tr.sample(ts)
    Pt, Vt = _cubic(ts)
    assert np.max(np.abs(P - Pt)) < 1e-9 * np.max(np.abs(Pt)) + 1e-9
    assert np.max(np.abs(V - Vt)) < 1e-9 * np.max(np.abs(Vt)) + 1e-9


def test_passes_through_samples_and_is_c1_at_knots(scenario_frame):
    rng = np.random.default_rng(6)
    t = np.cumsum(rng.uniform(0.25, 1.0, 30))
    p, v = rng.normal(size=(30, 3)) * 50, rng.normal(size=(30, 3)) * 5  # arbitrary data
    tr = _track(scenario_frame, t, p, v)
    for k in range(1, 29):
        s = tr.at(t[k])
        assert np.allclose(s.pos_enu, p[k], atol=1e-9) and np.allclose(s.vel_enu, v[k], atol=1e-9)
        pos, vel = tr.sample([t[k] - 1e-9, t[k] + 1e-9])  # left and right limits agree
        assert np.allclose(pos[0], pos[1], atol=1e-6) and np.allclose(vel[0], vel[1], atol=1e-3)


def test_velocity_is_the_derivative_of_position(scenario_frame):
    rng = np.random.default_rng(7)
    t = np.cumsum(rng.uniform(0.25, 1.0, 30))
    p, v = rng.normal(size=(30, 3)) * 50, rng.normal(size=(30, 3)) * 5
    tr = _track(scenario_frame, t, p, v)
    h = 1e-4
    ts = rng.uniform(t[0] + h, t[-1] - h, 300)
    (pp, _), (pm, _) = tr.sample(ts + h), tr.sample(ts - h)
    _, vel = tr.sample(ts)
    # central difference error is O(h^2 |p'''|); |p'''| <~ 6 |dp| / dt^3 here
    assert np.max(np.abs((pp - pm) / (2 * h) - vel)) < 1e-3


def test_refuses_outside_span_and_inside_gaps(scenario_frame):
    t = np.array([0.0, 1.0, 2.0, 10.0, 11.0])
    p = np.zeros((5, 3))
    tr = _track(scenario_frame, t, p, np.zeros((5, 3)), gaps=[(2.0, 10.0)])
    assert tr.t0 == 0.0 and tr.duration == 11.0 and tr.t_end == 11.0
    assert tr.covers(1.5) and tr.covers(2.0) and tr.covers(10.0)
    assert not tr.covers(5.0) and not tr.covers(-0.1) and not tr.covers(11.5)
    with pytest.raises(SourceError, match="gap"):
        tr.at(5.0)
    with pytest.raises(SourceError, match="outside"):
        tr.at(11.5)
    tr.at(11.0)


def test_bad_arrays_are_source_errors(scenario_frame):
    with pytest.raises(SourceError):
        _track(scenario_frame, [0.0, 0.0], np.zeros((2, 3)), np.zeros((2, 3)))
    with pytest.raises(SourceError):
        _track(scenario_frame, [0.0, 1.0], np.zeros((3, 3)), np.zeros((2, 3)))


def test_geodetic_and_shift(scenario_frame):
    t = np.array([0.0, 1.0])
    p = np.array([[100.0, 200.0, 50.0], [110.0, 200.0, 50.0]])
    v = np.array([[10.0, 0, 0], [10.0, 0, 0]])
    tr = _track(scenario_frame, t, p, v)
    s = tr.at(0.5)
    assert np.allclose(scenario_frame.geodetic_to_enu(s.lat_deg, s.lon_deg, s.alt_msl_m), s.pos_enu, atol=1e-6)
    moved = tr.shifted([1.0, -2.0, 3.0])
    assert np.allclose(moved.at(0.5).pos_enu - s.pos_enu, [1.0, -2.0, 3.0])
