"""``ic.fly`` flies with every flight key of the scenario's ``eve`` section exactly as
``isjc-cosim fly --scenario`` does (the placement keys of recorded logs are
tests/integration/test_real_logs.py's)."""

from __future__ import annotations

import numpy as np

import isjc_cosim as ic
from isjc_cosim.cli import main
from isjc_cosim.mavlink import read_truth


def test_fly_honours_the_scenario_flight_keys_as_the_cli_does(tmp_path, capsys):
    toml = tmp_path / "sc.toml"
    toml.write_text('seed = 3\n[eve]\nflightplan = "s_turns"\nwind_ned_mps = [4.0, -2.0, 0.0]\n'
                    'turbulence = "light"\ntelemetry_hz = 20.0\ncruise_speed_mps = 19.0\n'
                    'bank_limit_deg = 35.0\n')
    assert main(["fly", "s_turns", "--scenario", str(toml), "--duration", "4", "--out",
                 str(tmp_path / "cli.tlog")]) == 0
    capsys.readouterr()
    sc = ic.load_scenario(toml)
    by_api = ic.fly("s_turns", scenario=sc, duration_s=4.0, out=tmp_path / "api.tlog")
    by_cli = read_truth(tmp_path / "cli.tlog", sc.geometry.frame(), window="all")
    assert (tmp_path / "api.tlog").read_bytes() == (tmp_path / "cli.tlog").read_bytes()
    assert np.array_equal(by_api.t, by_cli.t) and np.array_equal(by_api.pos, by_cli.pos)
    assert len(by_api) == 81                          # 20 Hz for 4 s: the key was flown
    # the keys change the flight: without them it is another one
    plain = ic.fly("s_turns", duration_s=4.0)
    assert len(plain) == 41 and not np.allclose(plain.pos[-1], by_api.pos[-1], atol=1.0)
