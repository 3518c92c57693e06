"""Evaluation: what a run's tables are scored by, apart from how they are drawn.

* :mod:`.secrecy` -- the secrecy outage (one definition for the run summary, the
  assertions and the pages) and the insecure-service rate beside it;
* :mod:`.maneuvers` -- the slots where the E-UAV maneuvers.
"""
