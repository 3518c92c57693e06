"""The JSBSim loop: initial condition, lockstep stepping, wind, turbulence, truth read-out.

One :class:`FlightDynamics` owns one ``jsbsim.FGFDMExec``.  It is stepped at the FDM rate
(default 100 Hz, so that the 10, 20, 25 and 50 Hz telemetry instants and every 1 s slot
instant fall exactly on FDM steps).

Environment (``docs/calibration.md``):

* steady wind: ``atmosphere/wind-{north,east,down}-fps`` (the velocity of the air mass,
  towards north / east / down);
* turbulence: JSBSim's MIL-F-8785C / MIL-HDBK-1797 Dryden model (``turb-type`` 3,
  "Milspec"), severity mapped to the 20 ft wind speed and the probability-of-exceedance
  index as in MIL-F-8785C Fig. 10 and FlightGear's presets (:data:`TURBULENCE`);
* JSBSim's random generator is seeded through ``simulation/randomseed`` before the
  first step, so a run repeats bit for bit for a given seed.
"""

from __future__ import annotations

import math
import os

import jsbsim
import numpy as np

from ..errors import InputError
from ..frames import LocalFrame, _enu_rotation
from ..truth import TruthState
from .aircraft import AircraftSpec
from .autopilot import Sensors

FT = 0.3048
KT = 0.514444
LBF = 4.4482216152605

#: severity -> (wind speed at 20 ft [kt], MIL-F-8785C probability-of-exceedance index)
TURBULENCE = {"none": (0.0, 0), "light": (15.0, 3), "moderate": (30.0, 4), "severe": (45.0, 6)}


class FlightDynamics:
    """A JSBSim aircraft in the scenario's local frame.

    Parameters
    ----------
    spec : AircraftSpec
    frame : LocalFrame
        Scenario origin; its altitude is the terrain elevation (flat ground).
    fdm_hz : float
    wind_ned : (3,) m/s, air-mass velocity towards north, east, down.
    turbulence : "none" | "light" | "moderate" | "severe"
    seed : int, JSBSim's random seed (turbulence).
    """

    def __init__(self, spec: AircraftSpec, frame: LocalFrame, *, fdm_hz: float = 100.0,
                 wind_ned=(0.0, 0.0, 0.0), turbulence: str = "none", seed: int = 0):
        if turbulence not in TURBULENCE:
            raise InputError(f"turbulence must be one of {', '.join(TURBULENCE)}, got {turbulence!r}",
                             key="eve.turbulence")
        self.spec, self.frame = spec, frame
        self.dt = 1.0 / float(fdm_hz)
        self.fdm_hz = float(fdm_hz)
        jsbsim.FGJSBBase().debug_lvl = 0          # no start-up banner on stdout
        fdm = jsbsim.FGFDMExec(None)
        fdm.set_debug_level(0)
        fdm.set_aircraft_path(str(spec.aircraft_path))
        fdm.set_engine_path(str(spec.engine_path))
        fdm.set_systems_path(str(spec.systems_path))
        if not fdm.load_model(spec.name):
            raise InputError(f"JSBSim could not load aircraft {spec.name!r}", key="aircraft")
        # shipped models (c172x) declare CSV logs, opened at run_ic even when disabled
        n_out = 0
        while n_out < 64 and fdm.set_output_filename(n_out, os.devnull):
            n_out += 1
        fdm.disable_output()
        fdm.set_dt(self.dt)
        fdm["simulation/randomseed"] = int(seed)
        self.fdm = fdm
        self._wind = [float(w) for w in wind_ned]
        self._turb = turbulence
        self.terrain_m = frame.alt0_m
        self._rot = _enu_rotation(frame.lat0_deg, frame.lon0_deg)
        self.steps = 0
        self._lin = self._linearisation(frame)
        pm = fdm.get_property_manager()
        node = lambda name: pm.get_node(name, True)  # noqa: E731
        self.copter = spec.kind == "copter"
        # a multirotor takes collective thrust and body rates (its FCS closes the rate loops)
        self._cmd = [node(n).set_double_value for n in (
            ("fcs/thrust-cmd-n", "fcs/p-cmd-rps", "fcs/q-cmd-rps", "fcs/r-cmd-rps") if self.copter
            else ("fcs/elevator-cmd-norm", "fcs/aileron-cmd-norm", "fcs/rudder-cmd-norm",
                  "fcs/throttle-cmd-norm"))]
        self._att = [node(n).get_double_value for n in (
            "attitude/phi-rad", "attitude/theta-rad", "attitude/psi-rad")]
        self._rates = [node(n).get_double_value for n in (
            "velocities/p-rad_sec", "velocities/q-rad_sec", "velocities/r-rad_sec")]
        self._rotor_ext = ([node(f"fcs/rotor-{i}/thrust-ext-n").set_double_value for i in range(4)]
                           if self.copter else [])
        self._sens = [node(n).get_double_value for n in (
            "attitude/phi-rad", "attitude/theta-rad", "velocities/p-rad_sec",
            "velocities/q-rad_sec", "velocities/r-rad_sec", "aero/alpha-rad", "aero/beta-rad",
            "velocities/vt-fps", "position/h-sl-meters", "velocities/v-down-fps")]
        self._geo = [node(n).get_double_value for n in (
            "position/lat-geod-rad", "position/long-gc-rad", "position/h-sl-meters",
            "velocities/v-east-fps", "velocities/v-north-fps", "velocities/v-down-fps",
            "position/h-agl-ft")]
        self._agl = self._geo[6]
        # the truth read-out at the telemetry rate: nodes looked up once, not by name
        # on every sample
        self._truth = [node(n).get_double_value for n in (
            "position/lat-geod-deg", "position/long-gc-deg", "position/h-sl-meters",
            "velocities/v-east-fps", "velocities/v-north-fps", "velocities/v-down-fps",
            "inertia/mass-slugs", "forces/fbx-total-lbs", "forces/fby-total-lbs",
            "forces/fbz-total-lbs", "attitude/phi-rad", "attitude/theta-rad",
            "attitude/psi-rad", "velocities/p-rad_sec", "velocities/q-rad_sec",
            "velocities/r-rad_sec", "velocities/vt-fps")]

    @staticmethod
    def _linearisation(frame: LocalFrame):
        """d(ENU)/d(lat, lon, alt) at the origin, by central differences of the exact
        transform: the cheap position guidance uses at 20 Hz (error < 0.1 m within 1 km
        of the origin); the truth itself is always converted exactly."""
        lat0, lon0, alt0 = frame.lat0_deg, frame.lon0_deg, frame.alt0_m
        h = 1e-4
        jac = np.empty((3, 3))
        for i, d in enumerate(((h, 0, 0), (0, h, 0), (0, 0, 10.0))):
            pp = frame.geodetic_to_enu(lat0 + d[0], lon0 + d[1], alt0 + d[2])
            pm_ = frame.geodetic_to_enu(lat0 - d[0], lon0 - d[1], alt0 - d[2])
            jac[:, i] = (pp - pm_) / (2 * (d[i] if i == 2 else math.radians(d[i])))
        return math.radians(lat0), math.radians(lon0), alt0, jac.tolist()

    # ------------------------------------------------------------------ setup
    def initialise(self, pos_enu, heading_rad: float, airspeed_mps: float, throttle: float):
        """Level flight at ``pos_enu`` heading ``heading_rad`` (from north, clockwise) at
        ``airspeed_mps``, wings level, controls centred, ``throttle`` set (a multirotor:
        airspeed 0, its rotors at the speed that carries its weight)."""
        fdm = self.fdm
        lat, lon, alt = self.frame.enu_to_geodetic(np.asarray(pos_enu, dtype=float))
        fdm["ic/terrain-elevation-ft"] = self.terrain_m / FT
        fdm["ic/lat-geod-deg"] = float(lat)
        fdm["ic/long-gc-deg"] = float(lon)
        fdm["ic/h-sl-ft"] = float(alt) / FT
        fdm["ic/psi-true-deg"] = math.degrees(heading_rad)
        fdm["ic/vt-kts"] = airspeed_mps / KT
        fdm["ic/alpha-deg"] = math.degrees(self.spec.alpha0_rad)
        fdm["ic/gamma-deg"] = 0.0
        for axis, w in zip(("north", "east", "down"), self._wind):
            fdm[f"ic/vw-{axis}-fps"] = w / FT       # run_ic() sets the wind from the IC
        if not fdm.run_ic():
            raise InputError("JSBSim rejected the initial condition", key="aircraft")
        for axis, w in zip(("north", "east", "down"), self._wind):
            fdm[f"atmosphere/wind-{axis}-fps"] = w / FT
        if self.copter:    # rotors at the hover speed, collective at the weight
            c = self.spec.copter
            w = fdm["inertia/weight-lbs"] * LBF
            for i in range(4):
                fdm[f"fcs/rotor-{i}/omega-rps"] = math.sqrt(w / 4.0 / c.k_thrust)
            fdm["fcs/thrust-cmd-n"] = w
        else:
            fdm["propulsion/set-running"] = -1
            fdm["fcs/throttle-cmd-norm"] = throttle
        w20, sev = TURBULENCE[self._turb]
        if w20 > 0:
            fdm["atmosphere/turb-type"] = 3
            fdm["atmosphere/turbulence/milspec/windspeed_at_20ft_AGL-fps"] = w20 * KT / FT
            fdm["atmosphere/turbulence/milspec/severity"] = sev
        else:
            fdm["atmosphere/turb-type"] = 0

    # ------------------------------------------------------------------ stepping
    def command(self, elevator: float, aileron: float, rudder: float, throttle: float):
        c = self._cmd
        c[0](elevator)
        c[1](aileron)
        c[2](rudder)
        c[3](throttle)

    def step(self):
        if not self.fdm.run():
            raise RuntimeError("JSBSim stopped")
        self.steps += 1

    def autopilot_steps(self, autopilot, n: int, roll_c: float, h_c: float, v_c: float):
        """Up to ``n`` FDM steps with ``autopilot`` (an :class:`~.autopilot.Autopilot`)
        holding the set-points (:meth:`~.autopilot.Autopilot.fly` on this model's property
        nodes): the lockstep loop's stretch between two guidance steps.  Returns
        ``(steps flown, lowest AGL read [m], the AGL not > 0 that stopped it or None)``."""
        k, low, bad = autopilot.fly(n, self._sens[:9], self._cmd, self.fdm.run, self.agl_m,
                                    roll_c, h_c, v_c, airspeed_scale=FT, h_offset=self.terrain_m)
        self.steps += k
        return k, low, bad

    @property
    def t_s(self) -> float:
        """FDM time, exactly ``steps / fdm_hz``."""
        return self.steps / self.fdm_hz

    # ------------------------------------------------------------------ read-out
    def sensors(self) -> Sensors:
        g = self._sens
        return Sensors(g[0](), g[1](), g[2](), g[3](), g[4](), g[5](), g[6](), g[7]() * FT,
                       g[8]() - self.terrain_m, -g[9]() * FT)

    def attitude(self):
        """(roll, pitch, yaw) [rad]."""
        a = self._att
        return a[0](), a[1](), a[2]()

    def body_rates(self):
        """(p, q, r) [rad/s]."""
        r = self._rates
        return r[0](), r[1](), r[2]()

    def command_rotors(self, thrusts_n):
        """A multirotor's four rotor thrust commands [N], bypassing its FCS rate loops
        and mixer (``fcs/rotor-cmd-external`` = 1, set by :meth:`external_rotors`)."""
        for s, v in zip(self._rotor_ext, thrusts_n):
            s(v)

    def external_rotors(self):
        self.fdm["fcs/rotor-cmd-external"] = 1.0

    def agl_m(self) -> float:
        return self._agl() * FT

    def airspeed_mps(self) -> float:
        """True airspeed [m/s] (as :meth:`sensors` reads it)."""
        return self._sens[7]() * FT

    def guidance_state(self):
        """(x, y, z, vx, vy, vz) ENU from the linearised transform (guidance only)."""
        g = self._geo
        lat0, lon0, alt0, J = self._lin
        dla, dlo, dal = g[0]() - lat0, g[1]() - lon0, g[2]() - alt0
        return (J[0][0] * dla + J[0][1] * dlo + J[0][2] * dal,
                J[1][0] * dla + J[1][1] * dlo + J[1][2] * dal,
                J[2][0] * dla + J[2][1] * dlo + J[2][2] * dal,
                g[3]() * FT, g[4]() * FT, -g[5]() * FT)

    def position_velocity(self):
        """(pos_enu, vel_enu) exact (WGS-84 -> ENU about the origin)."""
        return self._position_velocity([g() for g in self._truth[:6]])

    def _position_velocity(self, v):
        """:meth:`position_velocity` from (lat, lon [deg], alt [m], v_east, v_north,
        v_down [ft/s])."""
        lat, lon = v[0], v[1]
        pos = self.frame.geodetic_to_enu(lat, lon, v[2])
        r_here = _enu_rotation(lat, lon)          # rows E, N, U of the aircraft in ECEF
        v_here = np.array([v[3], v[4], -v[5]]) * FT
        return np.asarray(pos, dtype=float), self._rot @ (r_here.T @ v_here)

    def truth(self, t_s: float) -> TruthState:
        """The full :class:`TruthState` now, stamped ``t_s`` (exact WGS-84 -> ENU)."""
        v = [g() for g in self._truth]
        pos, vel = self._position_velocity(v)
        acc = np.array(v[7:10]) / v[6] * FT
        return TruthState(
            t_s=float(t_s), pos_enu=np.asarray(pos, dtype=float), vel_enu=vel,
            lat_deg=float(v[0]), lon_deg=float(v[1]), alt_msl_m=float(v[2]),
            roll_rad=v[10], pitch_rad=v[11], yaw_rad=v[12], rates_rps=np.array(v[13:16]),
            accel_body_mps2=acc, airspeed_mps=v[16] * FT)
