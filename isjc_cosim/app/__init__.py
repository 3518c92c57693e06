"""The application layer: the ``isjc-cosim`` commands, which parse, call and print.

- :mod:`.run`, :mod:`.sweep_command`, :mod:`.fly`, :mod:`.inspect`, :mod:`.replay`,
  :mod:`.report`, :mod:`.plan`, :mod:`.worst_case` -- the sub-commands (their parsers
  built in :mod:`isjc_cosim.cli`);
- :mod:`.flags` -- each command's table of the options that set a scenario key, whose
  help the key's field writes.

What the commands share with :mod:`isjc_cosim.api` (the flight cache, truth sourcing,
output staging, executors, the study store, the sweep and the worst-case search) is the
engine, :mod:`isjc_cosim.engine`; what they report is computed in :mod:`isjc_cosim.evaluation`.
Neither the engine nor the library imports this package.  A command builds one
validated :class:`~isjc_cosim.scenario.Scenario` and hands it down; nothing else travels.
"""
