"""``isjc-cosim inspect SOURCE``: read E-UAV truth from a ``.tlog`` or a live MAVLink
connection and print a summary of the track and the source's sorties, each with a
ready-to-paste ``--eve-window``.

Exit status (also in ``--help``): 0 the source was read (its problems, if any, one line
each on stderr as warnings); 2 it could not be (one line, from the command's error
boundary, no traceback), or ``--strict`` and it has a problem.
"""

from __future__ import annotations

import sys
import warnings

import argparse

from ..mavlink import read_truth
from ..arguments import check_sysid
from ..mavlink.live import check_wait
from ..scenario import load_scenario
from ..engine.sources import eve_start_enu, placement
from ..engine.staging import check_file_target, npz_is_ours, write_npz


EXIT_CODES = """exit status:
  0  the source was read; its problems (gaps, reboots, corrupt bytes, position jumps)
     are warnings, one line each on stderr
  2  it could not be read (no such file, no MAVLink, no position, silent link, a bad
     option), or --strict and it has a problem: one line on stderr"""


def add_parser(sub) -> None:
    """The ``inspect`` sub-command's options."""
    ap = sub.add_parser("inspect", help="summarise the E-UAV track a .tlog or a MAVLink "
                                        "connection carries",
                        description="Read E-UAV truth from a .tlog or a MAVLink connection "
                                    "and print a summary of the track and of the source's "
                                    "sorties (takeoff, landing, height range, gaps and a "
                                    "ready-to-paste --eve-window for each).",
                        epilog=EXIT_CODES, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("source", help=".tlog file or pymavlink connection string (udpin:HOST:PORT, tcp:...)")
    ap.add_argument("--scenario", default=None, help="scenario TOML giving the origin (default: paper)")
    ap.add_argument("--eve-sysid", type=int, default=None,
                    help="system id of the E-UAV, 1..255 (default: the one vehicle that sends "
                         "positions)")
    ap.add_argument("--origin-from-first-fix", action="store_true",
                    help="origin under the first flying fix, z above home (= --anchor "
                         "first-fix:0,0; default off)")
    ap.add_argument("--anchor", default=None, metavar="none|first-fix[:X,Y[,Z]]|LAT,LON[,ALT]",
                    help="place the track (first-fix without a point: the scenario's E-UAV "
                         "start; default: the scenario's eve.anchor, none in the paper's)")
    ap.add_argument("--alt", default=None, metavar="anchor|home|DZ",
                    help="altitude: as the anchor says, height above home, or that plus DZ [m] "
                         "(default: the scenario's eve.alt, anchor in the paper's)")
    ap.add_argument("--window", default=None, metavar="auto|all|START:END",
                    help="which part of the source's clock [s] (default: the scenario's "
                         "eve.window; auto in the paper's: the longest gap-free airborne "
                         "part of any sortie)")
    ap.add_argument("--max-gap", type=float, default=5.0,
                    help="longest gap without position [s] (default: 5)")
    ap.add_argument("--timeout", type=float, default=10.0,
                    help="live: time-out for silence [s] (default: 10)")
    ap.add_argument("--duration", type=float, default=None,
                    help="live: stop after this much track [s] (default: at the time-out or "
                         "the stream's end)")
    ap.add_argument("--strict", action="store_true", help="treat warnings as errors (default off)")
    ap.add_argument("--save-npz", default=None,
                    help="store t, pos, vel in this .npz (default: none)")


def inspect_command(args) -> int:
    """Print the summary of ``args.source``; 0 once it was read (see :data:`EXIT_CODES`)."""
    def _show(message, category, filename, lineno, file=None, line=None):
        print(f"isjc-cosim: warning: {message}", file=sys.stderr)

    for value, option, optional in ((args.timeout, "--timeout", False),
                                    (args.duration, "--duration", True),
                                    (args.max_gap, "--max-gap", False)):
        check_wait(value, option, optional=optional)
    check_sysid(args.eve_sysid, "--eve-sysid")
    sc = load_scenario(args.scenario)
    if args.save_npz is not None:    # before any reading: never replaces what is not ours
        check_file_target(args.save_npz, suffix=".npz", option="--save-npz", ours=npz_is_ours)

    def _ready():
        print(f"listening on {args.source}", flush=True)

    # parsed here so that an error names the option typed (the reader's name is run's)
    anchor, alt, window = placement(sc, args.anchor, args.alt, args.window,
                                    spell=lambda name: f"--{name}")
    start = eve_start_enu(sc) if anchor.mode == "first-fix" and anchor.target_enu is None else None
    shown = warnings.showwarning
    warnings.showwarning = _show
    try:
        track = read_truth(args.source, sc.geometry.frame(), eve_sysid=args.eve_sysid,
                           origin_from_first_fix=args.origin_from_first_fix, anchor=anchor,
                           alt=alt, window=window, start_enu=start,
                           max_gap_s=args.max_gap, timeout_s=args.timeout,
                           duration_s=args.duration, strict=args.strict, on_open=_ready,
                           on_progress=lambda s: print(f"received {s:.1f} s of track",
                                                       file=sys.stderr, flush=True))
    finally:
        warnings.showwarning = shown
    print(track.summary(), flush=True)
    for note in track.notes:
        print(f"note     {note}", flush=True)
    print(sorties_text(track.sorties), flush=True)
    if args.save_npz is not None:
        write_npz(args.save_npz, track.npz_arrays())
    return 0


def sorties_text(sorties) -> str:
    """The sorties block of the summary: one line each, with its ``--eve-window``."""
    if not sorties:
        return "sorties  none (the vehicle never leaves the ground)"
    lines = [f"sorties  {len(sorties)} (source clock; height above the ground level it took "
             "off from; --eve-window: its longest gap-free part)"]
    lines += [f"  {s.line()}" for s in sorties]
    return "\n".join(lines)
