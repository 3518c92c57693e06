"""The application layer: the commands and what they need besides the model.

- :mod:`.run`, :mod:`.sweep`, :mod:`.fly`, :mod:`.inspect` -- the ``isjc-cosim``
  sub-commands (parsed in :mod:`isjc_cosim.cli`);
- :mod:`.flights` -- the flight cache (JSBSim -> MAVLink tlog) and one study run;
- :mod:`.sources` -- truth sourcing from a tlog or a live MAVLink connection;
- :mod:`.staging` -- the output policy: where results may be written, atomically;
- :mod:`.executors`, :mod:`.store` -- a sweep's runs in this process, a process pool or
  Dask, and the resumable study folder.

The library (``scenario``, ``study``, ``results``, ``cosim``, ``isjc/``, ``flight/``,
``mavlink/``) never imports this package.  A command builds one validated
:class:`~isjc_cosim.scenario.Scenario` and hands it down; nothing else travels.
"""
