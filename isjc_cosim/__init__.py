"""isjc-cosim: integrated sensing, jamming and communications (ISJC) co-simulation.

A hovering information UAV (I-UAV) serves ground users, jams an eavesdropping UAV
(E-UAV) with artificial noise and senses it from the AN echo (Wei, Liu, Ng, Schober,
ICASSP 2022).  JSBSim flies the E-UAV; MAVLink carries its ground truth to the
I-UAV side (tracker and allocator), which never imports JSBSim.

The public API is the names in :data:`__all__` (``docs/api.md``); every other module
is private.  Names are imported on first use, so ``import isjc_cosim`` stays cheap.
"""

__version__ = "0.1.0"

_EXPORTS = {
    "Scenario": "scenario", "load_scenario": "scenario",
    "fly": "api", "read_truth": "api", "simulate": "api", "sweep": "api",
    "Result": "api", "SweepResult": "api",
    "TruthTrack": "mavlink.track", "TruthState": "truth",
    "Tracker": "isjc.interfaces", "Allocator": "isjc.interfaces",
    "Prediction": "isjc.interfaces", "Posterior": "isjc.interfaces",
    "ChannelSide": "isjc.interfaces", "MeasurementModel": "isjc.sensing.measurement",
    "SlotProblem": "isjc.allocation.problem", "Allocation": "isjc.interfaces",
    "build_tracker": "isjc.tracking.factory", "SlotAllocator": "isjc.allocation.allocator",
    "InputError": "errors",
    "recorded_track": "testing", "RECORDED_PLANS": "testing",
    "assert_consistent": "testing", "assert_secure": "testing", "assert_c4": "testing",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name):
    if name in _EXPORTS:
        import importlib
        value = getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))
