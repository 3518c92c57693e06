"""Coordinate frames: WGS-84 geodetic <-> ECEF <-> local ENU, and NED <-> ENU.

The ISJC side works in local ENU metres about the scenario origin (x east, y north,
z up).  MAVLink speaks NED (LOCAL_POSITION_NED) and geodetic degE7 / mm
(GLOBAL_POSITION_INT).  All conversions are exact (no flat-earth approximation).
"""

from __future__ import annotations

import math

import numpy as np

WGS84_A = 6378137.0
WGS84_F = 1.0 / 298.257223563
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)


def geodetic_to_ecef(lat_deg, lon_deg, alt_m):
    """WGS-84 latitude, longitude [deg], ellipsoidal altitude [m] -> ECEF [m]."""
    if isinstance(lat_deg, float) and isinstance(lon_deg, float) and isinstance(alt_m, float):
        # one point (the flight's read-out at the telemetry rate): the same operations in
        # math's scalar functions, which give numpy's bits without its per-call cost
        lat, lon = math.radians(lat_deg), math.radians(lon_deg)
        n = WGS84_A / math.sqrt(1.0 - WGS84_E2 * math.sin(lat) ** 2)
        cl = math.cos(lat)
        return np.array([(n + alt_m) * cl * math.cos(lon), (n + alt_m) * cl * math.sin(lon),
                         (n * (1.0 - WGS84_E2) + alt_m) * math.sin(lat)])
    lat, lon = np.radians(lat_deg), np.radians(lon_deg)
    n = WGS84_A / np.sqrt(1.0 - WGS84_E2 * np.sin(lat) ** 2)
    x = (n + alt_m) * np.cos(lat) * np.cos(lon)
    y = (n + alt_m) * np.cos(lat) * np.sin(lon)
    z = (n * (1.0 - WGS84_E2) + alt_m) * np.sin(lat)
    return np.stack(np.broadcast_arrays(x, y, z), axis=-1)


def ecef_to_geodetic(ecef):
    """ECEF [m] -> (lat_deg, lon_deg, alt_m), Bowring's iteration to sub-millimetre."""
    ecef = np.asarray(ecef, dtype=float)
    if ecef.shape == (3,):
        return _ecef_to_geodetic_point(*ecef.tolist())
    x, y, z = ecef[..., 0], ecef[..., 1], ecef[..., 2]
    lon = np.arctan2(y, x)
    p = np.hypot(x, y)
    lat = np.arctan2(z, p * (1.0 - WGS84_E2))
    for _ in range(6):
        n = WGS84_A / np.sqrt(1.0 - WGS84_E2 * np.sin(lat) ** 2)
        alt = p / np.cos(lat) - n
        lat = np.arctan2(z, p * (1.0 - WGS84_E2 * n / (n + alt)))
    n = WGS84_A / np.sqrt(1.0 - WGS84_E2 * np.sin(lat) ** 2)
    alt = p / np.cos(lat) - n
    return np.degrees(lat), np.degrees(lon), alt


def _ecef_to_geodetic_point(x: float, y: float, z: float):
    """:func:`ecef_to_geodetic` of one point, the same operations in scalar functions
    (numpy's hypot, which rounds as libm does, not math.hypot)."""
    lon = math.atan2(y, x)
    p = float(np.hypot(x, y))
    lat = math.atan2(z, p * (1.0 - WGS84_E2))
    for _ in range(6):
        n = WGS84_A / math.sqrt(1.0 - WGS84_E2 * math.sin(lat) ** 2)
        alt = p / math.cos(lat) - n
        lat = math.atan2(z, p * (1.0 - WGS84_E2 * n / (n + alt)))
    n = WGS84_A / math.sqrt(1.0 - WGS84_E2 * math.sin(lat) ** 2)
    alt = p / math.cos(lat) - n
    return np.float64(math.degrees(lat)), np.float64(math.degrees(lon)), np.float64(alt)


def _enu_rotation(lat0_deg, lon0_deg):
    if isinstance(lat0_deg, float) and isinstance(lon0_deg, float):
        lat, lon = math.radians(lat0_deg), math.radians(lon0_deg)
        sl, cl, so, co = math.sin(lat), math.cos(lat), math.sin(lon), math.cos(lon)
    else:
        lat, lon = np.radians(lat0_deg), np.radians(lon0_deg)
        sl, cl, so, co = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
    # rows: east, north, up expressed in ECEF
    return np.array([[-so, co, 0.0],
                     [-sl * co, -sl * so, cl],
                     [cl * co, cl * so, sl]])


class LocalFrame:
    """Local ENU tangent frame about a geodetic origin."""

    def __init__(self, lat0_deg: float, lon0_deg: float, alt0_m: float):
        self.lat0_deg, self.lon0_deg, self.alt0_m = float(lat0_deg), float(lon0_deg), float(alt0_m)
        self._r = _enu_rotation(lat0_deg, lon0_deg)
        self._o = geodetic_to_ecef(lat0_deg, lon0_deg, alt0_m)

    def geodetic_to_enu(self, lat_deg, lon_deg, alt_m) -> np.ndarray:
        d = geodetic_to_ecef(lat_deg, lon_deg, alt_m) - self._o
        return d @ self._r.T

    def enu_to_geodetic(self, enu):
        ecef = np.asarray(enu, dtype=float) @ self._r + self._o
        return ecef_to_geodetic(ecef)

    def __repr__(self) -> str:
        return f"LocalFrame({self.lat0_deg}, {self.lon0_deg}, {self.alt0_m})"


def ned_to_enu(v):
    """(north, east, down) -> (east, north, up); works on (..., 3) arrays."""
    v = np.asarray(v, dtype=float)
    return np.stack([v[..., 1], v[..., 0], -v[..., 2]], axis=-1)


def enu_to_ned(v):
    """(east, north, up) -> (north, east, down); its own inverse up to the order."""
    v = np.asarray(v, dtype=float)
    return np.stack([v[..., 1], v[..., 0], -v[..., 2]], axis=-1)
