"""The MAVLink boundary (docs/architecture.md): truth telemetry out, any MAVLink source in.

- :class:`TelemetryRecorder` writes :class:`~isjc_cosim.truth.TruthState` samples as
  MAVLink 2 (``common`` dialect) to a ``.tlog`` (stamped with simulation time) and/or a
  live pymavlink connection (``udpout:127.0.0.1:14550``).
- :func:`read_truth` reads a ``.tlog`` or a live connection string back into a
  :class:`TruthTrack` in local ENU, interpolated to any instant.
- ``isjc-cosim inspect SOURCE`` prints a summary of a source (:mod:`isjc_cosim.app.inspect`).
"""

from .encode import EPOCH_US, TruthEncoder, decode_state
from .tlog import TelemetryRecorder
from .track import TruthTrack

__all__ = ["TelemetryRecorder", "read_truth", "TruthTrack", "TelemetryWarning", "TruthEncoder",
           "decode_state", "EPOCH_US"]


def __getattr__(name):
    # the reader loads on first use: it pulls in pymavlink's mavutil for live links,
    # which writing telemetry does not need
    if name in ("read_truth", "TelemetryWarning"):
        from . import reader
        return getattr(reader, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
