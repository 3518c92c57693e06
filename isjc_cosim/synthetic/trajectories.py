"""Synthetic E-UAV truth trajectories (test and calibration data; no JSBSim needed).

- :class:`Kinematic` trajectories with analytic position and velocity:
  :func:`constant_velocity`, :func:`coordinated_turn` (level circle, bank
  tan(phi) = V^2 / (g R)), :func:`figure_eight` (a multicopter pattern).
- :class:`CopterFlight`: a multicopter's whole flight, ground to ground (the shapes of
  the real vehicles' logs of :mod:`.telemetry`).
- Slot-rate truths for the tracker: :func:`cv_trajectory` (constant velocity with the
  filter's own process noise, eq. 10) and :func:`turn_trajectory` (piecewise straight and
  coordinated-turn legs, exact kinematics).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..frames import enu_to_ned
from ..isjc.tracking.motion import process_covariance, transition_matrix
from ..mavlink.encode import G0
from ..truth import TruthState


@dataclass
class Kinematic:
    """An analytic trajectory: ``pos_vel(t) -> (pos_enu, vel_enu)``, plus attitude."""

    pos_vel: Callable[[float], tuple[np.ndarray, np.ndarray]]
    bank: Callable[[float], float] = lambda t: 0.0
    yaw_rate: Callable[[float], float] = lambda t: 0.0

    def state(self, t: float) -> TruthState:
        """Truth at ``t`` with heading along the ground track, pitch = flight-path angle."""
        p, v = self.pos_vel(t)
        vn, ve, vd = enu_to_ned(v)
        yaw = math.atan2(ve, vn)
        pitch = math.atan2(-vd, math.hypot(vn, ve))
        roll = self.bank(t)
        r = self.yaw_rate(t)
        rates = np.array([-r * math.sin(pitch), r * math.sin(roll) * math.cos(pitch),
                          r * math.cos(roll) * math.cos(pitch)])
        acc = np.array([G0 * math.sin(pitch), 0.0, -G0 * math.cos(pitch) / math.cos(roll)])
        return TruthState(t_s=float(t), pos_enu=p, vel_enu=v, roll_rad=roll, pitch_rad=pitch,
                          yaw_rad=yaw, rates_rps=rates, accel_body_mps2=acc,
                          airspeed_mps=float(np.linalg.norm(v)))

    def states(self, duration_s: float = 92.0, rate_hz: float = 10.0) -> list[TruthState]:
        """Samples at ``rate_hz`` from 0 to ``duration_s`` inclusive."""
        n = int(round(duration_s * rate_hz))
        return [self.state(k / rate_hz) for k in range(n + 1)]


def constant_velocity(p0=(-400.0, 250.0, 120.0), v=(9.0, -3.0, 0.4)) -> Kinematic:
    """Straight, unaccelerated flight p(t) = p0 + v t."""
    p0, v = np.asarray(p0, float), np.asarray(v, float)
    return Kinematic(lambda t: (p0 + v * t, v.copy()))


def coordinated_turn(centre=(0.0, 100.0), radius=150.0, speed=20.0, alt=120.0,
                     clockwise=True, phase0=math.pi) -> Kinematic:
    """Level circle at constant speed (a coordinated turn: bank tan(phi) = V^2/(g R))."""
    c = np.asarray(centre, float)
    w = speed / radius * (-1.0 if clockwise else 1.0)  # angular rate about +z (ENU)

    def pv(t):
        a = phase0 + w * t
        p = np.array([c[0] + radius * math.cos(a), c[1] + radius * math.sin(a), alt])
        v = np.array([-radius * w * math.sin(a), radius * w * math.cos(a), 0.0])
        return p, v

    bank = math.atan(speed ** 2 / (G0 * radius)) * (1.0 if clockwise else -1.0)
    yaw_rate = speed / radius * (1.0 if clockwise else -1.0)  # heading rate (clockwise +)
    return Kinematic(pv, bank=lambda t: bank, yaw_rate=lambda t: yaw_rate)


def figure_eight(a=60.0, b=40.0, period=60.0, z0=30.0, dz=8.0) -> Kinematic:
    """A multicopter's figure eight x = a sin(wt), y = b sin(2wt), z = z0 + dz sin(wt/2)."""
    w = 2 * math.pi / period

    def pv(t):
        p = np.array([a * math.sin(w * t), b * math.sin(2 * w * t), z0 + dz * math.sin(w * t / 2)])
        v = np.array([a * w * math.cos(w * t), 2 * b * w * math.cos(2 * w * t),
                      dz * w / 2 * math.cos(w * t / 2)])
        return p, v

    return Kinematic(pv)


@dataclass
class CopterFlight:
    """A multicopter's whole flight: on the ground, vertical climb, figure eights, vertical
    descent, on the ground again (ENU about home; t = 0 at power-on).

    ``ground_s`` before takeoff and ``after_s`` after landing; it arms ``arm_lead_s``
    before takeoff and disarms that long after landing.  The figure eights are entered
    and left over ``ramp_s`` (the path parameter's rate rises as (1 - cos)/2), so the
    acceleration stays finite, as a real vehicle's does.
    """

    ground_s: float = 30.0
    climb_s: float = 8.0
    height_m: float = 20.0
    loops: int = 2
    period_s: float = 60.0
    a_m: float = 60.0
    b_m: float = 40.0
    after_s: float = 20.0
    arm_lead_s: float = 3.0
    ramp_s: float = 10.0

    @property
    def takeoff_s(self) -> float:
        return self.ground_s

    @property
    def landing_s(self) -> float:
        """Touch-down time."""
        return self.ground_s + 2 * self.climb_s + self.loops * self.period_s + self.ramp_s

    def _sigma(self, tau: float) -> tuple[float, float]:
        """Path parameter of the figure eights and its rate at ``tau`` into them."""
        r, S = self.ramp_s, self.loops * self.period_s
        D = S + r

        def ramp(x):
            return x / 2 - r / (2 * math.pi) * math.sin(math.pi * x / r), (1 - math.cos(math.pi * x / r)) / 2

        if tau < r:
            return ramp(tau)
        if tau > D - r:
            s, ds = ramp(D - tau)
            return S - s, ds
        return tau - r / 2, 1.0

    @property
    def duration_s(self) -> float:
        return self.landing_s + self.after_s

    def armed(self, t: float) -> bool:
        return self.takeoff_s - self.arm_lead_s <= t <= self.landing_s + self.arm_lead_s

    def landed_state(self, t: float) -> int:
        """MAV_LANDED_STATE: 1 on ground, 3 takeoff, 2 in air, 4 landing."""
        if t < self.takeoff_s or t > self.landing_s:
            return 1
        if t < self.takeoff_s + self.climb_s:
            return 3
        if t > self.landing_s - self.climb_s:
            return 4
        return 2

    def pos_vel(self, t: float):
        t0, c, h = self.takeoff_s, self.climb_s, self.height_m
        p, v = np.zeros(3), np.zeros(3)
        if t <= t0 or t >= self.landing_s:
            return p, v
        if t < t0 + c:                                  # cosine climb
            s = (t - t0) / c
            p[2], v[2] = h * (1 - math.cos(math.pi * s)) / 2, h * math.pi / (2 * c) * math.sin(math.pi * s)
            return p, v
        if t > self.landing_s - c:                      # cosine descent
            s = (self.landing_s - t) / c
            p[2], v[2] = h * (1 - math.cos(math.pi * s)) / 2, -h * math.pi / (2 * c) * math.sin(math.pi * s)
            return p, v
        w = 2 * math.pi / self.period_s
        sg, ds = self._sigma(t - t0 - c)
        p[:] = (self.a_m * math.sin(w * sg), self.b_m * math.sin(2 * w * sg), h)
        v[:] = (self.a_m * w * math.cos(w * sg) * ds, 2 * self.b_m * w * math.cos(2 * w * sg) * ds, 0.0)
        return p, v


@dataclass
class SortieFlights:
    """Several :class:`CopterFlight` sorties one after another, as a log of a day's
    flying holds them (each keeps its own ground time before and after; t = 0 at
    power-on).  ``offsets_enu``: where each sortie takes off (ENU about home)."""

    flights: tuple = ()
    offsets_enu: tuple = ()

    def _which(self, t: float):
        start = 0.0
        for k, f in enumerate(self.flights):
            if t < start + f.duration_s or k == len(self.flights) - 1:
                return k, f, t - start
            start += f.duration_s
        raise ValueError("no sortie")  # pragma: no cover - flights is never empty here

    @property
    def duration_s(self) -> float:
        return float(sum(f.duration_s for f in self.flights))

    def starts_s(self) -> list[float]:
        """Power-on time at which each sortie's stretch (ground time included) begins."""
        out, start = [], 0.0
        for f in self.flights:
            out.append(start)
            start += f.duration_s
        return out

    def takeoffs_landings(self) -> list[tuple[float, float]]:
        """(takeoff, touch-down) of each sortie [s after power-on]."""
        return [(s + f.takeoff_s, s + f.landing_s) for s, f in zip(self.starts_s(), self.flights)]

    def armed(self, t: float) -> bool:
        _, f, tau = self._which(t)
        return f.armed(tau)

    def landed_state(self, t: float) -> int:
        _, f, tau = self._which(t)
        return f.landed_state(tau)

    def pos_vel(self, t: float):
        k, f, tau = self._which(t)
        p, v = f.pos_vel(tau)
        if self.offsets_enu:
            p = p + np.asarray(self.offsets_enu[k], dtype=float)
        return p, v


def cv_trajectory(x0, n: int, delta: float, accel_var: float, rng: np.random.Generator,
                  t0: float = 0.0):
    """A constant-velocity truth with the EKF's own process noise (eq. 10), as TruthStates.

    alpha[n] = F alpha[n-1] + v, v ~ N(0, Q_alpha) with Q_alpha from
    :func:`isjc_cosim.isjc.tracking.motion.process_covariance` (``accel_var`` = q).
    """
    F = transition_matrix(delta)
    L = np.linalg.cholesky(process_covariance(delta, accel_var) + 1e-15 * np.eye(6))
    x = np.asarray(x0, float).copy()
    out = []
    for i in range(n):
        if i:
            x = F @ x + L @ rng.standard_normal(6)
        out.append(TruthState(t_s=t0 + i * delta, pos_enu=x[:3].copy(), vel_enu=x[3:].copy()))
    return out


def turn_trajectory(start, heading_deg: float, speed: float, legs, delta: float, z_rate=0.0):
    """A piecewise straight / coordinated-turn truth (exact kinematics) as TruthStates.

    ``legs`` is a list of (duration_s, turn_rate_dps): 0 is a straight leg, +/- a
    constant-rate turn (positive: clockwise seen from above).  Heading from north
    towards east.  Returns (states, turning) with ``turning`` a boolean per sample.
    """
    pos = np.asarray(start, float).copy()
    psi = math.radians(heading_deg)
    t, out, turning = 0.0, [], []
    sub = 20
    for dur, rate in legs:
        steps = int(round(dur / delta))
        w = math.radians(rate)
        for _ in range(steps):
            vel = np.array([speed * math.sin(psi), speed * math.cos(psi), z_rate])
            out.append(TruthState(t_s=t, pos_enu=pos.copy(), vel_enu=vel))
            turning.append(rate != 0.0)
            h = delta / sub
            for _ in range(sub):
                pos = pos + h * np.array([speed * math.sin(psi + 0.5 * w * h),
                                          speed * math.cos(psi + 0.5 * w * h), z_rate])
                psi += w * h
            t += delta
    return out, np.array(turning)
