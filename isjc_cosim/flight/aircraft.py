"""Aircraft lookup: ours (``aircraft/`` at the checkout's top level, package data in a wheel) first, then JSBSim's.

``--aircraft NAME`` names a folder ``aircraft/NAME/NAME.xml`` of this package or of
JSBSim's data (``jsbsim.get_default_root_dir()/aircraft``).  Our models carry tuned
autopilot gains; a JSBSim model is flown with conservative generic gains through the
same normalised FCS inputs (``fcs/aileron-cmd-norm`` etc.), which is where "its controls
allow" ends: an aircraft without those inputs, or one that cannot fly the plan's
airspeeds, is outside what the guidance can do.  Our multirotors (:data:`COPTERS`,
``quad``) are flown by the cascade of :mod:`.copter` instead, with copter mission
semantics, and say MAV_TYPE_QUADROTOR on MAVLink.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import jsbsim

from ..errors import InputError
from ..resources import AIRCRAFT_DIR, is_file
from .autopilot import AutopilotGains
from .copter import CopterParams


@dataclass
class AircraftSpec:
    """Where a model lives, and how our loops fly it."""

    name: str
    aircraft_path: Path      #: folder holding NAME/NAME.xml
    engine_path: Path
    systems_path: Path
    ours: bool
    gains: AutopilotGains = field(default_factory=AutopilotGains)
    min_airspeed_mps: float = 0.0
    max_airspeed_mps: float = math.inf
    throttle0: float = 0.6
    alpha0_rad: float = 0.05
    max_bank_deg: float = 90.0   #: caps the guidance bank limit for this aircraft
    #: lowest level-flight airspeed [m/s] (0: unknown); banks are limited to the load
    #: factor n = (V / v_min_level)^2 that the controls can hold at airspeed V
    v_min_level_mps: float = 0.0
    #: "fixed_wing" (bank-to-turn loops) or "copter" (the multirotor cascade, ``copter.py``)
    kind: str = "fixed_wing"
    copter: CopterParams | None = None
    #: HEARTBEAT MAV_TYPE of the vehicle
    mav_type: str = "FIXED_WING"


#: Gains for JSBSim's own light aircraft (heavier, slower in roll than the Aerosonde).
GENERIC_GAINS = AutopilotGains(kp_phi=1.5, ki_phi=0.2, kd_phi=0.3, kp_theta=2.0, ki_theta=0.8,
                               kq=0.8, k_beta=0.5, ki_beta=0.1, k_r=1.0, k_ari=0.0, k_turn_elev=0.0,
                               throttle_ff_per_mps=0.0, kp_v=0.05, ki_v=0.02,
                               k_h=0.006, ki_h=0.0005, gamma_max_rad=math.radians(8.0))

#: Known stall margins for a few shipped models: commanded airspeed is raised to this.
_SHIPPED_MIN_AIRSPEED = {"c172x": 33.0, "c172p": 33.0, "c172r": 33.0, "c182": 35.0,
                         "pa28": 35.0, "J3Cub": 22.0}


#: our multirotors and their outer-loop parameters
COPTERS = {"quad": CopterParams()}

#: library plans drawn for another aircraft than the scenario's default (the multirotor
#: plans hold, stop and climb vertically: a fixed wing cannot fly them)
LIBRARY_AIRCRAFT = {"hover_dash": "quad", "stop_and_go": "quad", "vertical_jink": "quad",
                    "orbit": "quad"}


def _ours() -> list[str]:
    if not AIRCRAFT_DIR.is_dir():
        return []
    return sorted(p.name for p in AIRCRAFT_DIR.iterdir() if (p / f"{p.name}.xml").is_file())


def _shipped() -> list[str]:
    root = Path(jsbsim.get_default_root_dir()) / "aircraft"
    return sorted(p.name for p in root.iterdir() if (p / f"{p.name}.xml").is_file())


def available_aircraft() -> dict[str, list[str]]:
    """``{"ours": [...], "jsbsim": [...]}``."""
    return {"ours": _ours(), "jsbsim": _shipped()}


def resolve_aircraft(name: str) -> AircraftSpec:
    """The :class:`AircraftSpec` for ``name``; unknown names raise :class:`InputError`."""
    name = str(name)
    if name in COPTERS and is_file(AIRCRAFT_DIR / name / f"{name}.xml"):
        d = AIRCRAFT_DIR / name
        return AircraftSpec(name, AIRCRAFT_DIR, d, d, True, min_airspeed_mps=0.5,
                            max_airspeed_mps=COPTERS[name].v_max_mps, throttle0=0.0,
                            alpha0_rad=0.0, kind="copter", copter=COPTERS[name],
                            mav_type="QUADROTOR")
    if is_file(AIRCRAFT_DIR / name / f"{name}.xml"):
        d = AIRCRAFT_DIR / name
        return AircraftSpec(name, AIRCRAFT_DIR, d / "Engines", d / "Systems", True,
                            AutopilotGains(), min_airspeed_mps=17.0, max_airspeed_mps=32.0,
                            throttle0=0.72, alpha0_rad=0.05, v_min_level_mps=16.0)
    root = Path(jsbsim.get_default_root_dir())
    if is_file(root / "aircraft" / name / f"{name}.xml"):
        return AircraftSpec(name, root / "aircraft", root / "engine", root / "systems", False,
                            GENERIC_GAINS, min_airspeed_mps=_SHIPPED_MIN_AIRSPEED.get(name, 0.0),
                            throttle0=0.7, alpha0_rad=0.03, max_bank_deg=30.0)
    av = available_aircraft()
    raise InputError(f"unknown aircraft {name!r}; ours: {', '.join(av['ours']) or '(none)'}; "
                     f"JSBSim ships: {', '.join(av['jsbsim'])}", key="aircraft")
