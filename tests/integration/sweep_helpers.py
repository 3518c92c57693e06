"""Fake run functions for the sweep-machinery tests (no physics: they only exercise
the executors and the store).  Each is a deterministic function of the run's spec."""

from __future__ import annotations

import time

import numpy as np

from isjc_cosim import results


def fake_run(spec):
    """Slot rows drawn from a generator seeded by the spec's seed and allocation values."""
    sc = spec.scenario
    mse, scheme = float(sc["allocation"]["mse_max"]), sc["allocation"]["scheme"]
    rng = np.random.default_rng([spec.seed, int(mse * 1000), scheme == "isjc"])
    n = sc["system"]["n_slots"]
    rows = []
    for i in range(n):
        v = rng.normal(size=12)
        k = int(rng.integers(0, 11))
        rows.append({
            "scheme": scheme, "mse_max": mse, "seed": spec.seed,
            "flightplan": sc["eve"]["flightplan"], "slot": i + 1, "t_s": float(i),
            **{f"true_{c}": v[j] for j, c in enumerate(("x", "y", "z", "vx", "vy", "vz"))},
            **{f"est_{c}": v[6 + j] for j, c in enumerate(("x", "y", "z", "vx", "vy", "vz"))},
            "pred_mse": mse * rng.random(), "post_mse": rng.random(), "sq_err": rng.random(),
            "nees": 6 * rng.random(), "nis": 4 * rng.random(), "n_scheduled": k,
            "scheduled": results.format_scheduled(range(k)), "n_secure_true": k, "n_leaking": 0,
            "max_true_leakage": 0.0, "min_true_rate": 5.0, "p_info_w": 0.5, "p_an_w": 0.5,
            "sensing_snr_db": -10.0, "solve_s": 0.01, "status": "optimal",
        })
    slots = results.slots_frame(rows)
    return slots, results.summarise(slots, wall_s=0.0)


def slow_fake_run(spec):
    time.sleep(0.4)
    return fake_run(spec)


def flaky_run(spec):
    """Fails for MSE_max = 14 (a stand-in for a crashing run), else ``fake_run``."""
    if spec.scenario["allocation"]["mse_max"] == 14:
        raise ValueError("boom")
    return fake_run(spec)


# --------------------------------------------------------------------------- flight caching

#: Pause between recorded states of a synthetic flight [s]: makes caching take long
#: enough that a kill can land while the ``.part`` file is being written.
CACHE_PAUSE_S = 0.02


def _synthetic_record_flight(sc, tlog_path, *, duration_s, mavlink_out=None):
    """Stand-in for JSBSim: a straight flight, seeded by the scenario seed, recorded
    slowly through the real :class:`TelemetryRecorder` (so a kill leaves ``.part``)."""
    from isjc_cosim.mavlink import TelemetryRecorder
    from isjc_cosim.synthetic import trajectories

    rng = np.random.default_rng(sc.seed)
    traj = trajectories.constant_velocity(p0=tuple(rng.uniform(-300, 300, 3) + [0, 0, 400]),
                                          v=tuple(rng.uniform(-10, 10, 3)))
    states = traj.states(duration_s, 5.0)
    with TelemetryRecorder(sc.geometry.frame(), tlog_path=tlog_path) as rec:
        for st in states:
            rec.record(st)
            time.sleep(CACHE_PAUSE_S)
    return states


def caching_run(spec):
    """``fake_run`` whose rows also carry the truth read back from a flight cached by
    :func:`isjc_cosim.engine.flights.cached_flight` in the sweep's ``flights/`` (a corrupt or
    half-written cache would change the rows)."""
    from unittest import mock

    from isjc_cosim.engine import flights, sources

    sc = spec.build_scenario()
    dur = flights.flight_duration(sc, sc.system.n_slots)
    with mock.patch.object(flights, "record_flight", _synthetic_record_flight):
        path = flights.cached_flight(sc, spec.cache_dir, duration_s=dur)
    track = sources.read_source(path, sc)
    slots, _ = fake_run(spec)
    for i in range(len(slots)):
        p = track.at(track.t0 + i * sc.system.slot_s).state
        for j, c in enumerate(("true_x", "true_y", "true_z", "true_vx", "true_vy", "true_vz")):
            slots.loc[i, c] = float(p[j])
    return slots, results.summarise(slots, wall_s=0.0)
