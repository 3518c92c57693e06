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


class _OnePoint:
    """numpy's functions used below, for one point: math's scalar functions, which give
    numpy's bits without its per-call cost, and numpy's hypot (it rounds as libm does;
    math.hypot does not)."""

    radians, degrees = staticmethod(math.radians), staticmethod(math.degrees)
    sin, cos, sqrt, arctan2 = (staticmethod(math.sin), staticmethod(math.cos),
                               staticmethod(math.sqrt), staticmethod(math.atan2))

    @staticmethod
    def hypot(x, y):
        return float(np.hypot(x, y))


def _floats(*v) -> bool:
    return all(isinstance(x, float) for x in v)


def geodetic_to_ecef(lat_deg, lon_deg, alt_m):
    """WGS-84 latitude, longitude [deg], ellipsoidal altitude [m] -> ECEF [m]."""
    m = _OnePoint if _floats(lat_deg, lon_deg, alt_m) else np
    lat, lon = m.radians(lat_deg), m.radians(lon_deg)
    n = WGS84_A / m.sqrt(1.0 - WGS84_E2 * m.sin(lat) ** 2)
    x = (n + alt_m) * m.cos(lat) * m.cos(lon)
    y = (n + alt_m) * m.cos(lat) * m.sin(lon)
    z = (n * (1.0 - WGS84_E2) + alt_m) * m.sin(lat)
    if m is _OnePoint:
        return np.array([x, y, z])
    return np.stack(np.broadcast_arrays(x, y, z), axis=-1)


def ecef_to_geodetic(ecef):
    """ECEF [m] -> (lat_deg, lon_deg, alt_m), Bowring's iteration to sub-millimetre."""
    ecef = np.asarray(ecef, dtype=float)
    if ecef.shape == (3,):
        m = _OnePoint
        x, y, z = ecef.tolist()
    else:
        m = np
        x, y, z = ecef[..., 0], ecef[..., 1], ecef[..., 2]
    lon = m.arctan2(y, x)
    p = m.hypot(x, y)
    lat = m.arctan2(z, p * (1.0 - WGS84_E2))
    for _ in range(6):
        n = WGS84_A / m.sqrt(1.0 - WGS84_E2 * m.sin(lat) ** 2)
        alt = p / m.cos(lat) - n
        lat = m.arctan2(z, p * (1.0 - WGS84_E2 * n / (n + alt)))
    n = WGS84_A / m.sqrt(1.0 - WGS84_E2 * m.sin(lat) ** 2)
    alt = p / m.cos(lat) - n
    if m is _OnePoint:
        return np.float64(m.degrees(lat)), np.float64(m.degrees(lon)), np.float64(alt)
    return m.degrees(lat), m.degrees(lon), alt


def _enu_rotation(lat0_deg, lon0_deg):
    m = _OnePoint if _floats(lat0_deg, lon0_deg) else np
    lat, lon = m.radians(lat0_deg), m.radians(lon0_deg)
    sl, cl, so, co = m.sin(lat), m.cos(lat), m.sin(lon), m.cos(lon)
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
