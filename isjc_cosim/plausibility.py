"""Physical plausibility of the E-UAV truth over a run's slots, checked before the loop.

A truth track can be well formed and still describe no scene the model holds for:

* the E-UAV inside the I-UAV's keep-out radius ``geometry.keepout_m`` (at the I-UAV
  itself the channel's path loss beta_0 / d^2 of eq. (2) diverges: an ANEES of 1e19);
* the E-UAV farther from the I-UAV than :data:`~isjc_cosim.scenario.MAX_RANGE_M` (a
  fix off the globe or a glitch thousands of kilometres away);
* the E-UAV below the ground plane z = 0 where the users stand (``--eve-alt -5000``).

Each is refused (:class:`InputError` naming the source and the first slot) -- except a
dip of at most :data:`GROUND_TOLERANCE_M` below the ground, the altitude noise of a
fix on the ground, which is warned about once.
"""

from __future__ import annotations

import warnings

import numpy as np

from .errors import InputError

#: A truth this far below z = 0 is the altitude noise of a landed vehicle: warned [m].
GROUND_TOLERANCE_M = 5.0


class PlausibilityWarning(UserWarning):
    """A truth sample slightly below the ground plane."""


def check_truth(sc, pos: np.ndarray, source: str | None = None) -> None:
    """Refuse (or warn about) the slot positions ``pos`` (n, 3) of the E-UAV, ENU [m]."""
    from .scenario import MAX_RANGE_M
    pos = np.asarray(pos, dtype=float).reshape(-1, 3)
    where = source or None
    bad = np.flatnonzero(~np.all(np.isfinite(pos), axis=1))
    if bad.size:
        raise InputError(f"the E-UAV position is not finite in slot {bad[0] + 1}",
                         source=where)
    q_b = np.asarray(sc.geometry.iuav_enu, dtype=float)
    d = np.linalg.norm(pos - q_b, axis=1)
    keep = sc.geometry.keepout_m
    for mask, what in ((d < keep, f"inside the I-UAV's keep-out radius of {keep:g} m "
                                  "(geometry.keepout_m)"),
                       (d > MAX_RANGE_M, f"farther than {MAX_RANGE_M / 1e3:g} km from the "
                                         "I-UAV: off the scenario (a fix off the globe, or "
                                         "a GPS glitch?)")):
        hit = np.flatnonzero(mask)
        if hit.size:
            n = hit[0]
            raise InputError(f"the E-UAV is {d[n]:.4g} m from the I-UAV in slot {n + 1}, "
                             f"{what}; {hit.size} of {len(d)} slots", source=where)
    below = np.flatnonzero(pos[:, 2] < 0.0)
    if below.size:
        n = below[np.argmin(pos[below, 2])]
        if pos[n, 2] < -GROUND_TOLERANCE_M:
            raise InputError(f"the E-UAV is {-pos[n, 2]:.4g} m below the ground (z = 0, where "
                             f"the users stand) in slot {n + 1}; {below.size} of {len(pos)} "
                             "slots underground (check --eve-alt / eve.alt)", source=where)
        warnings.warn(f"{where + ': ' if where else ''}the E-UAV dips {-pos[n, 2]:.2g} m "
                      f"below the ground in slot {n + 1} ({below.size} slots): altitude "
                      "noise of a landed vehicle?", PlausibilityWarning, stacklevel=3)
