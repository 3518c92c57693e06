"""Sorties: where a recorded vehicle takes off and lands, and which windows are usable.

A real log holds several flights (sorties) with ground time between them, and its
barometric altitude drifts while the vehicle sits armed on the ground.  The sorties
are found by :func:`find_sorties` from the height above a *ground level*, estimated
before each takeoff and re-estimated after each landing:

- **On the ground** the ground level follows the altitude: the median of the last
  :data:`GROUND_WINDOW_S` seconds of ground samples (so a barometer drifting by a
  metre or two before takeoff is followed, not mistaken for a climb).
- **Takeoff**: the height above that ground level exceeds :data:`TAKEOFF_HEIGHT_M`
  while the vehicle may fly (armed, where the HEARTBEAT armed flag changes in the log;
  not ON_GROUND, where EXTENDED_SYS_STATE reports a landed state).  The takeoff is
  dated back to the first sample of that climb above :data:`LIFTOFF_HEIGHT_M`.
- **Landing**: the vehicle disarms, reports ON_GROUND, or stays still near the ground
  for :data:`LANDED_STILL_S` (lower than :data:`LANDED_HEIGHT_M` above the takeoff's
  ground level, slower than :data:`STILL_SPEED_MPS`, its altitude within
  :data:`STILL_SPAN_M`).  The new ground level is that still stretch's median; the
  landing is the last sample more than :data:`LIFTOFF_HEIGHT_M` above it.
- A log that starts in the air (EXTENDED_SYS_STATE says so, the first fix is more than
  :data:`LIFTOFF_HEIGHT_M` above the log's home or moves faster than
  :data:`AIRBORNE_SPEED_MPS`) starts with a sortie whose ground level is the home
  altitude; one that ends in the air ends with one.  A "sortie" that never climbs
  :data:`TAKEOFF_HEIGHT_M` above its ground level (a barometer step) is none.

Each :class:`Sortie` runs from its first to its last airborne sample, lists the gaps
(no position for longer than ``max_gap_s``) inside it and its longest gap-free part,
the window a run can use (:meth:`Sortie.window`).  :func:`usable_windows` lists them
all; :func:`nearest_windows` names those closest to a refused window.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

#: height above the ground level that confirms a takeoff [m] (above baro noise and the
#: drift the ground level does not follow within GROUND_WINDOW_S)
TAKEOFF_HEIGHT_M = 2.0
#: a takeoff is dated back to, and a landing forward to, the samples above this [m]
LIFTOFF_HEIGHT_M = 1.0
#: the ground level is the median altitude of this many seconds of ground samples [s]
GROUND_WINDOW_S = 10.0
#: landed: this long still ... [s]
LANDED_STILL_S = 5.0
#: ... below this height above the takeoff's ground level (its drift in a sortie) [m]
LANDED_HEIGHT_M = 3.0
#: ... slower than this horizontally [m/s] (GPS noise on the ground stays below it)
STILL_SPEED_MPS = 1.0
#: ... with the altitude within this span [m] (a copter descending at 0.2 m/s is not)
STILL_SPAN_M = 0.8
#: a log whose first fix moves faster than this [m/s] starts in the air (GPS noise on
#: the ground stays well below it)
AIRBORNE_SPEED_MPS = 2.0
#: MAV_LANDED_STATE_ON_GROUND
ON_GROUND = 1


@dataclass(frozen=True)
class Sortie:
    """One flight: takeoff to landing on the source's clock [s].

    ``ground_m``: the ground level it took off from [m MSL]; ``height_m``: (min, max)
    height above it while airborne; ``gaps``: (start, end) spans inside it without a
    position; ``usable``: its longest gap-free part (start, end); ``starts``/``ends``:
    "takeoff" / "landing", or "log start" / "log end" when the log cuts it.
    """

    index: int
    takeoff_s: float
    landing_s: float
    ground_m: float
    height_m: tuple
    gaps: tuple = ()
    usable: tuple = (math.nan, math.nan)
    starts: str = "takeoff"
    ends: str = "landing"
    edges: tuple = field(default=(-math.inf, math.inf), repr=False)  # neighbouring samples

    @property
    def duration_s(self) -> float:
        return self.landing_s - self.takeoff_s

    @property
    def usable_s(self) -> float:
        return self.usable[1] - self.usable[0]

    def window(self) -> str:
        """``START:END`` of its longest gap-free part, ready for ``--eve-window``."""
        a, b, prev, nxt, _ = max(usable_windows([self]), key=lambda w: w[1] - w[0])
        return window_text(a, b, prev, nxt)

    def line(self) -> str:
        """One line for ``inspect``."""
        gaps = ", ".join(f"{a:.1f}..{b:.1f} s ({b - a:.1f} s)" for a, b in self.gaps) or "none"
        part = "" if not self.gaps else f" (longest gap-free part, {self.usable_s:.1f} s)"
        start = "takeoff" if self.starts == "takeoff" else "log starts airborne"
        end = "landing" if self.ends == "landing" else "log ends airborne"
        return (f"{self.index:3d}  {start} {self.takeoff_s:8.1f} s  {end} {self.landing_s:8.1f} s  "
                f"{self.duration_s:7.1f} s  height {self.height_m[0]:.1f}..{self.height_m[1]:.1f} m  "
                f"gaps {gaps}  --eve-window {self.window()}{part}")


def window_text(a: float, b: float, prev: float = -math.inf, nxt: float = math.inf) -> str:
    """``A:B`` covering [a, b], rounded outwards to the coarsest of 0.1, 0.01, 0.001 s
    that stays clear of the samples ``prev`` (before a) and ``nxt`` (after b)."""
    def edge(x, other, down):
        for d in (1, 2, 3):
            s = 10.0 ** d
            v = math.floor(x * s + 1e-9) / s if down else math.ceil(x * s - 1e-9) / s
            if (v > other) if down else (v < other):
                return f"{v:.{d}f}"
        return f"{x:.6f}"
    return f"{edge(a, prev, True)}:{edge(b, nxt, False)}"


def _state_at(events, t: np.ndarray, default):
    """Piecewise-constant value of time-stamped ``events`` [(t, v)] at each of ``t``."""
    if not events:
        return np.full(len(t), default, dtype=object)
    ev = sorted(events, key=lambda e: e[0])
    et = np.array([e[0] for e in ev], dtype=float)
    idx = np.searchsorted(et, t, side="right") - 1
    return np.array([ev[max(i, 0)][1] for i in idx], dtype=object)


def may_fly(t, *, landed=(), armed=()) -> tuple[np.ndarray, np.ndarray, list]:
    """Per sample: may the vehicle be airborne (armed where the log's armed flag changes,
    not ON_GROUND where it reports a landed state)?  Also the per-sample landed state
    (0 where unknown) and the names of the signals used."""
    t = np.asarray(t, dtype=float)
    ok = np.ones(len(t), dtype=bool)
    signals = []
    landed = [e for e in landed if e[1] != 0]   # MAV_LANDED_STATE_UNDEFINED says nothing
    state = np.zeros(len(t), dtype=int)
    if landed:
        state = _state_at(landed, t, landed[0][1]).astype(int)
        ok &= state != ON_GROUND
        signals.append("EXTENDED_SYS_STATE landed state")
    if armed and not all(a for _, a in armed):
        ok &= _state_at(armed, t, armed[0][1]).astype(bool)
        signals.append("HEARTBEAT armed flag")
    return ok, state, signals


def _gap_list(t, max_gap_s):
    dt = np.diff(t)
    return [(float(t[i]), float(t[i + 1])) for i in np.nonzero(dt > max_gap_s)[0]]


def _still_starts(t, alt, speed, ground, *, low_below):
    """Boolean per sample: a still stretch of LANDED_STILL_S starts here (low, slow,
    altitude within STILL_SPAN_M)."""
    n = len(t)
    quiet = (alt - ground < low_below) & (speed < STILL_SPEED_MPS)
    bad = np.concatenate([[0], np.cumsum(~quiet)])
    end = np.searchsorted(t, t + LANDED_STILL_S, side="left")
    out = np.zeros(n, dtype=bool)
    for i in np.nonzero(quiet & (end < n))[0]:
        m = end[i]
        if bad[m + 1] - bad[i] == 0:
            seg = alt[i:m + 1]
            out[i] = seg.max() - seg.min() <= STILL_SPAN_M
    return out


def find_sorties(t, alt_msl_m, speed_h_mps, *, home_alt_m: float, landed=(), armed=(),
                 max_gap_s: float = 5.0) -> tuple[list[Sortie], str]:
    """The sorties of one boot's samples (see the module docstring), and a line naming
    the signals that decided them."""
    t = np.asarray(t, dtype=float)
    alt = np.asarray(alt_msl_m, dtype=float)
    speed = np.asarray(speed_h_mps, dtype=float)
    n = len(t)
    ok, state, signals = may_fly(t, landed=landed, armed=armed)
    signal = ", ".join(["height above the ground level before takeoff"] + signals)
    if n == 0:
        return [], signal
    spans = []   # (i_takeoff, i_landing, ground, starts, ends)
    i = 0
    in_air = bool(ok[0] and (state[0] in (2, 3, 4) or alt[0] - home_alt_m > LIFTOFF_HEIGHT_M
                             or speed[0] > AIRBORNE_SPEED_MPS))
    ground = home_alt_m if in_air else float(alt[0])
    buf = []            # ground samples (t, alt) for the running median
    take = 0 if in_air else None
    starts = "log start" if in_air else "takeoff"
    while i < n:
        if not in_air:
            h = alt[i] - ground
            if h > TAKEOFF_HEIGHT_M and ok[i]:
                j = i
                floor_j = spans[-1][1] + 1 if spans else 0
                while j - 1 >= floor_j and ok[j - 1] and alt[j - 1] - ground > LIFTOFF_HEIGHT_M:
                    j -= 1
                take, in_air, starts = j, True, "takeoff"
                i += 1
                continue
            if h <= LIFTOFF_HEIGHT_M or not ok[i]:
                buf.append((t[i], alt[i]))
                while buf and buf[0][0] < t[i] - GROUND_WINDOW_S:
                    buf.pop(0)
                ground = float(np.median([a for _, a in buf]))
            i += 1
            continue
        # in the air from `take`: the first landing after it
        still = _still_starts(t[i:], alt[i:], speed[i:], ground, low_below=LANDED_HEIGHT_M)
        stop = np.nonzero(~ok[i:])[0]
        k_still = int(np.argmax(still)) + i if still.any() else n
        k_stop = int(stop[0]) + i if len(stop) else n
        k = min(k_still, k_stop)
        if k >= n:
            spans.append((take, n - 1, ground, starts, "log end"))
            break
        if k == k_still:
            m = int(np.searchsorted(t, t[k] + LANDED_STILL_S, side="left"))
            new_ground = float(np.median(alt[k:m + 1]))
        else:
            m = k
            new_ground = ground
        last = k - 1
        while last > take and alt[last] - new_ground <= LIFTOFF_HEIGHT_M:
            last -= 1
        spans.append((take, max(last, take), ground, starts, "landing"))
        in_air, ground = False, new_ground
        buf = [(t[q], alt[q]) for q in range(k, min(m + 1, n))]
        i = max(m, k) + 1 if k == k_still else k
    gaps = _gap_list(t, max_gap_s)
    out = []
    for a, b, g, s0, s1 in spans:
        if b <= a or np.max(alt[a:b + 1]) - g <= TAKEOFF_HEIGHT_M:
            continue      # never climbed to a takeoff's height: a baro step, not a flight
        ta, tb = float(t[a]), float(t[b])
        inside = [(x, y) for x, y in gaps if x >= ta and y <= tb]
        cuts = [ta] + [c for x, y in inside for c in (x, y)] + [tb]
        parts = [(cuts[q], cuts[q + 1]) for q in range(0, len(cuts), 2)]
        usable = max(parts, key=lambda p: p[1] - p[0])
        hh = alt[a:b + 1] - g
        out.append(Sortie(len(out) + 1, ta, tb, g, (float(hh.min()), float(hh.max())),
                          tuple(inside), usable, s0, s1,
                          (float(t[a - 1]) if a > 0 else -math.inf,
                           float(t[b + 1]) if b + 1 < n else math.inf)))
    return out, signal


def flying_mask(t, sorties) -> np.ndarray:
    """True at the samples inside a sortie."""
    t = np.asarray(t, dtype=float)
    m = np.zeros(len(t), dtype=bool)
    for s in sorties:
        m |= (t >= s.takeoff_s) & (t <= s.landing_s)
    return m


def usable_windows(sorties) -> list[tuple]:
    """Every gap-free airborne part of every sortie: (start, end, the sample before it,
    the sample after it, sortie)."""
    out = []
    for s in sorties:
        cuts = [s.edges[0], s.takeoff_s] + [c for a, b in s.gaps for c in (a, b)] + [
            s.landing_s, s.edges[1]]
        for q in range(1, len(cuts) - 1, 2):
            if cuts[q + 1] > cuts[q]:
                out.append((cuts[q], cuts[q + 1], cuts[q - 1], cuts[q + 2], s))
    return out


def nearest_windows(sorties, start: float, end: float, k: int = 3) -> str:
    """The ``k`` usable windows closest to [start, end], as ready-to-paste options."""
    wins = usable_windows(sorties)
    if not wins:
        return "none (the vehicle never flies)"

    def dist(w):
        return max(0.0, w[0] - end, start - w[1]), -(w[1] - w[0])
    best = sorted(wins, key=dist)[:k]
    return ", ".join(f"--eve-window {window_text(*w[:4])} (sortie {w[4].index}, "
                     f"{w[1] - w[0]:.1f} s)" for w in sorted(best, key=lambda w: w[0]))
