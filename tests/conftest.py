"""Shared pytest fixtures: recorded E-UAV trajectories from tests/data/*.tlog.

``recorded_tlog(name)`` -> Path of ``tests/data/<name>.tlog``;
``recorded_track(name, **read_truth_kw)`` -> :class:`isjc_cosim.mavlink.TruthTrack`
(cached per session) in the default scenario's frame.

Names: flown by JSBSim from the library plans (``tests/data/make_recorded.py``):
``straight``, ``s_turns``, ``paper_intercept``; synthetic
(``tests/data/make_synthetic.py``): ``synthetic_straight``, ``synthetic_turn``,
``ardupilot_copter`` (read with its origin under the first fix, it is far away).
A missing file skips the test with the command that makes it.
"""

from __future__ import annotations

from pathlib import Path

import pytest

DATA_DIR = Path(__file__).resolve().parent / "data"
RECORDED = ("straight", "s_turns", "paper_intercept")
SYNTHETIC = ("synthetic_straight", "synthetic_turn", "ardupilot_copter")
_FAR_AWAY = {"ardupilot_copter": {"origin_from_first_fix": True}}


def _tlog_path(name: str) -> Path:
    path = DATA_DIR / f"{name}.tlog"
    if not path.is_file():
        maker = "make_recorded.py" if name in RECORDED else "make_synthetic.py"
        pytest.fail(f"{path.name} missing: run python3 tests/data/{maker}")
    return path


@pytest.fixture(scope="session")
def scenario_frame():
    """The default scenario's LocalFrame (origin 49.5730 N, 11.0270 E, 280 m)."""
    from isjc_cosim.scenario import Scenario

    return Scenario().geometry.frame()


@pytest.fixture(scope="session")
def recorded_tlog():
    """Factory: ``recorded_tlog("s_turns")`` -> Path to tests/data/s_turns.tlog."""
    return _tlog_path


@pytest.fixture(scope="session")
def recorded_track(scenario_frame):
    """Factory: ``recorded_track("s_turns")`` -> TruthTrack (ENU about the scenario origin)."""
    from isjc_cosim.mavlink import read_truth

    cache: dict = {}

    def _get(name: str, **kw):
        kw = {**_FAR_AWAY.get(name, {}), **kw}
        key = (name, tuple(sorted(kw.items())))
        if key not in cache:
            cache[key] = read_truth(_tlog_path(name), scenario_frame, **kw)
        return cache[key]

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
