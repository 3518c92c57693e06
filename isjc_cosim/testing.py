"""Testing a tracker or an allocator against recorded maneuvers: data and assertions.

The recorded truth of each library plan ships with the package
(:data:`RECORDED_PLANS`, flown by ``isjc-cosim fly``); :func:`recorded_track` reads one
back through MAVLink.  The assertions check one run's ``slots`` table (the columns of
:data:`isjc_cosim.results.SLOT_COLUMNS`) and fail with a message that names the bound
and the slots that broke it:

* :func:`assert_consistent` -- the tracker's NEES and NIS against their chi-square bands;
* :func:`assert_secure` -- the secrecy outage under the TRUE E-UAV channel (and, on
  request, the insecure-service rate);
* :func:`assert_c4` -- the tracking-MSE constraint C4, Tr(C_hat_e[n]) <= MSE_max (eq. 17).

They raise :class:`AssertionError`, so they work in pytest, unittest and a notebook
alike.  The pytest fixtures built on them are in :mod:`isjc_cosim.pytest_plugin`.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from .resources import RECORDED_DIR, library_names, resolve_recorded

#: Library plans whose recorded truth ships with the package.
RECORDED_PLANS: tuple[str, ...] = tuple(library_names(RECORDED_DIR, ".tlog"))

#: Statuses of slots where the allocator ran and C4 was part of the problem it met:
#: ``optimal`` is a verified feasible solution of (17) with C4 (the separate baseline
#: chooses its sensing share to meet C4); ``deadline`` serves the largest set already
#: verified feasible with C4 when the deadline cut the search (checked where it serves
#: anyone: a cut slot with no verified set sends AN only).  ``an_only`` (the
#: initialisation slot, or no feasible user set) and ``solver_failed`` fall back to AN
#: without C4.
C4_STATUSES: tuple[str, ...] = ("optimal", "deadline")

_TRACKS: dict = {}


def recorded_tlog(name_or_path: str | os.PathLike) -> Path:
    """The shipped tlog of a library plan (``"s_turns"``), or a user's tlog by path."""
    return resolve_recorded(name_or_path)


def recorded_track(name_or_path: str | os.PathLike, frame=None, **read_truth_kw):
    """A :class:`~isjc_cosim.mavlink.TruthTrack` of a recorded plan or a tlog path.

    ENU about ``frame``: a :class:`~isjc_cosim.frames.LocalFrame`, a Scenario (its
    origin) or None (the default scenario's); ``read_truth_kw`` go to
    :func:`isjc_cosim.mavlink.read_truth`.  Cached per process: treat it as read-only.
    """
    from . import arguments as A
    from .mavlink import read_truth
    from .scenario import Scenario, check_frame

    A.check_path(name_or_path, "name_or_path")
    check_frame(frame)
    A.check_options(read_truth_kw, read_truth, "read_truth_kw")
    if frame is None or isinstance(frame, Scenario):
        frame = (frame or Scenario()).geometry.frame()
    try:
        path = recorded_tlog(name_or_path).resolve()
    except A.InputError as exc:
        raise A.InputError(exc.message, source=exc.source, key="name_or_path") from None
    key = (str(path), frame.lat0_deg, frame.lon0_deg, frame.alt0_m,
           tuple(sorted(read_truth_kw.items())))
    if key not in _TRACKS:
        _TRACKS[key] = read_truth(str(path), frame, **read_truth_kw)
    return _TRACKS[key]


class IsjcRun(NamedTuple):
    """A run's per-slot table (``results.SLOT_COLUMNS``) and its summary dict."""

    slots: Any
    summary: dict


def make_scenario(source=None, **dotted):
    """A validated Scenario: the defaults, a TOML path or a Scenario, with dotted overrides."""
    from .api import _scenario

    sc = _scenario(source)
    return sc.replace(**dotted) if dotted else sc


def run_recorded(track: Any = "s_turns", *, tracker=None, allocator=None, scenario=None,
                 n_slots: int | None = 20, **simulate_kw) -> IsjcRun:
    """A short co-simulation on a recorded track, with a user's tracker or allocator.

    ``track``: a library plan name, a tlog path or a TruthTrack; ``scenario`` (default
    the paper's) also sets the ENU frame the track is read in.  ``tracker=`` and
    ``allocator=`` are passed to :func:`isjc_cosim.cosim.simulate` only when given.
    """
    from .api import simulate
    from .engine.flights import plan_label

    from . import arguments as A
    from .scenario import check_scenario_arg
    if not isinstance(track, (str, os.PathLike)):
        A.check_implements(track if track is not None else object(), "track", ("at",),
                           "a truth track (a plan name, a tlog path or a TruthTrack)")
    check_scenario_arg(scenario)
    sc = scenario if scenario is not None else make_scenario()
    label = ""
    if isinstance(track, (str, os.PathLike)):
        label = plan_label(str(track))
        track = recorded_track(track, sc)
    simulate_kw.setdefault("flightplan", label)
    res = simulate(sc, track, n_slots=n_slots, tracker=tracker, allocator=allocator,
                   **simulate_kw)
    return IsjcRun(res.slots, res.summary)


# --------------------------------------------------------------------------- assertions
# ``slots`` is a pandas DataFrame with the columns of results.SLOT_COLUMNS.

def _worst(slots, col: str, idx, largest: bool, k: int, fmt: str = ".3g") -> str:
    vals = slots.loc[idx, col].sort_values(ascending=not largest).head(k)
    return ", ".join(f"{int(slots.at[i, 'slot'])}: {v:{fmt}}" for i, v in vals.items())


def _mean_test(slots, col: str, dof: int, prob: float, k: int):
    """(ok, message) of the time-averaged ``col`` against the chi2(dof n)/n band
    (:func:`isjc_cosim.evaluation.consistency.time_average_test`)."""
    from .evaluation.consistency import time_average_test

    vals = slots[col].to_numpy(float)
    idx = slots.index[np.isfinite(vals)]
    t = time_average_test(vals, dof, prob)
    n = t["n"]
    if n == 0:
        return None, f"no finite {col.upper()} in {len(slots)} slots", math.nan
    mean, (lo, hi), (plo, phi), inside = t["mean"], t["band"], t["slot_band"], t["inside"]
    name = col.upper()
    where = {"inside": "inside",
             "above": "above (overconfident: errors larger than the covariance says)",
             "below": "below (pessimistic: covariance larger than the errors)"}[t["verdict"]]
    msg = (f"mean {name} {mean:.3g} over {n} slots is {where} the {prob:g} band "
           f"[{lo:.3g}, {hi:.3g}] of chi2({dof} n)/n (expected {dof}); "
           f"{100 * inside:.0f}% of slots inside the per-slot band [{plo:.3g}, {phi:.3g}]")
    ok = t["verdict"] == "inside"
    if not ok:
        msg += (f"; worst slots (slot: {name}): "
                f"{_worst(slots, col, idx, largest=mean > hi, k=k)}")
    return ok, msg, inside


def assert_consistent(slots, prob: float = 0.95, *, state_dim: int = 6,
                      meas_dim: int = 4, burn_in: int = 0, min_inside: float | None = None,
                      n_worst: int = 5) -> None:
    """Assert the tracker's NEES and NIS are consistent with its covariances (chi-square).

    Aggregation: the time average of the per-slot NEES over the n slots where it is
    finite, compared with the two-sided ``prob`` band of chi2(state_dim n)/n (Bar-Shalom's
    single-run time-average test: n NEES of a consistent filter sum to chi2(state_dim n)
    when the slots are independent); the NIS likewise with chi2(meas_dim n)/n over the
    slots with an update (the initialisation slot has none).  A NIS column with no finite
    value (a tracker that reports none) is not tested.  The share of slots inside the
    per-slot band chi2(dof) is reported and, when ``min_inside`` is given, must be at
    least that.  The failure message names the band, the mean, the direction
    (overconfident or pessimistic) and the ``n_worst`` slots.

    ``state_dim`` 6 is alpha_e = [q; q_dot]; ``meas_dim`` 4 is the number of independent
    components of the built-in echo beta = [tau, nu, sin theta, cos theta, sin phi]
    (delay, Doppler and two angles), the NIS's degrees of freedom.  ``burn_in`` leaves
    out the slots numbered up to it: the transient after the initialisation from the
    external cue, whose error the covariance of the first echo does not describe.
    """
    from . import arguments as A
    A.check_slots_table(slots, "slots", ("slot", "nees", "nis"))
    if A.check_number(prob, "prob", lo=0.0, hi=1.0, open_lo=True) == 1.0:
        raise A.InputError(f"expected a probability in (0, 1), got {prob!r}", key="prob")
    A.check_int(state_dim, "state_dim", lo=1)
    A.check_int(meas_dim, "meas_dim", lo=1)
    A.check_int(burn_in, "burn_in", lo=0)
    A.check_number(min_inside, "min_inside", lo=0.0, hi=1.0, optional=True)
    A.check_int(n_worst, "n_worst", lo=0)
    slots = slots[slots["slot"] > burn_in].reset_index(drop=True)
    problems, notes = [], []
    for col, dof in (("nees", state_dim), ("nis", meas_dim)):
        res = _mean_test(slots, col, dof, prob, n_worst)
        if res[0] is None:
            if col == "nees":
                problems.append(res[1])
            continue
        ok, msg, inside = res
        if min_inside is not None and inside < min_inside:
            ok = False
            msg += f"; fewer than the required {100 * min_inside:.0f}% inside"
        (notes if ok else problems).append(msg)
    if problems:
        after = f" after a burn-in of {burn_in} slots" if burn_in else ""
        raise AssertionError(f"tracker inconsistent{after}: " + "; and ".join(problems)
                             + ("" if not notes else " (" + "; ".join(notes) + ")"))


def assert_secure(slots, max_outage: float = 0.0, *, max_insecure: float | None = None,
                  n_worst: int = 5) -> None:
    """Assert the true secrecy outage rate is at most ``max_outage``.

    The secrecy outage rate is the summary's ``secrecy_outage_rate``
    (:func:`isjc_cosim.evaluation.scoring.secrecy_outage_rate`): the share of scheduled
    users whose leakage under the TRUE E-UAV channel exceeds R_Leakage,
    sum_n n_leaking / sum_n n_scheduled.  With ``max_insecure``, the insecure-service rate
    (:func:`~isjc_cosim.evaluation.scoring.insecure_service_rate`, users whose true rate
    is also below R_min counted, 1 - sum_n n_secure_true / sum_n n_scheduled) must be at
    most that too.  A run that schedules nobody fails: its security says nothing of the
    allocator.
    """
    from . import arguments as A
    from .evaluation.scoring import insecure_service_rate, secrecy_outage_rate
    need = ("slot", "n_scheduled", "n_leaking", "max_true_leakage", "min_true_rate") + (
        () if max_insecure is None else ("n_secure_true",))
    A.check_slots_table(slots, "slots", need)
    A.check_number(max_outage, "max_outage", lo=0.0, hi=1.0)
    A.check_number(max_insecure, "max_insecure", lo=0.0, hi=1.0, optional=True)
    A.check_int(n_worst, "n_worst", lo=0)
    n_sched = slots["n_scheduled"].to_numpy(float)
    total = float(n_sched.sum())
    if total <= 0:
        raise AssertionError(f"no user was scheduled in any of {len(slots)} slots: "
                             "the secrecy outage is undefined")
    s = slots.reset_index(drop=True)
    problems = []
    checks = [("secrecy outage", secrecy_outage_rate(s), max_outage, "max_outage",
               s["n_leaking"].to_numpy(float), "leaking above R_Leakage")]
    if max_insecure is not None:
        checks.append(("insecure-service rate", insecure_service_rate(s), max_insecure,
                       "max_insecure", n_sched - s["n_secure_true"].to_numpy(float),
                       "not served securely (rate below R_min or leakage above R_Leakage)"))
    for what, rate, bound, arg, lost, how in checks:
        if rate <= bound:
            continue
        bad = np.flatnonzero(lost > 0)
        order = bad[np.argsort(-lost[bad], kind="stable")][:n_worst]
        worst = ", ".join(
            f"{int(s.at[i, 'slot'])}: {int(lost[i])}/{int(n_sched[i])} "
            f"(leak {s.at[i, 'max_true_leakage']:.3g}, rate {s.at[i, 'min_true_rate']:.3g})"
            for i in order)
        problems.append(
            f"{what} {rate:.3g} > {arg} {bound:g}: {int(lost.sum())} of {int(total)} "
            f"scheduled users in {bad.size} of {len(s)} slots {how} under the true channel; "
            f"worst slots (slot: count/scheduled, max true leakage, min true rate "
            f"[bit/s/Hz]): {worst}")
    if problems:
        raise AssertionError("; and ".join(problems))


def assert_c4(slots, *, rtol: float | None = None, n_worst: int = 5) -> None:
    """Assert C4, pred_mse <= mse_max, on every slot where the allocator met (17).

    Checked on the slots whose status is in :data:`C4_STATUSES`, within the relative
    tolerance ``rtol`` (default the allocation's numpy verification tolerance,
    :data:`isjc_cosim.isjc.allocation.verify.VERIFY_TOL`).  Such a slot with a NaN
    ``pred_mse`` fails, and so does a run with no such slot (nothing was checked).
    """
    from . import arguments as A
    A.check_slots_table(slots, "slots", ("slot", "status", "pred_mse", "mse_max"))
    A.check_number(rtol, "rtol", lo=0.0, hi=1.0, optional=True)
    A.check_int(n_worst, "n_worst", lo=0)
    if rtol is None:
        from .isjc.allocation.verify import VERIFY_TOL
        rtol = VERIFY_TOL
    s = slots.reset_index(drop=True)
    ran = (s["status"].isin(C4_STATUSES) & ((s["status"] == "optimal")
                                            | (s["n_scheduled"] > 0))).to_numpy()
    if not ran.any():
        counts = s["status"].value_counts().to_dict()
        raise AssertionError(f"C4 was never applied: no slot with status in {C4_STATUSES} "
                             f"(statuses: {counts})")
    pred = s["pred_mse"].to_numpy(float)
    cap = s["mse_max"].to_numpy(float)
    excess = np.where(ran, pred / cap - 1.0, -np.inf)
    excess = np.where(ran & ~np.isfinite(pred), np.inf, excess)
    bad = np.flatnonzero(excess > rtol)
    if bad.size == 0:
        return
    order = bad[np.argsort(-excess[bad], kind="stable")][:n_worst]
    worst = ", ".join(f"{int(s.at[i, 'slot'])}: {pred[i]:.4g} > {cap[i]:g}"
                      f"{'' if not math.isfinite(excess[i]) else f' (+{100 * excess[i]:.2g}%)'}"
                      for i in order)
    raise AssertionError(
        f"C4 violated: pred_mse > mse_max (relative tolerance {rtol:g}) in {bad.size} of "
        f"{int(ran.sum())} slots where the allocator applied C4 (status {C4_STATUSES}); "
        f"worst slots (slot: pred_mse > mse_max): {worst}")
