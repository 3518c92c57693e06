"""The built-in trackers by name: the scenario's ``tracker`` section -> a :class:`Tracker`.

``tracker.model`` in cv, ct, ca (one motion model, :class:`~.tracker.EUAVTracker`) or imm
(the interacting multiple model of ``tracker.imm_models``, :class:`~.imm.IMMTracker`),
each under the filter of ``tracker.filter``.  Both implement
:class:`~.interfaces.Tracker`; the slot loop builds its default tracker here.
"""

from __future__ import annotations

import numpy as np

from .imm import IMMTracker
from .sensing import SensingConstants
from .tracker import EUAVTracker


def build_tracker(scenario, consts: SensingConstants | None = None,
                  rng: np.random.Generator | None = None):
    """The tracker named by the scenario's ``tracker`` section (IMM or one model)."""
    from ..errors import InputError
    from ..scenario import Scenario
    if not isinstance(scenario, Scenario):
        raise InputError(f"expected a Scenario, got {type(scenario).__name__}", key="scenario")
    if consts is not None and not isinstance(consts, SensingConstants):
        raise InputError(f"expected SensingConstants or None, got {type(consts).__name__}",
                         key="consts")
    if rng is not None and not isinstance(rng, np.random.Generator):
        raise InputError(f"expected a numpy Generator or None, got {type(rng).__name__}",
                         key="rng")
    if scenario.tracker.model == "imm":
        return IMMTracker(scenario, consts, rng)
    return EUAVTracker(scenario, consts, rng)
