"""TruthTrack: a time-stamped ENU truth trajectory, interpolated to any instant.

Between two samples (t_i, p_i, v_i) and (t_j, p_j, v_j) the position is the cubic
Hermite polynomial matching both positions and both velocities, and the velocity is
its derivative, so positions and velocities are consistent at every instant
(finite differences of :meth:`TruthTrack.at` positions give its velocities) and the
track passes exactly through the samples.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import SourceError
from ..frames import LocalFrame
from ..truth import TruthState

_EPS = 1e-9


def hermite(t, t0, t1, p0, v0, p1, v1):
    """Cubic Hermite position and velocity on [t0, t1] (vectorised over leading axes)."""
    h = (t1 - t0)[..., None]
    s = ((t - t0) / (t1 - t0))[..., None]
    s2, s3 = s * s, s * s * s
    pos = ((2 * s3 - 3 * s2 + 1) * p0 + (s3 - 2 * s2 + s) * h * v0
           + (-2 * s3 + 3 * s2) * p1 + (s3 - s2) * h * v1)
    vel = ((6 * s2 - 6 * s) * p0 / h + (3 * s2 - 4 * s + 1) * v0
           + (-6 * s2 + 6 * s) * p1 / h + (3 * s2 - 2 * s) * v1)
    return pos, vel


def reconcile_positions(t, pos, vel, sigma_pos, sigma_vel, jerk_mps3):
    """Positions made consistent with the reported velocities, within their quantisation.

    Integer fields quantise position (degE7: ~1.1 cm) far more coarsely, relative to a
    short sample interval h, than velocity (1 cm/s): the Hermite velocity between two
    samples carries ~1.5 dp/h of position rounding (0.17 m/s at 10 Hz).  This solves, per
    axis, the least-squares problem

        min sum_i (p~_i - p_i)^2 / sigma_pos^2
            + sum_i (p~_{i+1} - p~_i - h_i (v_i + v_{i+1}) / 2)^2 / s_i^2,
        s_i^2 = h_i^2 sigma_vel^2 / 2 + (h_i^3 jerk / 12)^2,

    (the trapezoid rule with its truncation error for a jerk bound), a tridiagonal
    system.  At low rates (large h) the second term is weak and positions are kept; at
    high rates the velocities fix the rounding.

    Parameters
    ----------
    t : (n,)  pos, vel : (n, 3)  sigma_pos : (3,) per-axis position noise [m]
    sigma_vel : velocity noise [m/s]  jerk_mps3 : jerk scale of the motion [m/s^3]
    """
    from scipy.linalg import solve_banded

    n = len(t)
    if n < 3:
        return np.array(pos, dtype=float)
    h = np.diff(t)
    d = h[:, None] * 0.5 * (vel[:-1] + vel[1:])
    w = 1.0 / (0.5 * (h * sigma_vel) ** 2 + (h ** 3 * jerk_mps3 / 12.0) ** 2)
    out = np.empty_like(pos, dtype=float)
    for k in range(3):
        wp = 1.0 / float(sigma_pos[k]) ** 2
        ab = np.zeros((3, n))
        diag = np.full(n, wp)
        diag[:-1] += w
        diag[1:] += w
        ab[1] = diag
        ab[0, 1:] = -w
        ab[2, :-1] = -w
        rhs = wp * pos[:, k]
        wd = w * d[:, k]
        rhs[:-1] -= wd
        rhs[1:] += wd
        out[:, k] = solve_banded((1, 1), ab, rhs)
    return out


@dataclass(eq=False)
class TruthTrack:
    """E-UAV truth samples in local ENU (metres, m/s, about ``frame``'s origin).

    Attributes
    ----------
    t : (n,) sample times [s] on the source's clock (ours: simulation time)
    pos, vel : (n, 3) ENU position and velocity
    frame : the LocalFrame the ENU coordinates refer to
    gaps : list of (t_start, t_end) spans longer than ``max_gap_s`` with no sample;
        :meth:`at` refuses instants inside them
    source, sysid, compid, message : where the samples came from
    att, rates, accel, airspeed : optional per-sample (n, 3) / (n,) arrays (NaN if unknown)
    warnings : the recoverable problems the reader found in the source (also issued
        as :class:`~.reader.TelemetryWarning`)
    notes : what the reader did on purpose (the window of the flight it kept, the
        anchor that placed it), one line each
    placed : True when the samples are not the source's as they are (anchored, or cut
        to a window)
    sorties : the :class:`~.sorties.Sortie` list of the source's boot (takeoff to
        landing on the source's clock, whatever window was kept); empty when not read
        from a source
    """

    t: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    frame: LocalFrame
    gaps: list = field(default_factory=list)
    source: str = ""
    sysid: int | None = None
    compid: int | None = None
    message: str = ""
    att: np.ndarray | None = None
    rates: np.ndarray | None = None
    accel: np.ndarray | None = None
    airspeed: np.ndarray | None = None
    warnings: list = field(default_factory=list)
    notes: list = field(default_factory=list)
    placed: bool = False
    sorties: list = field(default_factory=list)

    def __post_init__(self):
        self.t = np.asarray(self.t, dtype=float)
        self.pos = np.asarray(self.pos, dtype=float).reshape(-1, 3)
        self.vel = np.asarray(self.vel, dtype=float).reshape(-1, 3)
        if not (len(self.t) == len(self.pos) == len(self.vel)) or len(self.t) < 1:
            raise SourceError("a track needs matching t, pos, vel with at least one sample",
                              source=self.source or None)
        if np.any(np.diff(self.t) <= 0):
            raise SourceError("track times must increase strictly", source=self.source or None)

    # ------------------------------------------------------------- properties
    @property
    def t0(self) -> float:
        """First sample time [s]."""
        return float(self.t[0])

    @property
    def t_end(self) -> float:
        """Last sample time [s]."""
        return float(self.t[-1])

    @property
    def duration(self) -> float:
        """Covered span t_end - t0 [s]."""
        return float(self.t[-1] - self.t[0])

    def __len__(self) -> int:
        return len(self.t)

    def covers(self, t_s: float) -> bool:
        """True when :meth:`at` can answer for ``t_s`` (inside the span, not in a gap)."""
        return self._check(np.atleast_1d(float(t_s)), raise_=False)

    # ------------------------------------------------------------ interpolation
    def _check(self, ts: np.ndarray, raise_: bool = True) -> bool:
        lo, hi = self.t[0] - _EPS, self.t[-1] + _EPS
        bad = (ts < lo) | (ts > hi) | ~np.isfinite(ts)
        if np.any(bad):
            if not raise_:
                return False
            tb = float(ts[np.argmax(bad)])
            raise SourceError(f"t = {tb:.3f} s is outside the track's span "
                              f"[{self.t0:.3f}, {self.t_end:.3f}] s", source=self.source or None)
        for a, b in self.gaps:
            inside = (ts > a + _EPS) & (ts < b - _EPS)
            if np.any(inside):
                if not raise_:
                    return False
                raise SourceError(f"t = {float(ts[np.argmax(inside)]):.3f} s falls in a gap of the "
                                  f"source with no position from {a:.3f} s to {b:.3f} s",
                                  source=self.source or None)
        return True

    def sample(self, times) -> tuple[np.ndarray, np.ndarray]:
        """Positions and velocities (m, 3) at ``times`` (m,), cubic Hermite.

        Raises SourceError for an instant outside [t0, t_end] or inside a gap.
        """
        ts = np.atleast_1d(np.asarray(times, dtype=float))
        self._check(ts)
        ts = np.clip(ts, self.t[0], self.t[-1])
        if len(self.t) == 1:
            return np.repeat(self.pos, len(ts), 0), np.repeat(self.vel, len(ts), 0)
        j = np.clip(np.searchsorted(self.t, ts, side="right"), 1, len(self.t) - 1)
        i = j - 1
        return hermite(ts, self.t[i], self.t[j], self.pos[i], self.vel[i], self.pos[j], self.vel[j])

    def _lin(self, arr, t_s, angle=False):
        a = np.unwrap(arr, axis=0) if angle else arr
        if a.ndim == 1:
            out = np.interp(t_s, self.t, a)
        else:
            out = np.array([np.interp(t_s, self.t, a[:, k]) for k in range(a.shape[1])])
        if angle:
            out = (out + np.pi) % (2 * np.pi) - np.pi
        return out

    def at(self, t_s: float) -> TruthState:
        """The truth at ``t_s`` (position/velocity cubic Hermite; attitude, rates,
        acceleration, airspeed linear; geodetic through ``frame``)."""
        pos, vel = self.sample([t_s])
        pos, vel = pos[0], vel[0]
        lat, lon, alt = self.frame.enu_to_geodetic(pos)
        att = self._lin(self.att, t_s, angle=True) if self.att is not None else np.full(3, np.nan)
        return TruthState(
            t_s=float(t_s), pos_enu=pos, vel_enu=vel, lat_deg=float(lat), lon_deg=float(lon),
            alt_msl_m=float(alt), roll_rad=float(att[0]), pitch_rad=float(att[1]), yaw_rad=float(att[2]),
            rates_rps=self._lin(self.rates, t_s) if self.rates is not None else np.full(3, np.nan),
            accel_body_mps2=self._lin(self.accel, t_s) if self.accel is not None else np.full(3, np.nan),
            airspeed_mps=float(self._lin(self.airspeed, t_s)) if self.airspeed is not None else float("nan"))

    def states(self):
        """The samples themselves as :class:`TruthState` (no interpolation)."""
        return [self.at(float(t)) for t in self.t]

    def shifted(self, offset_enu) -> "TruthTrack":
        """A copy with every position moved by ``offset_enu`` (3,) metres (same frame)."""
        off = np.asarray(offset_enu, dtype=float).reshape(3)
        return TruthTrack(self.t.copy(), self.pos + off, self.vel.copy(), self.frame, list(self.gaps),
                          self.source, self.sysid, self.compid, self.message, self.att,
                          self.rates, self.accel, self.airspeed)

    def summary(self) -> str:
        """One paragraph describing the track (for the reader CLI)."""
        speed = np.linalg.norm(self.vel, axis=1)
        dt = np.diff(self.t)
        rate = f"{1 / np.median(dt):.2f} Hz (intervals {dt.min():.3f}..{dt.max():.3f} s)" if len(dt) else "-"
        lo, hi = self.pos.min(0), self.pos.max(0)
        lines = [
            f"source   {self.source}",
            f"vehicle  sysid {self.sysid} compid {self.compid}, from {self.message}",
            f"samples  {len(self.t)} at {rate}",
            f"time     {self.t0:.3f} .. {self.t_end:.3f} s (duration {self.duration:.3f} s)",
            f"origin   {self.frame.lat0_deg:.7f} N {self.frame.lon0_deg:.7f} E {self.frame.alt0_m:.2f} m",
            f"ENU x    {lo[0]:.1f} .. {hi[0]:.1f} m",
            f"ENU y    {lo[1]:.1f} .. {hi[1]:.1f} m",
            f"ENU z    {lo[2]:.1f} .. {hi[2]:.1f} m",
            f"speed    {speed.min():.2f} .. {speed.max():.2f} m/s",
            f"first    pos {np.array2string(self.pos[0], precision=2)} vel {np.array2string(self.vel[0], precision=2)}",
            f"last     pos {np.array2string(self.pos[-1], precision=2)} vel {np.array2string(self.vel[-1], precision=2)}",
            f"gaps     {', '.join(f'{a:.2f}..{b:.2f} s' for a, b in self.gaps) or 'none'}",
        ]
        return "\n".join(lines)

    def npz_arrays(self) -> dict:
        """t, pos, vel and the origin (lat, lon, alt), as :meth:`save_npz` stores them."""
        return {"t": self.t, "pos": self.pos, "vel": self.vel,
                "origin": np.array([self.frame.lat0_deg, self.frame.lon0_deg,
                                    self.frame.alt0_m])}

    def save_npz(self, path) -> None:
        """Store t, pos, vel (and the origin) in a .npz file (for comparisons)."""
        np.savez(path, **self.npz_arrays())
