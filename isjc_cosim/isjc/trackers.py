"""The built-in trackers by name: the scenario's ``tracker`` section -> a :class:`Tracker`.

``tracker.model`` in cv, ct, ca (one motion model, :class:`~.tracker.EUAVTracker`) or imm
(the interacting multiple model of ``tracker.imm_models``, :class:`~.imm.IMMTracker`),
each under the filter of ``tracker.filter``.  Both implement
:class:`~.interfaces.Tracker`; the slot loop builds its default tracker here.
"""

from __future__ import annotations

import numpy as np

from .imm import IMMTracker
from .sensing import SensingConstants, check_model_args
from .tracker import EUAVTracker


def build_tracker(scenario, consts: SensingConstants | None = None,
                  rng: np.random.Generator | None = None):
    """The tracker named by the scenario's ``tracker`` section (IMM or one model)."""
    check_model_args(scenario, consts, rng)
    if scenario.tracker.model == "imm":
        return IMMTracker(scenario, consts, rng)
    return EUAVTracker(scenario, consts, rng)
