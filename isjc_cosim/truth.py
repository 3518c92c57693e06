"""The ground-truth state of the E-UAV, the one type that crosses the MAVLink boundary.

The flight side produces :class:`TruthState` samples from JSBSim; the MAVLink encoder
turns them into messages; the MAVLink reader turns any source back into
:class:`TruthState` samples.  The I-UAV side sees only these (docs/architecture.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class TruthState:
    """E-UAV truth at one instant.

    Positions and velocities are local ENU about the scenario origin (x east,
    y north, z up) in metres and m/s; geodetic position is WGS-84 with altitude above
    MSL.  Attitude is the aerospace convention (roll, pitch, yaw about NED; yaw is
    the heading from north, clockwise).  Fields a source does not carry are NaN.
    """

    t_s: float
    pos_enu: np.ndarray
    vel_enu: np.ndarray
    lat_deg: float = float("nan")
    lon_deg: float = float("nan")
    alt_msl_m: float = float("nan")
    roll_rad: float = float("nan")
    pitch_rad: float = float("nan")
    yaw_rad: float = float("nan")
    rates_rps: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))  # p, q, r body
    accel_body_mps2: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))  # specific force
    airspeed_mps: float = float("nan")

    @property
    def state(self) -> np.ndarray:
        """alpha_e = [q_e; qdot_e] (paper Sec. 2), ENU."""
        return np.concatenate([self.pos_enu, self.vel_enu])
