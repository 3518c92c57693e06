"""The co-simulation slot loop (DESIGN.md section 1) and ``isjc-cosim run``.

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

The truth (a :class:`~isjc_cosim.mavlink.TruthTrack` read from MAVLink) enters only
steps 4 and 5.  Nothing in :func:`simulate` imports the flight side: the run command
flies the E-UAV first (:func:`record_flight`, lockstep JSBSim -> MAVLink tlog) and the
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

import hashlib
import json
import math
import shutil
import sys
import threading
import time
import warnings
from pathlib import Path
from typing import Callable

import numpy as np
import pandas as pd

from . import results
from .errors import InputError
from .resources import resolve_flightplan
from .scenario import MAX_SLOTS, Scenario, load_scenario, with_overrides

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
    from .isjc.allocation.problem import SlotProblem
    from .isjc.allocation.allocator import SlotAllocator
    from .isjc.allocation.scoring import score
    from .isjc.array import angles, upa_steering
    from .isjc.channel import channel_vector
    from .isjc.consistency import nees, squared_error
    from .isjc.sensing import RadarSensor, SensingConstants, measurement_function
    from .isjc.tracker import build_tracker

    t_wall = time.perf_counter()
    s, g, al = sc.system, sc.geometry, sc.allocation
    times = slot_times(track, s.slot_s, n_slots)
    q_b = np.asarray(g.iuav_enu, float)
    users = np.array([[x, y, 0.0] for x, y in g.users_en])
    h_users = channel_vector(q_b, users, s.beta0, s.tx_array)
    consts = SensingConstants.from_scenario(sc)
    sensor = RadarSensor(sc, consts)
    if tracker is None:
        tracker = build_tracker(sc, consts, rng=_rng(sc.seed, _STREAM_TRACKER))
    rng_cue, rng_radar, rng_alloc = (_rng(sc.seed, k) for k in
                                     (_STREAM_CUE, _STREAM_RADAR, _STREAM_ALLOC))
    if allocator is None:
        allocator = SlotAllocator.from_scenario(sc, realtime=realtime)
    rows, leaking = [], []
    pacer = _Pacer(s.slot_s, realtime)
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=len(times), unit="slot", file=sys.stderr, dynamic_ncols=True,
                   desc=f"{al.scheme} MSE_max={al.mse_max:g}")
    try:
        for i, t_n in enumerate(times):
            n = i + 1
            pacer.wait(n)
            truth = track.at(float(t_n))
            alpha = truth.state
            if n == 1:
                # ---- initialisation slot: AN-only MRT towards an external cue
                cue = alpha[:3] + rng_cue.normal(0.0, sc.tracker.init_pos_std_m, 3)
                th, ph, _ = angles(q_b, cue)
                a = upa_steering(th, ph, *s.tx_array)
                w_e = math.sqrt(s.p_max_w) * a / np.linalg.norm(a)
                cue_prior = (np.concatenate([cue, np.zeros(3)]),
                             np.diag([sc.tracker.init_pos_std_m ** 2] * 3
                                     + [sc.tracker.init_vel_std_mps ** 2] * 3))
                beta, snr = sensor.measure(truth, w_e, rng_radar, prior=cue_prior)
                if np.all(np.isfinite(beta)):
                    post = tracker.initialise(beta, snr)
                else:
                    # no detection (waveform sensing): start from the cue itself
                    post = tracker.initialise(
                        measurement_function(cue_prior[0], q_b, sc.sensing.fc_hz), None)
                pred, err2 = None, float("nan")
                sched: tuple[int, ...] = ()
                status, solve_s, pred_mse = "an_only", float("nan"), float("nan")
                p_info, p_an = 0.0, float(np.sum(np.abs(w_e) ** 2))
                scored = {"n_secure_true": 0, "max_true_leakage": math.nan,
                          "min_true_rate": math.nan, "true_leakage": []}
            else:
                # ---- start of slot n: predict, build, allocate (no truth used)
                pred = tracker.predict()
                problem = SlotProblem(
                    h_users=h_users, h_be_hat=pred.h_be_hat, sigma_h2=float(pred.sigma_h2),
                    a_sense=pred.a_sense, snr_per_w=float(pred.snr_per_w), c_pred=pred.c_pred,
                    fisher_per_snr=pred.fisher_per_snr,
                    p_max=s.p_max_w, r_min=s.r_min, r_leakage=s.r_leakage,
                    sigma_k2=s.sigma_k2_w, sigma_e2=s.sigma_e2_w, m_e=s.m_e,
                    mse_max=al.mse_max, meta={"slot": n, "scheme": al.scheme})
                alloc = allocator.allocate(problem, rng_alloc)
                sched = tuple(int(k) for k in alloc.scheduled)
                status, solve_s = str(alloc.status), float(alloc.solve_s)
                pred_mse = float(alloc.pred_mse)
                p_info, p_an = float(alloc.p_info_w), float(alloc.p_an_w)
                # ---- the echo from the TRUE state and the beam actually used for
                # sensing (ISJC: w_e; baseline: its probe, MF gain scaled by rho)
                w_sense = alloc.w_sense if alloc.w_sense is not None else alloc.w_e
                beta, snr = measure_echo(sensor, truth, w_sense, float(alloc.sense_gain),
                                         rng_radar, prior=(pred.x, pred.c_pred))
                post = tracker.update(beta, snr)
                # ---- scoring with the TRUE E-UAV channel
                h_true = channel_vector(q_b, alpha[:3], s.beta0, s.tx_array)
                scored = score(alloc, problem, h_true)
                err2 = float(np.sum(np.abs(h_true - pred.h_be_hat) ** 2))
            x_hat = np.asarray(post.x, float)
            met = {"post_mse": float(np.trace(post.cov)), "sq_err": squared_error(x_hat, alpha),
                   "nees": nees(x_hat, post.cov, alpha), "nis": float(post.nis)}
            row = {
                "scheme": al.scheme, "mse_max": al.mse_max, "seed": sc.seed,
                "flightplan": flightplan, "slot": n, "t_s": float(t_n),
                "true_x": alpha[0], "true_y": alpha[1], "true_z": alpha[2],
                "true_vx": alpha[3], "true_vy": alpha[4], "true_vz": alpha[5],
                "est_x": x_hat[0], "est_y": x_hat[1], "est_z": x_hat[2],
                "est_vx": x_hat[3], "est_vy": x_hat[4], "est_vz": x_hat[5],
                "pred_mse": pred_mse, "post_mse": met["post_mse"],
                "sq_err": met["sq_err"], "nees": met["nees"], "nis": met["nis"],
                "n_scheduled": len(sched), "scheduled": results.format_scheduled(sched),
                "n_secure_true": int(scored["n_secure_true"]),
                "max_true_leakage": float(scored["max_true_leakage"]),
                "min_true_rate": float(scored["min_true_rate"]),
                "p_info_w": p_info, "p_an_w": p_an,
                "sensing_snr_db": 10.0 * math.log10(snr) if snr > 0 else float("-inf"),
                "solve_s": solve_s, "status": status,
                **results.tracker_columns(tracker, pred, post, err2),
            }
            rows.append(row)
            leaking.append(int(np.sum(np.asarray(scored["true_leakage"], float)
                                      > s.r_leakage * (1 + 1e-9))))
            if on_slot is not None:
                on_slot(n, row)
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    slots = results.slots_frame(rows)
    summary = results.summarise(slots, n_leaking=leaking, wall_s=time.perf_counter() - t_wall)
    return slots, summary


def measure_echo(sensor, truth, w_sense, sense_gain: float, rng, prior=None):
    """beta_e[n] and its MF SNR for sensing beam ``w_sense`` with eq. (7) scaled by
    ``sense_gain`` (1 for ISJC; rho for the baseline's probing sub-slot); ``prior``
    (the prediction) gates the waveform sensor's search."""
    return sensor.measure(truth, math.sqrt(sense_gain) * np.asarray(w_sense, complex), rng,
                          prior=prior)


# --------------------------------------------------------------------------- truth sources

def flight_key(sc: Scenario, duration_s: float) -> str:
    """Cache key of a flight: plan contents, aircraft, wind, turbulence, seed, duration,
    telemetry rate and origin (what determines the tlog byte for byte)."""
    plan = resolve_flightplan(sc.eve.flightplan)
    d = {"plan": hashlib.sha256(plan.read_bytes()).hexdigest(), "aircraft": sc.eve.aircraft,
         "wind": sc.eve.wind_ned_mps, "turbulence": sc.eve.turbulence, "seed": sc.seed,
         "duration": duration_s, "rate": sc.eve.telemetry_hz,
         "origin": [sc.geometry.origin_lat_deg, sc.geometry.origin_lon_deg,
                    sc.geometry.origin_alt_m]}
    h = hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]
    return f"{plan.stem}-{h}"


def record_flight(sc: Scenario, tlog_path: str | Path, *, duration_s: float,
                  mavlink_out: str | None = None, on_plan_end=None) -> list:
    """Fly the E-UAV in JSBSim (lockstep) and record its truth as MAVLink to ``tlog_path``.

    This is the flight side of the boundary, used only by the run command; the slot
    loop then reads the tlog back.  Returns the flown TruthStates (for live replay).
    The flight lasts ``duration_s`` whatever the plan; if the plan ends earlier,
    ``on_plan_end`` (if given) is called with one line saying so.
    """
    from .flight.fly import Flight
    from .mavlink import TelemetryRecorder

    wind = sc.eve.wind_ned_mps if any(sc.eve.wind_ned_mps) else None
    flight = Flight(sc.eve.flightplan, scenario=sc, aircraft=sc.eve.aircraft, wind_ned=wind,
                    turbulence=sc.eve.turbulence, seed=sc.seed, duration_s=duration_s,
                    rate_hz=sc.eve.telemetry_hz)
    states = []
    with TelemetryRecorder(sc.geometry.frame(), tlog_path=tlog_path, mavlink_out=mavlink_out,
                           home=flight.home_geodetic) as rec:
        for st in flight.states():
            rec.record(st)
            states.append(st)
    if on_plan_end is not None and flight.end_s is not None and flight.end_s < duration_s:
        # the slots still need truth: the aircraft loitered about the last item meanwhile
        on_plan_end(f"{flight.plan_path.name}: the plan ends at t = {flight.end_s:.1f} s, before "
                    f"the {duration_s:g} s the slots need; the E-UAV loiters about its last "
                    "item for the rest")
    return states


def cached_flight(sc: Scenario, cache_dir: str | Path, *, duration_s: float) -> Path:
    """The tlog of this flight from ``cache_dir``, flown and stored (atomically) if absent."""
    path = Path(cache_dir) / f"{flight_key(sc, duration_s)}.tlog"
    if not path.exists():
        record_flight(sc, path, duration_s=duration_s)
    return path


def flight_duration(sc: Scenario, n_slots: int) -> float:
    """Flight time covering N slots at t_n = t0 + (n-1) delta, with one slot of margin."""
    return n_slots * sc.system.slot_s


def eve_start_enu(sc: Scenario) -> np.ndarray:
    """The scenario's E-UAV start: the first navigation row of its flight plan (where the
    JSBSim flight begins), ENU [m]."""
    from .flight.mission import load_mission
    return load_mission(resolve_flightplan(sc.eve.flightplan), sc.geometry.frame()).first_leg()[0]


#: ``run`` refuses a source whose first fix lies farther from the scenario origin [m]
MAX_UNANCHORED_M = 10e3


def read_source(source, sc: Scenario, *, eve_sysid: int | None = None,
                duration_s: float | None = None, anchor=None, alt=None, window=None,
                strict: bool | None = None):
    """A TruthTrack from a tlog path or a pymavlink connection string (MAVLink only).

    ``duration_s`` bounds a live source (stop once the track covers it).  ``anchor``,
    ``alt``, ``window`` and ``strict`` default to the scenario's ``eve`` keys; with no
    anchor a first fix more than :data:`MAX_UNANCHORED_M` from the scenario origin is
    refused (never computed on)."""
    from .mavlink import read_truth
    from .mavlink.placement import parse_alt, parse_anchor, parse_window
    from .resources import is_file
    ev = sc.eve

    def _opt(value, name, parse):  # a CLI value, else the scenario's key
        return parse(getattr(ev, name), f"eve.{name}") if value is None else parse(
            value, f"--eve-{name}")

    anchor = _opt(anchor, "anchor", parse_anchor)
    start = (eve_start_enu(sc) if anchor.mode == "first-fix" and anchor.target_enu is None
             else None)
    kw = dict(eve_sysid=eve_sysid, anchor=anchor, alt=_opt(alt, "alt", parse_alt),
              window=_opt(window, "window", parse_window), start_enu=start,
              strict=ev.strict if strict is None else strict, refuse_far_m=MAX_UNANCHORED_M,
              far_hint="place it with --eve-anchor first-fix (or LAT,LON[,ALT]; scenario key "
                       "eve.anchor)")
    if is_file(str(source)):
        return read_truth(str(source), sc.geometry.frame(), **kw)
    return read_truth(str(source), sc.geometry.frame(), duration_s=duration_s, **kw)


def run_spec(spec) -> tuple[pd.DataFrame, dict]:
    """Run one study run (a :class:`~isjc_cosim.study.RunSpec`): the sweep's run function.

    The flight is cached per flight parameters in ``spec.cache_dir`` and read back
    through MAVLink like any source.
    """
    sc = spec.build_scenario()
    n = sc.system.n_slots
    dur = flight_duration(sc, n)
    if spec.cache_dir:
        track = read_source(cached_flight(sc, spec.cache_dir, duration_s=dur), sc)
    else:
        import tempfile
        with tempfile.TemporaryDirectory(prefix="isjc-flight-") as tmp:
            tlog = Path(tmp) / "telemetry.tlog"
            record_flight(sc, tlog, duration_s=dur)
            track = read_source(tlog, sc)
    return simulate(sc, track, n_slots=n, flightplan=plan_label(sc.eve.flightplan))


def plan_label(name_or_path: str) -> str:
    """The ``flightplan`` column: a library plan's stem, or the path as given."""
    p = Path(name_or_path)
    try:
        rp = resolve_flightplan(name_or_path)
    except InputError:
        return str(name_or_path)
    from .resources import FLIGHTPLAN_DIR
    return rp.stem if rp.parent.resolve() == FLIGHTPLAN_DIR.resolve() else str(p)


# --------------------------------------------------------------------------- the command

def _scenario_from_args(args) -> Scenario:
    sc = load_scenario(args.scenario)
    over = {}
    if args.flightplan is not None:
        resolve_flightplan(args.flightplan)
        over["eve.flightplan"] = (args.flightplan, "--flightplan")
    if args.scheme is not None:
        over["allocation.scheme"] = (args.scheme, "--scheme")
    if args.mse_max is not None:
        over["allocation.mse_max"] = (args.mse_max, "--mse-max")
    if args.solver is not None:
        over["allocation.solver"] = (args.solver, "--solver")
    if args.seed is not None:
        over["seed"] = (args.seed, "--seed")
    if args.slots is not None:
        over["system.n_slots"] = (args.slots, "--slots")
    sc = with_overrides(sc, over, base_source=args.scenario and str(args.scenario)) if over else sc
    if not args.eve_source:
        _check_flight_names(sc, args.scenario)
    return sc


def _check_flight_names(sc: Scenario, source) -> None:
    """The plan and the aircraft JSBSim will fly exist: checked at load, naming the key."""
    from .flight.aircraft import resolve_aircraft
    for key, resolve, value in (("eve.flightplan", resolve_flightplan, sc.eve.flightplan),
                                ("eve.aircraft", resolve_aircraft, sc.eve.aircraft)):
        try:
            resolve(value)
        except InputError as exc:
            raise InputError(exc.message, source=None if source is None else str(source),
                             key=key) from None


def _replay(states, sc: Scenario, conn: str, stop: threading.Event, home=None) -> None:
    """Stream recorded truth states to a live MAVLink link, paced to the wall clock
    (``home``: the flight plan's, for HOME_POSITION and ``relative_alt``)."""
    from .mavlink import TelemetryRecorder
    with TelemetryRecorder(sc.geometry.frame(), mavlink_out=conn, realtime=True,
                           home=home) as rec:
        for st in states:
            if stop.is_set():
                break
            rec.record(st)


def format_summary(summary: dict, out: Path) -> str:
    """A few readable lines for the terminal."""
    s = summary
    return "\n".join([
        f"isjc-cosim run: scheme {s['scheme']}, MSE_max {s['mse_max']:g}, {s['slots']} slots "
        f"in {s['wall_s']:.1f} s",
        f"  users scheduled per slot   {s['avg_scheduled']:.2f}   securely served (true) "
        f"{s['avg_secure_true']:.2f}   secrecy outage rate {s['secrecy_outage_rate']:.3f}",
        f"  tracking RMSE              position {s['pos_rmse_m']:.2f} m   velocity "
        f"{s['vel_rmse_mps']:.2f} m/s   ANEES {s['anees']:.2f}",
        f"  allocation time per slot   median {s['median_solve_s'] * 1e3:.1f} ms   "
        f"p95 {s['p95_solve_s'] * 1e3:.1f} ms   deadline misses {s['deadline_misses']}",
        f"  wrote {out}/slots.parquet, summary.json, telemetry.tlog, figures/",
    ])


def run_command(args) -> int:
    """``isjc-cosim run [SCENARIO.toml] [...]`` (DESIGN.md section 3)."""
    if args.eve_source and args.flightplan:
        raise InputError("give either --flightplan (JSBSim flies it) or --eve-source "
                         "(recorded or live MAVLink), not both", key="--eve-source")
    if args.slots is not None and args.slots < 2:
        raise InputError(f"expected at least 2 slots (slot 1 initialises the tracker), "
                         f"got {args.slots}", key="--slots")
    sc = _scenario_from_args(args)
    out = Path(args.out)
    progress = not getattr(args, "no_progress", False) and sys.stderr.isatty()
    frame_label = plan_label(sc.eve.flightplan)
    with results.staged_dir(args.out) as stage:     # refuses a target not ours
        tlog = stage / "telemetry.tlog"
        states = None
        if args.eve_source:
            src = args.eve_source
            live_s = None if args.slots is None else (args.slots - 1) * sc.system.slot_s
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                track = read_source(src, sc, eve_sysid=args.eve_sysid, duration_s=live_s,
                                    anchor=getattr(args, "eve_anchor", None),
                                    alt=getattr(args, "eve_alt", None),
                                    window=getattr(args, "eve_window", None),
                                    strict=True if getattr(args, "eve_strict", False) else None)
            for w in caught:  # the source's problems, one line each
                print(f"isjc-cosim: warning: {w.message}", file=sys.stderr)
            for note in track.notes:
                print(f"isjc-cosim: {src}: {note}", file=sys.stderr)
            if Path(src).is_file() and not track.placed:
                shutil.copyfile(src, tlog)
            else:  # live, or placed/cut: store the truth the run used
                from .mavlink import TelemetryRecorder
                with TelemetryRecorder(sc.geometry.frame(), tlog_path=tlog) as rec:
                    for st in track.states():
                        rec.record(st)
            frame_label = Path(src).stem if Path(src).is_file() else str(src)
            n_slots = args.slots
        else:
            n_slots = sc.system.n_slots
            if progress:
                print(f"flying {frame_label} in JSBSim ({flight_duration(sc, n_slots):.0f} s)",
                      file=sys.stderr)
            states = record_flight(sc, tlog, duration_s=flight_duration(sc, n_slots),
                                   mavlink_out=None if args.realtime else args.mavlink_out,
                                   on_plan_end=lambda note: print(f"isjc-cosim: warning: {note}",
                                                                  file=sys.stderr))
            track = read_source(tlog, sc)
        stop = threading.Event()
        streamer = None
        if args.realtime and args.mavlink_out:
            if states is None:
                states = track.states()
            home = None
            if not args.eve_source:
                from .flight.mission import load_mission
                home = load_mission(resolve_flightplan(sc.eve.flightplan),
                                    sc.geometry.frame()).home_geodetic
            streamer = threading.Thread(target=_replay, args=(states, sc, args.mavlink_out, stop,
                                                              home), daemon=True)
            streamer.start()
        try:
            slots, summary = simulate(sc, track, n_slots=n_slots, flightplan=frame_label,
                                      progress=progress, realtime=args.realtime)
        finally:
            stop.set()
            if streamer is not None:
                streamer.join(timeout=5)
        results.write_parquet(stage / "slots.parquet", slots)
        results.write_json(stage / "summary.json", summary)
        from . import plots
        plots.run_figures(sc, slots, stage / "figures")
    print(format_summary(summary, out))
    return 0
