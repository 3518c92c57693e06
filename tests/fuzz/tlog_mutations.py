"""Mutations of a recorded .tlog: truncations, bit flips, garbage, re-stamped packets."""

from __future__ import annotations

import random
import struct

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from isjc_cosim.mavlink.tlog import _packet_length


def records(data: bytes) -> list[tuple[int, int]]:
    """(offset, length) of every record of a well-formed tlog (8-byte stamp + packet)."""
    out, i = [], 0
    while i + 8 < len(data):
        n = _packet_length(data, i + 8)
        if n is None or n < 0:
            break
        out.append((i, 8 + n))
        i += 8 + n
    return out


def retime(data: bytes, kind: str, field: str, value: int, which: int = -1) -> bytes:
    """Re-encode the ``which``-th message of type ``kind`` with ``field = value`` (a valid
    packet with a good CRC: only its time is impossible)."""
    mav = mavlink.MAVLink(None)
    mav.robust_parsing = True
    hits = []
    for off, n in records(data):
        try:
            msgs = mav.parse_buffer(bytearray(data[off + 8:off + n])) or []
        except Exception:  # noqa: BLE001
            continue
        for m in msgs:
            if m.get_type() == kind:
                hits.append((off, n, m))
    off, n, m = hits[which]
    setattr(m, field, value)
    enc = mavlink.MAVLink(None, srcSystem=m.get_srcSystem(), srcComponent=m.get_srcComponent())
    pkt = m.pack(enc)
    return data[:off + 8] + bytes(pkt) + data[off + n:]


def mutate(data: bytes, rng: random.Random) -> tuple[str, bytes]:
    """One random corruption of ``data``; returns (what was done, the bytes)."""
    kind = rng.choice(["truncate", "flip", "garbage", "splice", "stamp", "zero", "random"])
    if kind == "truncate":
        k = rng.randrange(len(data))
        return f"truncate at {k}", data[:k]
    if kind == "flip":
        b = bytearray(data)
        n = rng.choice([1, 4, 64, 1024])
        for _ in range(n):
            i = rng.randrange(len(b))
            b[i] ^= 1 << rng.randrange(8)
        return f"flip {n} bits", bytes(b)
    if kind == "garbage":
        k = rng.randrange(len(data))
        junk = rng.randbytes(rng.choice([1, 17, 300, 5000]))
        return f"{len(junk)} garbage bytes at {k}", data[:k] + junk + data[k:]
    if kind == "splice":
        a, b = sorted(rng.sample(range(len(data)), 2))
        return f"cut {a}..{b}", data[:a] + data[b:]
    if kind == "stamp":
        recs = records(data)
        off, _ = rng.choice(recs)
        t = rng.choice([0, 2**62, 2**64 - 1, rng.randrange(2**64)])
        return f"tlog stamp {t} at {off}", data[:off] + struct.pack(">Q", t) + data[off + 8:]
    if kind == "zero":
        a = rng.randrange(len(data))
        n = rng.choice([8, 100, 4000])
        return f"zero {n} bytes at {a}", data[:a] + bytes(n) + data[a + n:]
    n = rng.choice([0, 1, 9, 100, 20000])
    return f"{n} random bytes", rng.randbytes(n)
