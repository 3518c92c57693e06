"""The flight cache: JSBSim flies the E-UAV, its truth is recorded as MAVLink and read back.

The flight side of the MAVLink boundary, used by the commands and the API: the slot loop
(:func:`isjc_cosim.cosim.simulate`) reads the truth back from the tlog exactly as it
reads any other source (:func:`isjc_cosim.engine.sources.read_source`).
"""

from __future__ import annotations

import hashlib
import json
import tempfile
from pathlib import Path

import pandas as pd

from ..cosim import simulate
from ..flight.fly import Flight
from ..flight.maneuvers import plan_name, scenario_plan
from ..mavlink import TelemetryRecorder
from ..errors import InputError
from ..resources import FLIGHTPLAN_DIR, resolve_flightplan
from ..scenario import Scenario
from .sources import read_own_flight


def flight_key(sc: Scenario, duration_s: float) -> str:
    """Cache key of a flight: plan contents, aircraft, wind, turbulence, seed, duration,
    telemetry rate and origin (what determines the tlog byte for byte); for a generated
    plan also its family and intensity (a key without them is a library or user plan's,
    as before generated plans existed)."""
    plan = scenario_plan(sc)
    d = {"plan": hashlib.sha256(plan.read_bytes()).hexdigest(), "aircraft": sc.eve.aircraft,
         "wind": sc.eve.wind_ned_mps, "turbulence": sc.eve.turbulence, "seed": sc.seed,
         "duration": duration_s, "rate": sc.eve.telemetry_hz,
         "origin": [sc.geometry.origin_lat_deg, sc.geometry.origin_lon_deg,
                    sc.geometry.origin_alt_m]}
    if sc.eve.family:
        d.update(family=sc.eve.family, intensity_g=sc.eve.intensity_g)
    h = hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]
    stem = plan_name(sc.eve.family, sc.eve.intensity_g) if sc.eve.family else plan.stem
    return f"{stem}-{h}"


def record_flight(sc: Scenario, tlog_path: str | Path, *, duration_s: float,
                  mavlink_out: str | None = None, on_plan_end=None) -> list:
    """Fly the E-UAV in JSBSim (lockstep) and record its truth as MAVLink to ``tlog_path``.

    This is the flight side of the boundary, used only by the run command; the slot
    loop then reads the tlog back.  Returns the flown TruthStates (for live replay).
    The flight lasts ``duration_s`` whatever the plan; if the plan ends earlier,
    ``on_plan_end`` (if given) is called with one line saying so.
    """
    flight = Flight(scenario_plan(sc), scenario=sc, duration_s=duration_s)
    states = []
    with TelemetryRecorder(sc.geometry.frame(), tlog_path=tlog_path, mavlink_out=mavlink_out,
                           home=flight.home_geodetic, mav_type=flight.spec.mav_type) as rec:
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


def run_spec(spec) -> tuple[pd.DataFrame, dict]:
    """Run one study run (a :class:`~isjc_cosim.study.RunSpec`): the sweep's run function.

    The flight is cached per flight parameters in ``spec.cache_dir`` and read back
    through MAVLink like any source.
    """
    sc = spec.build_scenario()
    n = sc.system.n_slots
    dur = flight_duration(sc, n)
    if spec.cache_dir:
        track = read_own_flight(cached_flight(sc, spec.cache_dir, duration_s=dur), sc)
    else:
        with tempfile.TemporaryDirectory(prefix="isjc-flight-") as tmp:
            tlog = Path(tmp) / "telemetry.tlog"
            record_flight(sc, tlog, duration_s=dur)
            track = read_own_flight(tlog, sc)
    return simulate(sc, track, n_slots=n, flightplan=scenario_label(sc))


def scenario_label(sc: Scenario) -> str:
    """The ``flightplan`` column of a scenario's own flight: a generated plan's
    ``family_Gg`` name (:func:`~isjc_cosim.flight.maneuvers.plan_name`), else
    :func:`plan_label` of ``eve.flightplan``."""
    if sc.eve.family:
        return plan_name(sc.eve.family, sc.eve.intensity_g)
    return plan_label(sc.eve.flightplan)


def plan_label(name_or_path: str) -> str:
    """The ``flightplan`` column: a library plan's stem, or the path as given."""
    p = Path(name_or_path)
    try:
        rp = resolve_flightplan(name_or_path)
    except InputError:
        return str(name_or_path)
    return rp.stem if rp.parent.resolve() == FLIGHTPLAN_DIR.resolve() else str(p)


