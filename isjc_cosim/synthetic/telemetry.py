"""Synthetic telemetry logs of :mod:`.trajectories` (test data; no JSBSim needed).

- :func:`write_tlog`: our own recorder's log of a trajectory.
- :func:`write_ardupilot_style`: a log in the style of an ArduPilot multicopter seen by
  a ground station: only GLOBAL_POSITION_INT as position, at irregular 1-4 Hz, stamped
  with the vehicle's boot clock, among SYS_STATUS / VFR_HUD / RC_CHANNELS / HEARTBEAT
  from the vehicle and a MAVLink 1 ground-station HEARTBEAT from sysid 255.
- :func:`write_vehicle_log`: a ground station's log of several vehicles
  (:class:`VehicleLog`: ArduPilot or PX4 style, reboots, mixed MAVLink versions).

``tests/data/make_synthetic.py`` writes the files in ``tests/data/`` with these.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as apm

from ..frames import LocalFrame, enu_to_ned
from ..mavlink.tlog import TelemetryRecorder
from .trajectories import CopterFlight, Kinematic, figure_eight

#: ArduPilot SITL's default home (CMAC, Canberra): lat, lon [deg], alt MSL [m]
CMAC_HOME = (-35.363261, 149.165230, 584.0)


def write_tlog(path, frame: LocalFrame, states, **recorder_kw) -> None:
    """Record ``states`` with :class:`TelemetryRecorder` into ``path``."""
    with TelemetryRecorder(frame, tlog_path=path, **recorder_kw) as rec:
        for s in states:
            rec.record(s)


def _write_record(f, msg, mav, v1: bool, wall_s: float, last_stamp: int,
                  rng: np.random.Generator) -> int:
    """One tlog record: a big-endian microsecond stamp at the wall time ``wall_s`` plus a
    few ms of receive jitter (strictly after ``last_stamp``), then the packed packet as
    MAVLink 1 or 2.  Returns the stamp written."""
    buf = msg.pack(mav, force_mavlink1=v1)
    mav.seq = (mav.seq + 1) % 256
    jitter = float(rng.uniform(0.002, 0.02))
    stamp = max(last_stamp + 1, int(round((wall_s + jitter) * 1e6)))
    f.write(struct.pack(">Q", stamp) + bytes(buf))
    return stamp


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
            last_stamp = _write_record(f, msg, mav, v1, wall_epoch_s + t, last_stamp, rng)
    return times


# ------------------------------------------------------------------ real vehicles' shapes
#: a field near Boston, 6,074 km from the default scenario origin: lat, lon [deg], alt MSL [m]
BOSTON_FIELD = (42.360100, -71.058900, 12.0)
#: PX4 SITL's default home (Zurich): lat, lon [deg], alt MSL [m]
PX4_HOME = (47.397742, 8.545594, 488.0)


@dataclass
class VehicleLog:
    """One vehicle in :func:`write_vehicle_log`.

    ``flight``: anything with ``pos_vel(t)`` (ENU about ``home``), ``armed(t)`` and
    ``landed_state(t)`` and ``duration_s``.  ``style``: "ardupilot" (GLOBAL_POSITION_INT
    only, HEARTBEAT armed flag) or "px4" (GLOBAL_POSITION_INT + LOCAL_POSITION_NED +
    GPS_GLOBAL_ORIGIN + EXTENDED_SYS_STATE, HEARTBEAT always armed-looking as PX4's
    mode flags are).  ``heartbeat_v1``: the vehicle's HEARTBEAT as MAVLink 1 (mixed
    versions on one link).  ``reboot_at_s``: the vehicle's clock restarts there at
    ``reboot_clock_s``.  ``offset_enu``: added to every position.  ``vz_up``: send
    ``GLOBAL_POSITION_INT.vz`` positive up (ArduPilot before 2018) instead of the
    specification's positive down.  ``velocity``: False sends every velocity field as 0
    (a source that reports none).  ``local_ned``: also send LOCAL_POSITION_NED (None:
    as the style does).  ``banner``: a STATUSTEXT naming the firmware
    (``"ArduCopter V3.5.7 (b11c6af3)"``), sent every 10 s.  ``baro_drift_m``: a function
    of t added to every altitude (a barometer drifting on the ground).  ``silent``:
    (start, end) spans of t in which nothing of the vehicle arrives (a lost link).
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
    vz_up: bool = False
    velocity: bool = True
    local_ned: bool | None = None
    banner: str | None = None
    baro_drift_m: object = None
    silent: tuple = ()

    @property
    def sends_local(self) -> bool:
        return self.style == "px4" if self.local_ned is None else bool(self.local_ned)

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
            if vl.sends_local:
                events.append((t + 0.04, 0, vl.sysid, "origin", vl))
            if vl.banner and int(t) % 10 == 0:
                events.append((t + 0.05, 0, vl.sysid, "banner", vl))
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
                    pm = p.copy()
                    if vl.baro_drift_m is not None:
                        pm[2] += float(vl.baro_drift_m(t))
                    lat, lon, alt = frame.enu_to_geodetic(pm)
                    vn, ve, vd = enu_to_ned(v)
                    gvz = -vd if vl.vz_up else vd
                    vq = 100 if vl.velocity else 0
                    msgs = [apm.MAVLink_global_position_int_message(
                        boot_ms, int(round(float(lat) * 1e7)), int(round(float(lon) * 1e7)),
                        int(round(float(alt) * 1e3)), int(round((float(alt) - vl.home[2]) * 1e3)),
                        int(round(vn * vq)), int(round(ve * vq)), int(round(gvz * vq)),
                        int(round(math.degrees(math.atan2(ve, vn)) % 360 * 100)) % 36000)]
                    if vl.sends_local:
                        msgs.append(apm.MAVLink_local_position_ned_message(
                            boot_ms, float(pm[1]), float(pm[0]), float(-pm[2]),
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
                elif what == "banner":
                    msgs = [apm.MAVLink_statustext_message(apm.MAV_SEVERITY_INFO,
                                                           vl.banner.encode()[:50])]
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
            if vl is not None and any(a <= t < b for a, b in vl.silent):
                if what == "pos":
                    truth[sysid].pop()
                continue
            for msg in msgs:
                last_stamp = _write_record(f, msg, mav, v1, wall_epoch_s + t, last_stamp, rng)
    return truth
