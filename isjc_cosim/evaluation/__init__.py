"""Evaluation of finished studies: what model mismatch and imperfect sensing cost.

:func:`~isjc_cosim.evaluation.costs.paired_costs` pairs a deployable tracker's runs with
the analysis oracles flown on the same flight and replicate (``tracker.model`` =
``matched`` and ``genie``) and gives the paired differences with 95 % confidence
intervals.
"""

from .costs import COST_METRICS, paired_costs

__all__ = ["COST_METRICS", "paired_costs"]
