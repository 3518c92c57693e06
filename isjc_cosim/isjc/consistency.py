"""The filters' consistency statistics, defined in :mod:`isjc_cosim.evaluation.consistency`
(one home for evaluation); the filters weigh their modes by the same NIS."""

from ..evaluation.consistency import chi2_band, nees, nis, squared_error

__all__ = ["chi2_band", "nees", "nis", "squared_error"]
