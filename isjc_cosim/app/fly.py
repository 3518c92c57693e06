"""``isjc-cosim fly FLIGHTPLAN --out FILE.tlog``: one JSBSim flight recorded as MAVLink."""

from __future__ import annotations

import sys

from ..errors import InputError
from ..flight.aircraft import resolve_aircraft
from ..flight.fly import Flight, check_duration, end_of_plan_note
from ..mavlink import TelemetryRecorder
from ..scenario import Scenario, load_scenario, with_overrides
from ..engine.staging import check_tlog_target
from .flags import FLY_FLAGS, overrides


def fly_scenario(args) -> Scenario:
    """The scenario the flight flies: the file (or the paper's) with the options set,
    validated before any work; the aircraft (option or scenario key) must exist."""
    if args.duration is not None:
        check_duration(args.duration, key="--duration")
    sc = load_scenario(args.scenario)
    over = overrides(args, FLY_FLAGS)
    if over:
        sc = with_overrides(sc, over, base_source=args.scenario and str(args.scenario))
    key, src = (("--aircraft", None) if args.aircraft is not None else
                ("eve.aircraft", args.scenario))
    try:
        resolve_aircraft(sc.eve.aircraft)
    except InputError as exc:
        raise InputError(exc.message, source=src and str(src), key=key) from None
    return sc


def fly_command(args) -> int:
    """``isjc-cosim fly FLIGHTPLAN --out FILE.tlog ...``."""
    check_tlog_target(args.out)     # before any work: never replaces what is not ours
    sc = fly_scenario(args)
    flight = Flight(args.flightplan, scenario=sc, duration_s=args.duration)
    n = 0
    with TelemetryRecorder(flight.frame, tlog_path=args.out, mavlink_out=args.mavlink_out,
                           realtime=bool(args.realtime), home=flight.home_geodetic,
                           mav_type=flight.spec.mav_type) as rec:
        for st in flight.states():
            rec.record(st)
            n += 1
        if n < 2:       # raised inside the recorder: nothing is written
            raise InputError(f"the plan is complete at t = {flight.duration_s:g} s, before a "
                             "second state: a degenerate plan (one repeated point, or every "
                             "item done where the aircraft starts) flies no track -- give "
                             "waypoints apart, or --duration", source=str(args.flightplan))
    passes = flight.executor.waypoint_passes()
    print(f"flew {flight.plan_path.name} with {flight.spec.name}: {n} states at {flight.rate_hz:g} Hz "
          f"over {flight.duration_s:g} s, {len(passes)} waypoints reached, min AGL "
          f"{flight.min_agl_m:.1f} m, wall {flight.wall_s:.2f} s -> {args.out}", file=sys.stdout)
    print(end_of_plan_note(flight, "--duration"), file=sys.stdout if flight.end_s is not None
          else sys.stderr)
    return 0
