"""The built-in trackers by name: the scenario's ``tracker`` section -> a :class:`Tracker`.

``tracker.model`` in cv, ct, ca (one motion model, :class:`~.tracker.EUAVTracker`) or imm
(the interacting multiple model of ``tracker.imm_models``, :class:`~.imm.IMMTracker`),
each under the filter of ``tracker.filter``; or one of the two analysis oracles,
``matched`` and ``genie`` (:mod:`~.oracles`: told part of the truth, never deployable).
All implement :class:`~.interfaces.Tracker`; the slot loop builds its default tracker here.
"""

from __future__ import annotations

import numpy as np

from .imm import IMMTracker
from .oracles import GenieTracker, MatchedTracker
from ..sensing.measurement import SensingConstants, check_model_args
from .filters import EUAVTracker


def build_tracker(scenario, consts: SensingConstants | None = None,
                  rng: np.random.Generator | None = None):
    """The tracker named by the scenario's ``tracker`` section (IMM, one model or an
    oracle)."""
    check_model_args(scenario, consts, rng)
    kind = {"imm": IMMTracker, "matched": MatchedTracker, "genie": GenieTracker}
    return kind.get(scenario.tracker.model, EUAVTracker)(scenario, consts, rng)
