"""Reading speed and memory of the streamed tlog framer, by kind of content.

Writes three files into a temporary folder -- zeros (a sparse file: no packet at all),
random bytes (a magic byte every 128 bytes, each a candidate record to check) and
back-to-back copies of a shipped recording (every record a good packet that pymavlink
decodes) -- and times :func:`isjc_cosim.mavlink.tlog.iter_tlog` on each; then the peak
Python allocation of a second pass over the zeros (tracemalloc, which slows the loop, so
not during the timing).  The reference run in the same process is the dense recording:
the printed ratio is each kind's MB/s over the dense MB/s; the peak memory stays near one
block (``tlog._CHUNK``) whatever the file's size.

    python3 benchmarks/tlog_reading.py [--mb 256] [--dense-mb 8]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
import tracemalloc
from pathlib import Path

from isjc_cosim.mavlink import tlog
from isjc_cosim.resources import resolve_recorded


def measure(path: Path) -> tuple[float, int]:
    """(seconds, packets) of one framing pass over ``path``."""
    stats = tlog.FrameStats()
    t0 = time.perf_counter()
    for _ in tlog.iter_tlog(path, stats):
        pass
    return time.perf_counter() - t0, stats.n_packets


def peak_bytes(path: Path) -> int:
    tracemalloc.start()
    for _ in tlog.iter_tlog(path):
        pass
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return peak


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mb", type=int, default=256, help="size of the zero and random files")
    ap.add_argument("--dense-mb", type=int, default=8, help="size of the dense file")
    args = ap.parse_args()
    rec = resolve_recorded("straight").read_bytes()
    with tempfile.TemporaryDirectory(prefix="isjc-tlog-bench-") as tmp:
        files = {}
        p = Path(tmp) / "dense.tlog"
        p.write_bytes(rec * max(1, args.dense_mb * (1 << 20) // len(rec)))
        files["dense records"] = p
        p = Path(tmp) / "zeros.tlog"
        with open(p, "wb") as fh:
            fh.truncate(args.mb << 20)
        files["zeros (sparse)"] = p
        p = Path(tmp) / "random.tlog"
        with open(p, "wb") as fh:
            for _ in range(args.mb):
                fh.write(os.urandom(1 << 20))
        files["random bytes"] = p
        ref = None
        print(f"{'content':16s} {'MB':>6s} {'s':>7s} {'MB/s':>8s} {'ratio':>7s} {'packets':>8s}")
        for name, path in files.items():
            size = path.stat().st_size / 1e6
            dt, n = measure(path)
            rate = size / dt
            ref = ref or rate
            print(f"{name:16s} {size:6.0f} {dt:7.2f} {rate:8.1f} {rate / ref:7.1f} {n:8d}")
        peak = peak_bytes(files["zeros (sparse)"])
        print(f"peak Python allocation reading the {args.mb} MiB of zeros: {peak / 1e6:.1f} MB "
              f"(block {tlog._CHUNK / 1e6:.1f} MB)")


if __name__ == "__main__":
    main()
