"""Reading speed and memory of the tlog reader, by kind of content.

Writes four files into a temporary folder -- back-to-back copies of a shipped recording
(every record a good packet), a long synthetic flight at 50 Hz (the same messages, one
clock: a track the reader accepts), zeros (a sparse file: no packet at all) and random
bytes (a magic byte every 128 bytes, each a candidate record to check) -- and times, in
this process:

* **lazy**: what :func:`~isjc_cosim.mavlink.read_truth` does with a file before it builds
  the track: :func:`~isjc_cosim.mavlink.tlog.iter_blocks` framed a window at a time and
  collected by ``_Collector.add_block`` (headers counted, events decoded one by one,
  position messages as payload arrays);
* **reference**: every record decoded by pymavlink (:func:`~isjc_cosim.mavlink.tlog.iter_tlog`)
  and collected message by message (``_Collector.add``, the path of a live source);

the printed ratio is lazy over reference.  Then the whole ``read_truth`` of the flight both
ways (the track build after the collection is the same code), and the peak Python
allocation (tracemalloc, not during the timing) of both collections of the flight and of
the lazy framing of the zeros (one window, ``tlog._CHUNK``, whatever the file's size).

    python3 benchmarks/tlog_reading.py [--mb 64] [--dense-mb 8]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
import tracemalloc
import warnings
from pathlib import Path

from isjc_cosim.mavlink import reader, tlog
from isjc_cosim.resources import resolve_recorded
from isjc_cosim.scenario import Scenario
from isjc_cosim.synthetic import telemetry, trajectories


def lazy(path: Path):
    col = reader._Collector()
    for block in tlog.iter_blocks(path):
        col.add_block(block)
    return col


def reference(path: Path):
    col = reader._Collector()
    for _stamp, msg in tlog.iter_tlog(path):
        col.add(msg)
    return col


def _message_by_message(self, block):
    mav = tlog.new_parser()
    for j in range(len(block)):
        self.add(block.decode(j, mav))


def timed(fn, *args) -> float:
    t0 = time.perf_counter()
    fn(*args)
    return time.perf_counter() - t0


def peak(fn, *args) -> tuple[int, int]:
    """(bytes still held by what ``fn`` returns, peak bytes while it ran)."""
    tracemalloc.start()
    kept = fn(*args)
    held, top = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    del kept
    return held, top


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mb", type=int, default=64, help="size of the zero and random files")
    ap.add_argument("--dense-mb", type=int, default=8, help="size of the dense files")
    args = ap.parse_args()
    frame = Scenario().geometry.frame()
    rec = resolve_recorded("straight").read_bytes()
    warnings.simplefilter("ignore")
    with tempfile.TemporaryDirectory(prefix="isjc-tlog-bench-") as tmp:
        files = {}
        p = Path(tmp) / "copies.tlog"
        p.write_bytes(rec * max(1, args.dense_mb * (1 << 20) // len(rec)))
        files["recording copies"] = p
        p = Path(tmp) / "flight.tlog"
        seconds = args.dense_mb * (1 << 20) / 275.0 / 50.0      # ~275 bytes per 50 Hz sample
        telemetry.write_tlog(p, frame, trajectories.constant_velocity().states(seconds, 50.0))
        files["50 Hz flight"] = p
        p = Path(tmp) / "zeros.tlog"
        with open(p, "wb") as fh:
            fh.truncate(args.mb << 20)
        files["zeros (sparse)"] = p
        p = Path(tmp) / "random.tlog"
        with open(p, "wb") as fh:
            for _ in range(args.mb):
                fh.write(os.urandom(1 << 20))
        files["random bytes"] = p

        print(f"{'content':17s} {'MB':>6s} {'lazy MB/s':>10s} {'ref MB/s':>9s} {'ratio':>7s}")
        for name, path in files.items():
            size = path.stat().st_size / 1e6
            t_lazy = min(timed(lazy, path) for _ in range(2))
            t_ref = timed(reference, path)
            print(f"{name:17s} {size:6.0f} {size / t_lazy:10.1f} {size / t_ref:9.1f} "
                  f"{t_ref / t_lazy:7.1f}")

        flight = files["50 Hz flight"]
        size = flight.stat().st_size / 1e6
        t_lazy = timed(reader.read_truth, flight, frame)
        add_block = reader._Collector.add_block
        reader._Collector.add_block = _message_by_message
        try:
            t_ref = timed(reader.read_truth, flight, frame)
        finally:
            reader._Collector.add_block = add_block
        n = len(reader.read_truth(flight, frame))
        print(f"read_truth of the 50 Hz flight ({n} samples, {size:.1f} MB): lazy "
              f"{size / t_lazy:.1f} MB/s, reference {size / t_ref:.1f} MB/s, ratio "
              f"{t_ref / t_lazy:.1f} (the track build after the collection is common)")
        lazy(flight)                      # the one-time caches are not the samples'
        (h_lazy, m_lazy), (h_ref, m_ref) = peak(lazy, flight), peak(reference, flight)
        print(f"collecting the flight, Python allocation kept: lazy {h_lazy / 1e6:.1f} MB, "
              f"reference {h_ref / 1e6:.1f} MB ({h_lazy / n:.0f} and {h_ref / n:.0f} bytes per "
              f"sample); peak: lazy {m_lazy / 1e6:.1f} MB, reference {m_ref / 1e6:.1f} MB")
        _, m = peak(lambda q: [None for _ in tlog.iter_blocks(q)], files["zeros (sparse)"])
        print(f"peak Python allocation framing the {args.mb} MiB of zeros: {m / 1e6:.1f} MB "
              f"(window {tlog._CHUNK / 1e6:.1f} MB)")


if __name__ == "__main__":
    main()
