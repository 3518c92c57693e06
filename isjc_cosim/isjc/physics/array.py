"""Uniform planar array (UPA) steering vectors and geometry angles (paper Sec. 2).

Conventions (contracts.md): local ENU metres, x east, y north, z up.  The azimuth
theta in [-pi, pi] is measured from north (+y) towards east (+x), so that
sin(theta) = dx / rho and cos(theta) = dy / rho with rho the horizontal distance
(this is what eq. (8) measures); the elevation phi in [-pi/2, pi/2] has
sin(phi) = dz / d.  The UPAs lie in the horizontal x-y plane with half-wavelength
spacing: the direction cosines are u_x = cos(phi) sin(theta) and
u_y = cos(phi) cos(theta), and element (m_x, m_y), m_x = 0..M_x-1 (rows, along x),
m_y = 0..M_y-1 (columns, along y), has phase pi (m_x u_x + m_y u_y).  Elements are
stacked row-major, index m_x * M_y + m_y.  Every entry has unit modulus, so
||A||^2 = M_x M_y.
"""

from __future__ import annotations

import functools

import numpy as np


def direction_cosines(theta, phi):
    """(u_x, u_y) = (cos phi sin theta, cos phi cos theta) of the UPA in the x-y plane."""
    theta = np.asarray(theta, dtype=float)
    phi = np.asarray(phi, dtype=float)
    c = np.cos(phi)
    return c * np.sin(theta), c * np.cos(theta)


@functools.lru_cache(maxsize=32)
def element_indices(mx: int, my: int) -> tuple[np.ndarray, np.ndarray]:
    """Row and column indices (m_x, m_y) of the stacked UPA elements, row-major.

    Cached (the steering vector is evaluated several times per slot); read-only arrays.
    """
    m_x, m_y = np.meshgrid(np.arange(mx), np.arange(my), indexing="ij")
    out = m_x.ravel().astype(float), m_y.ravel().astype(float)
    for a in out:
        a.flags.writeable = False
    return out


def upa_steering(theta, phi, mx: int, my: int) -> np.ndarray:
    """Steering vector A_{Mx,My}(theta, phi) of an Mx x My half-wavelength UPA (Sec. 2).

    Parameters
    ----------
    theta, phi : float or array
        Azimuth from north towards east and elevation [rad] (module docstring);
        broadcast together.
    mx, my : int
        Rows (along x, east) and columns (along y, north).

    Returns
    -------
    (..., mx*my) complex
        exp(j pi (m_x u_x + m_y u_y)), unit-modulus entries, row-major stacking.
    """
    ux, uy = direction_cosines(theta, phi)
    m_x, m_y = element_indices(int(mx), int(my))
    phase = np.pi * (ux[..., None] * m_x + uy[..., None] * m_y)
    return np.exp(1j * phase)


def angles(q_from, q_to):
    """Azimuth, elevation and distance from ``q_from`` to ``q_to`` (ENU, Sec. 2).

    Parameters
    ----------
    q_from, q_to : (..., 3) array
        Positions [m]; broadcast together.

    Returns
    -------
    theta, phi, d
        theta = atan2(dx, dy) in [-pi, pi] (from north towards east),
        phi = arcsin(dz / d) in [-pi/2, pi/2], d = ||q_to - q_from||.
    """
    diff = np.asarray(q_to, dtype=float) - np.asarray(q_from, dtype=float)
    dx, dy, dz = diff[..., 0], diff[..., 1], diff[..., 2]
    d = np.sqrt(dx * dx + dy * dy + dz * dz)
    theta = np.arctan2(dx, dy)
    phi = np.arcsin(np.clip(dz / d, -1.0, 1.0))
    return theta, phi, d
