"""Velocity conventions: the reader's vertical speed agrees with the positions whatever
sign the firmware sent, and a source without velocities gets the positions' rate."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from isjc_cosim.mavlink import read_truth
from isjc_cosim.mavlink.velocity import (Firmware, firmware_from, firmware_vz_up, parse_banner,
                                         velocity_convention)
from isjc_cosim.synthetic import telemetry as syn
from isjc_cosim.synthetic import trajectories

BOOT = syn.VehicleLog().boot_offset_s
FLIGHT = trajectories.CopterFlight(loops=1)
OLD = "ArduCopter V3.5.7 (b11c6af3)"


def _log(path, **kw):
    """A copter's flight with GLOBAL_POSITION_INT at 1 Hz (as old ArduCopter sent it), so
    that 1-s slots fall on its samples, where the track's velocity is the reported one."""
    kw.setdefault("rate_hz", (1.0, 1.0))
    syn.write_vehicle_log(path, [syn.VehicleLog(flight=FLIGHT, **kw)], rng=np.random.default_rng(5))
    return path


def _read(path, **kw):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        tr = read_truth(path, None, anchor="first-fix:0,0", **kw)
    return tr, [str(w.message) for w in caught]


def _slot_sign_agreement(tr):
    """Share of the 1-s slots t0 + n, climbing or sinking (|dz/dt| > 0.3 m/s by the
    central difference of the slots' positions), where the track's vz has the sign of
    the positions' rate."""
    ts = tr.t0 + np.arange(0.0, tr.duration + 1e-9, 1.0)
    pos, vel = tr.sample(ts)
    rate = np.gradient(pos[:, 2], ts)
    moving = np.abs(rate) > 0.3
    return int(moving.sum()), float(np.mean(np.sign(vel[moving, 2]) == np.sign(rate[moving])))


@pytest.mark.parametrize("kw, flipped", [({}, False), ({"vz_up": True}, True),
                                         ({"vz_up": True, "banner": OLD}, True),
                                         ({"vz_up": True, "local_ned": True}, True)])
def test_either_vz_convention_gives_the_positions_sign(tmp_path, kw, flipped):
    tr, warned = _read(_log(tmp_path / "v.tlog", **kw))
    assert not warned
    n, share = _slot_sign_agreement(tr)
    assert n >= 10 and share >= 0.95, (n, share)
    truth = np.array([FLIGHT.pos_vel(t - BOOT)[1] for t in tr.t])
    assert np.max(np.abs(tr.vel - truth)) < 0.01      # cm/s fields, the truth's own values
    said = [x for x in tr.notes if "GLOBAL_POSITION_INT.vz" in x]
    assert bool(said) == flipped
    if flipped:
        assert "positive up" in said[0] and "flipped to the specification" in said[0]
        assert ("ArduCopter V3.5.7" in said[0]) == ("banner" in kw)


def test_the_old_sign_read_as_the_specification_would_contradict_the_positions(tmp_path):
    """What the check prevents: the same log with vz taken at its word."""
    path = _log(tmp_path / "v.tlog", vz_up=True)
    tr, _ = _read(path)
    tr.vel[:, 2] *= -1.0                  # as the reader took it before the check
    n, share = _slot_sign_agreement(tr)
    assert n >= 10 and share < 0.05


def test_a_log_with_no_velocity_takes_it_from_the_positions(tmp_path):
    tr, warned = _read(_log(tmp_path / "v.tlog", velocity=False, rate_hz=(1.0, 4.0)))
    assert any("velocities are all zero" in w for w in warned)
    truth = np.array([FLIGHT.pos_vel(t - BOOT)[1] for t in tr.t])
    inner = slice(3, -3)
    assert np.sqrt(np.mean((tr.vel[inner] - truth[inner]) ** 2)) < 0.3   # 1-4 Hz differences
    n, share = _slot_sign_agreement(tr)
    assert n >= 10 and share >= 0.95
    # the sortie is still found (horizontal speed from the positions as well)
    assert len(tr.sorties) == 1 and FLIGHT.takeoff_s < tr.t0 - BOOT < FLIGHT.takeoff_s + FLIGHT.climb_s


def _level(n=60, vz=0.0):
    t = np.arange(n, dtype=float)
    pos = np.column_stack([5.0 * t, np.zeros(n), 50.0 + vz * t])
    vel = np.column_stack([np.full(n, 5.0), np.zeros(n), np.full(n, vz)])
    return t, pos, vel


def test_firmware_decides_only_where_the_data_cannot():
    t, pos, vel = _level()
    vel[:, 2] = 0.05                     # a level flight: no step climbs faster than 0.3 m/s
    old = firmware_from(3, 2, [OLD])
    v, note, bad, axes = velocity_convention(t, pos, vel, "GLOBAL_POSITION_INT", max_gap_s=5.0,
                                             firmware=old)
    assert np.allclose(v[:, 2], -0.05) and "as ArduCopter V3.5.7 sends it" in note
    assert bad is None and axes == []
    new = firmware_from(3, 2, ["ArduCopter V4.0.3 (abc)"])
    v, note, _, _ = velocity_convention(t, pos, vel, "GLOBAL_POSITION_INT", max_gap_s=5.0,
                                        firmware=new)
    assert np.allclose(v[:, 2], 0.05) and note is None
    # climbing data that follow the specification win over an old firmware's banner
    t, pos, vel = _level(vz=1.5)
    v, note, _, _ = velocity_convention(t, pos, vel, "GLOBAL_POSITION_INT", max_gap_s=5.0,
                                        firmware=old)
    assert np.allclose(v[:, 2], 1.5) and "the data decide" in note


def test_local_position_ned_is_the_second_opinion():
    t, pos, vel = _level()
    vel[:, 2] = np.where(np.arange(len(t)) % 2, 0.6, -0.6)   # wobble, no net climb
    local = (t + 0.01, np.column_stack([vel[:, :2], -vel[:, 2]]))
    v, note, _, _ = velocity_convention(t, pos, vel, "GLOBAL_POSITION_INT", max_gap_s=5.0,
                                        local=local)
    assert np.allclose(v[:, 2], -vel[:, 2]) and "LOCAL_POSITION_NED" in note


def test_a_velocity_in_neither_sign_is_replaced_by_the_positions_rate():
    t, pos, vel = _level(vz=0.05)
    vel[:, 0] = 0.0                      # east velocity missing while it moves at 5 m/s
    v, note, bad, axes = velocity_convention(t, pos, vel, "GLOBAL_POSITION_INT", max_gap_s=5.0)
    assert axes == [0] and "neither sign" in bad and "east axis" in bad


def test_north_and_east_swapped_are_put_back():
    t = np.arange(60, dtype=float)
    pos = np.column_stack([30.0 * np.sin(t / 9.0), 20.0 * np.cos(t / 7.0), np.full(60, 50.0)])
    true = np.column_stack([30.0 / 9.0 * np.cos(t / 9.0), -20.0 / 7.0 * np.sin(t / 7.0),
                            np.zeros(60)])
    v, note, bad, axes = velocity_convention(t, pos, true[:, [1, 0, 2]], "GLOBAL_POSITION_INT",
                                             max_gap_s=5.0)
    assert np.array_equal(v, true) and bad is None and axes == []
    assert "horizontal velocity is east = vx, north = vy" in note


@pytest.mark.parametrize("text, got", [("ArduCopter V3.5.7 (b11c6af3)", ("copter", (3, 5, 7))),
                                       ("APM:Copter V3.3.3 (e1bf6b7b)", ("copter", (3, 3, 3))),
                                       ("ArduPlane V3.8.2", ("plane", (3, 8, 2))),
                                       ("APMrover2 V3.2.0", ("rover", (3, 2, 0))),
                                       ("PreArm: Compass not calibrated", None)])
def test_firmware_banners(text, got):
    assert parse_banner(text) == got


def test_which_firmware_sends_vz_up():
    assert firmware_vz_up(Firmware(3, "copter", (3, 5, 7))) is True
    assert firmware_vz_up(Firmware(3, "copter", (3, 6, 0))) is False
    assert firmware_vz_up(Firmware(3, "plane", (3, 8, 5))) is True
    assert firmware_vz_up(Firmware(12, "copter", (1, 12, 0))) is None      # PX4
    assert firmware_vz_up(firmware_from(3, 2, [], (3 << 24) | (5 << 16) | (7 << 8))) is True


@pytest.mark.parametrize("vz_up", [False, True])
def test_fifty_hertz_quantised_positions_do_not_confuse_the_check(tmp_path, vz_up):
    """At 50 Hz a degE7 step (1.1 cm) in 20 ms reads as 0.55 m/s: the check differences
    the positions over a second, so a level axis is not taken for a contradiction."""
    short = trajectories.CopterFlight(loops=1, period_s=20.0, ground_s=3.0, after_s=3.0)
    path = tmp_path / "fast.tlog"
    syn.write_vehicle_log(path, [syn.VehicleLog(flight=short, rate_hz=(45.0, 50.0), vz_up=vz_up)],
                          rng=np.random.default_rng(8))
    tr, warned = _read(path)
    assert not warned
    truth = np.array([short.pos_vel(t - BOOT)[1] for t in tr.t])
    # cm/s rounding (5 mm/s) + the ms stamp's rounding (0.5 ms) times the 20-s eight's
    # largest acceleration, 2 b (2 pi / 10 s)^2 = 15.8 m/s^2
    assert np.max(np.abs(tr.vel - truth)) < 0.005 + 15.8 * 5e-4
    assert any("vz is positive up" in x for x in tr.notes) == vz_up
