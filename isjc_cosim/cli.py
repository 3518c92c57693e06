"""The ``isjc-cosim`` command: ``fly``, ``run``, ``sweep``, ``report``, ``inspect``, ``replay``,
``plan``, ``worst-case``.

Each sub-command parses its arguments here and hands them to its module of the
application layer (:mod:`isjc_cosim.app`).  Bad input ends in one line on stderr and exit status 2, never a
traceback.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .errors import InputError


def _add_fly(sub) -> None:
    from .app.flags import FLY_FLAGS, add_flags
    from .scenario import MAX_FLIGHT_S
    p = sub.add_parser("fly", help="fly one plan in JSBSim and record the truth telemetry")
    p.add_argument("flightplan", help="QGC WPL 110 .waypoints file, or a library plan name")
    p.add_argument("--out", required=True, help="output .tlog file (required)")
    add_flags(p, FLY_FLAGS)
    p.add_argument("--duration", type=float, default=None,
                   help=f"flight time [s], in (0, {MAX_FLIGHT_S:g}] (default: until the plan's "
                        "last item completes, within that bound; after the last item the "
                        "aircraft loiters about it)")
    p.add_argument("--scenario", default=None,
                   help="scenario TOML for origin and defaults (default: the paper's)")
    p.add_argument("--mavlink-out", default=None,
                   help="also stream live, e.g. udpout:127.0.0.1:14550 (default: none)")
    p.add_argument("--realtime", action="store_true",
                   help="pace the flight to the wall clock (default off: as fast as JSBSim "
                        "runs)")


def _add_run(sub) -> None:
    from .app.flags import RUN_FLAGS, SOURCE_FLAGS, add_flags
    p = sub.add_parser("run", help="one co-simulation (default: the paper's setup)")
    p.add_argument("scenario", nargs="?", default=None, help="scenario TOML (default: paper)")
    add_flags(p, RUN_FLAGS[:1])
    p.add_argument("--eve-source", default=None,
                   help="truth from a .tlog or a pymavlink connection string instead of JSBSim "
                        "(default: none, JSBSim flies --flightplan)")
    p.add_argument("--eve-sysid", type=int, default=None,
                   help="MAVLink system id of the E-UAV, 1..255 (default: the one vehicle "
                        "that sends positions, less ground stations)")
    add_flags(p, SOURCE_FLAGS)
    add_flags(p, RUN_FLAGS[1:])
    p.add_argument("--out", default="out/run", help="output folder (default out/run)")
    p.add_argument("--mavlink-out", default=None,
                   help="stream the truth live to a ground station (default: none)")
    p.add_argument("--realtime", action="store_true",
                   help="live mode: pace slots to the wall clock (default off)")
    p.add_argument("--no-progress", action="store_true",
                   help="no progress bar (default: a bar on stderr when it is a terminal)")
    p.add_argument("--no-figures", action="store_true",
                   help="write no figures/ (default: draw the scene and slot figures, "
                        "PNG and SVG)")


def _add_sweep(sub) -> None:
    p = sub.add_parser("sweep", help="a grid of runs from a study TOML")
    from .arguments import MAX_WORKERS
    from .resources import STUDIES_DIR
    names = ", ".join(sorted(f.stem for f in STUDIES_DIR.glob("*.toml")))
    p.add_argument("study", help=f"study TOML, or a library study name ({names})")
    p.add_argument("--out", default=None, help="output folder (default out/<study name>)")
    p.add_argument("--workers", type=int, default=None,
                   help=f"local worker processes, 1..{MAX_WORKERS} (default: one per CPU)")
    p.add_argument("--dask", default=None, metavar="ADDRESS",
                   help="Dask scheduler, tcp://HOST:PORT (default: none, local processes)")
    p.add_argument("--dask-wait", type=float, default=None, metavar="S",
                   help="seconds to wait for a Dask worker to join (default 60)")
    p.add_argument("--resume", action="store_true",
                   help="skip runs already stored in --out (default off: --out must be new "
                        "or a finished study of the same definition)")
    p.add_argument("--no-progress", action="store_true",
                   help="no progress bar (default: a bar on stderr when it is a terminal)")


def _add_report(sub) -> None:
    p = sub.add_parser("report", help="a study's results page (Markdown, HTML, figures)")
    p.add_argument("study_dir", help="a finished study folder (isjc-cosim sweep --out)")
    p.add_argument("--out", required=True, help="page folder (index.md, index.html, figures/; required)")


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="isjc-cosim", description="ISJC co-simulation: fly the E-UAV in JSBSim, run the "
        "slot loop against its MAVLink truth, sweep studies and write their results pages.")
    from . import __version__
    ap.add_argument("--version", action="version", version=f"isjc-cosim {__version__}")
    sub = ap.add_subparsers(dest="command", required=True)
    _add_fly(sub)
    _add_run(sub)
    _add_sweep(sub)
    _add_report(sub)
    from .app.inspect import add_parser
    add_parser(sub)
    from .app.replay import add_parser as add_replay
    add_replay(sub)
    from .app.plan import add_parser as add_plan
    add_plan(sub)
    from .app.worst_case import add_parser as add_worst
    add_worst(sub)
    return ap


#: Exit status of an internal error (a bug), distinct from bad input (2), a sweep with
#: failed runs (1) and an interrupt (130).
EXIT_BUG = 3


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def _out_path(args) -> str | None:
    out = getattr(args, "out", None)
    return None if out in (None, "") else str(out)


def _inputs(args) -> str:
    """The input files named on the command line (for errors that carry no path)."""
    names = [getattr(args, k, None) for k in ("scenario", "study", "flightplan", "eve_source")]
    return ", ".join(str(n) for n in names if n) or "the default scenario"


def _users_path(path, out: str | None) -> str:
    """``path`` with a hidden staging folder of ``--out`` (``.NAME.XXXX.partial``) shown
    as the ``--out`` the user gave."""
    import re
    if not out:
        return str(path)
    name = re.escape(Path(out).name)
    return re.sub(rf"^.*?/?\.{name}\.[^/]*\.partial(?=/|$)", out.rstrip("/"), str(path))


def _os_error(exc: OSError, args) -> str:
    what = exc.strerror or type(exc).__name__
    out = _out_path(args)
    if exc.filename is not None:
        where = _users_path(exc.filename, out) + (
            f" -> {_users_path(exc.filename2, out)}" if exc.filename2 else "")
        return f"{where}: {what}"
    return f"{what} (writing {out})" if out else f"{what} ({_one_line(exc)})"


def _bug_log(args, argv) -> Path:
    """Write the traceback of an unexpected exception to a log file; return its path.

    The file goes to the output's parent folder, else the working folder, else the
    temporary folder -- wherever it can be written."""
    import datetime as dt
    import os
    import platform
    import tempfile
    import traceback

    from . import __version__
    stamp = dt.datetime.now(dt.timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    name = f"isjc-cosim-error-{stamp}-{os.getpid()}.log"
    text = (f"isjc-cosim {__version__}, Python {platform.python_version()}, "
            f"{platform.platform()}\ncommand: isjc-cosim {' '.join(argv)}\n\n"
            + traceback.format_exc())
    out = _out_path(args)
    folders = ([Path(out).expanduser().parent] if out else []) + [Path.cwd(),
                                                                  Path(tempfile.gettempdir())]
    for folder in folders:
        try:
            path = folder / name
            with open(path, "x", encoding="utf-8") as fh:
                fh.write(text)
            return path
        except OSError:
            continue
    return Path(tempfile.gettempdir()) / name   # pragma: no cover - nowhere writable


class Interrupted(KeyboardInterrupt):
    """A termination signal (SIGTERM from ``timeout``, systemd or SLURM; SIGHUP from a
    closed terminal), raised in the main thread like Ctrl-C's KeyboardInterrupt: the
    command unwinds (a sweep stops its pool and releases its lock, a half-built result
    is removed) and exits with 128 + the signal's number."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


def _on_signal(signum, frame):
    raise Interrupted(signum)


def _install_signal_handlers() -> dict:
    """Route SIGTERM and SIGHUP to :class:`Interrupted`; return the handlers replaced.
    A SIGHUP the process was started with ignored (``nohup``) stays ignored: whoever
    started it asked for the command to outlive its terminal."""
    import signal
    old = {}
    for name in ("SIGTERM", "SIGHUP"):
        sig = getattr(signal, name, None)
        if sig is None or (name == "SIGHUP" and signal.getsignal(sig) is signal.SIG_IGN):
            continue
        try:
            old[sig] = signal.signal(sig, _on_signal)
        except (ValueError, OSError):       # not the main thread: leave them be
            pass
    return old


def _one_line_warning(message, category, filename, lineno, file=None, line=None):
    print(f"isjc-cosim: warning: {_one_line(message)}", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    """Run one command (see :func:`_main`); the signal handlers and the warning display
    it sets are put back afterwards, so a caller in the same process keeps its own."""
    import signal
    import warnings
    shown = warnings.showwarning
    handlers = {}
    try:
        return _main(argv, handlers)
    finally:
        warnings.showwarning = shown
        for sig, handler in handlers.items():
            try:
                signal.signal(sig, handler)
            except (ValueError, OSError, TypeError):
                pass


def _main(argv: list[str] | None, handlers: dict) -> int:
    """Run one command.  The error boundary: bad input, unreadable or unwritable paths,
    undecodable text and too-deep nesting end in one line on stderr and exit 2; anything
    else is a bug, reported in one line naming the log file that holds its traceback."""
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser().parse_args(argv)
    handlers.update(_install_signal_handlers())
    import warnings
    warnings.showwarning = _one_line_warning
    try:
        if args.command == "fly":
            from .app.fly import fly_command
            return fly_command(args)
        if args.command == "run":
            from .app.run import run_command
            return run_command(args)
        if args.command == "sweep":
            from .app.sweep_command import sweep_command
            return sweep_command(args)
        if args.command == "report":
            from .app.report import report_command
            return report_command(args)
        if args.command == "inspect":
            from .app.inspect import inspect_command
            return inspect_command(args)
        if args.command == "replay":
            from .app.replay import replay_command
            return replay_command(args)
        if args.command == "plan":
            from .app.plan import plan_command
            return plan_command(args)
        if args.command == "worst-case":
            from .app.worst_case import worst_case_command
            return worst_case_command(args)
    except KeyboardInterrupt as exc:
        import signal
        signum = getattr(exc, "signum", int(signal.SIGINT))
        print(f"isjc-cosim: interrupted ({signal.Signals(signum).name}); nothing half "
              "written is left, and a sweep resumes with --resume", file=sys.stderr)
        return 128 + signum
    except InputError as exc:
        print(f"isjc-cosim: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"isjc-cosim: error: {_one_line(_os_error(exc, args))}", file=sys.stderr)
        return 2
    except UnicodeError as exc:
        print(f"isjc-cosim: error: text in a wrong encoding ({_one_line(exc)}) while reading "
              f"{_inputs(args)}; files must be UTF-8", file=sys.stderr)
        return 2
    except RecursionError:
        print(f"isjc-cosim: error: input nested too deeply while reading {_inputs(args)}",
              file=sys.stderr)
        return 2
    except Exception as exc:
        log = _bug_log(args, argv)
        print(f"isjc-cosim: internal error (a bug, not your input): {type(exc).__name__}: "
              f"{_one_line(exc)[:200]}; the traceback is in {log}", file=sys.stderr)
        return EXIT_BUG
    return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
