"""``isjc-cosim replay LOG --mavlink-out CONN [--speed X]``: a log's truth, live again.

The log's truth (one vehicle, one boot, a window of its clock) is read as ``run`` reads
it, and re-sent as MAVLink 2 (our recorder's messages: HEARTBEAT, GLOBAL_POSITION_INT,
HIL_STATE_QUATERNION, LOCAL_POSITION_NED, ...) at the log's own clock: each sample
leaves at its own time stamp, divided by ``--speed``, and carries that stamp
(``time_boot_ms``), so a ground station or a live ``run --eve-source udpin:...`` sees
the vehicle as the log saw it.  The geodetic positions are the log's (no anchor: the
receiver places the track as it would place the log); the velocities are the reader's,
in the specification's convention whatever the firmware sent; HOME_POSITION is the
ground level the window's sortie took off from, so the receiver finds the same sortie.
"""

from __future__ import annotations

import sys
import time
import warnings

from ..arguments import check_sysid
from ..errors import InputError
from ..mavlink import TelemetryRecorder, read_truth
from ..mavlink.live import check_wait
from ..mavlink.placement import parse_window

#: fastest replay [x real time]: the receiver's UDP buffer holds a few seconds of a
#: 50 Hz log at this rate
MAX_SPEED = 1000.0


def add_parser(sub) -> None:
    """The ``replay`` sub-command's options."""
    ap = sub.add_parser("replay", help="re-send a log's truth live at the log's own clock",
                        description="Re-send a .tlog's E-UAV truth (or a window of it) as live "
                                    "MAVLink at the log's own clock, for a ground station or a "
                                    "live `run --eve-source udpin:...`.")
    ap.add_argument("log", help=".tlog file")
    ap.add_argument("--mavlink-out", required=True, metavar="CONN",
                    help="pymavlink output, e.g. udpout:127.0.0.1:14550 (required)")
    ap.add_argument("--speed", type=float, default=1.0,
                    help=f"time scale: 1 = the log's own pace, 10 = ten times faster "
                         f"(<= {MAX_SPEED:g}; default: 1)")
    ap.add_argument("--eve-window", default="all", metavar="auto|all|START:END",
                    help="part of the log's clock [s] (default all; auto: its longest sortie)")
    ap.add_argument("--eve-sysid", type=int, default=None,
                    help="system id of the vehicle, 1..255 (default: the one vehicle that "
                         "sends positions)")
    ap.add_argument("--max-gap", type=float, default=5.0,
                    help="longest gap without position [s] (default: 5)")


def replay_command(args) -> int:
    """Send the truth; print what was sent."""
    if not (0.0 < args.speed <= MAX_SPEED):
        raise InputError(f"expected a speed in (0, {MAX_SPEED:g}], got {args.speed:g}",
                         key="--speed")
    window = parse_window(args.eve_window, "--eve-window")
    check_sysid(args.eve_sysid, "--eve-sysid")
    check_wait(args.max_gap, "--max-gap")        # named as typed, not as the reader's key
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        track = read_truth(args.log, None, eve_sysid=args.eve_sysid, origin_from_first_fix=True,
                           window=window, max_gap_s=args.max_gap)
    for w in caught:
        print(f"isjc-cosim: warning: {w.message}", file=sys.stderr)
    for note in track.notes:
        if not note.startswith("placed by anchor"):  # our own frame for re-encoding
            print(f"isjc-cosim: {args.log}: {note}", file=sys.stderr)
    sent, wall = replay_track(track, args.mavlink_out, speed=args.speed)
    print(f"replayed {sent} samples of sysid {track.sysid}, {track.t0:.1f}..{track.t_end:.1f} s of "
          f"the log's clock, at {args.speed:g}x in {wall:.1f} s -> {args.mavlink_out}")
    return 0


def replay_track(track, conn: str, *, speed: float = 1.0) -> tuple[int, float]:
    """Send ``track``'s samples to ``conn`` paced at ``speed`` x its own clock; (samples
    sent, wall seconds)."""
    frame = track.frame
    ground = frame.alt0_m
    for s in track.sorties:   # the ground the window's sortie took off from
        if s.takeoff_s - 1e-6 <= track.t0 <= s.landing_s + 1e-6:
            ground = s.ground_m
            break
    home = (frame.lat0_deg, frame.lon0_deg, ground)
    start = time.monotonic()
    with TelemetryRecorder(frame, mavlink_out=conn, realtime=speed, home=home,
                           sysid=track.sysid or 1, compid=track.compid or 1) as rec:
        for st in track.states():
            rec.record(st)
    return len(track), time.monotonic() - start
