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
            "scheduled": results.format_scheduled(range(k)), "n_secure_true": k,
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
