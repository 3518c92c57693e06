"""The slot loop: causality, determinism, C4, and the run command's outputs.

The loop runs on truth tracks built here or recorded (MAVLink only);
``test_run_default_writes_every_output`` flies JSBSim through the real command.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from isjc_cosim import cosim, results
from isjc_cosim.mavlink import TruthTrack, read_truth
from isjc_cosim.scenario import Scenario
from tests.cli_helpers import cli

TIMING = ["solve_s"]


def _track(n=10, turn_from=None, t0=3.0):
    """A 23 m/s leg towards the users at 120 m, 250 m out; from ``turn_from`` s on, a
    hard turn (8 m/s^2 to the north)."""
    sc = Scenario()
    t = t0 + np.arange(0.0, n + 0.01, 0.1)
    pos = np.zeros((len(t), 3))
    vel = np.zeros((len(t), 3))
    v = np.array([16.8, -15.7, 0.0])
    for i, ti in enumerate(t - t0):
        pos[i] = np.array([-200.0, 160.0, 120.0]) + v * ti
        vel[i] = v
        if turn_from is not None and ti > turn_from:
            dt = ti - turn_from
            pos[i, 1] += 0.5 * 8.0 * dt * dt
            vel[i, 1] += 8.0 * dt
    return TruthTrack(t, pos, vel, sc.geometry.frame(), source="synthetic")


def test_tracker_columns_and_a_users_tracker_in_the_loop():
    """The tracker columns: sigma_h^2 the allocator assumed, the true channel error and
    the inside flag agree; an IMM adds its mode probabilities; ``simulate(tracker=...)``
    drives any :class:`Tracker` through the same loop."""
    from isjc_cosim.isjc.physics.channel import channel_vector
    from isjc_cosim.isjc.tracking.factory import build_tracker
    sc = Scenario().replace(**{"tracker.model": "imm"})
    a, sa = cosim.simulate(sc, _track(), n_slots=4)
    assert sa["tracker_model"] == "imm" and (a["tracker_model"] == "imm").all()
    modes = [f"mode_prob_{m}" for m in sc.tracker.imm_models.split(",")]
    # the mode probabilities come last but for the secrecy column, appended after them
    assert list(a.columns[-len(modes) - 1:]) == modes + list(results.SECRECY_COLUMNS)
    assert np.allclose(a[modes].sum(axis=1), 1.0)
    rest = a.iloc[1:]
    assert pd.isna(a["inside_bound"].iloc[0]) and np.isnan(a["sigma_h2"].iloc[0])
    assert ((rest["true_channel_err2"] <= rest["sigma_h2"]) == rest["inside_bound"]).all()
    s = sc.system
    q_b = np.array(sc.geometry.iuav_enu)

    class Recording:
        """Wraps a built-in tracker and records its predictions (a user's tracker)."""
        model = "recorded-imm"

        def __init__(self):
            self.inner, self.preds = build_tracker(sc, rng=cosim._rng(sc.seed, 4)), []

        def initialise(self, beta, snr):
            return self.inner.initialise(beta, snr)

        def predict(self):
            self.preds.append(self.inner.predict())
            return self.preds[-1]

        def update(self, beta, snr):
            return self.inner.update(beta, snr)

    rec = Recording()
    b, sb = cosim.simulate(sc, _track(), n_slots=4, tracker=rec)
    assert sb["tracker_model"] == "recorded-imm"
    pd.testing.assert_frame_equal(a.drop(columns=TIMING + ["tracker_model"]),
                                  b.drop(columns=TIMING + ["tracker_model"]))
    h_true = channel_vector(q_b, b[["true_x", "true_y", "true_z"]].to_numpy()[1:], s.beta0,
                            s.tx_array)
    err2 = np.sum(np.abs(h_true - np.array([p.h_be_hat for p in rec.preds])) ** 2, axis=1)
    assert np.allclose(err2, b["true_channel_err2"].iloc[1:])


def test_allocation_is_causal():
    """Changing the truth from slot k on changes nothing the I-UAV decided for slot k
    (it used only estimates up to k-1) and nothing before k."""
    sc = Scenario()
    a, _ = cosim.simulate(sc, _track(), n_slots=6)
    b, _ = cosim.simulate(sc, _track(turn_from=4.5), n_slots=6)
    k = 6                                          # slot 6 at t0 + 5 s: first changed truth
    assert np.allclose(a.loc[:k - 2, "true_y"], b.loc[:k - 2, "true_y"])
    assert not np.isclose(a.loc[k - 1, "true_y"], b.loc[k - 1, "true_y"])
    decided = ["n_scheduled", "scheduled", "p_info_w", "p_an_w", "pred_mse", "status"]
    pd.testing.assert_frame_equal(a.loc[:k - 1, decided], b.loc[:k - 1, decided])
    pd.testing.assert_frame_equal(a.drop(columns=TIMING).loc[:k - 2],
                                  b.drop(columns=TIMING).loc[:k - 2])
    assert not np.isclose(a.loc[k - 1, "est_y"], b.loc[k - 1, "est_y"])   # the echo saw it


def test_loop_is_deterministic_and_meets_c4():
    sc = Scenario().replace(**{"seed": 5})
    a, sa = cosim.simulate(sc, _track(), n_slots=5, flightplan="synthetic")
    b, sb = cosim.simulate(sc, _track(), n_slots=5, flightplan="synthetic")
    pd.testing.assert_frame_equal(a.drop(columns=TIMING), b.drop(columns=TIMING))
    c, _ = cosim.simulate(sc.replace(seed=6), _track(), n_slots=2)
    assert not np.allclose(a["est_x"][:2], c["est_x"])          # the seed reaches the noise
    assert tuple(a.columns) == (results.SLOT_COLUMNS + results.TRACKER_COLUMNS
                                  + results.C4_COLUMNS + results.SECRECY_COLUMNS)
    assert tuple(sa) == results.SUMMARY_KEYS and sa["tracker_model"] == "cv"
    assert a["slot"].tolist() == list(range(1, 6))
    assert (a["n_scheduled"] > 0).any()                           # the allocator was exercised
    assert np.allclose(np.diff(a["t_s"]), sc.system.slot_s)
    assert set(a["status"]) <= set(results.STATUSES)
    assert a.loc[0, "status"] == "an_only" and a.loc[0, "n_scheduled"] == 0
    served = a[a["n_scheduled"] > 0]
    assert (served["pred_mse"] <= served["mse_max"] + 1e-6).all()       # C4
    assert (a["n_secure_true"] <= a["n_scheduled"]).all()
    assert (a["p_info_w"] + a["p_an_w"] <= sc.system.p_max_w * (1 + 1e-6)).all()   # C1
    for r in a.itertuples():
        assert len(results.parse_scheduled(r.scheduled)) == r.n_scheduled
    # the truth columns are the track at the slot instants
    tr = _track()
    pos, vel = tr.sample(a["t_s"].to_numpy())
    assert np.allclose(a[["true_x", "true_y", "true_z"]], pos)
    assert np.allclose(a[["true_vx", "true_vy", "true_vz"]], vel)


def test_separate_scheme_runs():
    sc = Scenario().replace(**{"allocation.scheme": "separate"})
    s, summ = cosim.simulate(sc, _track(), n_slots=5)
    assert (s["scheme"] == "separate").all() and summ["scheme"] == "separate"
    assert np.isfinite(s["sq_err"]).all()


def test_run_default_writes_every_output(tmp_path):
    """``isjc-cosim run`` (paper defaults; 8 slots for speed) writes every output of docs/usage.md."""
    out = tmp_path / "run"
    p = cli("run", "--slots", "8", "--out", str(out))
    assert p.returncode == 0, p.stderr
    assert "MSE_max 14" in p.stdout and "scheduled" in p.stdout
    slots = pd.read_parquet(out / "slots.parquet")
    assert tuple(slots.columns) == (results.SLOT_COLUMNS + results.TRACKER_COLUMNS
                                  + results.C4_COLUMNS + results.SECRECY_COLUMNS)
    assert len(slots) == 8
    assert (slots["flightplan"] == "paper_intercept").all() and (slots["scheme"] == "isjc").all()
    summary = json.loads((out / "summary.json").read_text())
    assert tuple(summary) == results.SUMMARY_KEYS and summary["slots"] == 8
    assert summary["mse_max"] == 14.0
    track = read_truth(out / "telemetry.tlog", Scenario().geometry.frame())
    assert track.duration >= 7.0
    pos, _ = track.sample(slots["t_s"].to_numpy())
    assert np.allclose(slots[["true_x", "true_y", "true_z"]], pos)   # the truth is the tlog's
    figs = sorted(f.name for f in (out / "figures").iterdir())
    assert figs == ["scene.png", "scene.svg", "slots.png", "slots.svg"]
    assert not [f for f in tmp_path.iterdir() if f.name != "run"]    # no staging left


def test_run_on_a_recorded_tlog(tmp_path, recorded_tlog):
    src = recorded_tlog("synthetic_turn")
    track = read_truth(src, Scenario().geometry.frame())
    out = tmp_path / "r"
    p = cli("run", "--eve-source", str(src), "--slots", "4", "--out", str(out), "--seed", "2")
    assert p.returncode == 0, p.stderr
    slots = pd.read_parquet(out / "slots.parquet")
    assert len(slots) == 4 and (slots["seed"] == 2).all()
    assert (slots["flightplan"] == "synthetic_turn").all()
    assert (out / "telemetry.tlog").read_bytes() == src.read_bytes()
    too_many = int(track.duration) + 5
    bad = tmp_path / "bad"
    p = cli("run", "--eve-source", str(src), "--slots", str(too_many), "--out", str(bad))
    assert p.returncode == 2 and "slots" in p.stderr and "Traceback" not in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1
    assert not bad.exists() and sorted(f.name for f in tmp_path.iterdir()) == ["r"]


def test_live_mode_paces_slots_to_the_wall_clock(tmp_path):
    """--realtime: slot n starts (n-1) delta after slot 1; lockstep does not wait."""
    import time
    sc = Scenario().replace(**{"system.slot_s": 0.3})
    starts = []
    t0 = time.monotonic()
    cosim.simulate(sc, _track(n=2), n_slots=4, realtime=True,
                   on_slot=lambda n, row: starts.append(time.monotonic() - t0))
    assert starts[-1] >= 3 * 0.3 - 0.01
    starts.clear()
    t0 = time.monotonic()
    s, _ = cosim.simulate(sc, _track(n=2), n_slots=4,
                          on_slot=lambda n, row: starts.append(time.monotonic() - t0))
    assert np.allclose(np.diff(s["t_s"]), 0.3)


def test_calibrated_bound_is_causal_and_sees_no_truth():
    """With the ``calibrated`` bound, changing the truth from slot k on changes nothing the
    allocator saw up to slot k (its prediction is made from posteriors up to k-1): every
    slot problem up to k is identical, field by field.  The perturbed echo then moves the
    calibration (slot k's miss proxy and later inflations), so the test can fail."""
    import dataclasses

    from isjc_cosim.isjc.allocation.allocator import SlotAllocator
    from isjc_cosim.isjc.tracking.coverage import CALIBRATION_COLUMNS
    sc = Scenario().replace(**{"tracker.uncertainty_bound": "calibrated"})

    class Seeing:
        """The built-in allocator, recording every problem it is given."""

        def __init__(self):
            self.inner, self.seen = SlotAllocator.from_scenario(sc), []

        def allocate(self, problem, rng):
            self.seen.append(problem)
            return self.inner.allocate(problem, rng)

    k, n = 6, 8                                    # slot 6 at t0 + 5 s: first changed truth
    runs = []
    for track in (_track(n=8), _track(n=8, turn_from=4.5)):
        seeing = Seeing()
        slots, summary = cosim.simulate(sc, track, n_slots=n, allocator=seeing)
        runs.append((slots, summary, seeing.seen))
    (a, sa, pa), (b, sb, pb) = runs
    tail = list(CALIBRATION_COLUMNS) + list(results.SECRECY_COLUMNS)
    assert list(a.columns[-len(tail):]) == tail
    assert not np.isclose(a.loc[k - 1, "true_y"], b.loc[k - 1, "true_y"])
    for slot in range(2, k + 1):                   # slot problems 2..k
        for f in dataclasses.fields(pa[slot - 2]):
            x, y = getattr(pa[slot - 2], f.name), getattr(pb[slot - 2], f.name)
            if isinstance(x, np.ndarray):
                assert np.array_equal(x, y), (slot, f.name)
            else:
                assert x == y, (slot, f.name)
    state = ["sigma_h2", "bound_inflation", "bound_innovation", "bound_conformal"]
    pd.testing.assert_frame_equal(a.loc[:k - 1, state], b.loc[:k - 1, state])
    # the truth did reach the echo, hence the calibration, after slot k's allocation
    after = ["bound_miss_proxy", "bound_inflation", "sigma_h2"]
    assert not np.allclose(a.loc[k - 1:, after].to_numpy(float),
                           b.loc[k - 1:, after].to_numpy(float), equal_nan=True)
    assert 0.0 <= sa["ball_coverage"] <= 1.0
    assert sa["ball_coverage"] == pytest.approx(a["inside_bound"].iloc[1:].astype(bool).mean())


def test_calibrated_bound_serves_a_users_tracker_like_the_built_in():
    """A user's tracker that answers only ``Prediction(x, c_pred)`` gets the same
    calibrated bound, hence the same slots, as the built-in tracker it wraps."""
    from isjc_cosim.isjc.interfaces import Prediction
    from isjc_cosim.isjc.tracking.factory import build_tracker
    sc = Scenario().replace(**{"tracker.uncertainty_bound": "calibrated"})

    class Minimal:
        model = "minimal"

        def __init__(self):
            self.inner = build_tracker(sc, rng=cosim._rng(sc.seed, 4))

        def initialise(self, beta, snr):
            return self.inner.initialise(beta, snr)

        def predict(self):
            p = self.inner.predict()
            return Prediction(x=p.x, c_pred=p.c_pred)

        def update(self, beta, snr):
            return self.inner.update(beta, snr)

    track = _track(turn_from=2.0)
    a, _ = cosim.simulate(sc, track, n_slots=5)
    b, _ = cosim.simulate(sc, track, n_slots=5, tracker=Minimal())
    pd.testing.assert_frame_equal(a.drop(columns=TIMING + ["tracker_model"]),
                                  b.drop(columns=TIMING + ["tracker_model"]))
    assert (a["bound_inflation"].iloc[1:] >= 1.0).all()
