"""``isjc-cosim plan FAMILY --intensity G --out F.waypoints``: a generated flight plan.

The plan is :func:`isjc_cosim.flight.maneuvers.design`'s for the scenario (its I-UAV,
slots, aircraft and cruise airspeed): a QGC WPL 110 file ``fly`` and ``run
--flightplan`` read like any other.  An intensity beyond the aircraft's envelope is
refused naming the limit (exit 2, nothing written).
"""

from __future__ import annotations

from pathlib import Path

from ..errors import InputError
from ..flight import maneuvers
from ..flight.mission import HEADER, plan_text
from ..scenario import load_scenario, with_overrides
from ..engine.staging import check_file_target, out_lock
from .flags import PLAN_FLAGS, add_flags, overrides


def add_parser(sub) -> None:
    """The ``plan`` sub-command's options."""
    p = sub.add_parser("plan", help="write a generated maneuver plan (a family at an intensity)",
                       description="Write the flight plan of one maneuver family at a peak "
                                   "lateral acceleration (speed: longitudinal) of G g, at the "
                                   "fixed geometry of docs/calibration.md (Generated plans).")
    p.add_argument("family", choices=maneuvers.FAMILIES)
    p.add_argument("--intensity", type=float, required=True, metavar="G",
                   help="peak lateral acceleration [g] (speed: longitudinal); 0 flies straight "
                        "(required)")
    p.add_argument("--out", required=True, help="output .waypoints file (required)")
    add_flags(p, PLAN_FLAGS)
    p.add_argument("--scenario", default=None,
                   help="scenario TOML (I-UAV, slots, aircraft; default: the paper's)")


def _ours(text: str):
    """An existing file is replaced only when it already holds this very plan."""
    def same(path: Path) -> bool:
        try:
            return path.read_text() == text
        except (OSError, UnicodeError):
            return False
    return same


def plan_command(args) -> int:
    """Write the plan; print its geometry and the envelope it was checked against."""
    sc = load_scenario(args.scenario)
    over = {"eve.family": (args.family, "FAMILY"), "eve.intensity_g": (args.intensity, "--intensity")}
    over.update(overrides(args, PLAN_FLAGS))
    sc = with_overrides(sc, over, base_source=args.scenario and str(args.scenario))
    try:
        maneuvers.check_intensity(sc)
    except InputError as exc:
        key = {"eve.intensity_g": "--intensity", "eve.family": "FAMILY"}.get(exc.key, exc.key)
        raise InputError(f"{exc.message} (sets {exc.key})", key=key) from None
    d = maneuvers.design(sc)
    text = plan_text(d.rows, sc.geometry.frame())
    assert text.startswith(HEADER)
    final = check_file_target(args.out, suffix=".waypoints", option="--out", ours=_ours(text))
    from ..results import _atomic_path
    with out_lock(final, args.out, "--out"):
        with _atomic_path(final) as tmp:
            Path(tmp).write_text(text)
    env = maneuvers.envelope(sc)
    extra = ", ".join(f"{k} {v:.4g}" for k, v in d.parameters.items())
    print(f"wrote {args.out}: {d.family} at {d.intensity_g:g} g, {len(d.rows)} rows; centreline "
          f"{d.offset_m:.1f} m north of the I-UAV at {maneuvers.ALT_M:g} m, mean range "
          f"{d.mean_range_m:.1f} m over {sc.system.n_slots} slots" + (f"; {extra}" if extra else ""))
    print(f"envelope: {env.describe(d.family)}")
    return 0
