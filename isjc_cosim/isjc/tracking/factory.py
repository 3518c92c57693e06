"""The built-in trackers by name: the scenario's ``tracker`` section -> a :class:`Tracker`.

``tracker.model`` in cv, ct, ca (one motion model under the filter of ``tracker.filter``,
:func:`~.filters.build_filter`: one class per filter) or imm (the interacting multiple
model of ``tracker.imm_models`` over such filters, :func:`build_imm`); or one of the two
analysis oracles, ``matched`` and ``genie`` (:mod:`~.oracles`: told part of the truth,
never deployable).  All implement :class:`~isjc_cosim.isjc.interfaces.Tracker`; the slot
loop builds its default tracker here.
"""

from __future__ import annotations

import numpy as np

from ..sensing.measurement import SensingConstants, check_model_args
from .filters import build_filter
from .imm import IMMTracker
from .oracles import GenieTracker, MatchedTracker


def build_imm(scenario, consts: SensingConstants | None = None,
              rng: np.random.Generator | None = None, *, models=None,
              filter: str | None = None) -> IMMTracker:
    """The IMM of ``tracker.imm_models`` (or ``models``), each mode the filter of
    ``tracker.filter`` (or ``filter``)."""
    check_model_args(scenario, consts, rng)
    consts = consts or SensingConstants.from_scenario(scenario)
    names = list(models or scenario.tracker.imm_models.split(","))
    # the modes' own MC draws are never used (the bound is taken from the mixture)
    modes = [build_filter(scenario, consts, np.random.default_rng(0), model=m, filter=filter)
             for m in names]
    return IMMTracker(scenario, modes, consts, rng)


def build_tracker(scenario, consts: SensingConstants | None = None,
                  rng: np.random.Generator | None = None):
    """The tracker named by the scenario's ``tracker`` section (IMM, one model or an
    oracle)."""
    check_model_args(scenario, consts, rng)
    kind = {"imm": build_imm, "matched": MatchedTracker, "genie": GenieTracker}
    return kind.get(scenario.tracker.model, build_filter)(scenario, consts, rng)
