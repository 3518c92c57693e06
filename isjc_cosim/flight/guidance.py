"""Guidance: from a :class:`~isjc_cosim.flight.mission.NavTarget` to autopilot set-points.

Lateral: the L1 nonlinear path-following law of Park, Deyst and How ("A new nonlinear
guidance logic for trajectory tracking", AIAA GNC 2004).  A reference point is chosen on
the desired path at distance L1 ahead of the aircraft; with eta the angle from the
ground-velocity vector to the line of sight to that point, the commanded lateral
acceleration is

    a_cmd = 2 V_g^2 sin(eta) / L1,                                   (Park eq. 1)

and the bank command phi_cmd = atan(a_cmd / g), clipped to the bank limit.  On a circle
of radius R the law is exact in the steady state (sin eta = L1 / 2R gives a = V^2/R).
L1 follows from a period T and damping zeta as L1 = zeta T V_g / pi (ArduPilot's
``NAVL1_PERIOD`` convention); on loiters it is capped at ``loiter_l1_frac`` R so that the
L1 circle always meets the loiter circle.

Vertical and speed: the target altitude and airspeed pass through to the autopilot, which
turns altitude error into a flight-path-angle command (``autopilot.py``).

Everything here is plain float arithmetic (no numpy) because it runs at the guidance rate
inside the lockstep loop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

G0 = 9.80665


@dataclass
class GuidanceParams:
    """Lateral guidance settings (``docs/calibration.md``)."""

    bank_limit_deg: float = 50.0    #: |phi_cmd| limit [deg]
    l1_period_s: float = 12.0       #: L1 period T [s]
    l1_damping: float = 0.75        #: L1 damping zeta
    loiter_l1_frac: float = 1.2     #: on loiters L1 <= this * R (must be < 2)
    min_groundspeed_mps: float = 5.0


@dataclass
class SetPoint:
    """What guidance hands the autopilot each guidance step."""

    roll_rad: float
    altitude_m: float
    airspeed_mps: float
    lat_accel_mps2: float   #: commanded lateral acceleration, positive to the right


def _los_eta(vx: float, vy: float, dx: float, dy: float) -> float:
    """Signed angle from velocity (vx, vy) to line of sight (dx, dy), positive = LOS to
    the right of the velocity (clockwise seen from above, ENU x-y)."""
    cross = vx * dy - vy * dx          # > 0: LOS to the left (counter-clockwise)
    dot = vx * dx + vy * dy
    return -math.atan2(cross, dot)


def l1_track(px, py, vx, vy, ax, ay, bx, by, l1):
    """L1 reference angle eta for following the line A -> B (extended beyond B).

    Returns eta [rad] (positive: turn right).  Far from the line (cross-track > L1) the
    reference point is the foot of the perpendicular, which turns the aircraft towards
    the line at the largest rate the law allows.
    """
    ux, uy = bx - ax, by - ay
    L = math.hypot(ux, uy)
    if L < 1e-6:
        return _los_eta(vx, vy, bx - px, by - py)
    ux, uy = ux / L, uy / L
    s = (px - ax) * ux + (py - ay) * uy           # along-track from A
    fx, fy = ax + s * ux, ay + s * uy              # foot of the perpendicular
    d = math.hypot(px - fx, py - fy)
    ahead = math.sqrt(l1 * l1 - d * d) if d < l1 else 0.0
    rx, ry = fx + ahead * ux, fy + ahead * uy
    return _los_eta(vx, vy, rx - px, ry - py)


def l1_loiter(px, py, vx, vy, cx, cy, radius, cw, l1):
    """L1 reference angle eta for circling (cx, cy) at ``radius``, clockwise if ``cw``.

    The reference point is where the circle of radius L1 about the aircraft meets the
    loiter circle, the intersection ahead in the loiter direction; from far outside it is
    the tangent point, from deep inside the point opposite.
    """
    rx, ry = px - cx, py - cy
    r = math.hypot(rx, ry)
    th = math.atan2(ry, rx)
    if r < 1e-6:
        return _los_eta(vx, vy, radius * math.cos(th) - rx, radius * math.sin(th) - ry)
    if r >= radius + l1:
        delta = math.acos(min(1.0, radius / r))                 # tangent point
    else:
        c = (r * r + radius * radius - l1 * l1) / (2.0 * r * radius)
        delta = math.acos(max(-1.0, min(1.0, c)))
    ang = th - delta if cw else th + delta
    tx, ty = cx + radius * math.cos(ang), cy + radius * math.sin(ang)
    return _los_eta(vx, vy, tx - px, ty - py)


class L1Guidance:
    """Turns NavTargets into bank, altitude and airspeed set-points (Park et al. 2004)."""

    def __init__(self, params: GuidanceParams | None = None):
        self.p = params or GuidanceParams()
        self.bank_limit = math.radians(self.p.bank_limit_deg)

    def l1_distance(self, vg: float) -> float:
        return self.p.l1_damping * self.p.l1_period_s * vg / math.pi

    def lateral_accel(self, nav, px, py, vx, vy) -> float:
        """Commanded lateral acceleration [m/s^2], positive to the right (Park eq. 1)."""
        vg = max(math.hypot(vx, vy), self.p.min_groundspeed_mps)
        l1 = self.l1_distance(vg)
        if nav.mode == "loiter":
            R = float(nav.loiter_radius_m)
            l1 = min(l1, self.p.loiter_l1_frac * R)
            eta = l1_loiter(px, py, vx, vy, float(nav.target_enu[0]), float(nav.target_enu[1]),
                            R, bool(nav.loiter_cw), l1)
        else:
            eta = l1_track(px, py, vx, vy, float(nav.prev_enu[0]), float(nav.prev_enu[1]),
                           float(nav.target_enu[0]), float(nav.target_enu[1]), l1)
        # beyond +-90 deg keep turning the short way at the full rate of the law
        s = math.sin(eta) if abs(eta) <= 0.5 * math.pi else math.copysign(1.0, eta)
        return 2.0 * vg * vg * s / l1

    def update(self, nav, px, py, vx, vy) -> SetPoint:
        a = self.lateral_accel(nav, px, py, vx, vy)
        phi = math.atan2(a, G0)
        phi = max(-self.bank_limit, min(self.bank_limit, phi))
        return SetPoint(phi, float(nav.altitude_m), float(nav.airspeed_mps), a)
