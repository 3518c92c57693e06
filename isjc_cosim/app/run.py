"""``isjc-cosim run``: one co-simulation run into a result folder.

Builds the validated :class:`~isjc_cosim.scenario.Scenario` from the file and the
options, sources the truth (JSBSim through the flight cache, or a recorded or live
MAVLink source), runs the slot loop and writes ``slots.parquet``, ``summary.json``,
``telemetry.tlog`` and ``figures/`` atomically (:func:`~isjc_cosim.engine.staging.staged_dir`).
"""

from __future__ import annotations

import math
import shutil
import sys
import threading
import warnings
from pathlib import Path

from .. import results
from ..arguments import check_sysid
from ..cosim import simulate
from ..errors import InputError
from ..flight.aircraft import resolve_aircraft
from ..flight.mission import load_mission
from ..mavlink import TelemetryRecorder
from ..mavlink.live import is_connection_string
from ..resources import resolve_flightplan
from ..scenario import Scenario, load_scenario, with_overrides
from ..flight.maneuvers import scenario_plan
from ..engine.flights import flight_duration, record_flight, scenario_label
from ..engine.sources import read_own_flight, read_source
from ..engine.staging import staged_dir
from .flags import RUN_FLAGS, overrides


def _scenario_from_args(args) -> Scenario:
    sc = load_scenario(args.scenario)
    if args.flightplan is not None:
        resolve_flightplan(args.flightplan)
    over = {}
    for key, (value, flag) in overrides(args, RUN_FLAGS).items():
        over[key] = (value, flag)
        if key == "eve.flightplan":
            over["eve.family"] = ("", flag)     # the file, not a generated plan
            over["eve.intensity_g"] = (0.0, flag)
    sc = with_overrides(sc, over, base_source=args.scenario and str(args.scenario)) if over else sc
    if not args.eve_source:
        _check_flight_names(sc, args.scenario)
    return sc


def _check_flight_names(sc: Scenario, source) -> None:
    """The plan and the aircraft JSBSim will fly exist: checked at load, naming the key."""
    for key, resolve, value in (("eve.flightplan", resolve_flightplan, sc.eve.flightplan),
                                ("eve.aircraft", resolve_aircraft, sc.eve.aircraft)):
        try:
            resolve(value)
        except InputError as exc:
            raise InputError(exc.message, source=None if source is None else str(source),
                             key=key) from None
    if sc.eve.family:                    # a generated plan inside the aircraft's envelope
        from ..flight.maneuvers import check_intensity
        check_intensity(sc, source=None if source is None else str(source))


def _replay(states, sc: Scenario, conn: str, stop: threading.Event, home=None) -> None:
    """Stream recorded truth states to a live MAVLink link, paced to the wall clock
    (``home``: the flight plan's, for HOME_POSITION and ``relative_alt``)."""
    with TelemetryRecorder(sc.geometry.frame(), mavlink_out=conn, realtime=True,
                           home=home) as rec:
        for st in states:
            if stop.is_set():
                break
            rec.record(st)


def format_summary(summary: dict, out: Path, figures: bool = True) -> str:
    """A few readable lines for the terminal."""
    s = summary
    outage = s['secrecy_outage_rate']
    # the rate is per scheduled user: with nobody scheduled it is undefined, not zero
    outage = ("n/a (no user scheduled: the rate is per scheduled user)" if math.isnan(outage)
              else f"{outage:.3f}")
    return "\n".join([
        f"isjc-cosim run: scheme {s['scheme']}, MSE_max {s['mse_max']:g}, {s['slots']} slots "
        f"in {s['wall_s']:.1f} s",
        f"  users scheduled per slot   {s['avg_scheduled']:.2f}   securely served (true) "
        f"{s['avg_secure_true']:.2f}   secrecy outage rate {outage}",
        f"  tracking RMSE              position {s['pos_rmse_m']:.2f} m   velocity "
        f"{s['vel_rmse_mps']:.2f} m/s   ANEES {s['anees']:.2f}",
        f"  allocation time per slot   median {s['median_solve_s'] * 1e3:.1f} ms   "
        f"p95 {s['p95_solve_s'] * 1e3:.1f} ms   deadline misses {s['deadline_misses']}",
        *([f"  tracker {s['oracle']}: an analysis oracle told the truth, not a deployable "
           "tracker"] if s.get("oracle") else []),
        f"  wrote {out}/slots.parquet, summary.json, telemetry.tlog" + (", figures/" if figures
                                                                     else ""),
    ])


def _recorded_truth(args, sc: Scenario, tlog: Path):
    """The truth of ``--eve-source`` (a tlog or a live link), its problems said one line
    each; the truth the run used is stored as the result's ``telemetry.tlog``."""
    src = args.eve_source
    n_live = args.slots if args.slots is not None else sc.system.n_slots
    live_s = (n_live - 1) * sc.system.slot_s
    on_progress = None
    if is_connection_string(str(src)) and not Path(src).is_file():
        # a live stream may never end by itself: it is read for the run's slots
        print(f"isjc-cosim: reading {src} until it covers {live_s:g} s of track "
              f"({n_live} slots{'' if args.slots is not None else ', the scenario default; --slots sets it'})"
              " or goes quiet", file=sys.stderr)

        def on_progress(covered: float) -> None:
            print(f"isjc-cosim: {src}: {covered:.1f} of {live_s:g} s of track", file=sys.stderr)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        track = read_source(src, sc, eve_sysid=args.eve_sysid, duration_s=live_s,
                            on_progress=on_progress,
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
        with TelemetryRecorder(sc.geometry.frame(), tlog_path=tlog) as rec:
            for st in track.states():
                rec.record(st)
    return track, (Path(src).stem if Path(src).is_file() else str(src))


def _flown_truth(args, sc: Scenario, tlog: Path, label: str, progress: bool):
    """JSBSim flies the scenario's plan for N slots into ``tlog``; the truth is read back
    from it through MAVLink.  Returns the track and the flown states (for live replay)."""
    dur = flight_duration(sc, sc.system.n_slots)
    if progress:
        print(f"flying {label} in JSBSim ({dur:.0f} s)", file=sys.stderr)
    states = record_flight(sc, tlog, duration_s=dur,
                           mavlink_out=None if args.realtime else args.mavlink_out,
                           on_plan_end=lambda note: print(f"isjc-cosim: warning: {note}",
                                                          file=sys.stderr))
    return read_own_flight(tlog, sc), states


def _start_replay(args, sc: Scenario, track, states, stop: threading.Event):
    """Live mode with ``--mavlink-out``: a thread streaming the truth in step with the
    slots (None otherwise)."""
    if not (args.realtime and args.mavlink_out):
        return None
    if states is None:
        states = track.states()
    home = None
    if not args.eve_source:
        home = load_mission(scenario_plan(sc),
                            sc.geometry.frame()).home_geodetic
    streamer = threading.Thread(target=_replay, args=(states, sc, args.mavlink_out, stop, home),
                                daemon=True)
    streamer.start()
    return streamer


def run_command(args) -> int:
    """``isjc-cosim run [SCENARIO.toml] [...]``."""
    if args.eve_source and args.flightplan:
        raise InputError("give either --flightplan (JSBSim flies it) or --eve-source "
                         "(recorded or live MAVLink), not both", key="--eve-source")
    if not args.eve_source:
        for flag in ("eve_anchor", "eve_alt", "eve_window", "eve_sysid"):
            if getattr(args, flag, None) is not None:
                raise InputError("places or selects a recorded or live source: it needs "
                                 "--eve-source (JSBSim's own flight is in the scenario's frame)",
                                 key="--" + flag.replace("_", "-"))
        if getattr(args, "eve_strict", False):
            raise InputError("checks a recorded or live source: it needs --eve-source",
                             key="--eve-strict")
    check_sysid(args.eve_sysid, "--eve-sysid")
    if args.slots is not None and args.slots < 2:
        raise InputError(f"expected at least 2 slots (slot 1 initialises the tracker), "
                         f"got {args.slots}", key="--slots")
    sc = _scenario_from_args(args)
    out = Path(args.out)
    progress = not getattr(args, "no_progress", False) and sys.stderr.isatty()
    with staged_dir(args.out) as stage:     # refuses a target not ours
        tlog = stage / "telemetry.tlog"
        states = None
        if args.eve_source:
            track, label = _recorded_truth(args, sc, tlog)
            n_slots = args.slots
        else:
            label = scenario_label(sc)
            track, states = _flown_truth(args, sc, tlog, label, progress)
            n_slots = sc.system.n_slots
        stop = threading.Event()
        streamer = _start_replay(args, sc, track, states, stop)
        try:
            slots, summary = simulate(sc, track, n_slots=n_slots, flightplan=label,
                                      progress=progress, realtime=args.realtime)
        finally:
            stop.set()
            if streamer is not None:
                streamer.join(timeout=5)
        results.write_parquet(stage / "slots.parquet", slots)
        results.write_json(stage / "summary.json", summary)
        if not getattr(args, "no_figures", False):
            from .. import plots     # matplotlib only when a figure is drawn
            plots.run_figures(sc, slots, stage / "figures")
    print(format_summary(summary, out, figures=not getattr(args, "no_figures", False)))
    return 0
