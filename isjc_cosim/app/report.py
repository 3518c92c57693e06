"""``isjc-cosim report STUDY_DIR --out PAGE_DIR``: a study's results page, from its tables.

Everything on the page comes from the study folder's ``runs.parquet`` and
``slots.parquet`` (and ``study.json`` / ``timing.json``); nothing is typed by hand.  The
page folder holds ``index.md``, ``index.html`` (self-contained: the figures embedded as
PNG) and ``figures/`` (PNG and SVG).  Regenerating from the same study folder gives the
same bytes apart from the lines that carry times.

The tables and their definitions (each column) are computed in
:mod:`isjc_cosim.evaluation.tables` (per configuration, against ``straight``, the
coverage of the uncertainty ball, the regime claims) and
:func:`isjc_cosim.evaluation.costs.mismatch_costs` (the *mismatch cost* of a deployable
tracker, the paired difference of securely served users per slot, ``matched`` minus the
tracker, per plan where the study has ``matched`` runs); this module renders them:
the digits each cell carries (its own 95 % interval's), the sentences and the page.

The page opens with its headline and the figure that answers the study's question
(:func:`_figures_for`: dose-response, trackers side by side, per-plan bars, the regime
map or the paper's Fig. 4), each caption saying what is drawn and averaged; its
reproduction command names the study as the user gave it to ``sweep``
(``study.json``'s ``sweep_argument``).
"""

from __future__ import annotations

import base64
import html
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from ..errors import InputError
from ..study import axis_keys
from ..engine import staging
from ..engine.store import SWEEP_ARGUMENT, changed_inputs
from ..evaluation.costs import mismatch_costs
from ..evaluation.tables import (COVERAGE_SLACK, OUTAGE_LIMIT, REFERENCE_PLAN, against_reference,
                                 ball_exits, claims_of, leak_check, config_table, coverage_pairs, coverage_table,
                                 finite_mean, mean_ci, median_ranges, read_json_object,
                                 read_study_tables, run_metrics, scheme_curves)


#: columns of the per-configuration table: (header, format)
TABLE_FORMATS = {
    "runs": "{:d}", "served": "{:.3f}", "secure": "{:.3f}", "outage": "{:.4f}",
    "pos RMSE turn": "{:.2f}", "pos RMSE straight": "{:.2f}",
    "vel RMSE turn": "{:.2f}", "vel RMSE straight": "{:.2f}",
    "ANEES": "{:.2f}", "outside ball": "{:.3f}", "AN power": "{:.3f}",
    "sensing SNR": "{:.1f}", "max leakage": "{:.4f}",
}
COST_FORMATS = {"pairs": "{:d}", "secure loss": "{:.3f}", "95 % half-width": "{:.3f}",
                "served loss": "{:.3f}", "pos RMSE ratio": "{:.2f}"}
MISMATCH_FORMATS = {"flightplan": None, "model": None, "pairs": "{:d}",
                    "secure": "{:+.3f}", "secure lo": "{:+.3f}", "secure hi": "{:+.3f}",
                    "outage": "{:+.4f}", "ball exits": "{:+.3f}",
                    "sensing secure": "{:+.3f}", "sensing lo": "{:+.3f}", "sensing hi": "{:+.3f}"}


# --------------------------------------------------------------------------- cells


#: per-configuration columns that are means over the group's runs, with the run column
#: each averages (their 95 % intervals set the digits the page prints)
RUN_MEANS = {"served": "avg_scheduled", "secure": "avg_secure_true",
             "outage": "secrecy_outage_rate", "ANEES": "anees"}


def ci_decimals(half_width: float, default: int) -> int:
    """Decimals that state a mean to two significant figures of its 95 % half-width, at
    most ``default`` (a half-width of 0.043 gives 3 decimals, of 0.43 gives 2; none
    known, or 0: ``default``)."""
    if not math.isfinite(half_width) or half_width <= 0:
        return default
    return int(min(default, max(0, 1 - math.floor(math.log10(half_width)))))


def ci_cells(runs: pd.DataFrame, table: pd.DataFrame, keys: list[str],
             formats: dict) -> tuple[pd.DataFrame, dict]:
    """``table`` with each run-mean cell (``RUN_MEANS``) printed to the precision its own
    95 % interval over the row's runs supports, and the formats to render it with."""
    out, fmts = table.copy(), dict(formats)
    groups = [g for _, g in runs.groupby(keys, sort=True)]
    assert len(groups) == len(table)
    for col, src in RUN_MEANS.items():
        default = int(formats[col].split(".")[1].split("f")[0])
        cells = []
        for value, g in zip(table[col], groups):
            d = ci_decimals(mean_ci(g[src])[1], default)
            cells.append("–" if not np.isfinite(value) else f"{value:.{d}f}")
        out[col] = cells
        fmts[col] = None
    return out, fmts



#: columns of the coverage tables: (header, format)
COVERAGE_FORMATS = {"runs": "{:d}", "coverage": "{:.3f}", "min run coverage": "{:.3f}",
                    "outage": "{:.4f}", "leaking user-slots": "{:d}", "served": "{:.3f}",
                    "secure": "{:.3f}", "median sigma_h2": "{:.3g}",
                    "median inflation": "{:.3g}"}
PAIR_FORMATS = {"coverage mc": "{:.3f}", "coverage calibrated": "{:.3f}",
                "served ratio": "{:.3f}", "secure ratio": "{:.3f}",
                "sigma_h2 ratio": "{:.3g}", "outage calibrated": "{:.4f}"}



def coverage_sentence(table: pd.DataFrame, pairs: pd.DataFrame, target: float) -> str:
    """What the coverage tables show, in one paragraph."""
    cal = table[table["uncertainty_bound"] == "calibrated"]
    mc = table[table["uncertainty_bound"] == "mc"]
    floor = target - COVERAGE_SLACK
    text = []
    if len(cal):
        ok = int((cal["min run coverage"] >= floor).sum())
        text.append(f"With `calibrated` (coverage {target:g}), {ok} of {len(cal)} "
                    f"configurations kept every run's coverage at or above {floor:.2f} "
                    f"(smallest run {cal['min run coverage'].min():.3f}, pooled "
                    f"{cal['coverage'].min():.3f}-{cal['coverage'].max():.3f}); `mc` pooled "
                    f"{mc['coverage'].min():.3f}-{mc['coverage'].max():.3f}.")
        ok = int((cal["outage"].fillna(0.0) <= OUTAGE_LIMIT).sum())
        text.append(f"The true secrecy outage of `calibrated` was at most {OUTAGE_LIMIT:g} of "
                    f"the scheduled user-slots in {ok} of {len(cal)} configurations (largest "
                    f"{cal['outage'].max():.4f}, {int(cal['leaking user-slots'].sum())} leaking "
                    f"user-slots in all; `mc`: {int(mc['leaking user-slots'].sum())}).")
    if len(pairs):
        text.append(f"It served {pairs['served ratio'].min():.2f}-"
                    f"{pairs['served ratio'].max():.2f} times the users of `mc` on the same "
                    f"plan and model (median {pairs['served ratio'].median():.2f}), with a "
                    f"median sigma_h^2 {pairs['sigma_h2 ratio'].min():.2f}-"
                    f"{pairs['sigma_h2 ratio'].max():.2f} times `mc`'s.")
    return " ".join(text)


# --------------------------------------------------------------------------- the page

@dataclass
class Page:
    """A results page as blocks: ("h1"|"h2"|"p"|"code", text), ("table", DataFrame,
    formats) and ("figure", name, caption)."""

    blocks: list

    def markdown(self) -> str:
        out = []
        for b in self.blocks:
            if b[0] == "h1":
                out.append(f"# {b[1]}\n")
            elif b[0] == "h2":
                out.append(f"## {b[1]}\n")
            elif b[0] == "p":
                out.append(b[1] + "\n")
            elif b[0] == "code":
                out.append("```\n" + b[1] + "\n```\n")
            elif b[0] == "table":
                out.append(_md_table(b[1], b[2]) + "\n")
            elif b[0] == "figure":
                out.append(f"![{b[2].replace('`', '')}](figures/{b[1]}.png)\n\n{b[2]} "
                           f"([SVG](figures/{b[1]}.svg))\n")
        return "\n".join(out)

    def html(self, figures: Path) -> str:
        body = []
        for b in self.blocks:
            if b[0] in ("h1", "h2", "p"):
                tag = b[0]
                body.append(f"<{tag}>{_inline_html(b[1])}</{tag}>")
            elif b[0] == "code":
                body.append(f"<pre><code>{html.escape(b[1])}</code></pre>")
            elif b[0] == "table":
                body.append(_html_table(b[1], b[2]))
            elif b[0] == "figure":
                data = base64.b64encode((figures / f"{b[1]}.png").read_bytes()).decode()
                body.append(f'<figure><img alt="{html.escape(b[2].replace("`", ""))}" '
                            f'src="data:image/png;base64,{data}"/>'
                            f"<figcaption>{_inline_html(b[2])}</figcaption></figure>")
        title = next((b[1] for b in self.blocks if b[0] == "h1"), "results").replace("`", "")
        style = ("body{font-family:sans-serif;max-width:70em;margin:2em auto;padding:0 1em}"
                 "table{border-collapse:collapse;font-size:90%}"
                 "td,th{border:1px solid #bbb;padding:2px 6px;text-align:right}"
                 "img{max-width:100%}code,pre{background:#f4f4f4}")
        return ("<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>"
                + html.escape(title) + "</title><style>" + style + "</style></head><body>\n"
                + "\n".join(body) + "\n</body></html>\n")


def _cell(v, fmt: str | None) -> str:
    if isinstance(v, (float, np.floating)) and not np.isfinite(v):
        return "–"
    if fmt is None:
        return str(v)
    if fmt == "{:d}":
        return fmt.format(int(v))
    return fmt.format(float(v))


def _md_table(df: pd.DataFrame, formats: dict) -> str:
    head = "| " + " | ".join(df.columns) + " |"
    rule = "|" + "|".join("---" for _ in df.columns) + "|"
    rows = ["| " + " | ".join(_cell(r[c], formats.get(c)) for c in df.columns) + " |"
            for _, r in df.iterrows()]
    return "\n".join([head, rule] + rows)


def _html_table(df: pd.DataFrame, formats: dict) -> str:
    head = "".join(f"<th>{html.escape(str(c))}</th>" for c in df.columns)
    rows = "".join("<tr>" + "".join(f"<td>{html.escape(_cell(r[c], formats.get(c)))}</td>"
                                    for c in df.columns) + "</tr>" for _, r in df.iterrows())
    return f"<table><thead><tr>{head}</tr></thead><tbody>{rows}</tbody></table>"


def _inline_html(text: str) -> str:
    """Escape, then render the two markdown spans the page uses: `code` and *emphasis*
    (outside code)."""
    import re
    parts = html.escape(text).split("`")
    return "".join(f"<code>{p}</code>" if i % 2 else
                   re.sub(r"\*([^*\s](?:[^*]*[^*\s])?)\*", r"<em>\1</em>", p)
                   for i, p in enumerate(parts))


def inputs_text(recorded, flown=None) -> str:
    """The page's warning, where an input file the sweep read has changed since (the first
    command would then not give these tables again); empty where every input is as swept.
    ``flown``: the plans the runs flew (the ``flightplan`` column), so that a plan file a
    folder recorded but no run read (an older sweep recorded the base scenario's plan
    too) is not counted."""
    changed = changed_inputs(recorded)
    if flown is not None:
        flown = {str(p) for p in flown}
        changed = {k: v for k, v in changed.items()
                   if not k.endswith(".waypoints") or Path(k).stem in flown}
    if not changed:
        return ""
    names = ", ".join(f"`{k}` ({why})" for k, why in sorted(changed.items()))
    return (f" Since the sweep, its input {names} differs from the file in this checkout "
            "(SHA-256 recorded in `study.json`): the tables are those of the inputs as swept, "
            "and the first command would now give other runs.")


def software_text(timing: dict) -> str:
    """The page's Software line: the versions the sweep recorded in ``timing.json`` (one
    line per distinct set, if a resumed study ran under several), else this environment's,
    said so."""
    from .. import provenance
    seen = []
    for sess in timing.get("sessions") or []:
        v = sess.get("software")
        if isinstance(v, dict) and v and v not in seen:
            seen.append(v)
    if not seen:
        return (f"Software: {provenance.software_line(provenance.software())} (the "
                "environment that drew this page; the sweep recorded none).")
    if len(seen) == 1:
        return f"Software: {provenance.software_line(seen[0])}."
    return "Software, per sweep session: " + "; ".join(
        provenance.software_line(v) for v in seen) + "."


def _items(names) -> str:
    """`a`; `a` and `b`; `a`, `b` and `c`."""
    names = [f"`{n}`" for n in names]
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]


def _span(lo: float, hi: float, fmt: str = "{:.0f}") -> str:
    """``lo-hi``, or the one value where both print alike."""
    a, b = fmt.format(lo), fmt.format(hi)
    return a if a == b else f"{a}-{b}"


def _config(row, keys: list[str]) -> str:
    """A configuration in words: its values, the plan as ``on `plan```."""
    parts = []
    for k in keys:
        v = row[k]
        if k == "flightplan":
            continue
        parts.append(f"{k} = {v:g}" if isinstance(v, (int, float, np.floating, np.integer))
                     and not isinstance(v, bool) else f"`{v}`")
    if "flightplan" in keys:
        parts.append(f"on `{row['flightplan']}`")
    head = ", ".join(parts[:-1] if "flightplan" in keys else parts)
    tail = parts[-1] if "flightplan" in keys else ""
    return " ".join(x for x in (head, tail) if x) or "all runs"


def _scheme_sentence(runs: pd.DataFrame, keys: list[str] | None = None) -> str | None:
    """ISJC against the separate baseline over MSE_max (the paper's Fig. 4 claim), with
    the regime of the largest and of the smallest paired difference."""
    if not {"scheme", "mse_max"} <= set(runs.columns) or runs["scheme"].nunique() < 2:
        return None
    tab = scheme_curves(runs)
    if not {"isjc", "separate"} <= set(tab.columns) or len(tab) < 2:
        return None
    other = [k for k in (keys or []) if k not in ("mse_max", "scheme")
             and runs[k].nunique() > 1]
    if not (runs["avg_secure_true"].astype(float) > 0).any():
        return (f"Neither scheme securely served anybody at any of the {len(tab)} MSE_max "
                f"values ({tab.index.min():g} to {tab.index.max():g}), so the two cannot be "
                "told apart.")
    more = int((tab["isjc"] > tab["separate"]).sum())
    best = float(tab["isjc"].idxmax())
    lo, hi = tab.index.min(), tab.index.max()
    text = (f"The proposed scheme securely serves more users per slot than the separate-"
            f"sensing baseline at {more} of {len(tab)} MSE_max values (from "
            f"{tab.loc[lo, 'isjc']:.2f} against {tab.loc[lo, 'separate']:.2f} at MSE_max = "
            f"{lo:g} to {tab.loc[hi, 'isjc']:.2f} against {tab.loc[hi, 'separate']:.2f} at "
            f"{hi:g}")
    text += (f"; means over the runs of every {_items(other)})" if other else ")")
    text += f"; its curve is highest at MSE_max = {best:g}."
    if other:
        d = scheme_curves(runs, other)
        d = (d["isjc"] - d["separate"]).dropna()
        if len(d):
            kmax, kmin = d.idxmax(), d.idxmin()
            name = [*other, "mse_max"]
            cfg = lambda k: ", ".join(f"{n} = {v:g}" if isinstance(v, (int, float)) else
                                      f"{n} `{v}`" for n, v in zip(name, k))
            text += (f" Per configuration the difference ranges from {d.min():+.2f} "
                     f"({cfg(kmin)}) to {d.max():+.2f} ({cfg(kmax)}).")
    return text



def _cost_sentence(cost: pd.DataFrame, slots: pd.DataFrame, iuav) -> str:
    """The paired difference of each plan against ``straight``, in one sentence."""
    worst = cost.loc[cost["secure loss"].idxmax()]
    best = cost.loc[cost["secure loss"].idxmin()]
    if worst["secure loss"] < 0 and "flightplan" in slots:
        rng = median_ranges(slots, iuav)
        others = rng.drop(REFERENCE_PLAN, errors="ignore")
        if len(cost) == 1:
            head = (f"`{best['flightplan']}` securely served {-best['secure loss']:.2f} more "
                    f"users per slot than `{REFERENCE_PLAN}`")
        else:
            head = (f"Every plan securely served more users per slot than `{REFERENCE_PLAN}` "
                    f"(from {-worst['secure loss']:.2f} more on `{worst['flightplan']}` to "
                    f"{-best['secure loss']:.2f} more on `{best['flightplan']}`)")
        return (head + f", because `{REFERENCE_PLAN}` flies farther from the I-UAV (median "
                f"range {rng.get(REFERENCE_PLAN, float('nan')):.0f} m against "
                f"{_span(others.min(), others.max())} m): at this geometry the served users "
                "measure range, not model mismatch.")
    text = (f"Against the constant-velocity reference `{REFERENCE_PLAN}`, "
            f"`{worst['flightplan']}` costs the most: "
            if len(cost) > 1 else f"Against `{REFERENCE_PLAN}`, `{worst['flightplan']}` costs ")
    text += (f"{worst['secure loss']:.3f} ± {worst['95 % half-width']:.3f} securely "
             f"served users per slot (95 % interval over {int(worst['pairs'])} paired runs)")
    if len(cost) > 1:
        text += (f", and `{best['flightplan']}` the least "
                 f"({best['secure loss']:.3f} ± {best['95 % half-width']:.3f})")
    return text + "."


def _compare_sentence(runs: pd.DataFrame, table: pd.DataFrame, keys: list[str],
                      axes) -> str | None:
    """The compared configurations (tracker model first, :func:`plots.split_keys`) side
    by side: means over runs of outage, ball exits and securely served users, and the
    configuration (plan included) with the largest outage and the most ball exits."""
    from .. import plots
    if "model" not in runs or runs["model"].nunique() < 2:
        return None
    drawn, averaged = plots.split_keys(runs, axes, skip=("flightplan", "mse_max", "family",
                                                         "intensity_g"))
    met = run_metrics(runs)
    combos = plots._combos(runs, drawn)
    per = []
    for c in combos:
        g = plots._select(met.join(runs[drawn]), drawn, c)
        per.append((plots.combo_label(drawn, c), finite_mean(g["outage"]),
                    finite_mean(g["ball exits"]), finite_mean(g["secure"])))
    dose = {"family", "intensity_g"} <= set(keys) and "family" in runs
    plans = sorted(runs["flightplan"].unique()) if "flightplan" in runs else []
    if dose:
        fams = sorted(runs["family"].unique())
        g = runs["intensity_g"].astype(float)
        where = (f"over the families {_items(fams)} at intensities {g.min():g}-{g.max():g} g"
                 if len(fams) > 1 else f"over `{fams[0]}` at intensities "
                 f"{g.min():g}-{g.max():g} g")
    else:
        where = (f"on `{plans[0]}`" if len(plans) == 1 else f"over {len(plans)} plans")
    avg = f", and over {_items(averaged)}" if averaged else ""
    text = (f"Side by side {where} ({runs['replicate'].nunique()} seeds each; means over "
            f"runs{avg}), true secrecy outage (of the scheduled user-slots), ball exits "
            f"(of the slots) and securely served users per slot, per "
            f"{', '.join(f'`{k}`' for k in drawn)}: "
            + "; ".join(f"`{n}` {o:.2f} %, {b:.1f} %, {s_:.2f}" for n, o, b, s_ in per) + ".")
    by = (["family", "intensity_g"] if dose else
          ["flightplan"] if "flightplan" in keys else [])
    mm = mismatch_costs(runs, by) if by else pd.DataFrame()
    if len(mm):
        col = "mismatch_avg_secure_true"
        per_model = []
        for m, g in mm.groupby("model", sort=True):
            w = g.loc[g[col].idxmax()]
            at = (f"`{w['family']}` at {w['intensity_g']:g} g" if dose
                  else f"on `{w['flightplan']}`")
            per_model.append(f"`{m}` {g[col].mean():+.2f} (largest {w[col]:+.2f} "
                             f"[{w[col + '_lo']:+.2f}, {w[col + '_hi']:+.2f}] {at})")
        over = "families and intensities" if dose else "plans"
        text += (" Mismatch cost (securely served users per slot of `matched` minus the "
                 f"tracker's, paired, mean over {over}; the largest with its 95 % "
                 "interval): " + "; ".join(per_model) + ".")
    t = table[np.isfinite(table["outage"].astype(float))]
    if len(t):
        wo = t.loc[t["outage"].astype(float).idxmax()]
        wb = table.loc[table["outside ball"].astype(float).idxmax()]
        worst = (f"the largest outage is {100 * wo['outage']:.2f} % ({_config(wo, keys)})"
                 if wo["outage"] > 0 else "no configuration leaked")
        text += (f" Per configuration (mean over its seeds) {worst} and the most ball exits "
                 f"are {100 * wb['outside ball']:.1f} % ({_config(wb, keys)}).")
    return text


def _leak_sentence(runs: pd.DataFrame, slots: pd.DataFrame, r_leak: float,
                   keys: list[str] | None = None) -> str:
    """Whether any scheduled user's true leakage exceeded R_Leakage, per scheme (or
    tracker model), with the configuration of the highest true secrecy outage rate (mean
    over its seeds).  A grid over ``system.r_leakage`` compares each slot with its own
    run's bound."""
    groups, varying = leak_check(runs, slots, r_leak, keys)
    parts, broke = [], False
    for c in groups:
        name = c["name"]
        if c["largest"] is None:
            parts.append(f"`{name}` scheduled nobody")
            continue
        if not c["n_slots"]:
            parts.append(f"`{name}`: never (largest {c['largest']:.4f}, a margin of "
                         f"{c['margin']:.4f})")
            continue
        broke = True
        n_slots, n_runs = c["n_slots"], c["n_runs"]
        text = (f"`{name}`: in {n_slots} slot{'s' if n_slots != 1 else ''} of {n_runs} "
                f"run{'s' if n_runs != 1 else ''} (largest {c['largest']:.4g} bit/s/Hz")
        if c["worst_config"] is not None:
            cfg_keys = list(c["worst_config"])
            text += (f"; true secrecy outage rate up to {c['worst_outage']:.4f} per "
                     f"configuration, {_config(c['worst_config'], cfg_keys)}")
        parts.append(text + ")")
    if parts and all(p.endswith("scheduled nobody") for p in parts):
        return ("Nobody was scheduled, so the secrecy guarantee was never put to the test -- "
                + "; ".join(parts) + ".")
    head = ("The secrecy guarantee broke: a" if broke else "The secrecy guarantee held: no")
    what = "its run's R_Leakage" if varying else f"R_Leakage = {r_leak:g} bit/s/Hz"
    return (f"{head} scheduled user's true leakage exceeded {what}"
            f"{' in some slots' if broke else ''} -- " + "; ".join(parts) + ".")


def _ball_sentence(slots: pd.DataFrame) -> str | None:
    b = ball_exits(slots)
    if b is None:
        return None
    text = (f"The true channel error lay outside the allocator's uncertainty ball in "
            f"{100 * b['outside']:.1f} % of the slots")
    per = b["per_plan"]
    if per is not None:
        text += (f" (per plan from {100 * per.min():.1f} % on `{per.idxmin()}` to "
                 f"{100 * per.max():.1f} % on `{per.idxmax()}`)")
    return (text + f"; its largest squared norm was {b['ratio_max']:.2f} × sigma_h^2 (median "
            f"{b['ratio_median']:.3f}).")


def headline(runs: pd.DataFrame, slots: pd.DataFrame, cost: pd.DataFrame, r_leak: float,
             iuav=(0.0, 0.0, 100.0), keys: list[str] | None = None,
             table: pd.DataFrame | None = None, axes=None) -> str:
    """The page's opening sentences, from the tables: what the study compares (tracker
    models side by side; else the plans against ``straight``; else the schemes), then
    the secrecy check and the uncertainty ball."""
    keys = keys or ["flightplan"]
    s = []
    lead = (_compare_sentence(runs, table, keys, axes or keys)
            if table is not None else None)
    if lead:
        s.append(lead)
    elif len(cost):
        s.append(_cost_sentence(cost, slots, iuav))
    else:
        s.append(_scheme_sentence(runs, keys) or _runs_sentence(runs))
    s.append(_leak_sentence(runs, slots, r_leak, keys))
    ball = _ball_sentence(slots)
    if ball:
        s.append(ball)
    return " ".join(s)


def _runs_sentence(runs: pd.DataFrame) -> str:
    """What a study with nothing to compare ran, with its served users' extremes."""
    n = len(runs)
    plans = sorted(runs["flightplan"].unique())
    where = f"on `{plans[0]}`" if len(plans) == 1 else f"on {len(plans)} plans"
    srv = runs["avg_secure_true"].astype(float)
    text = (f"{n} run{'s' if n != 1 else ''} {where}: {srv.mean():.2f} securely served "
            "users per slot on average")
    if n > 1 and f"{srv.min():.2f}" == f"{srv.max():.2f}":
        text += " (every run alike)"
    elif n > 1:
        text += (f" (runs from {srv.min():.2f}, seed {int(runs.loc[srv.idxmin(), 'seed'])}, "
                 f"to {srv.max():.2f}, seed {int(runs.loc[srv.idxmax(), 'seed'])})")
    return text + "."



def _read_timing(path: Path) -> dict:
    """``timing.json`` (the sessions' wall times), or {} with a warning if unreadable."""
    if not path.is_file():
        return {}
    try:
        timing = read_json_object(path)
        sessions = timing.get("sessions", [])
        if not isinstance(sessions, list) or not all(
                isinstance(x, dict) and all(isinstance(x.get(k, 0), (int, float, type(None)))
                                            and not isinstance(x.get(k, 0), bool)
                                            for k in ("wall_s", "workers", "runs_stored"))
                for x in sessions):
            raise InputError("expected a list of sessions with numbers", source=str(path),
                             key="sessions")
        return timing
    except InputError as exc:
        print(f"isjc-cosim: warning: {exc}; the page leaves the wall times out",
              file=sys.stderr)
        return {}


def build_page(study_dir: Path, figures: Path, page_dir: str = "PAGE") -> Page:
    """Read the study folder, write the figures into ``figures``, return the page
    (``page_dir``: the page folder as the command names it).  The page opens with the
    figure that answers the study's question (:func:`_figures_for`)."""
    from .. import plots
    from ..scenario import Scenario
    runs_p, slots_p = study_dir / "runs.parquet", study_dir / "slots.parquet"
    for p in (runs_p, slots_p, study_dir / "study.json"):
        if not p.is_file():
            raise InputError("not a finished study folder (no "
                             f"{p.name}; run `isjc-cosim sweep` first)", source=str(study_dir))
    runs, slots, definition = read_study_tables(study_dir)
    name = definition.get("name", study_dir.name)
    axes = axis_keys(definition.get("axes", {}))
    keys = [k.rsplit(".", 1)[-1] for k in axes]
    keys = [k for k in keys if k in runs.columns] or ["flightplan"]
    base = Scenario()
    r_leak = float(definition.get("base", {}).get("system", {}).get("r_leakage",
                                                                     base.system.r_leakage))
    iuav = definition.get("base", {}).get("geometry", {}).get("iuav_enu",
                                                              base.geometry.iuav_enu)
    timing = _read_timing(study_dir / "timing.json")
    table = config_table(runs, slots, keys)
    cost = against_reference(runs, keys)
    figs, notes = [], {}
    study = _StudyFigures(_figures_for(keys, runs), axes or keys)
    for p in plots.study_figures(study, runs, slots, figures, notes=notes):
        if p.suffix == ".png":
            figs.append(p.stem)
    tested = claims_of(runs, slots, keys, iuav) if "regimes" in study.figures else None
    # a study of trackers or plans leads with them; the claims follow
    compares = "model" in runs and runs["model"].nunique() > 1
    text = (regime_headline(runs, slots, tested, r_leak, keys, iuav)
            if tested and not len(cost) and not compares else
            headline(runs, slots, cost, r_leak, iuav, keys=keys, table=table, axes=axes))
    blocks = [("h1", f"Study `{name}`: results"), ("p", text)]
    if figs:
        blocks.append(("figure", figs[0], notes.get(figs[0], figs[0])))
    if tested:
        blocks += regime_blocks(runs, tested)
    given = definition.get(SWEEP_ARGUMENT)
    blocks += [
              ("h2", "How this page was made"),
              ("code", f"isjc-cosim sweep {given if isinstance(given, str) and given else name}"
                       f" --out {study_dir}{_workers(timing)}\n"
                       f"isjc-cosim report {study_dir} --out {page_dir}"),
              ("p", "The second command alone redraws this page from the study's tables "
                    "(`runs.parquet`, `slots.parquet`, `study.json`, `timing.json`)."
                    + inputs_text(definition.get("inputs"),
                                  runs["flightplan"].unique() if "flightplan" in runs else None)),
              ("p", software_text(timing)),
              ("p", _timing_text(runs, timing)),
              ("h2", "Per configuration"),
              ("p", "Means over runs (served, secure, outage, ANEES) or over slots (the "
                    "rest); turn slots are those with true horizontal acceleration above "
                    f"{plots.MANEUVER_ACCEL_MPS2:g} m/s^2. Units: users per slot, m, m/s, "
                    "W, dB, bit/s/Hz. Each mean over runs carries the digits that its own 95 % "
                    "interval over the row's runs supports."),
              ("table", *ci_cells(runs, table, keys, TABLE_FORMATS))]
    mm = mismatch_costs(runs, [k for k in ("flightplan",) if k in keys]
                              or ["flightplan"]) if "model" in keys else pd.DataFrame()
    if len(mm):
        blocks += [("h2", "Mismatch cost"),
                   ("p", "Per plan and deployable tracker: `matched` minus the tracker, paired "
                         "by seed and every other grid value, mean over the pairs with the "
                         "paired 95 % Student-t interval (securely served users per slot; "
                         "true secrecy outage and ball exits as shares). Sensing cost: "
                         "`genie` minus `matched`, securely served users per slot, paired "
                         "the same way (– without `genie` runs): what knowing the E-UAV's "
                         "state exactly adds to a tracker whose motion model is right."),
                   ("table", _mismatch_table(mm), MISMATCH_FORMATS)]
    if len(cost):
        blocks += [("h2", f"Against `{REFERENCE_PLAN}`"),
                   ("p", "Each plan's loss in securely served users per slot against "
                         f"`{REFERENCE_PLAN}` ({REFERENCE_PLAN} minus plan), paired by the "
                         "other grid values and the replicate; served loss the same for "
                         "scheduled users; position RMSE ratio plan / straight. The plans fly "
                         "at different ranges from the I-UAV, so this difference mixes range "
                         "with maneuver; the mismatch cost above (where the study has "
                         "`matched` runs) does not."),
                   ("table", cost, COST_FORMATS)]
    if "uncertainty_bound" in keys:
        target = float(definition.get("base", {}).get("tracker", {}).get(
            "coverage", base.tracker.coverage))
        ctab = coverage_table(runs, slots, keys)
        pairs = coverage_pairs(ctab, keys)
        blocks += [("h2", "Coverage of the uncertainty ball"),
                   ("p", coverage_sentence(ctab, pairs, target)),
                   ("p", "Coverage: share of the slots with a prediction whose true channel "
                         "error lay inside C3's ball (`inside_bound`), pooled over the runs, "
                         "and its smallest run value; outage: scheduled user-slots whose "
                         "true leakage exceeded R_Leakage over all scheduled user-slots, "
                         "pooled; median sigma_h2 over slots; median inflation: the "
                         "calibrated bound's factor on C_e[n|n-1] (`bound_inflation`)."),
                   ("table", ctab, COVERAGE_FORMATS)]
        if len(pairs):
            blocks += [("h2", "`calibrated` against `mc`"),
                       ("p", "Per plan and model: pooled coverage of each, and calibrated / "
                             "mc ratios of the mean served and securely served users per "
                             "slot and of the median sigma_h^2."),
                       ("table", pairs, PAIR_FORMATS)]
    if len(figs) > 1:
        blocks += [("h2", "More figures")]
        blocks += [("figure", f, notes.get(f, f)) for f in figs[1:]]
    return Page(blocks)


def _mismatch_table(mm: pd.DataFrame) -> pd.DataFrame:
    """The mismatch-cost table from :func:`isjc_cosim.evaluation.costs.mismatch_costs`."""
    return pd.DataFrame({
        "flightplan": mm["flightplan"], "model": mm["model"],
        "pairs": mm["n_pairs"].astype(int),
        "secure": mm["mismatch_avg_secure_true"],
        "secure lo": mm["mismatch_avg_secure_true_lo"],
        "secure hi": mm["mismatch_avg_secure_true_hi"],
        "outage": mm["mismatch_secrecy_outage_rate"],
        "ball exits": mm["mismatch_ball_exit_rate"],
        "sensing secure": mm["sensing_avg_secure_true"],
        "sensing lo": mm["sensing_avg_secure_true_lo"],
        "sensing hi": mm["sensing_avg_secure_true_hi"]})


REGIME_FORMATS = {"optimum": None, "diverged": None, "peak": "{:g}", "margin at": "{:g}", "margin": "{:+.3f}",
                  "margin p": "{:.3f}",
                  "advantage": "{:+.3f}", "adv lo": "{:+.3f}", "adv hi": "{:+.3f}",
                  "adv p": "{:.3f}", "adv at every MSE_max": None,
                  "turn log10 ratio": "{:+.2f}", "turn": None}
ADVANTAGE_FORMATS = {"mse_max": "{:g}", "n": "{:d}", "mean": "{:+.3f}", "lo": "{:+.3f}",
                     "hi": "{:+.3f}", "p": "{:.3f}", "verdict": None}



def regime_headline(runs: pd.DataFrame, slots: pd.DataFrame, tested: dict,
                    r_leak: float, keys: list[str] | None = None,
                    iuav=(0.0, 0.0, 100.0)) -> str:
    """The regimes page's sentences: each claim's verdict, the runs whose tracker
    diverged, ISJC against the baseline with its extremes, then the secrecy check."""
    from ..evaluation import regimes
    rk = tested["keys"]
    reps = runs["replicate"].nunique()
    n_reg = len(tested["table"])
    parts = [f"Over {n_reg} regime{'s' if n_reg != 1 else ''} "
             f"({' x '.join(f'`{k}`' for k in rk)}), {reps} replicates each:" if rk
             else f"Over the study's {reps} replicates:"]
    parts += [f"*{c['claim']}*: {c['verdict']}." for c in tested["claims"].to_dict("records")]
    lost = regimes.diverged_runs(slots, iuav)
    if lost:
        served = runs[runs["run_id"].isin(lost)]["avg_scheduled"].astype(float)
        parts.append(f"The tracker diverged (its position standard deviation above the "
                     f"E-UAV's range in most slots) in {len(lost)} of {len(runs)} runs "
                     f"({served.mean():.2f} users served per slot on average): the turn "
                     "claim cannot be tested there, and the serving claims there compare "
                     "runs that lost the E-UAV.")
    scheme = _scheme_sentence(runs, keys)
    if scheme:
        parts.append(scheme)
    s = " ".join(parts) + " " + _leak_sentence(runs, slots, r_leak, keys)
    ball = _ball_sentence(slots)
    return s + (" " + ball if ball else "")


def regime_blocks(runs: pd.DataFrame, tested: dict) -> list:
    """The claims verdict table and the per-regime tables."""
    rk, claims, table, adv = (tested[k] for k in ("keys", "claims", "table", "advantage"))
    keyfmt = {k: "{:g}" if pd.api.types.is_numeric_dtype(runs[k]) else None for k in rk}
    fmt = keyfmt | REGIME_FORMATS
    fmt |= {c: "{:.3f}" for c in table.columns if c.startswith(("C4 binds", "AN power"))}
    n_rep = runs["replicate"].nunique()
    n_cells = len(table)
    return [
        ("h2", "The paper's four claims"),
        ("p", f"Regimes: the cells of {', '.join(f'`{k}`' for k in rk) or 'the study'}. "
              f"Every comparison is paired by replicate ({n_rep} per cell: the runs of a "
              "replicate share flight and noise), with 95 % Student-t intervals over the "
              "replicates and paired t-tests. A claim holds in a regime when its interval "
              "lies above 0 (for the bound: when no slot after the tracker's convergence "
              "predicts an MSE above MSE_max); regimes where a claim cannot be tested "
              "(fewer than two pairs, or fewer than three MSE_max values for the optimum) "
              "are left out of its count."
              + (f" Each regime is tested at 5 %: over {n_cells} regimes about "
                 f"{0.025 * n_cells:.1f} false 'yes' (one-sided) are expected for a claim "
                 "that holds in none." if n_cells > 1 else "")),
        *([("p", "sigma_b^2 is no separate axis: the measurement variance is c_i / SNR "
                 "with c_i = paper_scale x the crb constants, and the SNR is inversely "
                 "proportional to sigma_b^2, so sensing depends on paper_scale x sigma_b^2 "
                 "only; +10 dB of sigma_b^2 with paper_scale / 10 gives the same run with "
                 "every SNR 10 dB lower (tests/integration/test_regime_axes.py).")]
          if "paper_scale" in rk else []),
        ("table", claims, {"claim": None, "verdict": None, "numbers": None}),
        ("h2", "Per regime"),
        ("p", "optimum: does served users against MSE_max peak inside the range? peak: the "
              "MSE_max of the largest mean; margin: at the interior MSE_max 'margin at', "
              "its served users minus the larger of both ends, mean over replicates, with "
              "the p of its paired t-test (each interior MSE_max tested at 5 % / their "
              "number). advantage: ISJC minus separate served "
              "users, mean over MSE_max per replicate, 95 % interval and p; 'adv at every "
              "MSE_max': significant at each MSE_max. turn: log10 of the mean squared "
              "error over turn slots over the other converged slots. C4 binds: share of "
              "ISJC slots serving somebody where C4 needs more AN power than jamming "
              "alone (`c4_binds`); AN power [W]: mean over ISJC slots."),
        ("table", table, fmt),
        ("h2", "Paired ISJC advantage per MSE_max"),
        ("table", adv, keyfmt | ADVANTAGE_FORMATS),
    ]


@dataclass
class _StudyFigures:
    figures: list
    axes: list


def _figures_for(keys: list[str], runs: pd.DataFrame) -> list[str]:
    """The figures a grid calls for, the one that answers the study's question first:
    dose-response for a grid over maneuver family and intensity, the trackers side by
    side for a grid over ``tracker.model``, per-plan bars for several plans, the regime
    map for a grid over MSE_max, the scheme and a calibration, the paper's Fig. 4 for one
    over MSE_max; then the per-slot maneuver curves of a plan study."""
    out = []
    several = lambda k: k in keys and k in runs and runs[k].nunique() > 1
    if several("family") and several("intensity_g"):
        out.append("dose")
    if out:
        pass                  # a dose study's plans are its generated ones: no plan bars
    elif "flightplan" in runs and several("model"):
        out.append("trackers")
    elif several("flightplan"):
        out.append("plans")
    if "mse_max" in keys and "scheme" in keys:
        out.append("regimes")
    if "mse_max" in keys:
        out.append("fig4")
    if "flightplan" in keys and "dose" not in out:
        out.append("maneuvers")
    return out


def _workers(timing: dict) -> str:
    """The ``--workers`` option of the last sweep session, as given ("" if none was)."""
    sessions = timing.get("sessions") or [{}]
    w = sessions[-1].get("workers")
    return f" --workers {w}" if w else ""


def _timing_text(runs: pd.DataFrame, timing: dict) -> str:
    per = runs["wall_s"].to_numpy(float)
    text = (f"Run time: {len(runs)} runs, median {np.median(per):.1f} s per run, "
            f"{per.sum():.0f} s in all (sum over runs).")
    sessions = timing.get("sessions") or []
    if sessions:
        wall = sum(float(x.get("wall_s", 0.0)) for x in sessions)
        workers = ", ".join(str(x.get("workers") or "default (one per CPU)")
                            for x in sessions)
        text += (f" Sweep wall time {wall:.0f} s ({wall / 60:.1f} min) in "
                 f"{len(sessions)} session(s), workers {workers}.")
    return text


def report_command(args) -> int:
    """``isjc-cosim report STUDY_DIR --out PAGE_DIR``."""
    study_dir = Path(args.study_dir)
    if not study_dir.is_dir():
        raise InputError("not a folder", source=str(study_dir))
    out = args.out
    with staging.staged_result(out, command="report") as stage:
        page = build_page(study_dir, stage / "figures", page_dir=str(out))
        (stage / "index.md").write_text(page.markdown(), encoding="utf-8")
        (stage / "index.html").write_text(page.html(stage / "figures"), encoding="utf-8")
    print(f"wrote {Path(out) / 'index.md'}, index.html, figures/", file=sys.stdout)
    return 0
