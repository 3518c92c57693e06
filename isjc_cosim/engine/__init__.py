"""The engine the commands and the Python API share.

- :mod:`.flights` -- the flight cache (JSBSim -> MAVLink tlog) and one study run;
- :mod:`.sources` -- truth sourcing from a tlog or a live MAVLink connection;
- :mod:`.staging` -- the output policy: where results may be written, atomically;
- :mod:`.executors`, :mod:`.store`, :mod:`.sweep` -- a sweep's runs in this process, a
  process pool or Dask, the resumable study folder, and the sweep that joins them.
- :mod:`.search` -- the worst-case search: CMA-ES over a maneuver family's plans, run on
  the same executors.

The library (``scenario``, ``study``, ``results``, ``cosim``, ``isjc/``, ``flight/``,
``mavlink/``, ``evaluation/``) never imports this package; :mod:`isjc_cosim.api` and
the commands of :mod:`isjc_cosim.app` do.
"""
