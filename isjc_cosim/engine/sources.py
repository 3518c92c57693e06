"""Truth sourcing: a TruthTrack from a recorded tlog or a live MAVLink connection."""

from __future__ import annotations

import numpy as np

from ..flight.mission import load_mission
from ..mavlink import read_truth
from ..mavlink.placement import parse_alt, parse_anchor, parse_window
from ..resources import is_file
from ..scenario import Scenario


def eve_start_enu(sc: Scenario) -> np.ndarray:
    """The scenario's E-UAV start: the first navigation row of its flight plan (where the
    JSBSim flight begins), ENU [m]."""
    from ..flight.maneuvers import scenario_plan
    return load_mission(scenario_plan(sc), sc.geometry.frame()).first_leg()[0]


#: ``run`` refuses a source whose first fix lies farther from the scenario origin [m]
MAX_UNANCHORED_M = 10e3


#: what a far source's refusal says to do, by where the options came from
FAR_HINT = {"cli": "place it with --eve-anchor first-fix (or LAT,LON[,ALT]; scenario key "
                   "eve.anchor)",
            "api": "place it with anchor='first-fix' (or 'LAT,LON[,ALT]'; scenario key "
                   "eve.anchor)"}


def placement(sc: Scenario, anchor=None, alt=None, window=None,
              spell=lambda name: f"--eve-{name}"):
    """(anchor, alt, window) of a recorded source, parsed: each value given, else the
    scenario's ``eve`` key; an error names the option (``spell(name)``) or the key."""
    def _opt(value, name, parse):
        return parse(getattr(sc.eve, name), f"eve.{name}") if value is None else parse(
            value, spell(name))
    return (_opt(anchor, "anchor", parse_anchor), _opt(alt, "alt", parse_alt),
            _opt(window, "window", parse_window))


def read_source(source, sc: Scenario, *, eve_sysid: int | None = None,
                duration_s: float | None = None, anchor=None, alt=None, window=None,
                strict: bool | None = None, via: str = "cli", on_progress=None,
                **read_kw):
    """A TruthTrack from a tlog path or a pymavlink connection string (MAVLink only).

    ``duration_s`` bounds a live source (stop once the track covers it).  ``anchor``,
    ``alt``, ``window`` and ``strict`` default to the scenario's ``eve`` keys; with no
    anchor a first fix more than :data:`MAX_UNANCHORED_M` from the scenario origin is
    refused (never computed on).  ``via`` ("cli" or "api") names the options in errors
    as the caller spells them; ``read_kw`` go to :func:`~isjc_cosim.mavlink.read_truth`
    (``refuse_far_m=None`` only warns about a far source)."""
    ev = sc.eve
    anchor, alt, window = placement(sc, anchor, alt, window, spell=(
        (lambda name: f"--eve-{name}") if via == "cli" else (lambda name: name)))
    if read_kw.get("origin_from_first_fix"):
        anchor = parse_anchor("first-fix:0,0")
    start = (eve_start_enu(sc) if anchor.mode == "first-fix" and anchor.target_enu is None
             else None)
    kw = dict(eve_sysid=eve_sysid, anchor=anchor, alt=alt, window=window, start_enu=start,
              strict=ev.strict if strict is None else strict, refuse_far_m=MAX_UNANCHORED_M,
              far_hint=FAR_HINT[via])
    kw.update(read_kw)
    if is_file(str(source)):
        return read_truth(str(source), sc.geometry.frame(), **kw)
    return read_truth(str(source), sc.geometry.frame(), duration_s=duration_s,
                      on_progress=on_progress, **kw)


def read_own_flight(tlog, sc: Scenario):
    """The truth of our own JSBSim flight of the scenario, read back from its tlog: it
    already lies in the scenario's frame and is flown for exactly the run, so the
    placement keys of foreign logs (``eve.anchor``, ``eve.alt``, ``eve.window``) do not
    apply to it."""
    return read_source(tlog, sc, anchor="none", alt="anchor", window="all")
