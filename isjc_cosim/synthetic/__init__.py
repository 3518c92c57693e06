"""Synthetic inputs for tests, benchmarks and calibration (no JSBSim, no network).

- :mod:`.trajectories`: E-UAV truth trajectories (analytic, and slot-rate truths for the
  tracker).
- :mod:`.telemetry`: MAVLink telemetry logs of those trajectories, in our recorder's and
  in ArduPilot's and PX4's styles.
- :mod:`.slot_problems`: per-slot allocation problems of the default geometry.
"""
