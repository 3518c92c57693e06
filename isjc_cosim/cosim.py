"""The co-simulation slot loop (paper Fig. 2).

Causality, as in the paper (Sec. 2, Fig. 2).  At the start of slot n the I-UAV knows
only its estimates up to slot n-1:

1. the tracker predicts alpha_hat[n|n-1] and C_e[n|n-1] (eq. 11): a ``Prediction``;
2. the slot problem is built from what the I-UAV knows -- the GU channels from the
   geometry, the predicted E-UAV channel h_be[n|n-1] (eq. 12) and its uncertainty
   radius sigma_h^2, the predicted steering vector and SNR per unit beam gain
   (eq. 7 at the predicted distance) and the Fisher term J at the predicted state
   (eq. 14);
3. the allocator schedules users and designs w_k, w_e (Sec. 4);
4. the radar sensor draws beta_e[n] from the TRUE state at t_n and the AN beamformer
   actually transmitted (for the separate-sensing baseline: its probing beam, with
   the MF gain scaled by the sensing share rho); the EKF updates (eqs. 13-15);
5. the slot is scored against the truth (true rates and leakage).

Each step is a function of its own: :func:`init_slot`, then per slot :func:`predict` ->
:func:`build_problem` -> :func:`allocate` -> :func:`sense` -> :func:`update` ->
:func:`score_slot` (together :func:`slot`); :func:`simulate` runs them over the slots
and :func:`isjc_cosim.results.slot_row` lays out each row.

The truth (a :class:`~isjc_cosim.mavlink.TruthTrack` read from MAVLink) enters only
steps 4 and 5, except for an analysis oracle (``tracker.model`` = ``matched`` or
``genie``, :mod:`isjc_cosim.isjc.tracking.oracles`): a tracker with an ``oracle`` name is told the
true states alpha_e[n-1], alpha_e[n] before slot n's prediction (:func:`reveal`), and
``summary.json`` names it (key ``oracle``).  Nothing in :func:`simulate` imports the flight side: the run command
flies the E-UAV first (:func:`isjc_cosim.engine.flights.record_flight`, lockstep JSBSim ->
MAVLink tlog) and the
loop reads the truth back from that tlog, exactly as it reads any other source.

Slot 1 (initialisation).  Before slot 1 nothing is known of the E-UAV.  We assume an
external cue (a surveillance fix): the first MAVLink fix plus a seeded Gaussian error
of ``tracker.init_pos_std_m`` per axis.  Slot 1 serves nobody and transmits AN only,
by MRT towards the cue, w_e = sqrt(p_max) A(cue) / ||A(cue)|| (the paper's fallback
beam); its echo gives beta_e[1], from which the EKF initialises.  Allocation starts
in slot 2, so slot 1's ``pred_mse`` and ``solve_s`` are NaN and its status is
``an_only``.

Slot instants t_n = t0 + (n - 1) delta, n = 1..N, t0 the first truth sample.

Seeding: one scenario seed; independent streams for the cue, the radar noise and
the allocator's Gaussian randomisation are spawned from it
(``numpy.random.SeedSequence([seed, stream])``), so a run repeats bit for bit.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
import pandas as pd

from . import results
from .errors import InputError
from .plausibility import check_truth
from .isjc.allocation.allocator import SlotAllocator
from .isjc.allocation.binding import NONE as binding_none
from .isjc.allocation.binding import c4_binding
from .isjc.allocation.problem import SlotProblem
from .isjc.allocation.scoring import score
from .isjc.physics.array import angles, upa_steering
from .isjc.physics.channel import channel_vector, mrt_beam
from .evaluation.consistency import nees, squared_error
from .isjc.tracking.coverage import CalibratedBound
from .isjc.interfaces import ChannelSide, check_allocation
from .isjc.sensing.measurement import SensingConstants, measurement_function
from .isjc.sensing.radar import RadarSensor
from .isjc.tracking.factory import build_tracker
from .scenario import MAX_SLOTS, Scenario

_STREAM_CUE, _STREAM_RADAR, _STREAM_ALLOC, _STREAM_TRACKER = 1, 2, 3, 4



def _rng(seed: int, stream: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([int(seed), stream]))


# --------------------------------------------------------------------------- the slot loop

class _Pacer:
    """Lockstep (no waiting) or live (slot n starts at wall time start + (n-1) delta)."""

    def __init__(self, slot_s: float, realtime: bool):
        self.slot_s, self.realtime = slot_s, realtime
        self.start = time.monotonic()

    def wait(self, n: int) -> None:
        if self.realtime:
            dt = self.start + (n - 1) * self.slot_s - time.monotonic()
            if dt > 0:
                time.sleep(dt)


def slot_times(track, slot_s: float, n_slots: int | None) -> np.ndarray:
    """t_n = t0 + (n-1) delta for the requested (or all covered) slots."""
    avail = int(math.floor(track.duration / slot_s + 1e-9)) + 1
    if n_slots is None and avail > MAX_SLOTS:
        raise InputError(f"the truth spans {track.duration:.6g} s, i.e. {avail} slots of "
                         f"{slot_s:g} s, more than the largest run ({MAX_SLOTS} slots): "
                         "choose --slots", source=track.source or None)
    if n_slots is None and avail < 2:
        raise InputError(f"the truth covers {track.duration:.3g} s, less than the 2 slots of "
                         f"{slot_s:g} s a run needs (slot 1 initialises the tracker)",
                         source=track.source or None)
    if n_slots is None:
        n_slots = avail
    if n_slots > avail:
        raise InputError(f"the truth covers {track.duration:.1f} s, i.e. {avail} slots of "
                         f"{slot_s:g} s, fewer than the {n_slots} requested",
                         source=track.source or None, key="--slots")
    if n_slots < 2:
        raise InputError("a run needs at least 2 slots (slot 1 initialises the tracker)",
                         key="--slots")
    return track.t0 + slot_s * np.arange(n_slots)


@dataclass
class _Run:
    """What stays fixed over a run's slots: the geometry, the sensor, the tracker, the
    allocator and the random streams (each its own, see the module docstring)."""

    sc: Scenario
    q_b: np.ndarray
    h_users: np.ndarray
    sensor: RadarSensor
    tracker: Any
    allocator: Any
    rng_cue: np.random.Generator
    rng_radar: np.random.Generator
    rng_alloc: np.random.Generator
    side: ChannelSide             # completes a tracker's Prediction(x, c_pred)
    calibrator: CalibratedBound | None = None   # tracker.uncertainty_bound = "calibrated"
    truth_prev: np.ndarray | None = None        # alpha_e[n-1], for an oracle's reveal()


@dataclass
class _Slot:
    """One slot's outcome: what the row and the summary are built from."""

    pred: Any                     # Prediction (None in slot 1)
    post: Any                     # Posterior
    scheduled: tuple[int, ...]
    status: str
    solve_s: float
    pred_mse: float
    p_info_w: float
    p_an_w: float
    snr: float
    scored: dict
    err2: float                   # ||h_be,true - h_be[n|n-1]||^2
    binding: dict                 # C4 against C3 on the AN beam (results.C4_COLUMNS)
    calibration: dict             # the calibrated bound's state (empty for mc, gamma)


def _start(sc: Scenario, *, realtime: bool, allocator=None, tracker=None) -> _Run:
    """The run's fixed parts; a user's ``tracker`` / ``allocator`` replace the built-ins."""
    s, g = sc.system, sc.geometry
    q_b = np.asarray(g.iuav_enu, float)
    users = np.array([[x, y, 0.0] for x, y in g.users_en])
    consts = SensingConstants.from_scenario(sc)
    sensor = RadarSensor(sc, consts)
    if tracker is None:
        tracker = build_tracker(sc, consts, rng=_rng(sc.seed, _STREAM_TRACKER))
    rng_cue, rng_radar, rng_alloc = (_rng(sc.seed, k) for k in
                                     (_STREAM_CUE, _STREAM_RADAR, _STREAM_ALLOC))
    if allocator is None:
        allocator = SlotAllocator.from_scenario(sc, realtime=realtime)
    # the tracker stream again, fresh: a user's tracker that predicts the built-in's state
    # and covariance gets the built-in's Monte-Carlo draws, hence the same bound
    side = ChannelSide(sc, consts, rng=_rng(sc.seed, _STREAM_TRACKER))
    calibrator = (CalibratedBound(side) if sc.tracker.uncertainty_bound == "calibrated"
                  else None)
    return _Run(sc, q_b, channel_vector(q_b, users, s.beta0, s.tx_array), sensor, tracker,
                allocator, rng_cue, rng_radar, rng_alloc, side, calibrator)


def oracle_name(tracker) -> str | None:
    """The oracle a tracker is (``matched``, ``genie``), None for a deployable one."""
    name = getattr(tracker, "oracle", None)
    return str(name) if name else None


def reveal(run: _Run, truth) -> None:
    """Before slot n's prediction, an oracle tracker is told alpha_e[n-1] (None in slot
    1) and alpha_e[n]; a deployable tracker is told nothing."""
    state = np.array(truth.state, float)
    if oracle_name(run.tracker) is not None:
        run.tracker.reveal(None if run.truth_prev is None else run.truth_prev.copy(),
                           state.copy())
    run.truth_prev = state


def _calibration_state(run: _Run) -> dict:
    return {} if run.calibrator is None else run.calibrator.empty_state()


def init_slot(run: _Run, truth) -> _Slot:
    """Slot 1: AN-only MRT towards an external cue; its echo initialises the tracker."""
    sc, s = run.sc, run.sc.system
    alpha = truth.state
    reveal(run, truth)
    cue = alpha[:3] + run.rng_cue.normal(0.0, sc.tracker.init_pos_std_m, 3)
    th, ph, _ = angles(run.q_b, cue)
    a = upa_steering(th, ph, *s.tx_array)
    w_e = mrt_beam(a, s.p_max_w)
    cue_prior = (np.concatenate([cue, np.zeros(3)]),
                 np.diag([sc.tracker.init_pos_std_m ** 2] * 3
                         + [sc.tracker.init_vel_std_mps ** 2] * 3))
    beta, snr = run.sensor.measure(truth, w_e, run.rng_radar, prior=cue_prior)
    if np.all(np.isfinite(beta)):
        post = run.tracker.initialise(beta, snr)
    else:
        # no detection (waveform sensing): start from the cue itself
        post = run.tracker.initialise(
            measurement_function(cue_prior[0], run.q_b, sc.sensing.fc_hz), None)
    return _Slot(pred=None, post=post, scheduled=(), status="an_only", solve_s=math.nan,
                 pred_mse=math.nan, p_info_w=0.0, p_an_w=float(np.sum(np.abs(w_e) ** 2)),
                 snr=snr, scored={"n_secure_true": 0, "n_leaking": 0,
                                  "max_true_leakage": math.nan,
                                  "min_true_rate": math.nan, "true_leakage": []},
                 err2=math.nan, binding=dict(binding_none), calibration=_calibration_state(run))


def predict(run: _Run):
    """Step 1: alpha_hat[n|n-1], C_e[n|n-1] (eq. 11) from the tracker, and what follows
    from them (eqs. 7, 12, 14, C3's bound) wherever the tracker left it to the loop;
    with the ``calibrated`` bound, sigma_h^2 from the calibration's state, which only
    the predictions and posteriors up to slot n-1 have moved
    (:class:`~isjc_cosim.isjc.tracking.coverage.CalibratedBound`)."""
    pred = run.side.complete(run.tracker.predict())
    return pred if run.calibrator is None else run.calibrator.calibrate(pred)


def build_problem(run: _Run, pred, n: int) -> SlotProblem:
    """Step 2: the slot problem (17) from what the I-UAV knows -- no truth."""
    s, al = run.sc.system, run.sc.allocation
    return SlotProblem(
        h_users=run.h_users, h_be_hat=pred.h_be_hat, sigma_h2=float(pred.sigma_h2),
        a_sense=pred.a_sense, snr_per_w=float(pred.snr_per_w), c_pred=pred.c_pred,
        fisher_per_snr=pred.fisher_per_snr,
        p_max=s.p_max_w, r_min=s.r_min, r_leakage=s.r_leakage,
        sigma_k2=s.sigma_k2_w, sigma_e2=s.sigma_e2_w, m_e=s.m_e,
        mse_max=al.mse_max, meta={"slot": n, "scheme": al.scheme})


def allocate(run: _Run, problem: SlotProblem):
    """Step 3: schedule users and design w_k, w_e (Sec. 4); the answer checked
    (:func:`~isjc_cosim.isjc.interfaces.check_allocation`)."""
    alloc = run.allocator.allocate(problem, run.rng_alloc)
    check_allocation(alloc, problem)
    return alloc


def sense(run: _Run, truth, alloc, pred):
    """Step 4: the echo from the TRUE state and the beam actually used for sensing
    (ISJC: w_e; baseline: its probe, MF gain scaled by rho)."""
    w_sense = alloc.w_sense if alloc.w_sense is not None else alloc.w_e
    return measure_echo(run.sensor, truth, w_sense, float(alloc.sense_gain), run.rng_radar,
                        prior=(pred.x, pred.c_pred))


def update(run: _Run, beta, snr):
    """Step 5: the tracker's update with beta_e[n] (eqs. 13-15); the calibrated bound
    observes the posterior (the only thing of the echo it sees)."""
    post = run.tracker.update(beta, snr)
    if run.calibrator is not None:
        run.calibrator.observe(post)
    return post


def score_slot(run: _Run, truth, pred, problem, alloc, post, snr) -> _Slot:
    """Step 6: the slot scored with the TRUE E-UAV channel."""
    s = run.sc.system
    h_true = channel_vector(run.q_b, truth.state[:3], s.beta0, s.tx_array)
    return _Slot(pred=pred, post=post, scheduled=tuple(int(k) for k in alloc.scheduled),
                 status=str(alloc.status), solve_s=float(alloc.solve_s),
                 pred_mse=float(alloc.pred_mse), p_info_w=float(alloc.p_info_w),
                 p_an_w=float(alloc.p_an_w), snr=snr, scored=score(alloc, problem, h_true),
                 err2=float(np.sum(np.abs(h_true - pred.h_be_hat) ** 2)),
                 binding=c4_binding(problem, alloc),
                 calibration=({} if run.calibrator is None else dict(run.calibrator.state)))


def slot(run: _Run, n: int, truth) -> _Slot:
    """Slot n >= 2 (paper Fig. 2): predict -> build problem -> allocate -> sense ->
    update -> score (an oracle told the truth first, :func:`reveal`)."""
    reveal(run, truth)
    pred = predict(run)
    problem = build_problem(run, pred, n)
    alloc = allocate(run, problem)
    beta, snr = sense(run, truth, alloc, pred)
    post = update(run, beta, snr)
    return score_slot(run, truth, pred, problem, alloc, post, snr)


def _row(run: _Run, labels: dict, n: int, t_n: float, truth, out: _Slot) -> dict:
    """The slot's row of ``slots.parquet``: the outcome, its errors against the truth."""
    alpha, post = truth.state, out.post
    x_hat = np.asarray(post.x, float)
    return {**results.slot_row(labels, n, t_n, alpha, x_hat, pred_mse=out.pred_mse,
                               post_mse=float(np.trace(post.cov)),
                               sq_err=squared_error(x_hat, alpha),
                               nees=nees(x_hat, post.cov, alpha), nis=float(post.nis),
                               scheduled=out.scheduled, scored=out.scored,
                               p_info_w=out.p_info_w, p_an_w=out.p_an_w, snr=out.snr,
                               solve_s=out.solve_s, status=out.status),
            **results.tracker_columns(run.tracker, out.pred, post, out.err2),
            **out.binding, **out.calibration, "n_leaking": int(out.scored["n_leaking"])}


def simulate(sc: Scenario, track, *, n_slots: int | None = None, flightplan: str = "",
             progress: bool = False, realtime: bool = False,
             on_slot: Callable[[int, dict], None] | None = None,
             allocator=None, tracker=None) -> tuple[pd.DataFrame, dict]:
    """Run the slot loop on a MAVLink truth track; return (slots table, summary).

    Parameters
    ----------
    sc : Scenario
    track : TruthTrack
        The E-UAV truth as read from MAVLink (``.at(t)``, ``.t0``, ``.duration``).
    n_slots : int, optional
        Number of slots; default all the track covers.
    flightplan : str
        Label of the truth source for the ``flightplan`` column.
    progress : bool
        A tqdm bar on stderr.
    realtime : bool
        Pace slots to the wall clock (live mode); default lockstep.
    on_slot : callable, optional
        Called with (n, row) after each slot.
    allocator : Allocator, optional
        ``allocate(problem, rng) -> Allocation`` (:mod:`isjc_cosim.isjc.interfaces`);
        default the built-in :class:`~isjc_cosim.isjc.allocation.allocator.SlotAllocator`
        of the scenario's ``[allocation]`` section (deadline on the wall clock when
        ``realtime``, on its deterministic work budget otherwise).
    tracker : :class:`~isjc_cosim.isjc.interfaces.Tracker`, optional
        The E-UAV tracker; default built from the scenario's ``tracker`` section.  The
        slot problem is built from its :class:`Prediction` alone; squared error and NEES
        come from its :class:`Posterior` and the truth, the NIS from ``Posterior.nis``.
    """
    t_wall = time.perf_counter()
    times = slot_times(track, sc.system.slot_s, n_slots)
    check_truth(sc, track.sample(times)[0] if hasattr(track, "sample") else
                np.array([track.at(float(t)).pos_enu for t in times]),
                getattr(track, "source", None))
    run = _start(sc, realtime=realtime, allocator=allocator, tracker=tracker)
    labels = {"scheme": sc.allocation.scheme, "mse_max": sc.allocation.mse_max,
              "seed": sc.seed, "flightplan": flightplan}
    rows = []
    pacer = _Pacer(sc.system.slot_s, realtime)
    bar = _progress_bar(sc, len(times)) if progress else None
    try:
        for n, t_n in enumerate(times, start=1):
            pacer.wait(n)
            truth = track.at(float(t_n))          # enters only sensing and scoring
            out = init_slot(run, truth) if n == 1 else slot(run, n, truth)
            rows.append(_row(run, labels, n, float(t_n), truth, out))
            if on_slot is not None:
                on_slot(n, rows[-1])
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    slots = results.slots_frame(rows)
    summary = results.summarise(slots, wall_s=time.perf_counter() - t_wall)
    if oracle_name(run.tracker) is not None:
        # an analysis reference, never a deployable tracker: said so in the summary
        summary[results.ORACLE_KEY] = oracle_name(run.tracker)
    return slots, summary


def _progress_bar(sc: Scenario, total: int):
    from tqdm import tqdm
    return tqdm(total=total, unit="slot", file=sys.stderr, dynamic_ncols=True,
                desc=f"{sc.allocation.scheme} MSE_max={sc.allocation.mse_max:g}")


def measure_echo(sensor, truth, w_sense, sense_gain: float, rng, prior=None):
    """beta_e[n] and its MF SNR for sensing beam ``w_sense`` with eq. (7) scaled by
    ``sense_gain`` (1 for ISJC; rho for the baseline's probing sub-slot); ``prior``
    (the prediction) gates the waveform sensor's search."""
    return sensor.measure(truth, math.sqrt(sense_gain) * np.asarray(w_sense, complex), rng,
                          prior=prior)
