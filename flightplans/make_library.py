"""Regenerate the maneuver library (the ``*.waypoints`` next to this script) from its ENU designs.

QGC WPL 110, frame 3 (relative altitude), home at the default scenario origin.
The geometry and its reasoning are in docs/calibration.md.  Usage:
``python3 flightplans/make_library.py [NAME ...]``.
"""
import sys
from pathlib import Path

from isjc_cosim.flight.mission import plan_text
from isjc_cosim.frames import LocalFrame
from isjc_cosim.scenario import GeometryParams

_G = GeometryParams()
LAT0, LON0, ALT0 = _G.origin_lat_deg, _G.origin_lon_deg, _G.origin_alt_m
F = LocalFrame(LAT0, LON0, ALT0)
OUT = Path(__file__).resolve().parent

def wp(x, y, z, acc=0.0, hold=0.0):
    return (16, 3, hold, acc, 0.0, 0.0, x, y, z)
def lturns(x, y, z, turns, r):
    return (18, 3, turns, 0.0, r, 0.0, x, y, z)
def ltime(x, y, z, secs, r):
    return (19, 3, secs, 0.0, r, 0.0, x, y, z)
def lunlim(x, y, z, r):
    return (17, 3, 0.0, 0.0, r, 0.0, x, y, z)
def jump(row, rep):
    return (177, 2, float(row), float(rep), 0.0, 0.0, None, None, None)
def speed(v, kind=0):
    return (178, 2, float(kind), float(v), -1.0, 0.0, None, None, None)

def write(name, rows):
    (OUT / f"{name}.waypoints").write_text(plan_text(rows, F))

PLANS = {}
PLANS["straight"] = [wp(-1060, 110, 120), wp(1450, 110, 120)]
PLANS["paper_intercept"] = [
    wp(-403, 328, 120), wp(-170, 110, 120), wp(-40, 220, 120), wp(170, 150, 120),
    wp(160, -60, 120), wp(0, -190, 120), wp(-170, -80, 120), wp(-60, 80, 120),
    wp(120, 60, 120), wp(230, -40, 120), wp(100, -260, 120)]
PLANS["racetrack"] = [
    wp(-200, 140, 110), wp(200, 140, 110), wp(300, 0, 110), wp(200, -140, 110),
    wp(-200, -140, 110), wp(-300, 0, 110), jump(1, 2)]
def zig(xs, ya, yb, z, za=None):
    out = []
    for i, x in enumerate(xs):
        y = ya if i % 2 == 0 else yb
        zz = z if (za is None or i % 2 == 0) else za
        out.append(wp(x, y, zz))
    return out
PLANS["s_turns"] = zig([-200, -100, 0, 100, 200], -220, -60, 110) + [wp(280, -80, 110), wp(120, 20, 110), wp(280, 120, 110), wp(120, 220, 110)]
PLANS["evasive_jinks"] = (zig([-275, -165, -55, 55, 165, 275], -65, -155, 100, 115)
                          + zig([275, 165, 55, -55, -165, -275], 65, 155, 100, 115))
PLANS["figure8"] = [wp(-250, 230, 100), lturns(-100, 130, 100, 1, 100), lturns(100, 130, 100, 1, -100),
                    jump(2, 3)]
PLANS["climbing_spiral"] = [wp(-300, -150, 60), lturns(40, -20, 100, 1, 110), lturns(40, -20, 140, 1, 110),
                            lunlim(40, -20, 150, 110)]
PLANS["speed_change"] = [
    wp(-350, -150, 110), speed(28), wp(250, -150, 110), speed(18), wp(250, 150, 110),
    ltime(180, 190, 110, 12, -70), speed(28), wp(-300, 120, 110), speed(-2), wp(-300, -100, 110)]

# Multirotor plans (flown with --aircraft quad; isjc_cosim.flight.aircraft.LIBRARY_AIRCRAFT):
# ArduCopter semantics, holds at the points, speeds set by DO_CHANGE_SPEED.
PLANS["hover_dash"] = [                        # hold, sprint 300 m, hold, sprint back, hold
    speed(12), wp(-150, 60, 80, hold=15), wp(150, 60, 80, hold=15), wp(-150, 60, 80, hold=15)]
PLANS["stop_and_go"] = [                       # a 120 m square at 8 m/s, 5 s stops at its corners
    speed(8), wp(-60, -60, 80, hold=5), wp(60, -60, 80, hold=5), wp(60, 60, 80, hold=5),
    wp(-60, 60, 80, hold=5), wp(-60, -60, 80, hold=5)]
PLANS["vertical_jink"] = [                     # climbs and drops of 30-40 m, short side-steps
    speed(6), wp(0, 150, 60, hold=3), wp(0, 150, 100, hold=3), wp(30, 150, 70, hold=3),
    wp(30, 150, 110, hold=3), wp(-20, 150, 75, hold=3), wp(-20, 150, 105, hold=3),
    wp(0, 150, 60, hold=3)]
PLANS["orbit"] = [                             # two turns of a 60 m circle at 8 m/s
    speed(8), wp(-60, 0, 90), lturns(0, 0, 90, 2, 60), wp(0, -120, 90)]

if __name__ == "__main__":
    names = sys.argv[1:] or list(PLANS)
    for n in names:
        write(n, PLANS[n])
        print("wrote", n)
