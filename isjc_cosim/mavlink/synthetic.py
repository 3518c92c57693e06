"""Synthetic truth trajectories and telemetry logs (test data; no JSBSim needed).

- :class:`Kinematic` trajectories with analytic position and velocity:
  :func:`constant_velocity`, :func:`coordinated_turn` (level circle, bank
  tan(phi) = V^2 / (g R)), :func:`figure_eight` (a multicopter pattern).
- :func:`write_tlog`: our own recorder's log of a trajectory.
- :func:`write_ardupilot_style`: a log in the style of an ArduPilot multicopter seen by
  a ground station: only GLOBAL_POSITION_INT as position, at irregular 1-4 Hz, stamped
  with the vehicle's boot clock, among SYS_STATUS / VFR_HUD / RC_CHANNELS / HEARTBEAT
  from the vehicle and a MAVLink 1 ground-station HEARTBEAT from sysid 255.

``tests/data/make_synthetic.py`` writes the files in ``tests/data/`` with these.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as apm

from ..frames import LocalFrame, enu_to_ned
from ..truth import TruthState
from .encode import G0
from .tlog import TelemetryRecorder

#: ArduPilot SITL's default home (CMAC, Canberra): lat, lon [deg], alt MSL [m]
CMAC_HOME = (-35.363261, 149.165230, 584.0)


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


def write_tlog(path, frame: LocalFrame, states, **recorder_kw) -> None:
    """Record ``states`` with :class:`TelemetryRecorder` into ``path``."""
    with TelemetryRecorder(frame, tlog_path=path, **recorder_kw) as rec:
        for s in states:
            rec.record(s)


def write_ardupilot_style(path, traj: Kinematic | None = None, *, rng: np.random.Generator,
                          duration_s: float = 92.0, home=CMAC_HOME, boot_offset_s: float = 35.2,
                          rate_hz=(1.0, 4.0), vehicles=(1,), wall_epoch_s: float = 1_700_000_000.0):
    """Write an ArduPilot-multicopter-style .tlog (GLOBAL_POSITION_INT only, irregular).

    The trajectory ``traj`` (default :func:`figure_eight`) is ENU about ``home``; the
    vehicle's clock reads ``boot_offset_s + t``; position intervals are drawn uniformly
    in [1/rate_hz[1], 1/rate_hz[0]]; tlog stamps are arrival times (wall clock from
    ``wall_epoch_s``, a few ms of jitter).  ``vehicles`` lists the system ids that fly
    (the same path, offset 50 m east per extra vehicle).  Returns the list of vehicle
    clock times of the position samples of the first vehicle.
    """
    traj = traj or figure_eight()
    frame = LocalFrame(*home)
    events = []  # (t_sim, order, sysid, builder)
    for k, sysid in enumerate(vehicles):
        off = np.array([50.0 * k, 0.0, 0.0])
        t = float(rng.uniform(0.0, 0.3))
        while t <= duration_s:
            events.append((t, 1, sysid, ("pos", off)))
            t += float(rng.uniform(1.0 / rate_hz[1], 1.0 / rate_hz[0]))
        for t in np.arange(0.0, duration_s, 1.0):
            events.append((t + 0.01, 0, sysid, ("heartbeat", None)))
            events.append((t + 0.02, 0, sysid, ("sys_status", None)))
        for t in np.arange(0.0, duration_s, 0.5):
            events.append((t + 0.11, 0, sysid, ("vfr_hud", off)))
            events.append((t + 0.13, 0, sysid, ("rc", None)))
    for t in np.arange(0.0, duration_s, 1.0):
        events.append((t + 0.47, 0, 255, ("gcs", None)))
    events.sort(key=lambda e: (e[0], e[1], e[2]))

    mavs = {s: apm.MAVLink(None, srcSystem=s, srcComponent=1) for s in vehicles}
    gcs = apm.MAVLink(None, srcSystem=255, srcComponent=190)
    times, last_stamp = [], 0
    with open(path, "wb") as f:
        for t, _, sysid, (what, off) in events:
            boot_ms = int(round((boot_offset_s + t) * 1e3))
            if what == "gcs":
                mav, msg, v1 = gcs, apm.MAVLink_heartbeat_message(
                    apm.MAV_TYPE_GCS, apm.MAV_AUTOPILOT_INVALID, 0, 0, apm.MAV_STATE_ACTIVE, 3), True
            else:
                mav, v1 = mavs[sysid], False
                if what == "pos":
                    p, v = traj.pos_vel(t)
                    p = p + off
                    lat, lon, alt = frame.enu_to_geodetic(p)
                    vn, ve, vd = enu_to_ned(v)
                    msg = apm.MAVLink_global_position_int_message(
                        boot_ms, int(round(float(lat) * 1e7)), int(round(float(lon) * 1e7)),
                        int(round(float(alt) * 1e3)), int(round(p[2] * 1e3)),
                        int(round(vn * 100)), int(round(ve * 100)), int(round(vd * 100)),
                        int(round(math.degrees(math.atan2(ve, vn)) % 360 * 100)) % 36000)
                    if sysid == vehicles[0]:
                        times.append(boot_ms * 1e-3)
                elif what == "heartbeat":
                    msg = apm.MAVLink_heartbeat_message(
                        apm.MAV_TYPE_QUADROTOR, apm.MAV_AUTOPILOT_ARDUPILOTMEGA,
                        apm.MAV_MODE_FLAG_SAFETY_ARMED | apm.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                        3, apm.MAV_STATE_ACTIVE, 3)
                elif what == "sys_status":
                    msg = apm.MAVLink_sys_status_message(0x3F, 0x3F, 0x3F, 250, 15800, 1200, 87,
                                                         0, 0, 0, 0, 0, 0)
                elif what == "vfr_hud":
                    p, v = traj.pos_vel(t)
                    msg = apm.MAVLink_vfr_hud_message(float(np.linalg.norm(v[:2])), float(np.linalg.norm(v[:2])),
                                                      0, 52, float(p[2] + home[2]), float(v[2]))
                else:
                    msg = apm.MAVLink_rc_channels_message(boot_ms, 8, *([1500] * 8), *([0] * 10), 200)
            buf = msg.pack(mav, force_mavlink1=v1)
            mav.seq = (mav.seq + 1) % 256
            jitter = float(rng.uniform(0.002, 0.02))
            stamp = last_stamp = max(last_stamp + 1, int(round((wall_epoch_s + t + jitter) * 1e6)))
            f.write(struct.pack(">Q", stamp) + bytes(buf))
    return times


# ------------------------------------------------------------------ real vehicles' shapes
#: a field near Boston, 6,074 km from the default scenario origin: lat, lon [deg], alt MSL [m]
BOSTON_FIELD = (42.360100, -71.058900, 12.0)
#: PX4 SITL's default home (Zurich): lat, lon [deg], alt MSL [m]
PX4_HOME = (47.397742, 8.545594, 488.0)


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
class VehicleLog:
    """One vehicle in :func:`write_vehicle_log`.

    ``flight``: anything with ``pos_vel(t)`` (ENU about ``home``), ``armed(t)`` and
    ``landed_state(t)`` and ``duration_s``.  ``style``: "ardupilot" (GLOBAL_POSITION_INT
    only, HEARTBEAT armed flag) or "px4" (GLOBAL_POSITION_INT + LOCAL_POSITION_NED +
    GPS_GLOBAL_ORIGIN + EXTENDED_SYS_STATE, HEARTBEAT always armed-looking as PX4's
    mode flags are).  ``heartbeat_v1``: the vehicle's HEARTBEAT as MAVLink 1 (mixed
    versions on one link).  ``reboot_at_s``: the vehicle's clock restarts there at
    ``reboot_clock_s``.  ``offset_enu``: added to every position.
    """

    sysid: int = 1
    flight: object = field(default_factory=CopterFlight)
    home: tuple = BOSTON_FIELD
    style: str = "ardupilot"
    boot_offset_s: float = 12.5
    rate_hz: tuple = (1.0, 4.0)
    heartbeat_v1: bool = False
    reboot_at_s: float | None = None
    reboot_clock_s: float = 4.0
    offset_enu: tuple = (0.0, 0.0, 0.0)

    def clock(self, t: float) -> float:
        if self.reboot_at_s is not None and t >= self.reboot_at_s:
            return self.reboot_clock_s + (t - self.reboot_at_s)
        return self.boot_offset_s + t


def write_vehicle_log(path, vehicles, *, rng: np.random.Generator, gcs: bool = True,
                      wall_epoch_s: float = 1_700_000_000.0) -> dict:
    """Write a ground station's .tlog of ``vehicles`` (:class:`VehicleLog`), small.

    Returns, per sysid, the list of (power-on time t, vehicle clock, pos_enu about home)
    of the position samples written (the truth the tests compare with).
    """
    events = []
    truth = {}
    for vl in vehicles:
        truth[vl.sysid] = []
        t = float(rng.uniform(0.0, 0.3))
        while t <= vl.flight.duration_s:
            events.append((t, 1, vl.sysid, "pos", vl))
            t += float(rng.uniform(1.0 / vl.rate_hz[1], 1.0 / vl.rate_hz[0]))
        for t in np.arange(0.0, vl.flight.duration_s, 1.0):
            events.append((t + 0.01, 0, vl.sysid, "heartbeat", vl))
            events.append((t + 0.02, 0, vl.sysid, "home", vl))
            if vl.style == "px4":
                events.append((t + 0.03, 0, vl.sysid, "ess", vl))
                events.append((t + 0.04, 0, vl.sysid, "origin", vl))
        for t in np.arange(0.0, vl.flight.duration_s, 0.5):
            events.append((t + 0.11, 0, vl.sysid, "vfr_hud", vl))
    if gcs:
        dur = max(vl.flight.duration_s for vl in vehicles)
        for t in np.arange(0.0, dur, 1.0):
            events.append((t + 0.47, 0, 255, "gcs", None))
    events.sort(key=lambda e: (e[0], e[1], e[2]))
    mavs = {vl.sysid: apm.MAVLink(None, srcSystem=vl.sysid, srcComponent=1) for vl in vehicles}
    gmav = apm.MAVLink(None, srcSystem=255, srcComponent=190)
    last_stamp = 0
    with open(path, "wb") as f:
        for t, _, sysid, what, vl in events:
            v1 = False
            if what == "gcs":
                mav, v1 = gmav, True
                msgs = [apm.MAVLink_heartbeat_message(apm.MAV_TYPE_GCS, apm.MAV_AUTOPILOT_INVALID,
                                                      0, 0, apm.MAV_STATE_ACTIVE, 3)]
            else:
                mav = mavs[sysid]
                frame = LocalFrame(*vl.home)
                boot_ms = int(round(vl.clock(t) * 1e3))
                fl = vl.flight
                p, v = fl.pos_vel(t)
                p = p + np.asarray(vl.offset_enu, float)
                if what == "pos":
                    lat, lon, alt = frame.enu_to_geodetic(p)
                    vn, ve, vd = enu_to_ned(v)
                    msgs = [apm.MAVLink_global_position_int_message(
                        boot_ms, int(round(float(lat) * 1e7)), int(round(float(lon) * 1e7)),
                        int(round(float(alt) * 1e3)), int(round((float(alt) - vl.home[2]) * 1e3)),
                        int(round(vn * 100)), int(round(ve * 100)), int(round(vd * 100)),
                        int(round(math.degrees(math.atan2(ve, vn)) % 360 * 100)) % 36000)]
                    if vl.style == "px4":
                        msgs.append(apm.MAVLink_local_position_ned_message(
                            boot_ms, float(p[1]), float(p[0]), float(-p[2]),
                            float(v[1]), float(v[0]), float(-v[2])))
                    truth[sysid].append((t, boot_ms * 1e-3, p.copy()))
                elif what == "heartbeat":
                    px4 = vl.style == "px4"
                    flags = apm.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
                    if fl.armed(t):
                        flags |= apm.MAV_MODE_FLAG_SAFETY_ARMED
                    msgs = [apm.MAVLink_heartbeat_message(
                        apm.MAV_TYPE_QUADROTOR,
                        apm.MAV_AUTOPILOT_PX4 if px4 else apm.MAV_AUTOPILOT_ARDUPILOTMEGA,
                        flags, 3, apm.MAV_STATE_ACTIVE, 3)]
                    v1 = vl.heartbeat_v1
                elif what == "home":
                    lat, lon, alt = vl.home
                    msgs = [apm.MAVLink_home_position_message(
                        int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1e3)),
                        0, 0, 0, [1.0, 0.0, 0.0, 0.0], 0, 0, 0)]
                elif what == "ess":
                    msgs = [apm.MAVLink_extended_sys_state_message(0, fl.landed_state(t))]
                elif what == "origin":
                    lat, lon, alt = vl.home
                    msgs = [apm.MAVLink_gps_global_origin_message(
                        int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1e3)), 0)]
                else:
                    msgs = [apm.MAVLink_vfr_hud_message(float(np.linalg.norm(v[:2])),
                                                        float(np.linalg.norm(v[:2])), 0, 52,
                                                        float(p[2] + vl.home[2]), float(v[2]))]
            for msg in msgs:
                buf = msg.pack(mav, force_mavlink1=v1)
                mav.seq = (mav.seq + 1) % 256
                jitter = float(rng.uniform(0.002, 0.02))
                stamp = last_stamp = max(last_stamp + 1, int(round((wall_epoch_s + t + jitter) * 1e6)))
                f.write(struct.pack(">Q", stamp) + bytes(buf))
    return truth
