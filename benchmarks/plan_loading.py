"""Loading time of large flight plans: it must grow linearly with the row count.

Writes plans of N rows (home, a waypoint, N - 3 DO_CHANGE_SPEED rows, a waypoint: the
longest chain of DO rows, the worst case for the DO_JUMP loop check) and times
``load_mission`` on each.  The smallest plan is the reference run in the same process;
the printed ratio (time per row) / (reference time per row) stays near 1 when loading
is linear in the rows.

    python3 benchmarks/plan_loading.py [--rows 1000 10000] [--repeat 3]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from isjc_cosim.scenario import Scenario


def write_plan(path: Path, n_rows: int) -> Path:
    g = Scenario().geometry
    lat, lon, alt = g.origin_lat_deg, g.origin_lon_deg, g.origin_alt_m

    def row(seq, cmd, frame, p, xyz, current=0):
        return "\t".join([str(seq), str(current), str(frame), str(cmd)]
                         + [f"{v:.6f}" for v in p] + [f"{xyz[0]:.8f}", f"{xyz[1]:.8f}",
                                                      f"{xyz[2]:.6f}", "1"])

    lines = ["QGC WPL 110", row(0, 16, 0, (0, 0, 0, 0), (lat, lon, alt), current=1),
             row(1, 16, 3, (0, 0, 0, 0), (lat + 0.001, lon, 100.0))]
    lines += [row(i, 178, 2, (0, 20.0 + i % 5, -1, 0), (0, 0, 0)) for i in range(2, n_rows - 1)]
    lines.append(row(n_rows - 1, 16, 3, (0, 0, 0, 0), (lat + 0.002, lon, 100.0)))
    path.write_text("\n".join(lines) + "\n")
    return path


def time_load(path: Path, repeat: int) -> float:
    from isjc_cosim.flight.mission import load_mission
    frame = Scenario().geometry.frame()
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        m = load_mission(path, frame)
        best = min(best, time.perf_counter() - t0)
    assert len(m.items) == int(path.stem.split("_")[1])
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, nargs="+", default=[100, 1000, 10000])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        ref = None
        print(f"{'rows':>7} {'load [s]':>10} {'per row [us]':>13} {'ratio to first':>15}")
        for n in sorted(args.rows):
            t = time_load(write_plan(Path(tmp) / f"plan_{n}.waypoints", n), args.repeat)
            per = t / n
            ref = per if ref is None else ref
            print(f"{n:7d} {t:10.3f} {per * 1e6:13.1f} {per / ref:15.2f}")


if __name__ == "__main__":
    main()
