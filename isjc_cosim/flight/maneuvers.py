"""Generated flight plans: one maneuver family at a stated intensity, at fixed geometry.

A family draws a pattern about a straight centreline through a fixed region; its
intensity G is the peak lateral acceleration the pattern asks of the aircraft, in g (for
``speed`` the longitudinal acceleration).  At G = 0 every family is the same straight
pass.  With V the cruise airspeed and g = 9.80665 m/s^2:

* ``weave``: the centreline bent into y = A sin(2 pi x / lambda + phase), a waypoint every
  lambda / 16; A is sized so that the flight's own L1 guidance, flying the plan, commands
  a peak of G g (:func:`guided_peak_mps2`; the curve's own curvature A (2 pi / lambda)^2
  is ~0.9 G, the L1 loop's overshoot the rest);
* ``turn``: one constant-bank orbit (NAV_LOITER_TURNS, one turn) tangent to the
  centreline, away from the I-UAV, of radius R = V^2 / (G g), its middle at mid-run
  (L1 is exact on a circle: no sizing);
* ``jink``: a zigzag of legs of fixed length, each vertex an abrupt heading step
  Delta psi, sized like the weave: the L1 law answers a step with a = 2 V^2 sin(eta) / L1
  (Park eq. 1), eta the angle to its reference point on the new leg;
* ``speed``: the centreline flown at the airspeed V + Delta V / 2 sin(2 pi t / P), whose
  peak acceleration pi Delta V / P is G g divided by the airspeed loop's measured gain
  :data:`SPEED_LOOP_GAIN`, commanded as a staircase of DO_CHANGE_SPEED rows.

Fixed geometry: the plan flies east at :data:`ALT_M`, its pattern centred at mid-run on
the point :data:`OFFSET_M` north of the I-UAV, so every level shares the centreline, the
closest approach and the altitude.  A 92 s pass spans 2.1 km, and a pattern that turns
shortens it, so the time-mean range to the I-UAV then falls (``docs/calibration.md``);
with ``eve.maneuver_hold = "range"`` the centreline's offset is solved instead so that
the time-mean horizontal range over the run's slots equals that of the G = 0 pass.

The envelope (:func:`envelope`): bank, load factor n = 1 / cos(bank) and the stall
margin V / (V_min sqrt(n)) from the aircraft model (``AircraftSpec.v_min_level_mps``) and
the guidance's bank limit; an intensity beyond it is refused naming the limit.  Values
and reasoning: ``docs/calibration.md`` ("Generated plans").
"""

from __future__ import annotations

import atexit
import copy
import dataclasses
import hashlib
import json
import math
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import brentq

from ..errors import InputError
from ..scenario import Scenario
from .fly import AIRSPEED_SLEW_MPS2
from .guidance import G0

FAMILIES = ("weave", "turn", "jink", "speed")

#: the pattern's centre: this far north of the I-UAV (the ``straight`` plan's offset) [m]
OFFSET_M = 110.0
#: altitude of every generated plan above ground (the ``straight`` plan's) [m]
ALT_M = 120.0
#: the plan flies on this long past the run's slots, so it never ends inside them [s]
MARGIN_S = 30.0
#: weave wavelength [m]: over 4 L1 distances (66 m at 23 m/s), so L1 follows its curvature
WEAVE_WAVELENGTH_M = 400.0
#: waypoints per weave wavelength, and their acceptance radius [m] (a polyline's corners
#: are heading steps the L1 law answers at once: many small ones, taken close, follow
#: the curve's own curvature)
WEAVE_POINTS = 16
DENSE_ACCEPT_M = 5.0
#: jink leg length [m] (the library's ``evasive_jinks``: 142 m, ~6 s)
JINK_LEG_M = 140.0
#: speed-family period of the airspeed triangle wave [s] and the step of its staircase [s]
SPEED_PERIOD_S = 24.0
SPEED_STEP_S = 0.5
#: flown over commanded peak longitudinal acceleration of that sinusoid: the airspeed
#: loop's resonance near 2 pi / 24 s (Aerosonde at 23 m/s: 1.32-1.36 from 0.025 to 0.1 g
#: commanded, ``docs/calibration.md``); the commanded amplitude is divided by it
SPEED_LOOP_GAIN = 1.35
#: widest orbit of the turn family (a flight plan's loiter radius is at most 10 km) [m]
MAX_ORBIT_M = 10e3
#: the turn family's straight lead-in before its orbit, at least [m]
TURN_LEAD_M = 150.0


@dataclass(frozen=True)
class Envelope:
    """What the aircraft can fly at cruise; :attr:`lateral_g` and :attr:`longitudinal_g`
    bound the intensities."""

    aircraft: str
    airspeed_mps: float
    bank_deg: float           #: the binding bank limit
    bank_limit: str           #: which limit binds it
    load_factor: float        #: n = 1 / cos(bank)
    stall_margin: float       #: V / (V_min sqrt(n)) at that bank
    lateral_g: float          #: tan(bank)
    longitudinal_g: float     #: the speed family's ramp limit
    longitudinal_limit: str

    def limit_g(self, family: str) -> float:
        return self.longitudinal_g if family == "speed" else self.lateral_g

    def describe(self, family: str) -> str:
        if family == "speed":
            return (f"longitudinal {self.longitudinal_g:.3f} g ({self.longitudinal_limit}) for "
                    f"{self.aircraft} at {self.airspeed_mps:g} m/s")
        return (f"lateral {self.lateral_g:.3f} g for {self.aircraft} at {self.airspeed_mps:g} m/s: "
                f"bank {self.bank_deg:.1f} deg ({self.bank_limit}), load factor "
                f"{self.load_factor:.2f}, stall margin {self.stall_margin:.2f}")


def envelope(sc: Scenario) -> Envelope:
    """The fixed-wing envelope of the scenario's aircraft at ``eve.cruise_speed_mps``."""
    from .aircraft import resolve_aircraft
    spec = resolve_aircraft(sc.eve.aircraft)
    if spec.kind != "fixed_wing":
        raise InputError(f"generated plans are drawn for a fixed wing; {spec.name} is a "
                         f"{spec.kind}", key="eve.aircraft")
    v = min(spec.max_airspeed_mps, max(spec.min_airspeed_mps, sc.eve.cruise_speed_mps))
    limits = [(sc.eve.bank_limit_deg, f"eve.bank_limit_deg = {sc.eve.bank_limit_deg:g}"),
              (spec.max_bank_deg, f"the bank cap of {spec.name}")]
    vmin = spec.v_min_level_mps
    if vmin > 0:
        n_max = (v / vmin) ** 2
        bank_n = math.degrees(math.acos(min(1.0, 1.0 / n_max)))
        limits.append((bank_n, f"load factor (V / V_min)^2 = {n_max:.2f}, V_min {vmin:g} m/s"))
    bank, which = min(limits)
    n = 1.0 / math.cos(math.radians(bank))
    margin = v / (vmin * math.sqrt(n)) if vmin > 0 else math.inf
    # the triangle wave's slowest and fastest airspeeds stay inside the aircraft's range
    lo, hi = max(spec.min_airspeed_mps, MIN_PLAN_SPEED_MPS), spec.max_airspeed_mps
    room = min(v - lo, hi - v)
    lon = [(AIRSPEED_SLEW_MPS2, f"the autopilot's airspeed slew of the command, "
            f"{AIRSPEED_SLEW_MPS2:g} m/s^2, times the speed loop's gain {SPEED_LOOP_GAIN:g}"),
           (2.0 * math.pi * room / SPEED_PERIOD_S, f"the airspeed range {lo:g}..{hi:g} m/s over a "
            f"{SPEED_PERIOD_S:g} s sinusoid, times the speed loop's gain {SPEED_LOOP_GAIN:g}")]
    a_lon, lon_which = min(lon)
    return Envelope(spec.name, v, bank, which, n, margin, math.tan(math.radians(bank)),
                    SPEED_LOOP_GAIN * a_lon / G0, lon_which)


#: the speed family never commands below this (the Aerosonde's level-flight floor is
#: 16 m/s; its commanded airspeeds are clipped to >= 17 m/s) [m/s]
MIN_PLAN_SPEED_MPS = 17.0


def check_intensity(sc: Scenario, *, source: str | None = None) -> Envelope:
    """The envelope, after refusing an intensity beyond it (InputError naming the limit)."""
    fam, g = sc.eve.family, float(sc.eve.intensity_g)
    if fam not in FAMILIES:
        raise InputError(f"unknown family {fam!r} (known: {', '.join(FAMILIES)})",
                         source=source, key="eve.family")
    try:
        env = envelope(sc)
    except InputError as exc:
        raise InputError(exc.message, source=source, key=exc.key) from None
    if g > env.limit_g(fam) + 1e-12:
        raise InputError(f"{g:g} g is beyond the envelope of the {fam} family: "
                         f"{env.describe(fam)}", source=source, key="eve.intensity_g")
    return env


# --------------------------------------------------------------------------- design

@dataclass
class Design:
    """A generated plan: its rows (ENU, :func:`~.mission.plan_text`) and its geometry."""

    family: str
    intensity_g: float
    rows: list
    t_s: np.ndarray           #: design times over the run's slots
    xy: np.ndarray            #: design positions at ``t_s`` (ENU, m)
    offset_m: float           #: the centreline's offset north of the I-UAV
    mean_range_m: float       #: time-mean horizontal range to the I-UAV over the slots
    parameters: dict          #: the family's derived numbers (amplitude, radius, ...)


def _resample(pts: np.ndarray, s_query: np.ndarray) -> np.ndarray:
    """Points at arc lengths ``s_query`` along the polyline ``pts`` (from its start)."""
    seg = np.hypot(*np.diff(pts, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    return np.column_stack([np.interp(s_query, s, pts[:, 0]), np.interp(s_query, s, pts[:, 1])])


def guided_peak_mps2(rows, sc: Scenario, v: float, t_run: float) -> float:
    """Peak lateral acceleration the guidance commands flying ``rows`` (track rows of
    :func:`_shape`, centreline on the x axis) over ``t_run`` s: the mission executor and
    the L1 law of the flight (``mission.py``, ``guidance.py``) steering a point mass at
    airspeed V, its bank clipped at the guidance's limit (the roll loop, ~15 rad/s, is
    taken as instant)."""
    from .fly import GUIDANCE_HZ
    from .guidance import GuidanceParams, L1Guidance
    from .mission import MissionExecutor, load_mission, plan_text
    frame = sc.geometry.frame()
    enu = [_enu_row(r, np.zeros(2)) for r in rows]
    with tempfile.TemporaryDirectory(prefix="isjc-sizing-") as tmp:
        path = Path(tmp) / "plan.waypoints"
        path.write_text(plan_text(enu, frame))
        mission = load_mission(path, frame)
    ex = MissionExecutor(mission, cruise_speed_mps=v, duration_s=t_run)
    guid = L1Guidance(GuidanceParams(bank_limit_deg=sc.eve.bank_limit_deg,
                                     l1_period_s=sc.eve.l1_period_s))
    (p0, p1) = mission.first_leg()
    pos = np.array(p0, dtype=float)
    psi = math.atan2(p1[0] - p0[0], p1[1] - p0[1])       # heading from north, clockwise
    dt = 1.0 / GUIDANCE_HZ
    peak = 0.0
    for j in range(int(round(t_run * GUIDANCE_HZ)) + 1):
        vel = np.array([v * math.sin(psi), v * math.cos(psi), 0.0])
        nav = ex.update(j * dt, pos, vel)
        sp = guid.update(nav, pos[0], pos[1], vel[0], vel[1])
        acc = G0 * math.tan(sp.roll_rad)                 # positive: to the right
        peak = max(peak, abs(acc))
        psi += acc / v * dt
        pos = pos + vel * dt
    return peak


def _sized(build, a: float, lo: float, hi: float, sc: Scenario, v: float, t_run: float,
           g: float) -> float:
    """The pattern size in [lo, hi] whose guided peak (:func:`guided_peak_mps2`) is ``a``;
    at the bank limit's plateau, the smallest size that reaches it."""
    def f(x):
        return guided_peak_mps2(build(x), sc, v, t_run) - a
    if a <= 0.0:
        return 0.0
    top = f(hi)
    if top < 0.0:
        if top > -PLATEAU_TOL * a:         # the bank limit: the plateau is the envelope
            return float(brentq(lambda x: f(x) - top * 1.001, lo, hi, xtol=1e-3))
        raise InputError(f"{g:g} g: the L1 guidance commands at most {(top + a) / G0:.3f} g on "
                         "this pattern", key="eve.intensity_g")
    return float(brentq(f, lo, hi, xtol=1e-4 * hi))


#: an intensity within this fraction below the bank limit's plateau is sized to the plateau
PLATEAU_TOL = 0.02


def _enu_row(row, o):
    kind, x, y, extra = row
    if kind == "wp":
        return (16, 3, 0.0, float(extra or 0.0), 0.0, 0.0, o[0] + x, o[1] + y, ALT_M)
    if kind == "speed":
        return (178, 2, 0.0, float(extra), -1.0, 0.0, None, None, None)
    return (18, 3, 1.0, 0.0, float(extra), 0.0, o[0] + x, o[1] + y, ALT_M)   # one ccw turn


#: the shape parameters of each family a search may set (:func:`design`'s ``shape``),
#: with their ranges; every other number of a plan is fixed
SHAPES = {"weave": {"wavelength_m": (250.0, 500.0), "phase_deg": (0.0, 360.0)},
          "turn": {"at": (0.2, 0.8), "side": (-1.0, 1.0)},
          "jink": {"leg_m": (80.0, 300.0), "phase": (0.0, 1.0)},
          "speed": {"period_s": (12.0, 36.0)}}


def check_shape(family: str, shape: dict | None) -> dict:
    """``shape`` checked against :data:`SHAPES` (names and ranges)."""
    out = {}
    for k, val in (shape or {}).items():
        if k not in SHAPES[family]:
            raise InputError(f"the {family} family has no shape parameter {k!r} (known: "
                             f"{', '.join(SHAPES[family])})", key="shape")
        lo, hi = SHAPES[family][k]
        if not (isinstance(val, (int, float)) and lo <= val <= hi):
            raise InputError(f"{family} {k} = {val!r} is outside [{lo:g}, {hi:g}]", key="shape")
        out[k] = float(val)
    return out


def _shape(family: str, g: float, v: float, t_run: float, sc: Scenario, shape: dict | None = None):
    """The pattern in track coordinates (x east along the centreline, y north of it,
    origin = the pattern's centre): (rows as (kind, x, y, extra), dense (t, x, y), params).

    The plan starts (t = 0) V t_run / 2 before the centre and ends MARGIN_S past the run.
    """
    a = g * G0
    shape = shape or {}
    s0, s1 = -0.5 * v * t_run, v * (0.5 * t_run + MARGIN_S)
    t = np.arange(0.0, t_run + 1e-9, 0.1)
    params: dict = {}
    if family == "speed" or a == 0.0:
        # sinusoidal airspeed V + dv/2 sin(2 pi t / P), continuous with the cruise at t = 0:
        # peak acceleration pi dv / P = a at its crossings of V (a triangle's corners, or a
        # first command away from the cruise, are steps the speed loop overshoots)
        period = shape.get("period_s", SPEED_PERIOD_S)
        dv = a / SPEED_LOOP_GAIN * period / math.pi if family == "speed" else 0.0
        if family == "speed":
            params.update(speed_amplitude_mps=dv / 2.0, period_s=period)
        tt = np.arange(0.0, t_run + MARGIN_S + 1e-9, SPEED_STEP_S)

        def speed(tq):
            return v + 0.5 * dv * np.sin(2.0 * math.pi * np.asarray(tq, dtype=float) / period)
        tf = np.arange(0.0, t_run + MARGIN_S + 1e-9, 0.01)
        x = np.concatenate([[0.0], np.cumsum(speed(tf[:-1] + 0.005) * 0.01)])
        x -= np.interp(0.5 * t_run, tf, x)
        rows = []
        for i, tj in enumerate(tt):
            xj = float(np.interp(tj, tf, x))
            rows.append(("wp", xj, 0.0, DENSE_ACCEPT_M if dv > 0 else None))
            if dv > 0 and i + 1 < len(tt):
                rows.append(("speed", None, None, round(float(speed(tj + 0.5 * SPEED_STEP_S)), 3)))
        if dv == 0:
            rows = [rows[0], rows[-1]]
        dense = np.column_stack([t, np.interp(t, tf, x), np.zeros_like(t)])
        return rows, dense, params
    if family == "weave":
        lam = shape.get("wavelength_m", WEAVE_WAVELENGTH_M)
        k = 2.0 * math.pi / lam
        ph = math.radians(shape.get("phase_deg", 0.0))

        def build(amp):
            xs = np.linspace(s0 - lam, s1 + lam, int((s1 - s0 + 2 * lam) / 0.5) + 1)
            pts = np.column_stack([xs, amp * np.sin(k * xs + ph)])
            seg = np.hypot(*np.diff(pts, axis=0).T)
            sx = np.concatenate([[0.0], np.cumsum(seg)])
            sx -= np.interp(0.0, xs, sx)                    # arc length from the centre
            xa, xb = np.interp(s0, sx, xs), np.interp(s1, sx, xs)
            step = lam / WEAVE_POINTS
            grid = np.arange(math.ceil(xa / step) * step, xb + 1e-9, step)
            wx = np.concatenate([[xa], grid[grid > xa + 0.25 * step]])
            rows = [("wp", float(x), float(amp * math.sin(k * x + ph)), DENSE_ACCEPT_M) for x in wx]
            xt = np.interp(s0 + v * t, sx, xs)
            return rows, np.column_stack([t, xt, amp * np.sin(k * xt + ph)])
        amp0 = a / (v * v * k * k)                      # the curve's own peak curvature
        amp = _sized(lambda amp_: build(amp_)[0], a, 0.0, 2.0 * amp0, sc, v, t_run, g)
        rows, dense = build(amp)
        params.update(amplitude_m=amp, wavelength_m=lam, curve_peak_g=amp * k * k * v * v / G0)
        return rows, dense, params
    if family == "jink":
        leg = shape.get("leg_m", JINK_LEG_M)
        shift = shape.get("phase", 0.0)

        def build(dpsi):
            th = 0.5 * dpsi
            dx, h = leg * math.cos(th), leg * math.sin(th)
            n = int(math.ceil((s1 - s0) / leg)) + 4
            js = np.arange(-n, n + 1)
            vert = np.column_stack([(js + shift) * dx, np.where(js % 2 == 0, 0.5 * h, -0.5 * h)])
            sv = leg * (js - js[0]).astype(float)
            sv -= sv[n] + shift * leg                    # arc length from the centre
            start = _resample(vert, np.array([s0 - sv[0]]))[0]
            keep = (sv > s0 + 0.25 * leg) & (sv < s1 + leg)
            rows = [("wp", float(start[0]), float(start[1]), None)]
            rows += [("wp", float(x), float(y), None) for x, y in vert[keep]]
            return rows, np.column_stack([t, _resample(vert, s0 - sv[0] + v * t)]), h
        dpsi = _sized(lambda d: build(d)[0], a, 0.0, math.radians(120.0), sc, v, t_run, g)
        rows, dense, h = build(dpsi)
        params.update(heading_step_deg=math.degrees(dpsi), leg_m=leg, amplitude_m=0.5 * h)
        return rows, dense, params
    if family == "turn":
        r = v * v / a
        if r > MAX_ORBIT_M:
            raise InputError(f"{g:g} g: the turn family's orbit would be {r / 1e3:.1f} km wide "
                             f"(at most {MAX_ORBIT_M / 1e3:g} km, from "
                             f"{v * v / MAX_ORBIT_M / G0:.4f} g on)", key="eve.intensity_g")
        params.update(radius_m=r, bank_deg=math.degrees(math.atan(g)),
                      orbit_s=2.0 * math.pi * r / v)
        # the orbit's middle at the centre, unless the lead-in would be shorter than
        # TURN_LEAD_M (a wide orbit starts TURN_LEAD_M into the plan)
        side = 1.0 if shape.get("side", 1.0) >= 0.0 else -1.0   # +1: north, ccw
        s_mid = s0 + shape.get("at", 0.5) * v * t_run
        s_in = max(s_mid - math.pi * r, s0 + TURN_LEAD_M)
        x_tan = s_mid                                 # tangent point on the centreline
        s_out = s_in + 2.0 * math.pi * r

        def pos(s):
            s = np.asarray(s, dtype=float)
            th = (s - s_in) / r
            on = (s >= s_in) & (s <= s_out)
            x = np.where(s < s_in, x_tan + (s - s_in), np.where(on, x_tan + r * np.sin(th),
                                                               x_tan + (s - s_out)))
            y = np.where(on, side * (r - r * np.cos(th)), 0.0)
            return x, y
        xs, _ = pos(s0)
        xe = x_tan + max(s1 - s_out, 0.0) + 2.0 * JINK_LEG_M
        rows = [("wp", float(xs), 0.0, None), ("wp", x_tan, 0.0, None),
                ("orbit", x_tan, side * r, -side * r), ("wp", float(xe), 0.0, None)]
        dx, dy = pos(s0 + v * t)
        return rows, np.column_stack([t, dx, dy]), params
    raise InputError(f"unknown family {family!r} (known: {', '.join(FAMILIES)})",
                     key="eve.family")


def _mean_range(xy: np.ndarray, iuav: np.ndarray) -> float:
    return float(np.mean(np.hypot(xy[:, 0] - iuav[0], xy[:, 1] - iuav[1])))


def design(sc: Scenario, family: str | None = None, intensity_g: float | None = None,
           shape: dict | None = None) -> Design:
    """The plan of ``family`` at ``intensity_g`` (default: the scenario's ``eve`` keys)
    for the scenario's I-UAV, slots and aircraft; refused beyond the envelope.  Designs
    are kept per process (sizing flies the guidance, ~1-3 s)."""
    family = sc.eve.family if family is None else family
    g = float(sc.eve.intensity_g if intensity_g is None else intensity_g)
    if family not in FAMILIES:
        raise InputError(f"unknown family {family!r} (known: {', '.join(FAMILIES)})",
                         key="eve.family")
    shape = check_shape(family, shape)
    key = json.dumps([family, g, shape, dataclasses.asdict(sc.eve),
                      dataclasses.asdict(sc.geometry), dataclasses.asdict(sc.system)],
                     sort_keys=True, default=str)
    return copy.deepcopy(_design(key, family, g, sc, shape))


_DESIGNS: dict = {}


def _design(key: str, family: str, g: float, sc: Scenario, shape: dict) -> Design:
    if key not in _DESIGNS:
        if len(_DESIGNS) > 256:
            _DESIGNS.clear()
        _DESIGNS[key] = _new_design(sc, family, g, shape)
    return _DESIGNS[key]


def _new_design(sc: Scenario, family: str, g: float, shape: dict) -> Design:
    if family not in FAMILIES:
        raise InputError(f"unknown family {family!r} (known: {', '.join(FAMILIES)})",
                         key="eve.family")
    if not (math.isfinite(g) and g >= 0.0):
        raise InputError(f"expected an intensity >= 0 g, got {g!r}", key="eve.intensity_g")
    env = envelope(sc)
    if g > env.limit_g(family) + 1e-12:
        raise InputError(f"{g:g} g is beyond the envelope of the {family} family: "
                         f"{env.describe(family)}", key="eve.intensity_g")
    v = env.airspeed_mps
    t_run = sc.system.n_slots * sc.system.slot_s
    iuav = np.asarray(sc.geometry.iuav_enu[:2], dtype=float)
    rows, dense, params = _shape(family, g, v, t_run, sc, shape)
    _, ref, _ = _shape(family, 0.0, v, t_run, sc)
    target = _mean_range(ref[:, 1:] + [iuav[0], iuav[1] + OFFSET_M], iuav)

    def miss(off):
        return _mean_range(dense[:, 1:] + [iuav[0], iuav[1] + off], iuav) - target
    offset = OFFSET_M
    if sc.eve.maneuver_hold == "range" and abs(miss(OFFSET_M)) > 1e-6:
        hi = OFFSET_M
        while miss(hi) < 0.0 and hi < 5e3:
            hi += 100.0
        lo = OFFSET_M
        while miss(lo) > 0.0 and lo > 0.0:
            lo -= 25.0
        lo = max(lo, 0.0)
        if miss(lo) * miss(hi) > 0.0:
            raise InputError(f"no centreline offset gives the {family} family at {g:g} g "
                             f"the mean range {target:.0f} m", key="eve.intensity_g")
        offset = float(brentq(miss, lo, hi, xtol=1e-3))
    o = np.array([iuav[0], iuav[1] + offset])
    out = [_enu_row(r, o) for r in rows]
    xy = dense[:, 1:] + o
    return Design(family, g, out, dense[:, 0], xy, offset, _mean_range(xy, iuav),
                  {k: float(v_) for k, v_ in params.items()})


def plan_text_of(sc: Scenario, family: str | None = None,
                 intensity_g: float | None = None) -> str:
    """QGC WPL 110 text of :func:`design`'s plan (what ``isjc-cosim plan`` writes)."""
    from .mission import plan_text
    return plan_text(design(sc, family, intensity_g).rows, sc.geometry.frame())


_TMP: list[Path] = []


def scenario_plan(sc: Scenario) -> Path:
    """The plan JSBSim flies for ``sc``: ``eve.flightplan`` resolved, or with
    ``eve.family`` set the generated plan, written once per process to a temporary
    folder (removed at exit) under a name carrying its family, intensity and hash."""
    from ..resources import resolve_flightplan
    if not sc.eve.family:
        return resolve_flightplan(sc.eve.flightplan)
    text = plan_text_of(sc)
    if not _TMP:
        d = Path(tempfile.mkdtemp(prefix="isjc-plans-"))
        atexit.register(shutil.rmtree, d, ignore_errors=True)
        _TMP.append(d)
    h = hashlib.sha256(text.encode()).hexdigest()[:12]
    path = _TMP[0] / f"{plan_name(sc.eve.family, sc.eve.intensity_g)}-{h}.waypoints"
    if not path.exists():
        tmp = path.with_suffix(".part")
        tmp.write_text(text)
        tmp.replace(path)
    return path


def plan_name(family: str, intensity_g: float) -> str:
    """``weave_0.5g``: the ``flightplan`` label of a generated plan."""
    return f"{family}_{float(intensity_g):g}g"
