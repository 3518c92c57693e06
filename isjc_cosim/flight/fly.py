"""Fly one flight plan in JSBSim, lockstep, and yield the truth at the telemetry rate.

The loop (all in simulation time, deterministic for a given seed):

* FDM (JSBSim) and the inner loops at ``eve.fdm_hz`` (100 Hz);
* mission sequencing and L1 guidance at :data:`GUIDANCE_HZ` (20 Hz);
* a :class:`~isjc_cosim.truth.TruthState` every 1/``rate_hz`` s from t = 0 to
  t = ``duration_s`` inclusive (so a 92-slot co-simulation has truth at every slot instant).

Initial condition: the aircraft starts airborne, wings level at the plan's cruise airspeed,
over the first navigation row at its altitude, heading for the second (the first leg;
when the two coincide, heading away from home).  Because JSBSim's trim cannot settle the
brushless-motor propeller, the flight begins :data:`RUN_IN_S` seconds *before* t = 0 on
the backward extension of that leg, with the autopilot flying it; by t = 0 the aircraft
is in trimmed level cruise over the first row, and that run-in is never reported.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass
from typing import Iterator

import numpy as np

from ..errors import InputError
from ..resources import resolve_flightplan
from ..scenario import Scenario, load_scenario
from ..truth import TruthState
from .aircraft import AircraftSpec, resolve_aircraft
from .autopilot import Autopilot
from .fdm import FlightDynamics
from .guidance import GuidanceParams, L1Guidance

GUIDANCE_HZ = 20.0
RUN_IN_S = 20.0
#: slew rate of the airspeed command [m/s^2] (a DO_CHANGE_SPEED is flown as a ramp)
AIRSPEED_SLEW_MPS2 = 1.0


@dataclass
class _Leg:
    """A NavTarget-shaped straight leg used for the run-in."""

    prev_enu: np.ndarray
    target_enu: np.ndarray
    altitude_m: float
    airspeed_mps: float
    mode: str = "track"
    loiter_radius_m: float = 80.0
    loiter_cw: bool = True
    acceptance_m: float = 0.0
    index: int = -1



class Flight:
    """One lockstep flight; iterate :meth:`states`.  :attr:`executor` holds the mission's
    events and waypoint passes afterwards.

    Parameters
    ----------
    flightplan : str or path, optional
        Library plan name or ``.waypoints`` file (default ``scenario.eve.flightplan``).
    navigator : object, optional
        Instead of a plan: anything with ``update(t_s, pos_enu, vel_enu) -> NavTarget``
        plus ``start`` = (pos_enu (3,), heading_rad, airspeed_mps); used by tests.
    Other parameters default to the scenario's ``eve`` section.
    """

    def __init__(self, flightplan=None, *, scenario: Scenario | None = None, aircraft=None,
                 wind_ned=None, turbulence=None, seed=None, duration_s=None, rate_hz=None,
                 navigator=None, guidance: GuidanceParams | None = None):
        sc = scenario if scenario is not None else Scenario()
        ev = sc.eve
        self.scenario = sc
        self.frame = sc.geometry.frame()
        self.spec: AircraftSpec = resolve_aircraft(aircraft or ev.aircraft)
        self.rate_hz = float(rate_hz if rate_hz is not None else ev.telemetry_hz)
        if not 1.0 <= self.rate_hz <= 50.0:
            raise InputError(f"telemetry rate must be 1..50 Hz, got {self.rate_hz}", key="rate")
        self.duration_s = float(duration_s if duration_s is not None
                                else sc.system.n_slots * sc.system.slot_s)
        if not self.duration_s > 0:
            raise InputError(f"duration must be > 0 s, got {self.duration_s}", key="duration")
        self.seed = int(seed if seed is not None else sc.seed)
        self.turbulence = turbulence if turbulence is not None else ev.turbulence
        self.wind_ned = [float(w) for w in (wind_ned if wind_ned is not None else ev.wind_ned_mps)]
        if len(self.wind_ned) != 3 or not all(map(math.isfinite, self.wind_ned)):
            raise InputError(f"wind must be three finite numbers (N E D), got {wind_ned!r}",
                             key="wind")
        self.guidance = L1Guidance(guidance or GuidanceParams(
            bank_limit_deg=min(ev.bank_limit_deg, self.spec.max_bank_deg),
            l1_period_s=ev.l1_period_s))
        self.fdm_hz = float(ev.fdm_hz)
        self.cruise_mps = float(ev.cruise_speed_mps)
        self.plan_path = None
        if navigator is None:
            from .mission import MissionExecutor, load_mission
            self.plan_path = resolve_flightplan(flightplan or ev.flightplan)
            mission = load_mission(self.plan_path, self.frame)
            self._new_executor = lambda: MissionExecutor(  # noqa: E731
                mission, cruise_speed_mps=self.cruise_mps, duration_s=self.duration_s)
            self.executor = self._new_executor()
            self.start = self._start_from_mission(mission)
        else:
            self._new_executor = None
            self.executor = navigator
            self.start = navigator.start
        self.min_agl_m = math.inf
        self.wall_s = float("nan")

    def _start_from_mission(self, mission):
        """Over the first navigation row at its altitude, heading for the second (the
        library plans are drawn that way; home, row 0, is the origin)."""
        first, second = mission.first_leg()
        d = second[:2] - first[:2]
        if math.hypot(*d) < 1.0:
            d = first[:2] - np.asarray(mission.home_enu, dtype=float)[:2]
        if math.hypot(*d) < 1.0:
            d = np.array([0.0, 1.0])
        heading = math.atan2(d[0], d[1])
        return np.array(first, dtype=float), heading, self.cruise_mps

    def _where(self, what: str, t: float) -> InputError:
        src = str(self.plan_path) if self.plan_path is not None else "<navigator>"
        return InputError(f"{what} at t = {t:.2f} s", source=src)

    def states(self) -> Iterator[TruthState]:
        """Yield the truth at t = 0, 1/rate, ..., duration (inclusive); each call flies
        the plan afresh (a new JSBSim instance and mission executor)."""
        wall0 = time.perf_counter()
        if self._new_executor is not None:
            self.executor = self._new_executor()
        self.min_agl_m = math.inf
        spec = self.spec
        fhz = self.fdm_hz
        dyn = FlightDynamics(spec, self.frame, fdm_hz=fhz, wind_ned=self.wind_ned,
                             turbulence=self.turbulence, seed=self.seed)
        p_start, heading, v0 = self.start
        p_start = np.asarray(p_start, dtype=float)
        v0 = min(spec.max_airspeed_mps, max(spec.min_airspeed_mps, v0))
        u = np.array([math.sin(heading), math.cos(heading), 0.0])
        n_run = int(round(RUN_IN_S * fhz))
        p0 = p_start - u * v0 * RUN_IN_S
        dyn.initialise(p0, heading, v0, spec.throttle0)
        ap = Autopilot(spec.gains, 1.0 / fhz, throttle0=spec.throttle0, alpha0=spec.alpha0_rad)
        run_in = _Leg(p0, p_start, float(p_start[2]), v0)
        g_every = max(1, int(round(fhz / GUIDANCE_HZ)))
        n_total = n_run + int(round(self.duration_s * fhz))
        n_samples = int(math.floor(self.duration_s * self.rate_hz + 1e-9)) + 1
        sample_steps = [n_run + int(round(k * fhz / self.rate_hz)) for k in range(n_samples)]
        vmin, vmax = spec.min_airspeed_mps, spec.max_airspeed_mps
        next_k = 0
        sp = None
        v_c = None
        agl_m = dyn.agl_m
        for j in range(n_total + 1):
            if j % g_every == 0 or sp is None:
                x, y, z, vx, vy, vz = dyn.guidance_state()
                t_rel = (j - n_run) / fhz
                if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
                    raise RuntimeError(f"JSBSim state diverged at t = {t_rel:.2f} s")
                nav = run_in if j < n_run else self.executor.update(
                    t_rel, np.array((x, y, z)), np.array((vx, vy, vz)))
                sp = self.guidance.update(nav, x, y, vx, vy)
                if spec.v_min_level_mps > 0:           # bank for the load factor we can pull
                    n_max = (dyn.sensors().airspeed / spec.v_min_level_mps) ** 2
                    lim = math.acos(min(1.0, 1.0 / n_max)) if n_max > 1.0 else 0.0
                    sp.roll_rad = max(-lim, min(lim, sp.roll_rad))
                v_want = min(vmax, max(vmin, sp.airspeed_mps))
                dv = AIRSPEED_SLEW_MPS2 * g_every / fhz
                v_c = v_want if v_c is None else min(v_c + dv, max(v_c - dv, v_want))
            agl = agl_m()                                 # every FDM step
            if not agl > 0.0:                             # at or below ground, or NaN
                raise self._where(f"the aircraft touched the ground (AGL {agl:.1f} m)",
                                  (j - n_run) / fhz)
            if j >= n_run and agl < self.min_agl_m:
                self.min_agl_m = agl
            while next_k < n_samples and sample_steps[next_k] == j:
                yield dyn.truth((j - n_run) / fhz)     # = k / rate when rate divides fdm_hz
                next_k += 1
            if j == n_total:
                break
            dyn.command(*ap.step(dyn.sensors(), sp.roll_rad, sp.altitude_m, v_c))
            dyn.step()
        self.wall_s = time.perf_counter() - wall0


def fly(flightplan=None, *, scenario=None, aircraft=None, wind_ned=None, turbulence=None,
        seed=None, duration_s=None, rate_hz=None) -> Iterator[TruthState]:
    """Fly ``flightplan`` in JSBSim, lockstep; yield :class:`TruthState` at ``rate_hz``
    from t = 0 to ``duration_s`` inclusive (defaults: the scenario's ``eve`` section and
    N slots of delta seconds)."""
    return Flight(flightplan, scenario=scenario, aircraft=aircraft, wind_ned=wind_ned,
                  turbulence=turbulence, seed=seed, duration_s=duration_s,
                  rate_hz=rate_hz).states()


def fly_command(args) -> int:
    """``isjc-cosim fly FLIGHTPLAN --out FILE.tlog ...`` (DESIGN.md section 3)."""
    from ..mavlink import TelemetryRecorder
    from ..outputs import check_tlog_target

    check_tlog_target(args.out)     # before any work: never replaces what is not ours
    sc = load_scenario(args.scenario)
    flight = Flight(args.flightplan, scenario=sc, aircraft=args.aircraft, wind_ned=args.wind,
                    turbulence=args.turbulence, seed=args.seed, duration_s=args.duration,
                    rate_hz=args.rate)
    n = 0
    with TelemetryRecorder(flight.frame, tlog_path=args.out, mavlink_out=args.mavlink_out,
                           realtime=bool(args.realtime)) as rec:
        for st in flight.states():
            rec.record(st)
            n += 1
    passes = flight.executor.waypoint_passes()
    print(f"flew {flight.plan_path.name} with {flight.spec.name}: {n} states at {flight.rate_hz:g} Hz "
          f"over {flight.duration_s:g} s, {len(passes)} waypoints reached, min AGL "
          f"{flight.min_agl_m:.1f} m, wall {flight.wall_s:.2f} s -> {args.out}", file=sys.stdout)
    return 0
