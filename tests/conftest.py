"""Shared pytest fixtures: recorded E-UAV trajectories.

``recorded_tlog(name)`` -> Path of the tlog; ``recorded_track(name, **read_truth_kw)`` ->
:class:`isjc_cosim.mavlink.TruthTrack` (cached per session) in the default scenario's frame.

Names: each library plan, flown by JSBSim and shipped with the package
(``isjc_cosim/data/recorded/make_recorded.py``), read through the package's pytest
plugin (:mod:`isjc_cosim.pytest_plugin`); synthetic, in tests/data
(``tests/data/make_synthetic.py``): ``synthetic_straight``, ``synthetic_turn``,
``ardupilot_copter`` (read with its origin under the first fix, it is far away), and the
shapes of real vehicles' logs ``copter_far``, ``px4_copter``, ``two_copters``, ``copter_reboot``.
A missing file fails the test with the command that makes it.
"""

from __future__ import annotations

from pathlib import Path

import pytest

# the installed entry point registers the same module under this name: no double load
pytest_plugins = ("isjc_cosim.pytest_plugin",)

# the example project under data/ is a user's suite, run in a subprocess of its own
collect_ignore_glob = ["data/*"]

DATA_DIR = Path(__file__).resolve().parent / "data"
SYNTHETIC = ("synthetic_straight", "synthetic_turn", "ardupilot_copter", "copter_far",
             "px4_copter", "two_copters", "copter_reboot")
_FAR_AWAY = {"ardupilot_copter": {"origin_from_first_fix": True}}


def _tlog_path(name: str) -> Path:
    if name not in SYNTHETIC:
        from isjc_cosim.errors import InputError
        from isjc_cosim.testing import recorded_tlog

        try:
            return recorded_tlog(name)
        except InputError as exc:
            pytest.fail(f"{exc}: run python3 isjc_cosim/data/recorded/make_recorded.py")
    path = DATA_DIR / f"{name}.tlog"
    if not path.is_file():
        pytest.fail(f"{path.name} missing: run python3 tests/data/make_synthetic.py")
    return path


@pytest.fixture(scope="session")
def scenario_frame():
    """The default scenario's LocalFrame (origin 49.5730 N, 11.0270 E, 280 m)."""
    from isjc_cosim.scenario import Scenario

    return Scenario().geometry.frame()


@pytest.fixture(scope="session")
def recorded_tlog():
    """Factory: ``recorded_tlog("s_turns")`` -> Path to that recording."""
    return _tlog_path


@pytest.fixture(scope="session")
def recorded_track(isjc_track):
    """Factory: ``recorded_track("s_turns")`` -> TruthTrack (ENU about the scenario origin)."""

    def _get(name: str, **kw):
        return isjc_track(_tlog_path(name), **{**_FAR_AWAY.get(name, {}), **kw})

    return _get


@pytest.fixture
def free_udp_port() -> int:
    """A UDP port on the loopback that was free a moment ago (for live-link tests)."""
    import socket

    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port
