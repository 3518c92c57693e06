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
from pathlib import Path
from typing import Callable

import numpy as np
import pandas as pd

from . import results
from .errors import InputError
from .resources import resolve_flightplan
from .scenario import Scenario, load_scenario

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
             tracker=None) -> tuple[pd.DataFrame, dict]:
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
    tracker : :class:`~isjc_cosim.isjc.interfaces.Tracker`, optional
        The E-UAV tracker; default built from the scenario's ``tracker`` section.  The
        slot problem is built from its :class:`Prediction` alone; squared error and NEES
        come from its :class:`Posterior` and the truth, the NIS from ``Posterior.nis``.
    """
    from .isjc.allocation.problem import SlotProblem
    from .isjc.allocation.scheduling import allocate
    from .isjc.allocation.scoring import score
    from .isjc.array import angles, upa_steering
    from .isjc.channel import channel_vector
    from .isjc.sensing import RadarSensor, SensingConstants
    from .isjc.consistency import nees, squared_error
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
                beta, snr = sensor.measure(truth, w_e, rng_radar)
                post = tracker.initialise(beta, snr)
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
                alloc = allocate(problem, scheme=al.scheme, solver=al.solver, method="fast",
                                 rng=rng_alloc)
                sched = tuple(int(k) for k in alloc.scheduled)
                status, solve_s = str(alloc.status), float(alloc.solve_s)
                pred_mse = float(alloc.pred_mse)
                p_info, p_an = float(alloc.p_info_w), float(alloc.p_an_w)
                # ---- the echo from the TRUE state and the beam actually used for
                # sensing (ISJC: w_e; baseline: its probe, MF gain scaled by rho)
                w_sense = alloc.w_sense if alloc.w_sense is not None else alloc.w_e
                beta, snr = measure_echo(sensor, truth, w_sense, float(alloc.sense_gain),
                                         rng_radar)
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


def measure_echo(sensor, truth, w_sense, sense_gain: float, rng):
    """beta_e[n] and its MF SNR for sensing beam ``w_sense`` with eq. (7) scaled by
    ``sense_gain`` (1 for ISJC; rho for the baseline's probing sub-slot)."""
    return sensor.measure(truth, math.sqrt(sense_gain) * np.asarray(w_sense, complex), rng)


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
                  mavlink_out: str | None = None) -> list:
    """Fly the E-UAV in JSBSim (lockstep) and record its truth as MAVLink to ``tlog_path``.

    This is the flight side of the boundary, used only by the run command; the slot
    loop then reads the tlog back.  Returns the flown TruthStates (for live replay).
    """
    from .flight.fly import fly
    from .mavlink import TelemetryRecorder

    plan = resolve_flightplan(sc.eve.flightplan)
    wind = sc.eve.wind_ned_mps if any(sc.eve.wind_ned_mps) else None
    states = []
    with TelemetryRecorder(sc.geometry.frame(), tlog_path=tlog_path,
                           mavlink_out=mavlink_out) as rec:
        for st in fly(plan, scenario=sc, aircraft=sc.eve.aircraft, wind_ned=wind,
                      turbulence=sc.eve.turbulence, seed=sc.seed, duration_s=duration_s,
                      rate_hz=sc.eve.telemetry_hz):
            rec.record(st)
            states.append(st)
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


def read_source(source, sc: Scenario, *, eve_sysid: int | None = None,
                duration_s: float | None = None):
    """A TruthTrack from a tlog path or a pymavlink connection string (MAVLink only).

    ``duration_s`` bounds a live source (stop once the track covers it)."""
    from .mavlink import read_truth
    if Path(str(source)).is_file():
        return read_truth(str(source), sc.geometry.frame(), eve_sysid=eve_sysid)
    return read_truth(str(source), sc.geometry.frame(), eve_sysid=eve_sysid,
                      duration_s=duration_s)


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
        over["eve.flightplan"] = args.flightplan
    if args.scheme is not None:
        over["allocation.scheme"] = args.scheme
    if args.mse_max is not None:
        over["allocation.mse_max"] = args.mse_max
    if args.solver is not None:
        over["allocation.solver"] = args.solver
    if args.seed is not None:
        over["seed"] = args.seed
    if args.slots is not None:
        over["system.n_slots"] = args.slots
    try:
        return sc.replace(**over) if over else sc
    except InputError as exc:
        raise InputError(str(exc).replace("<override>: ", ""), key=None) from None


def _replay(states, sc: Scenario, conn: str, stop: threading.Event) -> None:
    """Stream recorded truth states to a live MAVLink link, paced to the wall clock."""
    from .mavlink import TelemetryRecorder
    with TelemetryRecorder(sc.geometry.frame(), mavlink_out=conn, realtime=True) as rec:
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
        f"p95 {s['p95_solve_s'] * 1e3:.1f} ms",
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
    with results.staged_dir(out) as stage:
        tlog = stage / "telemetry.tlog"
        states = None
        if args.eve_source:
            src = args.eve_source
            live_s = None if args.slots is None else (args.slots - 1) * sc.system.slot_s
            track = read_source(src, sc, eve_sysid=args.eve_sysid, duration_s=live_s)
            if Path(src).is_file():
                shutil.copyfile(src, tlog)
            else:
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
                                   mavlink_out=None if args.realtime else args.mavlink_out)
            track = read_source(tlog, sc)
        stop = threading.Event()
        streamer = None
        if args.realtime and args.mavlink_out:
            if states is None:
                states = track.states()
            streamer = threading.Thread(target=_replay, args=(states, sc, args.mavlink_out, stop),
                                        daemon=True)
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
