"""Evaluation: what a run or a study shows, computed from its tables.

- :mod:`.consistency` -- squared error, NEES, NIS and chi-square bands;
- :mod:`.regimes` -- the paper's claims tested per regime of a study;
- :mod:`.costs` -- what model mismatch and imperfect sensing cost, paired.

This package imports nothing itself: ``results`` and the filters import the modules
they need, and :mod:`.costs` imports ``results``, so an ``__init__`` that pulled
:mod:`.costs` in would close an import cycle.
"""
