"""Where the E-UAV maneuvers: the slots a constant-velocity model does not describe.

A slot is in a maneuver when the TRUE horizontal acceleration, from the finite
difference of the true velocities between slots, exceeds a threshold (default
:data:`MANEUVER_ACCEL_MPS2` = 2 m/s^2).  The figures shade these slots and the regime
statistics compare the tracking error inside them with the rest.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

MANEUVER_ACCEL_MPS2 = 2.0


def horizontal_accel(slots: pd.DataFrame) -> np.ndarray:
    """True horizontal acceleration magnitude per slot [m/s^2] (backward difference;
    the first slot takes the second's value)."""
    v = slots[["true_vx", "true_vy"]].to_numpy(float)
    t = slots["t_s"].to_numpy(float)
    if len(t) < 2:
        return np.zeros(len(t))
    a = np.linalg.norm(np.diff(v, axis=0), axis=1) / np.diff(t)
    return np.concatenate([a[:1], a])


def maneuver_mask(slots: pd.DataFrame, threshold: float = MANEUVER_ACCEL_MPS2) -> np.ndarray:
    """Slots whose true horizontal acceleration exceeds ``threshold`` [m/s^2]."""
    return horizontal_accel(slots) > threshold
