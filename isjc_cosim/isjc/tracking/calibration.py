"""Offline calibration of the tracker's open parameters (docs/calibration.md).

Not used by the slot loop: these fits regenerate the documented defaults and the
calibration tables.

- :func:`c4_steady_state`, :func:`c4_power_table`: the covariance recursion (eqs. 11, 14)
  at a frozen geometry under the C4-binding policy, and the AN power it needs along a flight.
- :func:`track_fixed_beam`: tracking with a fixed MRT AN beam, the allocator's stand-in in
  tracking studies.
- :func:`representative_cases`, :func:`fit_gamma`, :func:`default_gamma`: the Monte-Carlo
  fit of gamma in sigma_h^2 = ||gamma^H C_e[n|n-1]||^2 (Sec. 3.3, ``tracker.gamma``).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import least_squares

from ...scenario import Scenario
from ...synthetic.trajectories import cv_trajectory, turn_trajectory
from ..physics.array import angles, upa_steering
from ..physics.channel import mf_snr_per_w, mrt_beam
from .motion import process_covariance, transition_matrix
from ..sensing.information import fisher_per_snr, posterior_covariance, required_snr
from ..sensing.measurement import SensingConstants
from ..sensing.radar import RadarSensor
from ..interfaces import channel_error_samples
from .factory import build_tracker


def c4_steady_state(scenario, q_e, v_e, mse_max: float, consts: SensingConstants | None = None,
                    n_slots: int = 40, p_cap_w: float | None = None) -> dict:
    """Covariance recursion (eqs. 11, 14) at a frozen geometry under the C4-binding policy.

    Each slot the sensing SNR is the smallest meeting C4, :func:`required_snr`, capped at
    the SNR of the whole power on a perfect beam (16 p_max kappa).  Returns the final
    slot's required SNR ``s_min``, the cap ``s_max``, the AN power a perfectly aimed MRT
    beam needs (``p_needed_w``), and Tr(C_pred), Tr(C_hat).  Used for the calibration of
    the ``paper`` set (docs/calibration.md).
    """
    consts = consts or SensingConstants.from_scenario(scenario)
    sy = scenario.system
    q_b = np.asarray(scenario.geometry.iuav_enu, float)
    x = np.concatenate([np.asarray(q_e, float), np.asarray(v_e, float)])
    F = transition_matrix(sy.slot_s)
    Q = process_covariance(sy.slot_s, scenario.tracker.accel_psd)
    J = fisher_per_snr(x, q_b, consts, scenario.sensing.fc_hz)
    _, _, d = angles(q_b, x[:3])
    m_t = int(sy.tx_array[0] * sy.tx_array[1])
    kappa = float(mf_snr_per_w(d, sy.beta0, sy.rcs_m2, sy.g_mf,
                               int(sy.rx_array[0] * sy.rx_array[1]), sy.sigma_b2_w))
    s_max = kappa * m_t * (sy.p_max_w if p_cap_w is None else p_cap_w)
    C = np.diag([100.0] * 3 + [900.0] * 3)
    s = 0.0
    for _ in range(n_slots):
        Cp = F @ C @ F.T + Q
        s = required_snr(Cp, J, mse_max)
        C = posterior_covariance(Cp, J, min(s, s_max))
    return {"s_min": s, "s_max": s_max, "p_needed_w": s / (kappa * m_t),
            "tr_pred": float(np.trace(Cp)), "tr_post": float(np.trace(C)), "range_m": float(d)}


def track_fixed_beam(scenario, truths, rng: np.random.Generator, *, p_an_w: float = 0.5,
                     consts: SensingConstants | None = None, keep_cov: bool = False) -> dict:
    """Track a truth sequence with an MRT AN beam of ``p_an_w`` on the predicted E-UAV.

    The stand-in for the allocator in tracking studies: slot 0 initialises from a
    measurement with the beam on the true direction (acquisition), later slots aim at
    alpha_hat[n|n-1].  Returns per-slot arrays: t, x, x_true, sq_err, nees, nis, snr,
    post_mse, pred_mse (and x_pred, c_pred, P with ``keep_cov``; ``mode_prob`` for an
    IMM).  The tracker is the scenario's (:func:`build_tracker`).
    """
    sensor = RadarSensor(scenario, consts)
    trk = build_tracker(scenario, sensor.consts, rng=np.random.default_rng(rng.integers(2**63)))
    rows = {k: [] for k in ("t", "x", "x_true", "sq_err", "nees", "nis", "snr", "post_mse",
                            "pred_mse", "x_pred", "c_pred", "P")}
    for i, ts in enumerate(truths):
        if i == 0:
            theta, phi, _ = angles(trk.q_b, ts.pos_enu)
            beta, snr = sensor.measure(ts, mrt_beam(upa_steering(theta, phi, *trk.tx_array),
                                                    p_an_w), rng)
            trk.initialise(beta, snr)
            pred_mse = float("nan")
        else:
            trk.predict()
            rows["x_pred"].append(trk.x_pred)
            rows["c_pred"].append(trk.c_pred)
            pred_mse = float(np.trace(trk.c_pred))
            beta, snr = sensor.measure(ts, mrt_beam(trk.predicted_steering(), p_an_w), rng)
            trk.update(beta, snr)
        m = trk.metrics(ts.state)
        for k in ("sq_err", "nees", "nis", "post_mse"):
            rows[k].append(m[k])
        rows["t"].append(ts.t_s)
        rows["x"].append(trk.x)
        rows["x_true"].append(ts.state)
        rows["snr"].append(snr)
        rows["pred_mse"].append(pred_mse)
        rows["P"].append(trk.P)
        if hasattr(trk, "mu"):
            rows.setdefault("mode_prob", []).append(trk.mu.copy())
    out = {k: np.asarray(v) for k, v in rows.items() if keep_cov or k not in ("x_pred", "c_pred", "P")}
    return out


# ------------------------------------------------------------------ gamma of sigma_h^2
def representative_cases(scenario, rng: np.random.Generator, n_runs: int = 6) -> list:
    """(x_pred, C_pred) pairs from fixed-beam tracking of synthetic fixed-wing flights.

    Flights at 22 m/s, 60-150 m altitude, 50-300 m from the I-UAV: straight CV legs
    and S-turns at 15 deg/s, MRT AN powers 0.1-1 W (the default geometry's regime),
    tracked by the CV model under the iterated EKF (the filter the documented gamma was
    fitted with; at these ranges the filters' covariances agree).
    """
    scenario = scenario.replace(**{"tracker.model": "cv", "tracker.filter": "iekf"})
    cases = []
    for i in range(n_runs):
        alt = rng.uniform(60.0, 150.0)
        p = float(rng.choice([0.1, 0.3, 0.5, 1.0]))
        if i % 2 == 0:
            ang = rng.uniform(0, 2 * math.pi)
            r0 = rng.uniform(80.0, 200.0)
            start = [r0 * math.sin(ang), r0 * math.cos(ang), alt]
            v = 22.0 * np.array([math.cos(ang), -math.sin(ang), 0.0])
            truths = cv_trajectory(np.concatenate([start, v]), 15, scenario.system.slot_s,
                                   scenario.tracker.accel_psd, rng)
        else:
            legs = [(12, 0), (12, -15), (10, 0), (12, 15), (12, 0)]
            truths, _ = turn_trajectory([-110, -120, alt], 90.0, 22.0, legs, scenario.system.slot_s)
        out = track_fixed_beam(scenario, truths, rng, p_an_w=p, keep_cov=True)
        cases += list(zip(out["x_pred"], out["c_pred"]))
    return cases


def fit_gamma(scenario, cases, rng: np.random.Generator, *, quantile: float = 0.95,
              coverage: float = 0.95, n_samples: int = 2000) -> tuple[np.ndarray, dict]:
    """Monte-Carlo fit of gamma in sigma_h^2 = ||gamma^H C_e[n|n-1]||^2 (Sec. 3.3).

    For each case the ``quantile`` of ||h_be(alpha) - h_be(x_pred)||^2, alpha ~
    N(x_pred, C_pred), is estimated from ``n_samples`` draws; gamma minimises the squared
    log-ratio between ||C gamma||^2 and those quantiles (least squares), and is then
    scaled so the bound covers the quantile in a ``coverage`` share of the cases.
    Returns gamma and fit statistics (coverage, median / 95 % looseness ratio).
    """
    sy = scenario.system
    q_b = np.asarray(scenario.geometry.iuav_enu, float)
    z = rng.standard_normal((n_samples, 6))
    target = np.array([np.quantile(channel_error_samples(x, c, q_b, sy.beta0, sy.tx_array, z),
                                   quantile) for x, c in cases])
    Cs = np.array([c for _, c in cases])
    lt = np.log(target)

    def resid(g):
        return np.log(np.sum((Cs @ g) ** 2, axis=1) + 1e-300) - lt

    g0 = np.full(6, math.sqrt(np.median(target) / np.median(np.sum(Cs ** 2, axis=(1, 2)))))
    g = least_squares(resid, g0, method="lm").x
    ratio = np.exp(-resid(g))                      # target / bound
    g = g * math.sqrt(np.quantile(ratio, coverage))
    bound = np.sum((Cs @ g) ** 2, axis=1)
    stats = {"n_cases": len(cases), "coverage": float(np.mean(bound >= target)),
             "looseness_median": float(np.median(bound / target)),
             "looseness_p95": float(np.quantile(bound / target, 0.95)),
             "log10_rms_misfit": float(np.sqrt(np.mean(resid(g) ** 2)) / math.log(10))}
    return g, stats


def default_gamma(scenario=None) -> tuple[np.ndarray, dict]:
    """Regenerate the documented default ``tracker.gamma`` (seeds 2022 and 7, 8 runs)."""
    if scenario is None:
        scenario = Scenario()
    cases = representative_cases(scenario, np.random.default_rng(2022), n_runs=8)
    return fit_gamma(scenario, cases, np.random.default_rng(7))


def c4_power_table(scenario, truths, mse_values=(5, 8, 11, 14, 17, 20, 23, 26),
                   consts: SensingConstants | None = None) -> list[dict]:
    """Per MSE_max: the AN power C4 needs along a flight (frozen-geometry steady state).

    For each slot's true position and velocity, :func:`c4_steady_state` without a power
    cap; reports the median and quartiles of the power a perfectly aimed MRT beam needs
    [W], the median s_min, and the share of slots where 0 < p_needed < p_max (C4 binds
    and is attainable).  The calibration table of docs/calibration.md.
    """
    p_max = scenario.system.p_max_w
    rows = []
    for m in mse_values:
        res = [c4_steady_state(scenario, ts.pos_enu, ts.vel_enu, m, consts, p_cap_w=1e12)
               for ts in truths]
        p = np.array([r["p_needed_w"] for r in res])
        s = np.array([r["s_min"] for r in res])
        rows.append({"mse_max": m, "p_median_w": float(np.median(p)),
                     "p_q25_w": float(np.quantile(p, 0.25)), "p_q75_w": float(np.quantile(p, 0.75)),
                     "s_min_median": float(np.median(s)),
                     "binding_share": float(np.mean((p > 0) & (p < p_max)))})
    return rows
