"""One point's conversions (the flight's read-out and the encoder at the telemetry rate)
take scalar functions; they must give the bits of the array forms, so that a flight's
tlog does not depend on which form converted it."""

from __future__ import annotations

import numpy as np

from isjc_cosim.frames import _enu_rotation, ecef_to_geodetic, geodetic_to_ecef


def _points(n=2000, seed=11):
    rng = np.random.default_rng(seed)
    lat = np.concatenate([rng.uniform(-89.0, 89.0, n), 40.0 + rng.uniform(-0.05, 0.05, n)])
    lon = np.concatenate([rng.uniform(-180.0, 180.0, n), 116.0 + rng.uniform(-0.05, 0.05, n)])
    alt = np.concatenate([rng.uniform(-100.0, 9000.0, n), rng.uniform(0.0, 500.0, n)])
    return lat, lon, alt


def test_one_point_equals_the_array_form_bit_for_bit():
    lat, lon, alt = _points()
    ecef = geodetic_to_ecef(lat, lon, alt)              # the array form, all points at once
    glat, glon, galt = ecef_to_geodetic(ecef)
    for i in range(len(lat)):
        one = geodetic_to_ecef(float(lat[i]), float(lon[i]), float(alt[i]))
        assert np.array_equal(one, ecef[i])
        back = ecef_to_geodetic(ecef[i])
        assert (back[0], back[1], back[2]) == (glat[i], glon[i], galt[i])
        assert np.array_equal(_enu_rotation(float(lat[i]), float(lon[i])),
                              _enu_rotation(np.array(lat[i]), np.array(lon[i])))

