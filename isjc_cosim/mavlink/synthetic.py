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
from dataclasses import dataclass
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
