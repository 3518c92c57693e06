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

the printed ratio is lazy over reference.  Then the whole ``read_truth`` end to end of the
two dense files, as the reader does it (the track built on the arrays of its samples)
and as it did before (the same collection, the track built one sample at a time:
``tests/reference_track.py``), with the MB/s of each, the ratio, and the peak Python
allocation of each (tracemalloc, numpy's arrays included, not during the timing); and
the peak Python allocation of both collections of the flight and of the lazy framing of
the zeros (one window, ``tlog._CHUNK``, whatever the file's size).

    python3 benchmarks/tlog_reading.py [--mb 64] [--dense-mb 8]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
import tracemalloc
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))   # tests.reference_track

from isjc_cosim.mavlink import collect, reader, tlog
from isjc_cosim.resources import resolve_recorded
from isjc_cosim.scenario import Scenario
from isjc_cosim.synthetic import telemetry, trajectories
from tests.reference_track import per_sample


def lazy(path: Path):
    col = collect._Collector()
    for block in tlog.iter_blocks(path):
        col.add_block(block)
    return col


def reference(path: Path):
    col = collect._Collector()
    for _stamp, msg in tlog.iter_tlog(path):
        col.add(msg)
    return col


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

        print("\nread_truth end to end: the track built on arrays, and one sample at a time "
              "(samples: of the stream read, and kept; bytes of peak per sample read)")
        print(f"{'content':17s} {'MB':>6s} {'samples':>13s} {'arrays MB/s':>12s} "
              f"{'per-sample MB/s':>16s} {'ratio':>6s} {'peak MB (B/sample)':>19s} "
              f"{'per-sample peak':>16s}")
        for name in ("recording copies", "50 Hz flight"):
            path = files[name]
            size = path.stat().st_size / 1e6
            n_kept = len(reader.read_truth(path, frame))
            n = max(len(v) for v in lazy(path).pos.values())
            t_new = min(timed(reader.read_truth, path, frame) for _ in range(2))
            with per_sample():
                t_old = timed(reader.read_truth, path, frame)
                _, m_old = peak(reader.read_truth, path, frame)
            _, m_new = peak(reader.read_truth, path, frame)
            print(f"{name:17s} {size:6.1f} {n:6d}/{n_kept:6d} {size / t_new:12.1f} {size / t_old:16.2f} "
                  f"{t_old / t_new:6.1f} {m_new / 1e6:8.1f} ({m_new / n:6.0f}) "
                  f"{m_old / 1e6:8.1f} ({m_old / n:5.0f})")
        flight = files["50 Hz flight"]
        n = len(reader.read_truth(flight, frame))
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
