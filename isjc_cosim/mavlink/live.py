"""Live MAVLink sources: open any pymavlink connection string and yield messages.

pymavlink's ``mavutil.mavlink_connection`` sets up the link (so the connection-string
syntax is pymavlink's: ``udpin:HOST:PORT``, ``udpout:``, ``tcp:HOST:PORT``, ``tcpin:``,
a serial device ``/dev/ttyUSB0`` with an optional ``,BAUD``); the bytes are decoded by
our own MAVLink 2 parser (:func:`~.tlog.new_parser`), so mavutil's global dialect is
never touched.
"""

from __future__ import annotations

import contextlib
import io
import math
import select
import socket
import sys
import time

from ..errors import InputError, SourceError
from .tlog import mavlink_read, new_parser

#: connection-string prefixes understood by pymavlink
LIVE_PREFIXES = ("udpin:", "udpout:", "udp:", "udpbcast:", "tcp:", "tcpin:", "mcast:",
                 "uds:", "unix:", "ws:", "wss:", "wsserver:")


#: receive buffer asked for on UDP inputs (the kernel caps it at net.core.rmem_max)
UDP_RCVBUF_BYTES = 8 * 1024 * 1024


def is_connection_string(source: str) -> bool:
    """True for a pymavlink connection string (network prefix or a serial device)."""
    s = str(source)
    return s.startswith(LIVE_PREFIXES) or s.startswith("/dev/") or s.upper().startswith("COM")


#: the longest any network wait may be given [s] (a day): beyond it is a typo
MAX_WAIT_S = 86400.0
#: prefixes of connection strings that listen (bind a local address)
_LISTENING = ("udpin:", "udp:", "tcpin:")
#: addresses that listen on every interface
_ALL_INTERFACES = ("0.0.0.0", "::", "[::]", "*")


def check_wait(value, key: str, *, optional: bool = False) -> float | None:
    """A wait in seconds: a finite real number in (0, :data:`MAX_WAIT_S`]; ``inf``,
    ``nan``, zero, negatives and non-numbers are an InputError naming ``key``."""
    if value is None and optional:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputError(f"expected a number of seconds, got {value!r}", key=key)
    v = float(value)
    if not (math.isfinite(v) and 0 < v <= MAX_WAIT_S):
        raise InputError(f"expected finite seconds in (0, {MAX_WAIT_S:g}], got {value!r}",
                         key=key)
    return v


def listening_address(source: str) -> str:
    """``source`` with an empty listening host made loopback (``udpin::14550`` ->
    ``udpin:127.0.0.1:14550``); listening on every interface takes the explicit
    address (``udpin:0.0.0.0:14550``) and is said in one line on stderr."""
    for prefix in _LISTENING:
        if source.startswith(prefix):
            rest = source[len(prefix):]
            host, sep, port = rest.rpartition(":")
            if not sep:                    # udpin:14550: a port alone
                host, port = "", rest
            if host == "":
                return f"{prefix}127.0.0.1:{port}"
            if host in _ALL_INTERFACES:
                print(f"isjc-cosim: warning: {source} listens on every network interface; "
                      f"use {prefix}127.0.0.1:{port} unless the vehicle is on another "
                      "machine", file=sys.stderr)
            return source
    return source


def open_input(source: str, *, timeout_s: float):
    """Open a live source for reading; SourceError (one line) if it cannot be opened.

    TCP connections are retried quietly until ``timeout_s`` has passed.  A listening
    source with no host listens on loopback (:func:`listening_address`).
    """
    timeout_s = check_wait(timeout_s, "timeout_s")
    kwargs = {}
    source = listening_address(source)
    device = source
    if source.startswith("/dev/") or source.upper().startswith("COM"):
        if "," in source:
            device, baud = source.rsplit(",", 1)
            try:
                kwargs["baud"] = int(baud)
            except ValueError:
                raise SourceError(f"serial baud rate '{baud}' is not an integer", source=source) from None
    from pymavlink import mavutil     # only for a live link: it loads its dialect at import
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            with contextlib.redirect_stdout(io.StringIO()):  # mavutil prints retry chatter
                conn = mavutil.mavlink_connection(device, input=True, retries=0, **kwargs)
            port = getattr(conn, "port", None)
            if isinstance(port, socket.socket) and port.type == socket.SOCK_DGRAM:
                try:  # room for bursts from a lockstep (not paced) sender
                    port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, UDP_RCVBUF_BYTES)
                except OSError:
                    pass
            return conn
        except ModuleNotFoundError as exc:
            raise SourceError(f"cannot open: {exc.name} is not installed (pip install py{exc.name})",
                              source=source) from None
        except (OSError, ValueError, Exception) as exc:  # noqa: BLE001 - pymavlink raises many kinds
            reason = getattr(exc, "strerror", None) or str(exc) or type(exc).__name__
            retry = source.startswith("tcp:") and isinstance(exc, (ConnectionRefusedError, TimeoutError))
            if retry and time.monotonic() + 0.5 < deadline:
                time.sleep(0.5)
                continue
            waited = f" (tried for {timeout_s:g} s)" if retry else ""
            raise SourceError(f"cannot connect: {reason}{waited}", source=source) from None


def _read_bytes(conn, wait_s: float) -> bytes:
    """Up to one read of raw bytes from ``conn``, waiting at most ``wait_s``."""
    port = getattr(conn, "port", None)
    if isinstance(port, socket.socket):
        try:
            ready, _, _ = select.select([port], [], [], wait_s)
        except (OSError, ValueError):
            return b""
        if not ready:
            return b""
        try:
            if port.type == socket.SOCK_DGRAM:
                data, addr = port.recvfrom(65535)
                return data
            data = port.recv(65535)
        except (BlockingIOError, InterruptedError):
            return b""
        except OSError as exc:
            raise SourceError(f"connection lost: {exc.strerror or exc}", source=conn.address) from None
        if not data:  # TCP peer closed
            raise EOFError
        return data
    data = conn.recv()
    if not data:
        time.sleep(min(wait_s, 0.02))
        return b""
    return bytes(data)


def iter_live(conn, *, stop, stats: dict | None = None, poll_s: float = 0.05):
    """Yield ``(wall_time_s, message)`` from an open connection until ``stop()`` is true.

    ``stop`` is called after every read (also when nothing arrived) so the caller can
    end on quiet, on a covered duration or on a time-out.  Corrupt data (pymavlink's
    BAD_DATA: bad CRC or bytes that are no packet) is counted in ``stats['bad']``.
    A TCP peer closing the link ends the iteration.
    """
    stats = stats if stats is not None else {}
    stats.setdefault("bad", 0)
    stats.setdefault("bytes", 0)
    mav = new_parser()
    while not stop():
        try:
            data = _read_bytes(conn, poll_s)
        except EOFError:
            return
        if not data:
            continue
        stats["bytes"] += len(data)
        try:
            msgs = mav.parse_buffer(bytearray(data)) or []
        except Exception:  # noqa: BLE001 - robust parsing should not raise; count it
            stats["bad"] += 1
            continue
        now = time.monotonic()
        for m in msgs:
            if m.get_type() == "BAD_DATA":
                stats["bad"] += 1
            elif isinstance(m, mavlink_read.MAVLink_unknown):
                # pymavlink hands ids outside the dialect over unchecked: without their
                # CRC_EXTRA the CRC cannot be verified, so random bytes pass; drop them
                stats["unknown"] = stats.get("unknown", 0) + 1
            else:
                yield now, m
