"""Waveform-level sensing: validation against the Cramer-Rao bounds, and cost per slot.

``--validate``: sweep the MF output SNR (default -30..+30 dB in 5 dB steps) at a fixed
target of the default scenario's waveform (G_MF = 1e4 samples at B = 20 MHz, 4 x 4
receive UPA; 250 m, 600 Hz, theta = 40 deg, phi = -20 deg, all off the search grids),
``--pairs`` antithetic pairs per point (default 250 = 500 trials), in two search modes:

* ``track``: the gate of the slot loop about a prediction 0.1 cell off the truth with a
  negligible predicted spread, i.e. the floor gate (half a resolution cell per axis);
* ``acquire``: the whole window (0-1000 m, +-50 m/s, the visible half-space).

For each estimate it prints and writes (``--out``, default docs/results/waveform_crb.md
and docs/figures/waveform_crb.png/.svg) the empirical variance over the CRB, the bias
over the standard deviation, the detection rate at P_fa = 1e-3 and the median measured
SNR.  CRBs: c_tau / SNR, c_nu / SNR (the ``crb`` set), 6 / (pi^2 (M^2 - 1) SNR) per
direction cosine, var(theta) = var(u) / cos^2 phi, var(sin phi) = var(u) cot^2 phi (the
horizontal UPA); the Gaussian model's (sin phi) variance cos^2 phi c_phi / SNR is printed
beside it.

``--bench``: cost of one slot's measurement, waveform vs Gaussian in this process
(``RadarSensor.measure`` at a representative geometry), and one 92-slot co-simulation
with ``sensing.measurement = "waveform"`` on tests/data/paper_intercept.tlog (wall time
against the 92 s it spans).  Ends with one line ``waveform_ms=... gaussian_ms=...
ratio=... run_s=... realtime_factor=...``.

``--ml-check``: is the departure at 10 dB the estimator's or the problem's?  Two parts,
``--ml-trials`` trials each at ``--ml-snr`` dB (default 10 and 15):

* ``exact ML``: on the echo in the tracking gate, this estimator against the exact
  gated ML found by Newton ascent from 16 more starts (the gate centre +- a quarter
  cell per axis) as well as from its own estimate;
* ``d-D tone``: the gated ML of a d-dimensional complex tone (N = 8 samples per axis,
  unknown amplitude and phase, the truth 0.1 cell off the gate centre, gate +- half a
  cell, as the tracking gate) for d = 1..4: the same estimation problem with nothing of
  this waveform, CRB 6 / (4 pi^2 (N^2 - 1) SNR) per axis.

``--compare RUN_DIR...``: tracking RMSE and ANEES (all slots and within 400 m), slots with
an EKF update and the median sensing SNR of finished ``isjc-cosim run`` folders.

Run: ``python3 benchmarks/waveform.py --validate [--pairs 250] [--workers 2]``,
``python3 benchmarks/waveform.py --ml-check [--ml-trials 400] [--workers 2]``,
``python3 benchmarks/waveform.py --bench`` and ``... --compare out/w1 out/g1``.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

# one BLAS thread: the spinning OpenBLAS pool costs more than it gives on a shared machine
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]

from isjc_cosim.isjc.physics.echo import (EchoWaveform, Gate, angle_crb,  # noqa: E402
                                  direction_cosine_crb, estimation_trials)
from isjc_cosim.isjc.sensing.measurement import SPEED_OF_LIGHT, SensingConstants  # noqa: E402
from isjc_cosim.isjc.sensing.radar import GATE_FLOOR_CELLS  # noqa: E402
from isjc_cosim.scenario import Scenario  # noqa: E402

TARGET = {"tau": 2 * 250.0 / SPEED_OF_LIGHT, "nu": 600.0,
          "theta": math.radians(40.0), "phi": math.radians(-20.0)}
KEYS = ("tau", "nu", "ux", "uy", "theta", "sin_phi")


def waveform_of(sc: Scenario) -> EchoWaveform:
    s, se = sc.system, sc.sensing
    return EchoWaveform(int(round(s.g_mf)), se.bandwidth_hz, s.rx_array,
                        2 * se.max_range_m / SPEED_OF_LIGHT,
                        2 * se.fc_hz * se.max_speed_mps / SPEED_OF_LIGHT)


def track_gate(wf: EchoWaveform) -> Gate:
    """The slot loop's floor gate (``GATE_FLOOR_CELLS`` per axis) about a prediction
    0.1 cell off the truth in every coordinate."""
    ux = math.cos(TARGET["phi"]) * math.sin(TARGET["theta"])
    uy = math.cos(TARGET["phi"]) * math.cos(TARGET["theta"])
    cell = np.array([1.0 / wf.bw, 1.0 / wf.t_cpi, 2.0 / wf.mx, 2.0 / wf.my])
    return Gate(TARGET["tau"] + 0.1 * cell[0], TARGET["nu"] + 0.1 * cell[1],
                ux + 0.1 * cell[2], uy - 0.1 * cell[3], *(GATE_FLOOR_CELLS * cell))


def crb(sc: Scenario, snr: float) -> dict:
    c = SensingConstants.named("crb", sc)
    mx, my = sc.system.rx_array
    vu = float(direction_cosine_crb(mx, snr))
    ang = angle_crb(TARGET["theta"], TARGET["phi"], vu)
    return {"tau": c.c_tau / snr, "nu": c.c_nu / snr, "ux": vu,
            "uy": float(direction_cosine_crb(my, snr)), "theta": float(ang["theta"]),
            "sin_phi": float(ang["sin_phi"]),
            "sin_phi_gauss": math.cos(TARGET["phi"]) ** 2 * c.c_phi / snr}


def one_point(args):
    snr_db, mode, pairs, seed = args
    sc = Scenario()
    wf = waveform_of(sc)
    rng = np.random.default_rng(np.random.SeedSequence([seed, int(round(10 * snr_db) + 1000),
                                                        0 if mode == "track" else 1]))
    snr = 10 ** (snr_db / 10)
    gate = track_gate(wf) if mode == "track" else None
    t0 = time.perf_counter()
    e = estimation_trials(wf, snr, pairs, rng, gate=gate, pfa=sc.sensing.detection_pfa,
                          **TARGET)
    dt = (time.perf_counter() - t0) / (2 * pairs)
    b = crb(sc, snr)
    row = {"snr_db": snr_db, "mode": mode, "trials": 2 * pairs, "s_per_trial": dt,
           "pd": float(np.mean(e["detected"])),
           "snr_meas_db": float(10 * np.log10(np.median(e["snr"])))}
    for k in KEYS:
        v = float(np.var(e[k], ddof=1))
        row[f"{k}_ratio"] = v / b[k]
        row[f"{k}_bias"] = float(np.mean(e[k]) / math.sqrt(v)) if v > 0 else 0.0
        row[f"{k}_var"] = v
        row[f"{k}_crb"] = b[k]
    row["sin_phi_gauss_crb"] = b["sin_phi_gauss"]
    return row


def table(rows) -> str:
    head = ("| mode | SNR [dB] | trials | P_d | median measured SNR [dB] | "
            + " | ".join(f"var/CRB {k}" for k in KEYS) + " | "
            + " | ".join(f"bias/std {k}" for k in ("tau", "nu", "ux", "uy")) + " |")
    lines = [head, "|" + "---|" * (5 + len(KEYS) + 4)]
    for r in rows:
        lines.append(f"| {r['mode']} | {r['snr_db']:+.0f} | {r['trials']} | {r['pd']:.2f} | "
                     f"{r['snr_meas_db']:.1f} | "
                     + " | ".join(f"{r[k + '_ratio']:.3g}" for k in KEYS) + " | "
                     + " | ".join(f"{r[k + '_bias']:+.3f}" for k in ("tau", "nu", "ux", "uy"))
                     + " |")
    return "\n".join(lines)


def figure(rows, out: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    labels = {"tau": ("delay tau", "s^2"), "nu": ("Doppler nu", "Hz^2"),
              "ux": ("direction cosine u_x", ""), "uy": ("direction cosine u_y", ""),
              "theta": ("azimuth theta", "rad^2"), "sin_phi": ("sin(phi)", "")}
    fig, axes = plt.subplots(2, 3, figsize=(13, 7.5), sharex=True)
    for ax, k in zip(axes.ravel(), KEYS):
        for mode, mk in (("track", "o"), ("acquire", "s")):
            rr = [r for r in rows if r["mode"] == mode]
            if not rr:
                continue
            x = [r["snr_db"] for r in rr]
            ax.semilogy(x, [r[f"{k}_var"] for r in rr], mk + "-", ms=4,
                        label=f"MF, {mode} search")
        rr = sorted({r["snr_db"]: r for r in rows}.values(), key=lambda r: r["snr_db"])
        x = [r["snr_db"] for r in rr]
        ax.semilogy(x, [r[f"{k}_crb"] for r in rr], "k--", label="CRB")
        if k == "sin_phi":
            ax.semilogy(x, [r["sin_phi_gauss_crb"] for r in rr], "k:",
                        label="Gaussian model cos^2(phi) c_phi/SNR")
        ax.set_title(labels[k][0])
        ax.set_ylabel(f"variance [{labels[k][1]}]" if labels[k][1] else "variance")
        ax.grid(True, which="both", alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("MF output SNR, eq. (7) [dB]")
    axes[0, 0].legend(fontsize=8)
    axes[1, 2].legend(fontsize=8)
    fig.suptitle("Matched filter on the waveform-level echo vs the Cramer-Rao bound "
                 "(G_MF = 1e4, B = 20 MHz, 4x4 UPA)")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out.with_suffix(".png"), dpi=120)
    fig.savefig(out.with_suffix(".svg"))
    plt.close(fig)


def validate(args) -> None:
    snrs = ([float(v) for v in args.snr_list.split(",")] if args.snr_list else
            [float(v) for v in np.arange(args.snr_min, args.snr_max + 1e-9, args.snr_step)])
    def pairs(s, m):
        if m == "acquire":
            return args.acquire_pairs
        return args.pairs if s >= args.low_below else args.low_pairs
    jobs = [(s, m, pairs(s, m), args.seed) for m in ("track", "acquire") for s in snrs]
    order = sorted(range(len(jobs)), key=lambda i: -jobs[i][2])
    t0 = time.perf_counter()
    rows = []
    with ProcessPoolExecutor(max(1, args.workers)) as ex:
        futs = {i: ex.submit(one_point, jobs[i]) for i in order}
        for i in range(len(jobs)):
            r = futs[i].result()
            rows.append(r)
            print(table([r]).splitlines()[-1], flush=True)
    txt = table(rows)
    print(txt)
    print(f"# {sum(r['trials'] for r in rows)} trials in {time.perf_counter() - t0:.0f} s")
    md = Path(args.out_table)
    md.parent.mkdir(parents=True, exist_ok=True)
    md.write_text(f"<!-- written by: python3 benchmarks/waveform.py {' '.join(sys.argv[1:])} -->\n"
                  + txt + "\n")
    figure(rows, Path(args.out_figure))


def bench(args) -> None:
    from isjc_cosim.engine.sources import read_source
    from isjc_cosim.cosim import simulate
    from isjc_cosim.isjc.physics.array import angles, upa_steering
    from isjc_cosim.isjc.sensing.radar import RadarSensor
    sc_g = Scenario().replace(**{"sensing.parameter_set": "crb"})
    sc_w = sc_g.replace(**{"sensing.measurement": "waveform"})
    x = np.array([120.0, 90.0, 70.0, -15.0, 10.0, 1.0])
    prior = (x + np.array([3.0, -2.0, 1.0, 1.0, 1.0, 0.0]), np.diag([25.0] * 3 + [4.0] * 3))
    th, ph, _ = angles(np.asarray(sc_g.geometry.iuav_enu), x[:3])
    w = upa_steering(th, ph, *sc_g.system.tx_array) / 4.0
    out = {}
    for name, sc in (("gaussian", sc_g), ("waveform", sc_w)):
        sen = RadarSensor(sc)
        rng = np.random.default_rng(1)
        n = 2000 if name == "gaussian" else args.reps
        sen.measure(x, w, rng, prior=prior)
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(n):
            sen.measure(x, w, rng, prior=prior)
        out[name] = (time.perf_counter() - t0) / n
        out[name + "_cpu"] = (time.process_time() - c0) / n
        print(f"{name:9s} measurement: {out[name] * 1e3:8.3f} ms per slot wall, "
              f"{out[name + '_cpu'] * 1e3:8.3f} ms CPU ({n} calls)")
    ratio = out["waveform"] / out["gaussian"]
    print(f"ratio waveform / gaussian: {ratio:.0f}")
    track = read_source(ROOT / "tests/data/paper_intercept.tlog", sc_w)
    t0, c0 = time.perf_counter(), time.process_time()
    simulate(sc_w, track, n_slots=92)
    run_s, run_cpu = time.perf_counter() - t0, time.process_time() - c0
    span = 92 * sc_w.system.slot_s
    print(f"92-slot run with measurement = 'waveform' (crb constants): {run_s:.1f} s wall "
          f"({run_cpu:.1f} s CPU) for {span:.0f} s of flight: {run_s / span:.2f} x real time")
    print(f"waveform_ms={out['waveform'] * 1e3:.1f} gaussian_ms={out['gaussian'] * 1e3:.3f} "
          f"ratio={ratio:.0f} cpu_ratio={out['waveform_cpu'] / out['gaussian_cpu']:.0f} "
          f"run_s={run_s:.1f} run_cpu_s={run_cpu:.1f} realtime_factor={run_s / span:.2f}")


def _exact_ml_point(args):
    """Errors (in cells) of this estimator and of the multi-start gated ML, one SNR."""
    snr_db, pairs, seed = args
    sc = Scenario()
    wf = waveform_of(sc)
    gate = track_gate(wf)
    snr = 10 ** (snr_db / 10)
    rng = np.random.default_rng(np.random.SeedSequence([seed, int(round(10 * snr_db)), 7]))
    from isjc_cosim.isjc.physics.array import direction_cosines, upa_steering
    truth = np.array([TARGET["tau"] * wf.bw, TARGET["nu"] * wf.t_cpi,
                      *direction_cosines(TARGET["theta"], TARGET["phi"])])
    a = upa_steering(TARGET["theta"], TARGET["phi"], wf.mx, wf.my)
    amp = math.sqrt(snr / (wf.m_r * wf.n))
    lo, hi = wf._box(gate)
    centre, quarter = 0.5 * (lo + hi), 0.25 * (hi - lo)
    starts = centre + quarter * np.array(np.meshgrid(*[[-1.0, 1.0]] * 4,
                                                     indexing="ij")).reshape(4, -1).T
    step_max = np.array([0.5, 0.5, 1.0 / wf.mx, 1.0 / wf.my])
    ours, best, moved = [], [], 0
    for _ in range(pairs):
        spec = wf.an_spectrum(rng)
        x = wf.delayed(spec, TARGET["tau"])[0] * np.exp(2j * np.pi * TARGET["nu"] * wf.t)
        sig = np.outer(amp * a, x)
        noise = rng.standard_normal((2, wf.m_r, wf.n))
        v = math.sqrt(0.5) * (noise[0] + 1j * noise[1])
        for sgn in (1.0, -1.0):
            r = sig + sgn * v
            est = wf.estimate(r, spec, gate, 1.0)
            p1 = np.array([est.tau * wf.bw, est.nu * wf.t_cpi, est.ux, est.uy])
            rs = np.vstack([r.real, r.imag])
            noise_lvl = float(np.mean(r.real ** 2 + r.imag ** 2)) * wf.m_r
            f_best, p_best = abs(wf._terms(rs, spec, p1)[0]) ** 2, p1
            for s0 in starts:
                p, f, _ = wf.refine(rs, spec, s0, step_max, noise_lvl, lo, hi)
                if f > f_best * (1.0 + 1e-9):
                    f_best, p_best = f, p
            moved += int(p_best is not p1)
            ours.append(p1 - truth)
            best.append(p_best - truth)
    return snr_db, np.array(ours), np.array(best), moved


def _tone_point(args):
    """Gated ML errors of a d-D tone with unknown amplitude and phase, one (d, SNR)."""
    from scipy.optimize import minimize
    d, snr_db, trials, seed = args
    n_ax = 8
    k = np.arange(n_ax) - (n_ax - 1) / 2.0
    rng = np.random.default_rng(np.random.SeedSequence([seed, d, int(round(10 * snr_db))]))
    snr = 10 ** (snr_db / 10)
    f0 = np.full(d, 0.1 / n_ax)                       # 0.1 cell off the gate centre
    box = [(-0.5 / n_ax, 0.5 / n_ax)] * d
    grid = np.array(np.meshgrid(*[np.linspace(-0.5 / n_ax, 0.5 / n_ax, 5)] * d,
                                indexing="ij")).reshape(d, -1).T

    def chi(y, f):
        for i in range(d):
            y = np.tensordot(np.exp(-2j * np.pi * f[i] * k), y, axes=([0], [0]))
        return y

    sig = np.ones([n_ax] * d, complex)
    for i in range(d):
        shape = [1] * d
        shape[i] = n_ax
        sig = sig * np.exp(2j * np.pi * f0[i] * k).reshape(shape)
    amp = math.sqrt(snr / n_ax ** d)
    err = []
    for _ in range(trials):
        y = amp * sig * np.exp(2j * np.pi * rng.uniform()) + (
            rng.standard_normal(sig.shape) + 1j * rng.standard_normal(sig.shape)) / math.sqrt(2)
        cost = lambda f: -abs(chi(y, f)) ** 2             # noqa: E731
        p0 = min(grid, key=cost)
        res = minimize(cost, p0, method="L-BFGS-B", bounds=box,
                       options={"ftol": 1e-15, "gtol": 1e-13})
        err.append(res.x - f0)
    err = np.array(err)
    crb_f = 6.0 / (4.0 * math.pi ** 2 * snr * (n_ax ** 2 - 1))
    return d, snr_db, np.var(err, axis=0, ddof=1) / crb_f, err.mean(0) / err.std(0, ddof=1)


def ml_check(args) -> None:
    snrs = [float(v) for v in args.ml_snr.split(",")]
    cell_crb = lambda snr: np.array([  # noqa: E731  CRB in cells (1/B, 1/T, u)
        3.0 / (2.0 * math.pi ** 2), 6.0 / (4.0 * math.pi ** 2),
        6.0 / (math.pi ** 2 * 15.0), 6.0 / (math.pi ** 2 * 15.0)]) / snr
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max(1, args.workers)) as ex:
        tones = [ex.submit(_tone_point, (d, s, args.ml_trials, args.seed))
                 for d in (1, 2, 3, 4) for s in snrs]
        echoes = [ex.submit(_exact_ml_point, (s, args.ml_trials // 2, args.seed))
                  for s in snrs]
        print("| estimator | SNR [dB] | trials | var/CRB tau | var/CRB nu | var/CRB ux "
              "| var/CRB uy | max \|bias\|/std |")
        print("|---|---|---|---|---|---|---|---|")
        for f in echoes:
            snr_db, ours, best, moved = f.result()
            crb_c = cell_crb(10 ** (snr_db / 10))
            for name, e in (("this MF", ours), (f"exact gated ML ({moved} moved)", best)):
                v = np.var(e, axis=0, ddof=1) / crb_c
                b = np.max(np.abs(e.mean(0) / e.std(0, ddof=1)))
                print(f"| {name} | {snr_db:+.0f} | {len(e)} | "
                      + " | ".join(f"{x:.2f}" for x in v) + f" | {b:.3f} |", flush=True)
        print("\n| d-D tone, gated ML | SNR [dB] | trials | var/CRB per axis | mean | "
              "max \|bias\|/std |")
        print("|---|---|---|---|---|---|")
        for f in tones:
            d, snr_db, v, b = f.result()
            print(f"| d = {d} | {snr_db:+.0f} | {args.ml_trials} | "
                  + ", ".join(f"{x:.2f}" for x in v)
                  + f" | {float(np.mean(v)):.2f} | {float(np.max(np.abs(b))):.3f} |", flush=True)
    print(f"# {time.perf_counter() - t0:.0f} s")


def compare(dirs) -> None:
    """Tracking RMSE, ANEES and the share of slots with an EKF update, per run folder."""
    import json

    import pandas as pd
    print("| run | plan | slots | pos RMSE [m] | vel RMSE [m/s] | ANEES | pos RMSE <= 400 m [m] "
          "| ANEES <= 400 m | slots updated | median SNR [dB] |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for d in dirs:
        d = Path(d)
        summ = json.loads((d / "summary.json").read_text())
        sl = pd.read_parquet(d / "slots.parquet")
        rng = np.sqrt(sl.true_x ** 2 + sl.true_y ** 2 + (sl.true_z - 100.0) ** 2)
        near = sl[rng <= 400.0]
        pos_err = (sl.est_x - sl.true_x) ** 2 + (sl.est_y - sl.true_y) ** 2 \
            + (sl.est_z - sl.true_z) ** 2
        near_rmse = math.sqrt(float(pos_err[rng <= 400.0].mean())) if len(near) else math.nan
        print(f"| {d.name} | {sl.flightplan.iloc[0]} | {len(sl)} | {summ['pos_rmse_m']:.3g} | "
              f"{summ['vel_rmse_mps']:.3g} | {summ['anees']:.3g} | {near_rmse:.3g} | "
              f"{float(near.nees.mean()):.3g} | {int(sl.nis.notna().sum())} | "
              f"{float(np.median(sl.sensing_snr_db)):.1f} |")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--validate", action="store_true")
    ap.add_argument("--bench", action="store_true")
    ap.add_argument("--ml-check", action="store_true")
    ap.add_argument("--ml-trials", type=int, default=400,
                    help="trials per point of --ml-check")
    ap.add_argument("--ml-snr", default="10,15", help="comma-separated SNRs of --ml-check")
    ap.add_argument("--compare", nargs="+", metavar="RUN_DIR",
                    help="tabulate tracking error of finished runs (isjc-cosim run --out)")
    ap.add_argument("--pairs", type=int, default=250, help="antithetic pairs per point, track")
    ap.add_argument("--low-pairs", type=int, default=250,
                    help="antithetic pairs per track point below --low-below dB")
    ap.add_argument("--low-below", type=float, default=-math.inf)
    ap.add_argument("--acquire-pairs", type=int, default=100,
                    help="antithetic pairs per point, acquisition search")
    ap.add_argument("--snr-min", type=float, default=-30.0)
    ap.add_argument("--snr-max", type=float, default=30.0)
    ap.add_argument("--snr-step", type=float, default=5.0)
    ap.add_argument("--snr-list", default=None,
                    help="comma-separated SNRs [dB] instead of the range")
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--reps", type=int, default=30, help="waveform measurements timed")
    ap.add_argument("--out-table", default=str(ROOT / "docs/results/waveform_crb.md"))
    ap.add_argument("--out-figure", default=str(ROOT / "docs/figures/waveform_crb"))
    args = ap.parse_args(argv)
    if not (args.validate or args.bench or args.compare or args.ml_check):
        ap.error("give --validate, --bench, --ml-check or --compare")
    if args.compare:
        compare(args.compare)
    if args.validate:
        validate(args)
    if args.bench:
        bench(args)
    if args.ml_check:
        ml_check(args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
