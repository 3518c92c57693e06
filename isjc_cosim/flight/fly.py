"""Fly one flight plan in JSBSim, lockstep, and yield the truth at the telemetry rate.

The loop (all in simulation time, deterministic for a given seed):

* FDM (JSBSim) and the inner loops at ``eve.fdm_hz`` (100 Hz);
* mission sequencing and L1 guidance at :data:`GUIDANCE_HZ` (20 Hz);
* a :class:`~isjc_cosim.truth.TruthState` every 1/``rate_hz`` s from t = 0 to
  t = ``duration_s`` inclusive (so a 92-slot co-simulation has truth at every slot instant).

How long (:func:`plan_sequence` decides statically whether the plan ends):

* no ``duration_s``: until the last mission item completes (the last state is the first
  sample at or after that instant), at most :data:`MAX_FLIGHT_S`; a plan that never
  ends (DO_JUMP repeat -1, NAV_LOITER_UNLIM on its way) is refused before flying, and
  one that has not ended by the cap is an error;
* ``duration_s``: exactly that long.  Shorter than the plan: :attr:`Flight.not_reached`
  lists the items left.  Longer: after the last item the aircraft circles it (the last
  loiter's circle, else 80 m clockwise about the last waypoint at its altitude), as
  ArduPlane loiters at the end of a mission, until ``duration_s``.

Initial condition: the aircraft starts airborne, wings level at the plan's cruise airspeed,
over the first navigation row at its altitude, heading for the second (the first leg;
when the two coincide, heading away from home).  Because JSBSim's trim cannot settle the
brushless-motor propeller, the flight begins :data:`RUN_IN_S` seconds *before* t = 0 on
the backward extension of that leg, with the autopilot flying it; by t = 0 the aircraft
is in trimmed level cruise over the first row, and that run-in is never reported.

A multirotor (``spec.kind == "copter"``) starts hovering over the first row, nose towards
the second, and holds there :data:`COPTER_RUN_IN_S` before t = 0; its outer loops
(:mod:`.copter`) run at the FDM rate and write collective thrust and body rates to the
model's FCS, which closes the rate loops; after its last item it holds position (ArduCopter).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Iterator

import numpy as np

from ..errors import InputError
from ..resources import resolve_flightplan
from ..scenario import MAX_FLIGHT_S, Scenario, check_key
from ..truth import TruthState
from .aircraft import AircraftSpec, resolve_aircraft
from .autopilot import Autopilot
from .copter import IRIS, CopterController, CopterGuidance, PythonRateLoop
from .fdm import FlightDynamics
from .guidance import GuidanceParams, L1Guidance

GUIDANCE_HZ = 20.0
RUN_IN_S = 20.0
#: a multirotor starts hovering over the first row and holds there this long before t = 0
#: (the rotors and the integrators settle)
COPTER_RUN_IN_S = 5.0
#: rows visited by :func:`plan_sequence` before it gives up proving an end
_MAX_PLAN_VISITS = 100_000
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



def plan_sequence(mission) -> tuple[list, object]:
    """The navigation items in the order the executor flies them, and the item that makes
    the plan endless (None when it ends).

    Walks the rows as :class:`~.mission.MissionExecutor` does (DO_JUMP counters not reset
    by outer loops), without flying: NAV_LOITER_UNLIM and a DO_JUMP with repeat -1
    reached on the way never end.  More than ``_MAX_PLAN_VISITS`` visits are reported
    as endless too (the flight could not finish within any sensible cap).
    """
    from .mission import CMD_DO_JUMP, CMD_LOITER_UNLIM
    items = mission.items
    left = {it.index: int(it.params[1]) for it in items if it.command == CMD_DO_JUMP}
    seq, cur = [], 1
    for _ in range(_MAX_PLAN_VISITS):
        if cur >= len(items):
            return seq, None
        it = items[cur]
        if it.command == CMD_DO_JUMP:
            n = left[it.index]
            if n == -1:
                return seq, it
            if n > 0:
                left[it.index] = n - 1
                cur = int(it.params[0])
                continue
            cur += 1
            continue
        if it.is_nav:
            seq.append(it)
            if it.command == CMD_LOITER_UNLIM:
                return seq, it
        cur += 1
    return seq, items[cur]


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
    duration_s : float, optional
        Flight time; default: to the plan's end (module docstring), for a navigator the
        scenario's N slots.
    rate_loop : "fcs" | "python"
        A multirotor's body-rate loops and mixer: in its JSBSim FCS (the default), or in
        :class:`~.copter.PythonRateLoop` (the same loops, for the benchmark and its check).
    Other parameters default to the scenario's ``eve`` section.

    After :meth:`states`: :attr:`end_s` (when the last item completed, None if it did
    not), :attr:`not_reached` (navigation items not completed), :attr:`duration_s`.
    """

    def __init__(self, flightplan=None, *, scenario: Scenario | None = None, aircraft=None,
                 wind_ned=None, turbulence=None, seed=None, duration_s=None, rate_hz=None,
                 navigator=None, guidance: GuidanceParams | None = None, rate_loop: str = "fcs"):
        sc = scenario if scenario is not None else Scenario()
        ev = sc.eve
        if rate_loop not in ("fcs", "python"):
            raise ValueError(f"rate_loop must be 'fcs' or 'python', got {rate_loop!r}")
        self.rate_loop = rate_loop
        self.scenario = sc
        self.frame = sc.geometry.frame()
        self.spec: AircraftSpec = resolve_aircraft(aircraft or ev.aircraft)
        # arguments given here are checked against the scenario fields they stand for
        self.rate_hz = float(ev.telemetry_hz if rate_hz is None
                             else check_key("eve.telemetry_hz", rate_hz, key="rate_hz"))
        # no duration: fly the plan to its end (a plan-less navigator flies N slots)
        self.to_end = duration_s is None and navigator is None
        if self.to_end:
            self.duration_s = math.inf
        elif duration_s is None:
            self.duration_s = float(sc.system.n_slots * sc.system.slot_s)
        else:
            self.duration_s = check_duration(duration_s, key="duration_s")
        self.seed = int(sc.seed if seed is None else check_key("seed", seed, key="seed"))
        self.turbulence = ev.turbulence if turbulence is None else check_key(
            "eve.turbulence", turbulence, key="turbulence")
        self.wind_ned = list(ev.wind_ned_mps if wind_ned is None else check_key(
            "eve.wind_ned_mps", [float(w) for w in wind_ned], key="wind_ned"))
        self.guidance = L1Guidance(guidance or GuidanceParams(
            bank_limit_deg=min(ev.bank_limit_deg, self.spec.max_bank_deg),
            l1_period_s=ev.l1_period_s))
        self.fdm_hz = float(ev.fdm_hz)
        self.cruise_mps = float(ev.cruise_speed_mps)
        self.plan_path = None
        if navigator is None:
            from .mission import MissionExecutor, load_mission
            self.plan_path = resolve_flightplan(flightplan or ev.flightplan)
            copter = self.spec.kind == "copter"
            mission = load_mission(self.plan_path, self.frame, airspeed_range_mps=(
                self.spec.min_airspeed_mps, self.spec.max_airspeed_mps), aircraft=self.spec.name,
                **({"min_speed_mps": self.spec.min_airspeed_mps} if copter else {}))
            self.mission = mission
            self.sequence, endless = plan_sequence(mission)
            if self.to_end and endless is not None:
                why = ("DO_JUMP with repeat -1 loops for ever" if endless.name == "DO_JUMP" else
                       f"{endless.name} never completes")
                raise InputError(f"the plan never ends (row {endless.index}: {why}); give "
                                 "--duration to fly it for a stated time", source=str(self.plan_path),
                                 line=endless.line)
            self._new_executor = lambda: MissionExecutor(  # noqa: E731
                mission, cruise_speed_mps=min(self.cruise_mps, self.spec.max_airspeed_mps),
                duration_s=None if self.to_end else self.duration_s, copter=copter)
            self.executor = self._new_executor()
            self.start = self._start_from_mission(mission)
        else:
            self._new_executor = None
            self.executor = navigator
            self.start = navigator.start
            self.mission, self.sequence = None, []
        self.min_agl_m = math.inf
        self.wall_s = float("nan")
        self.end_s: float | None = None

    @property
    def home_geodetic(self) -> tuple:
        """The plan's home (row 0), else the scenario origin: lat, lon [deg], alt MSL [m]."""
        if self.mission is not None:
            return tuple(self.mission.home_geodetic)
        return (self.frame.lat0_deg, self.frame.lon0_deg, self.frame.alt0_m)

    @property
    def not_reached(self) -> list:
        """Navigation items of the plan's sequence not completed in the flight so far."""
        if self.mission is None:
            return []
        done = sum(1 for e in self.executor.events if e["kind"] == "done")
        return self.sequence[done:]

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
        copter = spec.kind == "copter"
        g_every = max(1, int(round(fhz / GUIDANCE_HZ)))
        if copter:      # hovering over the first row, nose towards the second
            n_run = int(round(COPTER_RUN_IN_S * fhz))
            dyn.initialise(p_start, heading, 0.0, 0.0)
            ctrl = CopterController(spec.copter, 1.0 / fhz)
            py_rates = PythonRateLoop(IRIS, 1.0 / fhz) if self.rate_loop == "python" else None
            if py_rates is not None:
                dyn.external_rotors()
            cguide = CopterGuidance(spec.copter, g_every / fhz)
            run_in = _Leg(p_start, p_start, float(p_start[2]), 0.0, mode="hold")
        else:
            v0 = min(spec.max_airspeed_mps, max(spec.min_airspeed_mps, v0))
            u = np.array([math.sin(heading), math.cos(heading), 0.0])
            n_run = int(round(RUN_IN_S * fhz))
            p0 = p_start - u * v0 * RUN_IN_S
            dyn.initialise(p0, heading, v0, spec.throttle0)
            ap = Autopilot(spec.gains, 1.0 / fhz, throttle0=spec.throttle0, alpha0=spec.alpha0_rad)
            run_in = _Leg(p0, p_start, float(p_start[2]), v0)
        to_end = self.to_end
        n_total = None if to_end else n_run + int(round(self.duration_s * fhz))
        n_samples = None if to_end else int(math.floor(self.duration_s * self.rate_hz + 1e-9)) + 1
        n_cap = n_run + int(round(MAX_FLIGHT_S * fhz))

        def sample_step(k: int) -> int:
            return n_run + int(round(k * fhz / self.rate_hz))

        vmin, vmax = spec.min_airspeed_mps, spec.max_airspeed_mps
        next_k = 0
        next_step = sample_step(0)
        sp = None
        v_c = None
        agl_m = dyn.agl_m
        self.end_s = None
        j = 0
        while True:
            if j % g_every == 0 or sp is None:
                x, y, z, vx, vy, vz = dyn.guidance_state()
                t_rel = (j - n_run) / fhz
                if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
                    raise RuntimeError(f"JSBSim state diverged at t = {t_rel:.2f} s")
                nav = run_in if j < n_run else self.executor.update(
                    t_rel, np.array((x, y, z)), np.array((vx, vy, vz)))
                if self.end_s is None and getattr(self.executor, "finished", False):
                    self.end_s = next(e["t_s"] for e in self.executor.events
                                      if e["kind"] == "mission_complete")
                if copter:
                    sp = cguide.update(nav, x, y, z, vx, vy, vz, dyn.attitude()[2])
                else:
                    sp = self.guidance.update(nav, x, y, vx, vy)
                    if spec.v_min_level_mps > 0:       # bank for the load factor we can pull
                        n_max = (dyn.airspeed_mps() / spec.v_min_level_mps) ** 2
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
            last = False
            while (n_samples is None or next_k < n_samples) and next_step == j:
                yield dyn.truth((j - n_run) / fhz)     # = k / rate when rate divides fdm_hz
                next_k += 1
                next_step = sample_step(next_k)
                last = to_end and self.end_s is not None   # first sample after the end
            if j == n_total or last:
                break
            if to_end and j >= n_cap:
                left = ", ".join(f"{it.index} ({it.name})" for it in self.not_reached[:5])
                raise self._where(f"the plan did not end within {MAX_FLIGHT_S:g} s of flight "
                                  f"(items not completed: {left})", MAX_FLIGHT_S)
            if copter:
                cmd = ctrl.step(sp, *dyn.guidance_state(), *dyn.attitude())
                if py_rates is None:
                    dyn.command(*cmd)
                else:
                    dyn.command_rotors(py_rates.step(*cmd, *dyn.body_rates()))
                dyn.step()
                j += 1
                continue
            # the steps up to the next guidance step, sample, end or cap (and the end of
            # the run-in, from which the lowest AGL counts) need the inner loops alone
            stop = j + g_every - j % g_every
            if (n_samples is None or next_k < n_samples) and next_step < stop:
                stop = next_step
            if n_total is not None and n_total < stop:
                stop = n_total
            if to_end and n_cap < stop:
                stop = n_cap
            if j + 1 < n_run < stop:
                stop = n_run
            k, low, bad = dyn.autopilot_steps(ap, max(1, stop - j), sp.roll_rad, sp.altitude_m, v_c)
            if j + 1 >= n_run and low < self.min_agl_m:
                self.min_agl_m = low
            j += k
            if bad is not None:
                raise self._where(f"the aircraft touched the ground (AGL {bad:.1f} m)",
                                  (j - n_run) / fhz)
        if to_end:
            self.duration_s = (j - n_run) / fhz
        self.wall_s = time.perf_counter() - wall0


def fly(flightplan=None, *, scenario=None, aircraft=None, wind_ned=None, turbulence=None,
        seed=None, duration_s=None, rate_hz=None) -> Iterator[TruthState]:
    """Fly ``flightplan`` in JSBSim, lockstep; yield :class:`TruthState` at ``rate_hz``
    from t = 0 to ``duration_s`` inclusive (defaults: the scenario's ``eve`` section; no
    duration: to the plan's end, see the module docstring)."""
    return Flight(flightplan, scenario=scenario, aircraft=aircraft, wind_ned=wind_ned,
                  turbulence=turbulence, seed=seed, duration_s=duration_s,
                  rate_hz=rate_hz).states()


def check_duration(duration_s, *, source: str | None = None, key: str = "duration_s") -> float:
    """A flight time limit: a finite number of seconds in (0, MAX_FLIGHT_S]."""
    if isinstance(duration_s, bool) or not isinstance(duration_s, (int, float)) \
            or not 0.0 < duration_s <= MAX_FLIGHT_S:
        raise InputError(f"expected a flight time in (0, {MAX_FLIGHT_S:g}] s (the longest "
                         f"flight), got {duration_s!r}", source=source, key=key)
    return float(duration_s)


def end_of_plan_note(flight: Flight, option: str) -> str:
    """One line: when the plan ended (and the loiter after it), or what it did not reach."""
    if flight.end_s is not None:
        last = flight.sequence[-1] if flight.sequence else None
        after = flight.duration_s - flight.end_s
        tail = (f"; then loitered about row {last.index} for {after:.1f} s (until "
                f"{flight.duration_s:g} s)" if not flight.to_end and after > 0 and last is not None
                else "")
        return f"mission complete at t = {flight.end_s:.1f} s (last item completed){tail}"
    left = flight.not_reached
    listed = ", ".join(f"row {it.index} ({it.name})" for it in left[:8])
    more = f" and {len(left) - 8} more" if len(left) > 8 else ""
    return (f"isjc-cosim: warning: {option} {flight.duration_s:g} s ends before the plan: "
            f"{len(left)} item(s) not completed: {listed}{more}")
