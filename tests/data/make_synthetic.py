"""Regenerate the synthetic telemetry logs in tests/data/ (deterministic, no JSBSim).

    python3 tests/data/make_synthetic.py

- synthetic_straight.tlog   our recorder, constant velocity, 10 Hz, 92 s
- synthetic_turn.tlog       our recorder, level coordinated turn (R 150 m, 20 m/s), 10 Hz, 92 s
- ardupilot_copter.tlog     ArduPilot-multicopter style: GLOBAL_POSITION_INT only at
                            irregular 1-4 Hz, figure eight about CMAC, with SYS_STATUS,
                            VFR_HUD, RC_CHANNELS and a ground-station HEARTBEAT (sysid 255)

Real vehicles' logs, far from the scenario origin, with their ground phases
(``isjc_cosim.synthetic.telemetry.write_vehicle_log``; a copter powered on, 30 s on the
ground, climbing to 20 m, figure eights, landing, 20 s on the ground):

- copter_far.tlog           ArduCopter at a field near Boston (6,074 km away): GLOBAL_POSITION_INT
                            at 1-4 Hz, HEARTBEAT armed flag as MAVLink 1 among MAVLink 2,
                            HOME_POSITION, a MAVLink 1 ground-station HEARTBEAT
- px4_copter.tlog           PX4 at its SITL home (Zurich, 250 km away): GLOBAL_POSITION_INT and
                            LOCAL_POSITION_NED at 4-10 Hz, GPS_GLOBAL_ORIGIN, EXTENDED_SYS_STATE
- two_copters.tlog          two ArduCopters (sysid 1 and 2, 40 m apart) and a ground station
- copter_reboot.tlog        ArduCopter rebooted on the ground after 20 s: its clock goes back
                            from 32.5 s to 4 s, then it flies

and a flight plan:

- hexagon_loiter.waypoints  a speed change, six hexagon waypoints, one loiter turn, a last
                            waypoint (about 230 s at 18 m/s); home 20 m above the origin
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from isjc_cosim.frames import LocalFrame
from isjc_cosim.scenario import Scenario
from isjc_cosim.synthetic import telemetry as syn
from isjc_cosim.synthetic import trajectories

HERE = Path(__file__).resolve().parent
SEED = 2026


def scenario_frame() -> LocalFrame:
    return Scenario().geometry.frame()


def write_hexagon_plan(path: Path, frame: LocalFrame) -> None:
    """The hexagon-and-loiter plan (QGC WPL 110): home 20 m above the scenario origin."""
    home = (frame.lat0_deg, frame.lon0_deg, frame.alt0_m + 20.0)
    centre, radius, rel_alt = np.array([0.0, 650.0]), 460.0, 110.0
    rows = [(16, 0, (0, 0, 0, 0), home)]
    rows.append((178, 2, (0, 18.0, -1, 0), (0.0, 0.0, 0.0)))            # DO_CHANGE_SPEED 18 m/s
    for k in range(6):                                                # hexagon, clockwise
        a = np.pi / 2 - k * np.pi / 3
        e, n = centre + radius * np.array([np.cos(a), np.sin(a)])
        lat, lon, _ = frame.enu_to_geodetic(np.array([e, n, 0.0]))
        rows.append((16, 3, (0, 0, 0, 0), (float(lat), float(lon), rel_alt)))
    lat, lon, _ = frame.enu_to_geodetic(np.array([*centre, 0.0]))
    rows.append((18, 3, (1, 0, 90.0, 0), (float(lat), float(lon), rel_alt)))  # one turn, R 90 m
    lat, lon, _ = frame.enu_to_geodetic(np.array([0.0, 0.0, 0.0]))
    rows.append((16, 3, (0, 0, 0, 0), (float(lat), float(lon), rel_alt)))
    lines = ["QGC WPL 110"]
    for i, (cmd, fr, prm, xyz) in enumerate(rows):
        lines.append("\t".join([str(i), "1" if i == 0 else "0", str(fr), str(cmd),
                                 *(f"{v:.6f}" for v in prm), f"{xyz[0]:.8f}", f"{xyz[1]:.8f}",
                                 f"{xyz[2]:.6f}", "1"]))
    path.write_text("\n".join(lines) + "\n")


def write_vehicle_logs(out: Path) -> None:
    """The real-vehicle-shaped logs listed in the module docstring."""
    V = syn.VehicleLog
    syn.write_vehicle_log(out / "copter_far.tlog", [V(heartbeat_v1=True)],
                          rng=np.random.default_rng(SEED + 1))
    short = trajectories.CopterFlight(loops=1)
    syn.write_vehicle_log(out / "px4_copter.tlog", [V(flight=short, home=syn.PX4_HOME, style="px4",
                                                      rate_hz=(4.0, 10.0))],
                          rng=np.random.default_rng(SEED + 2))
    syn.write_vehicle_log(out / "two_copters.tlog",
                          [V(sysid=1, flight=short), V(sysid=2, flight=short, offset_enu=(40.0, 0.0, 0.0))],
                          rng=np.random.default_rng(SEED + 3))
    syn.write_vehicle_log(out / "copter_reboot.tlog",
                          [V(flight=trajectories.CopterFlight(loops=1, ground_s=40.0),
                             reboot_at_s=20.0)],
                          rng=np.random.default_rng(SEED + 4))


def main(out: Path = HERE) -> None:
    frame = scenario_frame()
    write_vehicle_logs(out)
    write_hexagon_plan(out / "hexagon_loiter.waypoints", frame)
    syn.write_tlog(out / "synthetic_straight.tlog", frame,
                   trajectories.constant_velocity().states(92.0, 10.0))
    syn.write_tlog(out / "synthetic_turn.tlog", frame,
                   trajectories.coordinated_turn().states(92.0, 10.0))
    syn.write_ardupilot_style(out / "ardupilot_copter.tlog", rng=np.random.default_rng(SEED))
    for f in sorted(out.glob("*.tlog")):
        print(f"{f.name:28s} {f.stat().st_size:8d} bytes")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else HERE)
