"""A tracker's contract is a state and a covariance; an allocator's answer is checked.

The slot loop derives everything channel-side of a ``Prediction(x=..., c_pred=...)``
(eqs. 7, 12, 14 and C3's bound) with the same code and the same seeded draws as the
built-in trackers, so a tracker that hands over only the built-in's state and covariance
must give the built-in run bit for bit.  Bad answers from either plug-in end in one
InputError naming the field.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest

import isjc_cosim as ic
from isjc_cosim.engine.sources import read_source
from isjc_cosim.resources import RECORDED_DIR

TIMING = ["solve_s"]


@pytest.fixture(scope="module")
def case():
    sc = ic.Scenario()
    return sc, read_source(RECORDED_DIR / "paper_intercept.tlog", sc)


class StateOnly:
    """The built-in tracker, handing the loop nothing but x and C."""

    def __init__(self, scenario):
        self.inner = ic.build_tracker(scenario)
        self.model = self.inner.model

    def initialise(self, beta, snr):
        return self.inner.initialise(beta, snr)

    def predict(self):
        p = self.inner.predict()
        return ic.Prediction(x=p.x, c_pred=p.c_pred)

    def update(self, beta, snr):
        return self.inner.update(beta, snr)


def test_state_and_covariance_alone_give_the_built_in_run(case):
    sc, track = case
    ref, _ = ic.simulate(sc, track, n_slots=16).slots, None
    got = ic.simulate(sc, track, n_slots=16, tracker=StateOnly(sc)).slots
    assert ref["n_scheduled"].max() > 0                   # the allocator decided slots
    assert got["sigma_h2"].iloc[1:].gt(0).all()           # the loop derived C3's bound
    pd.testing.assert_frame_equal(got.drop(columns=TIMING), ref.drop(columns=TIMING),
                                  check_exact=True)


def test_derived_bound_follows_the_covariance(case):
    """Inflating C alone inflates the derived sigma_h^2 (the loop derives it from C)."""
    sc, _ = case
    side = ic.ChannelSide(sc, rng=np.random.default_rng(0))
    x = np.array([300.0, 200.0, 120.0, -10.0, 5.0, 0.0])
    c = np.diag([25.0, 25.0, 16.0, 4.0, 4.0, 1.0])
    s1 = side.complete(ic.Prediction(x=x, c_pred=c)).sigma_h2
    s4 = side.complete(ic.Prediction(x=x, c_pred=4.0 * c)).sigma_h2
    # small errors: ||dh||^2 is quadratic in the position error, so ~4x for 4x C
    assert 3.5 < s4 / s1 < 4.5
    kept = side.complete(ic.Prediction(x=x, c_pred=c, sigma_h2=7.0))
    assert kept.sigma_h2 == 7.0                            # a tracker's own value is kept


@pytest.mark.parametrize("field, value", [("x", np.zeros(5)), ("x", [np.nan] * 6),
                                          ("c_pred", np.eye(5)),
                                          ("c_pred", -np.eye(6)),
                                          ("c_pred", np.triu(np.ones((6, 6))))])
def test_a_bad_prediction_is_one_error_naming_the_field(case, field, value):
    sc, _ = case
    side = ic.ChannelSide(sc)
    good = {"x": np.array([300.0, 200.0, 120.0, 0, 0, 0]), "c_pred": np.eye(6)}
    with pytest.raises(ic.InputError, match=f"Prediction.{field}"):
        side.complete(ic.Prediction(**{**good, field: value}))


class Transposed:
    """The built-in allocator, with w_users handed back as (Nt, K)."""

    def __init__(self, scenario):
        self.inner = ic.SlotAllocator.from_scenario(scenario)

    def allocate(self, problem, rng):
        a = self.inner.allocate(problem, rng)
        return dataclasses.replace(a, w_users=a.w_users.T)


def test_a_wrongly_shaped_beamformer_is_one_error_naming_the_field(case):
    sc, track = case
    with pytest.raises(ic.InputError, match=r"Allocation\.w_users.*\(10, 16\)"):
        ic.simulate(sc, track, n_slots=3, allocator=Transposed(sc))


def test_measurement_model_inverts_its_own_echo():
    """g (eq. 8) then its inverse gives back the position and the radial speed."""
    sc = ic.Scenario()
    mm = ic.MeasurementModel.from_scenario(sc)
    assert [n for n, _ in mm.layout] == ["tau", "nu", "sin_theta", "cos_theta", "sin_phi"]
    rng = np.random.default_rng(1)
    for _ in range(20):
        alpha = np.r_[rng.uniform(-800, 800, 2), rng.uniform(20, 300), rng.normal(0, 15, 3)]
        fix = mm.invert(mm.h(alpha))
        assert np.allclose(fix.position, alpha[:3], atol=1e-6)
        u = (alpha[:3] - mm.q_b) / np.linalg.norm(alpha[:3] - mm.q_b)
        assert fix.radial_speed == pytest.approx(float(u @ alpha[3:]), abs=1e-9)
        R = mm.R(alpha, 100.0)
        d = np.sqrt(np.diag(R))
        assert R.shape == (5, 5) and np.linalg.matrix_rank(R / np.outer(d, d)) == 4
        assert np.allclose(mm.R(alpha, 200.0), R / 2)      # Q_beta = c_i / SNR
