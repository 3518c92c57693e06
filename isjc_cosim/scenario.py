"""Scenario model: typed sections, TOML loading and validation.

Defaults are the paper's Section 5 values (K=10, delta=1 s, N=92, p_max=30 dBm,
R_min=5 bit/s/Hz, R_Leakage=0.01 bit/s/Hz, G_MF=1e4, sigma_e^2=sigma_k^2=-99 dBm,
sigma_b^2=-50 dBm, beta_0^2=-50 dB, vartheta_e=0.1 m^2, 4x4 UPAs).  Every value the
paper leaves open has its default documented in ``docs/calibration.md``.

A scenario file is TOML with the sections below; every key is optional.  An unknown
section or key, a wrong type or a value out of range raises :class:`InputError`
naming the file and the dotted key.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import stat
import tomllib
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .errors import InputError
from .frames import LocalFrame


#: longest flight (and truth span) one run may ask for: N * delta <= this [s]
MAX_FLIGHT_S = 3600.0
#: largest slot count of one run (system.n_slots, --slots, a tlog read without --slots)
MAX_SLOTS = 10_000
#: longest slot: the constant-velocity model predicts one slot ahead, and at the E-UAV's
#: speeds (<= 100 m/s) 10 s already moves it 1 km between beams [s]
MAX_SLOT_S = 10.0
#: horizontal reach of the scenario about its origin (positions, plans) [m]
MAX_RANGE_M = 100e3
#: ceiling: highest altitude above the origin's ground level of any position, I-UAV or
#: plan row (small UAVs fly below 5 km; 10 km leaves room for any airliner-class model) [m]
MAX_ALT_M = 10e3
#: airspeed envelope any plan or scenario may ask for (an aircraft may narrow it) [m/s]
MIN_SPEED_MPS, MAX_SPEED_MPS = 5.0, 100.0
#: largest scenario or study file read [bytes]
MAX_TOML_BYTES = 4 << 20
#: seeds are non-negative 63-bit integers (numpy's SeedSequence and JSBSim take them)
MAX_SEED = 2**63 - 1


def _f(default, *, lo=None, hi=None, lo_open=False, choices=None, unit=None, doc="",
       seeded=True, parse=None):
    """A dataclass field with validation metadata.

    ``lo``/``hi`` bound every number of the value (each entry of a list); a tuple gives
    one bound per column (per entry of a vector, per column of a list of rows).
    ``unit`` ("" for a dimensionless number) is shown in errors and in the bound text
    appended to ``doc``.  ``seeded=False`` marks a key added after the studies' run
    seeds were fixed: it enters a run's seed only when set away from its default
    (:func:`unseeded_defaults`), so adding it re-seeds no published run.  ``parse`` is a
    string key's syntax check, ``parse(value, key)`` raising :class:`InputError`; the key
    keeps the text as written.
    """
    text = doc
    if unit is not None and (lo is not None or hi is not None):
        doc = f"{doc}; {bounds_text(lo, hi, lo_open, unit)}" if doc else bounds_text(lo, hi, lo_open, unit)
    # "text": the field's own words, without the bounds (docs/parameters.md has a column)
    meta = {"lo": lo, "hi": hi, "lo_open": lo_open, "choices": choices, "unit": unit, "doc": doc,
            "text": text, "seeded": seeded, "parse": parse}
    if isinstance(default, (list, tuple, dict)):
        return field(default_factory=lambda d=default: typing.cast(Any, type(d))(d), metadata=meta)
    return field(default=default, metadata=meta)


def bounds_text(lo, hi, lo_open, unit) -> str:
    """``"in (0, 1e+04] m^2"`` style text of a field's bounds."""
    def num(x):
        return str(x) if isinstance(x, int) else f"{x:g}"

    def g(b):
        return "(" + ", ".join(map(num, b)) + ")" if isinstance(b, tuple) else num(b)
    left = "-inf" if lo is None else g(lo)
    right = "inf" if hi is None else g(hi)
    u = f" {unit}" if unit else ""
    return f"in {'(' if lo_open or lo is None else '['}{left}, {right}{')' if hi is None else ']'}{u}"


def db_to_lin(db: float) -> float:
    return 10.0 ** (db / 10.0)


def dbm_to_w(dbm: float) -> float:
    return 10.0 ** ((dbm - 30.0) / 10.0)


@dataclass
class SystemParams:
    """Link budget and QoS (paper Section 5)."""

    n_users: int = _f(10, lo=1, hi=64, unit="", doc="K, number of ground users")
    slot_s: float = _f(1.0, lo=1e-3, hi=MAX_SLOT_S, unit="s", doc="delta, slot duration [s]")
    n_slots: int = _f(92, lo=2, hi=MAX_SLOTS, unit="", doc="N, number of slots (slot 1 initialises the tracker)")
    p_max_dbm: float = _f(30.0, lo=-30.0, hi=60.0, unit="dBm", doc="p_max [dBm]")
    r_min: float = _f(5.0, lo=0.0, lo_open=True, hi=50.0, unit="bit/s/Hz", doc="R_min [bit/s/Hz]")
    r_leakage: float = _f(0.01, lo=0.0, lo_open=True, hi=50.0, unit="bit/s/Hz", doc="R_Leakage [bit/s/Hz]")
    g_mf: float = _f(1e4, lo=1.0, hi=1e9, unit="", doc="G_MF, matched-filter gain (linear)")
    sigma_k_dbm: float = _f(-99.0, lo=-200.0, hi=30.0, unit="dBm", doc="sigma_k^2, GU noise power [dBm]")
    sigma_e_dbm: float = _f(-99.0, lo=-200.0, hi=30.0, unit="dBm", doc="sigma_e^2, E-UAV noise power [dBm]")
    sigma_b_dbm: float = _f(-50.0, lo=-200.0, hi=30.0, unit="dBm", doc="sigma_b^2, I-UAV echo noise + residual SI [dBm]")
    beta0_sq_db: float = _f(-50.0, lo=-200.0, hi=0.0, unit="dB", doc="beta_0^2, channel gain at 1 m [dB]")
    rcs_m2: float = _f(0.1, lo=0.0, lo_open=True, hi=1e4, unit="m^2", doc="vartheta_e, E-UAV radar cross-section [m^2]")
    tx_array: list = _f([4, 4], lo=1, hi=32, unit="elements", doc="(M_b^tx, M_b^ty) transmit UPA rows, columns")
    rx_array: list = _f([4, 4], lo=2, hi=32, unit="elements", doc="(M_b^rx, M_b^ry) receive UPA rows, columns (>= 2: the angle CRB)")
    eve_array: list = _f([4, 4], lo=1, hi=32, unit="elements", doc="(M_e^x, M_e^y) E-UAV UPA; M_e = product is the MRC gain")

    @property
    def p_max_w(self) -> float:
        return dbm_to_w(self.p_max_dbm)

    @property
    def sigma_k2_w(self) -> float:
        return dbm_to_w(self.sigma_k_dbm)

    @property
    def sigma_e2_w(self) -> float:
        return dbm_to_w(self.sigma_e_dbm)

    @property
    def sigma_b2_w(self) -> float:
        return dbm_to_w(self.sigma_b_dbm)

    @property
    def beta0(self) -> float:
        return math.sqrt(db_to_lin(self.beta0_sq_db))

    @property
    def m_e(self) -> int:
        return int(self.eve_array[0] * self.eve_array[1])


@dataclass
class GeometryParams:
    """Positions in local ENU metres about the scenario origin (z up)."""

    origin_lat_deg: float = _f(49.5730, lo=-90.0, hi=90.0, unit="deg", doc="scenario origin latitude (WGS-84)")
    origin_lon_deg: float = _f(11.0270, lo=-180.0, hi=180.0, unit="deg", doc="scenario origin longitude")
    origin_alt_m: float = _f(280.0, lo=-500.0, hi=9000.0, unit="m", doc="scenario origin altitude above MSL [m] (ground level)")
    iuav_enu: list = _f([0.0, 0.0, 100.0], lo=(-MAX_RANGE_M, -MAX_RANGE_M, 0.0), hi=(MAX_RANGE_M, MAX_RANGE_M, MAX_ALT_M), lo_open=True, unit="m", doc="q_b, hovering I-UAV position [m], z above ground")
    users_en: list = _f([
        [120.0, 60.0], [160.0, -40.0], [90.0, -140.0], [-30.0, -170.0], [-140.0, -110.0],
        [-180.0, 20.0], [-120.0, 130.0], [0.0, 170.0], [80.0, 150.0], [200.0, 100.0],
    ], lo=-MAX_RANGE_M, hi=MAX_RANGE_M, unit="m", doc="q_k = [x_k, y_k, 0], ground-user positions [m]; K rows")
    keepout_m: float = _f(10.0, lo=0.0, hi=1e3, unit="m", seeded=False,
                          doc="keep-out radius about the I-UAV: an E-UAV truth inside it is refused [m]")

    def frame(self) -> LocalFrame:
        """The local ENU frame about the scenario origin."""
        return LocalFrame(self.origin_lat_deg, self.origin_lon_deg, self.origin_alt_m)


@dataclass
class SensingParams:
    """Measurement model: sigma_i^2 = c_i / SNR (paper Sec. 3.1) or the waveform-level
    echo and matched filter (``measurement = "waveform"``); see calibration.md."""

    parameter_set: str = _f("paper", choices=("paper", "crb"), doc="c_i constants: 'paper' or 'crb'")
    fc_hz: float = _f(5.8e9, lo=1e8, hi=3e11, unit="Hz", doc="f_c, carrier frequency [Hz]")
    bandwidth_hz: float = _f(20e6, lo=1e3, hi=1e10, unit="Hz", doc="waveform bandwidth [Hz] (crb set)")
    paper_scale: float = _f(2e-6, lo=0.0, lo_open=True, hi=1e3, unit="",
                            doc="c_i of the 'paper' set = paper_scale * the 'crb' set (calibrated)")
    measurement: str = _f("gaussian", choices=("gaussian", "waveform"),
                          doc="beta_e[n]: 'gaussian' draw of eq. (9) or 'waveform' echo + matched filter")
    max_range_m: float = _f(1000.0, lo=0.0, lo_open=True, hi=MAX_RANGE_M, unit="m",
                            doc="waveform: delay window of the matched filter [m]")
    max_speed_mps: float = _f(50.0, lo=0.0, lo_open=True, hi=MAX_SPEED_MPS, unit="m/s",
                              doc="waveform: Doppler window, radial speed [m/s]")
    gate_sigma: float = _f(3.0, lo=0.0, lo_open=True, hi=100.0, unit="",
                           doc="waveform: search gate half-width in predicted std (>= 1 resolution cell)")
    detection_pfa: float = _f(1e-3, lo=0.0, hi=1.0, lo_open=True, unit="",
                              doc="waveform: false-alarm probability of the peak test (1: report every peak)")
    max_angle_std_rad: float = _f(0.5, lo=0.0, lo_open=True, hi=10.0, unit="rad",
                                  doc="gaussian: an echo whose angle std sqrt(c_theta / SNR) exceeds "
                                      "this is not detected (eq. 9's small-noise model is void)")


@dataclass
class TrackerParams:
    """E-UAV tracker of paper Sec. 3.3: motion model, filter, process noise (calibration.md)."""

    model: str = _f("cv", choices=("cv", "ct", "ca", "imm", "matched", "genie"),
                    doc="motion model: 'cv' (eq. 10), 'ct' coordinated turn, 'ca' constant "
                        "acceleration, 'imm' interacting multiple model of imm_models; "
                        "analysis oracles, never deployable: 'matched' the cv filter told "
                        "the truth's mean acceleration per slot, 'genie' told the true state")
    filter: str = _f("ukf", choices=("ekf", "iekf", "ukf", "sukf"),
                     doc="'ekf' the paper's EKF, 'iekf' iterated EKF, 'ukf' unscented (default), "
                         "'sukf' unscented with the position as range, azimuth, elevation")
    accel_psd: float = _f(2.0, lo=0.0, lo_open=True, hi=1e4, unit="m^2/s^3",
                          doc="q, white-acceleration PSD of Q_alpha [m^2/s^3]")
    matched_accel_psd: float = _f(0.2, lo=0.0, lo_open=True, hi=1e4, unit="m^2/s^3",
                                  seeded=False,
                                  doc="'matched' and 'genie': white-acceleration PSD left "
                                      "beside the known acceleration [m^2/s^3] (the "
                                      "straight flight's level)")
    init_pos_std_m: float = _f(10.0, lo=0.0, lo_open=True, hi=1e4, unit="m", doc="initial position std [m]")
    init_vel_std_mps: float = _f(30.0, lo=0.0, lo_open=True, hi=1e3, unit="m/s",
                                 doc="initial cross-range velocity std [m/s] (unobserved by nu)")
    iterations: int = _f(3, lo=1, hi=50, unit="", doc="Gauss-Newton steps of the 'iekf' update")
    ukf_kappa: float = _f(1.0, lo=0.0, hi=100.0, unit="",
                          doc="lambda of the unscented sigma points (weight of the centre)")
    ct_accel_psd: float = _f(0.0, lo=0.0, hi=1e4, unit="m^2/s^3", seeded=False,
                             doc="'ct': white-acceleration PSD beside the turn rate [m^2/s^3]; "
                                 "0: accel_psd (set it to give an IMM's ct mode its own)")
    turn_rate_psd: float = _f(1e-3, lo=0.0, lo_open=True, hi=10.0, unit="rad^2/s^3",
                              doc="'ct': turn-rate random-walk PSD [rad^2/s^3]")
    init_turn_rate_std_dps: float = _f(15.0, lo=0.0, lo_open=True, hi=180.0, unit="deg/s",
                                       doc="'ct': prior std of the turn rate [deg/s]")
    jerk_psd: float = _f(1.0, lo=0.0, lo_open=True, hi=1e4, unit="m^2/s^5",
                         doc="'ca': white-jerk PSD [m^2/s^5]")
    init_accel_std_mps2: float = _f(3.0, lo=0.0, lo_open=True, hi=100.0, unit="m/s^2",
                                    doc="'ca': prior std of the acceleration [m/s^2]")
    imm_models: str = _f("cv,ct,ca", choices=("cv,ct", "cv,ca", "cv,ct,ca"),
                         doc="'imm': its modes, comma separated")
    imm_switch_prob: float = _f(0.05, lo=0.0, lo_open=True, hi=0.5, unit="",
                                doc="'imm': probability of leaving a mode per slot")
    adaptive: bool = _f(False, doc="NIS-driven fading factor on the predicted covariance")
    adaptive_window: int = _f(5, lo=1, hi=100, unit="",
                              doc="updates in the fading factor's NIS mean")
    adaptive_max: float = _f(10.0, lo=1.0, hi=1e3, unit="", doc="upper limit of the fading factor")
    uncertainty_bound: str = _f("mc", choices=("mc", "gamma", "calibrated"),
                                doc="sigma_h^2: 'mc' quantile of ||dh_be||^2, the paper's ||gamma^H C||^2, "
                                    "or 'calibrated': 'mc' of the predicted covariance inflated online "
                                    "to hold the true channel in a share 'coverage' of slots")
    coverage: float = _f(0.95, lo=0.5, hi=0.999, unit="", seeded=False,
                         doc="'calibrated': share of slots whose true channel C3's ball must hold")
    calibration_rate: float = _f(1.0, lo=0.0, lo_open=True, hi=10.0, unit="", seeded=False,
                                 doc="'calibrated': step eta of the online conformal level "
                                     "(log-inflation per unit miss)")
    calibration_window: int = _f(1, lo=1, hi=100, unit="", seeded=False,
                                 doc="'calibrated': echoes in the innovation inflation's NIS sum")
    mc_samples: int = _f(200, lo=10, hi=100000, unit="", doc="samples of the 'mc' channel-uncertainty bound")
    mc_quantile: float = _f(0.95, lo=0.5, hi=1.0, unit="", doc="quantile of ||dh_be||^2 the bound covers")
    gamma: list = _f([-2.61083e-06, -4.10159e-06, 1.11497e-06, 7.498e-06, 9.37784e-06, -2.74643e-06], lo=-1.0, hi=1.0, unit="",
                     doc="gamma of sigma_h^2 = ||gamma^H C_e[n|n-1]||^2 (isjc.tracking.calibration.default_gamma)")


@dataclass
class AllocationParams:
    """Per-slot robust allocation (paper Sec. 4)."""

    mse_max: float = _f(14.0, lo=0.0, lo_open=True, hi=1e6, unit="m^2", doc="MSE_max of C4, Tr(C_hat_e) [m^2 + (m/s)^2]")
    scheme: str = _f("isjc", choices=("isjc", "separate"), doc="proposed ISJC or separate-sensing baseline")
    solver: str = _f("clarabel", choices=("clarabel", "scs"), doc="conic solver")
    deadline_s: float = _f(0.0, lo=0.0, hi=MAX_SLOT_S, unit="s", doc="allocation deadline per slot [s]; 0: system.slot_s - deadline_margin_s")
    deadline_margin_s: float = _f(0.2, lo=0.0, hi=MAX_SLOT_S, unit="s", doc="slot time kept for sensing, tracker update and scoring [s]")
    solver_threads: int = _f(1, lo=1, hi=64, unit="", seeded=False, doc="threads of each Clarabel solve (its parallel factorisation sums in a thread-count-dependent order: a large robust model moves at the 1e-5 level with the count; 1 runs a sweep of one worker per core without oversubscribing them)")
    lockstep_iter_s: float = _f(0.03, lo=0.0, lo_open=True, hi=10.0, unit="s", doc="lockstep deadline: calibrated seconds per robust Clarabel iteration")
    warm_start: bool = _f(True, doc="start each slot's de-selection at the previous slot's scheduled count")
    witness: str = _f("zf", choices=("zf", "none"), doc="zf: a verified zero-forcing witness decides feasible sets without the SDR (its beamformers are sent); none: always the SDR")
    baseline_leakage: str = _f("time_scaled", choices=("time_scaled", "per_symbol"), doc="separate baseline's leakage: time_scaled, a slot average over its 1 - rho data share (bound 2^(R_Leakage/(1-rho)) - 1); per_symbol, the bound 2^R_Leakage - 1 while it transmits")


# --------------------------------------------------------------------------- placement syntax
# The syntax of the keys that place a recorded track (eve.anchor, eve.alt, eve.window):
# pure parsing, so a scenario file is checked when it is loaded, whatever the source;
# the reader (:mod:`isjc_cosim.mavlink.placement`) applies the parsed values.

#: altitudes no MAVLink vehicle reaches [m MSL] (below the Dead Sea shore / above
#: stratospheric balloons)
MIN_ALT_MSL_M, MAX_ALT_MSL_M = -1000.0, 50_000.0


@dataclass(frozen=True)
class Anchor:
    """Where a foreign track is placed (``eve.anchor``; :mod:`isjc_cosim.mavlink.placement`)."""

    mode: str = "none"                   # "none", "first-fix", "point"
    point: tuple | None = None           # "point": (lat, lon, alt or None)
    target_enu: tuple | None = None      # "first-fix": (x, y, z or None); None = E-UAV start

    def __str__(self) -> str:
        if self.mode == "point":
            return ",".join(f"{v:.10g}" for v in self.point if v is not None)
        if self.mode == "first-fix" and self.target_enu is not None:
            return "first-fix:" + ",".join(f"{v:g}" for v in self.target_enu if v is not None)
        return self.mode


def _numbers(text: str, what: str, key: str, n_min: int, n_max: int) -> tuple:
    parts = [p.strip() for p in text.split(",")]
    try:
        vals = tuple(float(p) for p in parts)
    except ValueError:
        raise InputError(f"{what}: expected {n_min}..{n_max} numbers separated by commas, "
                         f"got {text!r}", key=key) from None
    if not n_min <= len(vals) <= n_max or not all(map(math.isfinite, vals)):
        raise InputError(f"{what}: expected {n_min}..{n_max} finite numbers, got {text!r}", key=key)
    return vals


def parse_anchor(value, key: str = "--eve-anchor") -> Anchor:
    """``none`` | ``first-fix[:X,Y[,Z]]`` | ``LAT,LON[,ALT]`` -> :class:`Anchor`."""
    if isinstance(value, Anchor):
        return value
    text = str(value).strip()
    low = text.lower()
    if low == "none":
        return Anchor("none")
    if not low:
        raise InputError("expected none, first-fix[:X,Y[,Z]] or LAT,LON[,ALT], got a blank "
                         "value", key=key)
    if low.startswith("first-fix"):
        rest = text[len("first-fix"):]
        if not rest:
            return Anchor("first-fix")
        if not rest.startswith(":"):
            raise InputError(f"expected first-fix or first-fix:X,Y[,Z], got {text!r}", key=key)
        v = _numbers(rest[1:], "first-fix target (ENU metres)", key, 2, 3)
        if math.hypot(v[0], v[1]) > MAX_RANGE_M or (len(v) > 2 and not 0.0 <= v[2] <= MAX_ALT_M):
            raise InputError(f"first-fix target {text[len('first-fix:'):]} outside the scenario "
                             f"(horizontal distance <= {MAX_RANGE_M:g} m, 0 <= Z <= {MAX_ALT_M:g} m)",
                             key=key)
        return Anchor("first-fix", target_enu=(v[0], v[1], v[2] if len(v) > 2 else None))
    v = _numbers(text, "anchor (none, first-fix or LAT,LON[,ALT])", key, 2, 3)
    if not (-90.0 <= v[0] <= 90.0 and -180.0 <= v[1] <= 180.0):
        raise InputError(f"anchor latitude/longitude ({v[0]:g}, {v[1]:g}) out of range", key=key)
    if len(v) > 2 and not MIN_ALT_MSL_M <= v[2] <= MAX_ALT_MSL_M:
        raise InputError(f"anchor altitude {v[2]:g} m outside [{MIN_ALT_MSL_M:g}, "
                         f"{MAX_ALT_MSL_M:g}] m MSL", key=key)
    return Anchor("point", point=(v[0], v[1], v[2] if len(v) > 2 else None))


def parse_alt(value, key: str = "--eve-alt"):
    """``anchor`` | ``home`` | a number DZ [m] -> "anchor", "home" or float DZ."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        dz = float(value)
    else:
        text = str(value).strip().lower()
        if text == "anchor":
            return "anchor"
        if text == "home":
            return "home"
        try:
            dz = float(text)
        except ValueError:
            raise InputError(f"expected anchor, home or a height offset in metres, got "
                             f"{value!r}", key=key) from None
    if not (math.isfinite(dz) and abs(dz) <= 20_000.0):
        raise InputError(f"height offset {dz:g} m must be finite and within +-20 km", key=key)
    return dz


def parse_window(value, key: str = "--eve-window"):
    """``auto`` | ``all`` | ``START:END`` (either side may be empty) -> "auto", "all" or
    (start, end) seconds of the source's clock."""
    if isinstance(value, tuple):
        return value
    text = str(value).strip().lower()
    if text == "auto":
        return "auto"
    if text == "all":
        return "all"
    if ":" not in text:
        raise InputError(f"expected auto, all or START:END (seconds of the source's clock), "
                         f"got {value!r}", key=key)
    a, b = text.split(":", 1)
    try:
        start = float(a) if a.strip() else -math.inf
        end = float(b) if b.strip() else math.inf
    except ValueError:
        raise InputError(f"START:END must be numbers of seconds, got {value!r}", key=key) from None
    if math.isnan(start) or math.isnan(end):
        raise InputError(f"START:END must be numbers of seconds, got {value!r}", key=key)
    if not start < end:
        raise InputError(f"window start must come before its end, got {value!r}", key=key)
    return (start, end)


@dataclass
class EveParams:
    """The E-UAV's flight: plan, aircraft, environment, telemetry."""

    flightplan: str = _f("paper_intercept", doc="library plan name or path to a .waypoints file")
    aircraft: str = _f("aerosonde", doc="JSBSim aircraft: ours (package data: aerosonde, quad) or one JSBSim ships")
    wind_ned_mps: list = _f([0.0, 0.0, 0.0], lo=(-40.0, -40.0, -10.0), hi=(40.0, 40.0, 10.0), unit="m/s", doc="steady wind (north, east, down) [m/s]")
    turbulence: str = _f("none", choices=("none", "light", "moderate", "severe"), doc="Milspec/Dryden severity")
    telemetry_hz: float = _f(10.0, lo=1.0, hi=50.0, unit="Hz", doc="MAVLink truth rate [Hz]")
    cruise_speed_mps: float = _f(23.0, lo=MIN_SPEED_MPS, hi=MAX_SPEED_MPS, unit="m/s", doc="airspeed of legs without DO_CHANGE_SPEED [m/s]")
    bank_limit_deg: float = _f(50.0, lo=10.0, hi=70.0, unit="deg", doc="guidance bank-angle limit [deg]")
    l1_period_s: float = _f(12.0, lo=2.0, hi=60.0, unit="s", doc="L1 guidance period [s]")
    fdm_hz: float = _f(100.0, lo=50.0, hi=1000.0, unit="Hz", doc="JSBSim integration rate [Hz]")
    anchor: str = _f("none", parse=parse_anchor, doc="recorded source placement: none | first-fix[:X,Y[,Z]] | LAT,LON[,ALT]")
    alt: str = _f("anchor", parse=parse_alt, doc="recorded source altitude: anchor | home | offset DZ [m] above home")
    window: str = _f("auto", parse=parse_window, doc="recorded source part: auto (the longest airborne gap-free sortie) | all | START:END [s]")
    strict: bool = _f(False, doc="a recorded source's warnings (jumps, gaps, ...) are errors")
    family: str = _f("", choices=("", "weave", "turn", "jink", "speed"), seeded=False,
                     doc="generated plan family flown instead of eve.flightplan ('' = fly eve.flightplan); isjc_cosim.flight.maneuvers")
    intensity_g: float = _f(0.0, lo=0.0, hi=10.0, unit="g", seeded=False,
                            doc="the generated plan's peak lateral acceleration (speed: longitudinal) [g], within the aircraft's envelope")
    maneuver_hold: str = _f("centre", choices=("centre", "range"), seeded=False,
                            doc="what a generated plan holds as the intensity varies besides its altitude: its centreline ('centre') or the mean range to the I-UAV ('range': the centreline's offset is solved for it)")


@dataclass
class Scenario:
    """A whole co-simulation scenario."""

    seed: int = _f(0, lo=0, hi=MAX_SEED, unit="", doc="master seed: flight turbulence, radar noise, randomisation")
    system: SystemParams = field(default_factory=SystemParams)
    geometry: GeometryParams = field(default_factory=GeometryParams)
    sensing: SensingParams = field(default_factory=SensingParams)
    tracker: TrackerParams = field(default_factory=TrackerParams)
    allocation: AllocationParams = field(default_factory=AllocationParams)
    eve: EveParams = field(default_factory=EveParams)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def replace(self, **dotted: Any) -> "Scenario":
        """A copy with ``{"allocation.mse_max": 8, "seed": 3}`` style overrides, validated."""
        d = self.to_dict()
        for key, value in dotted.items():
            if key != "seed":
                try:
                    scenario_field(key)
                except (KeyError, TypeError):
                    raise InputError("not a scenario key (see docs/usage.md)",
                                     source="<override>", key=key) from None
            set_dotted(d, key, value)
        return scenario_from_dict(d, source="<override>")


def unseeded_defaults() -> dict:
    """Dotted key -> default of every field marked ``seeded=False`` (:func:`_f`): keys that
    a study's run seed (:func:`isjc_cosim.study.run_seed`) leaves out at their default."""
    return dict(_unseeded_defaults())


@functools.lru_cache(maxsize=1)
def _unseeded_defaults() -> tuple:
    out = {}

    def walk(obj, prefix):
        for f in dataclasses.fields(obj):
            value = getattr(obj, f.name)
            if dataclasses.is_dataclass(value):          # a section
                walk(value, f"{prefix}{f.name}.")
            elif not f.metadata.get("seeded", True):
                out[prefix + f.name] = value
    walk(Scenario(), "")
    return tuple(out.items())


# --------------------------------------------------------------------------- validation

def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _check_number(v, meta: dict, col: int | None, key: str, source: str, what: str = "") -> None:
    """A number (or one list entry, column ``col``) against the field's bounds and unit."""
    unit = meta.get("unit") or ""
    if isinstance(v, float) and not math.isfinite(v):
        raise InputError(f"{what}expected a finite number{f' (in {unit})' if unit else ''}, "
                         f"got {v!r}", source=source, key=key)
    lo, hi = meta.get("lo"), meta.get("hi")
    if isinstance(lo, tuple):
        lo = lo[col or 0]
    if isinstance(hi, tuple):
        hi = hi[col or 0]
    lo_open = meta.get("lo_open")
    if (lo is not None and (v < lo or (lo_open and v == lo))) or (hi is not None and v > hi):
        rng = bounds_text(lo, hi, lo_open, unit)
        raise InputError(f"{what}expected a value {rng}, got {v!r}", source=source, key=key)


def _check_value(value: Any, f: dataclasses.Field, key: str, source: str) -> Any:
    tp = f.type if not isinstance(f.type, str) else _TYPES[f.type]
    meta = f.metadata
    if tp is bool:
        if not isinstance(value, bool):
            raise InputError(f"expected true or false, got {value!r}", source=source, key=key)
    elif tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise InputError(f"expected an integer, got {value!r}", source=source, key=key)
    elif tp is float:
        if not _is_number(value):
            raise InputError(f"expected a number, got {value!r}", source=source, key=key)
        value = float(value)
    elif tp is str:
        if not isinstance(value, str):
            raise InputError(f"expected a string, got {value!r}", source=source, key=key)
        if "\0" in value:
            raise InputError("the string holds a NUL character", source=source, key=key)
        if meta.get("parse") is not None:
            try:
                meta["parse"](value, key)
            except InputError as exc:
                raise InputError(exc.message, source=source, key=key) from None
    elif tp is list:
        default = f.default_factory()  # type: ignore[misc]
        value = _check_list(value, default, key, source, meta)
    if meta.get("choices") and value not in meta["choices"]:
        raise InputError(f"expected one of {', '.join(map(repr, meta['choices']))}, got {value!r}",
                         source=source, key=key)
    if tp in (int, float):
        _check_number(value, meta, None, key, source)
    return value


def _check_list(value: Any, default: list, key: str, source: str, meta: dict) -> list:
    """Lists keep the shape of their default: a flat vector, or rows of a fixed length;
    every entry is a finite number within the field's bounds."""
    if not isinstance(value, list):
        raise InputError(f"expected an array, got {short_repr(value)}", source=source, key=key)
    nested = bool(default) and isinstance(default[0], list)
    if nested:
        width = len(default[0])
        out = []
        for i, row in enumerate(value):
            if not isinstance(row, list) or len(row) != width or not all(map(_is_number, row)):
                raise InputError(f"row {i} must be an array of {width} numbers, got {short_repr(row)}",
                                 source=source, key=key)
            row = [float(v) for v in row]
            for c, v in enumerate(row):
                _check_number(v, meta, c, key, source, what=f"row {i}, entry {c}: ")
            out.append(row)
        return out
    if len(value) != len(default):
        raise InputError(f"expected an array of {len(default)} numbers, got {short_repr(value)}",
                         source=source, key=key)
    is_int = all(isinstance(v, int) for v in default)
    for v in value:
        if not _is_number(v) or (is_int and not isinstance(v, int)):
            kind = "integers" if is_int else "numbers"
            raise InputError(f"expected an array of {len(default)} {kind}, got {short_repr(value)}",
                             source=source, key=key)
    out = [int(v) for v in value] if is_int else [float(v) for v in value]
    for c, v in enumerate(out):
        _check_number(v, meta, c, key, source, what=f"entry {c}: ")
    return out


def short_repr(v: Any, n: int = 80) -> str:
    """repr of a value, cut for the one-line error (a hostile value may be huge)."""
    r = repr(v)
    return r if len(r) <= n else r[:n] + "..."


_TYPES = {"int": int, "float": float, "str": str, "list": list, "bool": bool}


def _build(cls: type, data: dict, prefix: str, source: str):
    if not isinstance(data, dict):
        raise InputError("expected a table", source=source, key=prefix.rstrip(".") or None)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    kwargs = {}
    for name, value in data.items():
        key = prefix + name
        if name not in fields:
            raise InputError(f"unknown key (known: {', '.join(fields)})", source=source, key=key)
        f = fields[name]
        ftype = f.type if not isinstance(f.type, str) else _TYPES.get(f.type)
        if ftype is None:  # a nested section
            sub = typing.get_type_hints(cls)[name]
            kwargs[name] = _build(sub, value, key + ".", source)
        else:
            kwargs[name] = _check_value(value, f, key, source)
    obj = cls(**kwargs)
    return obj


def _cross_checks(sc: Scenario, source: str) -> None:
    if len(sc.geometry.users_en) != sc.system.n_users:
        raise InputError(f"has {len(sc.geometry.users_en)} rows but system.n_users = "
                         f"{sc.system.n_users}", source=source, key="geometry.users_en")
    flight_s = sc.system.n_slots * sc.system.slot_s
    if flight_s > MAX_FLIGHT_S:
        raise InputError(f"{sc.system.n_slots} slots of {sc.system.slot_s:g} s need a "
                         f"{flight_s:g} s flight, longer than the longest flight "
                         f"({MAX_FLIGHT_S:g} s)", source=source, key="system.n_slots")
    al = sc.allocation
    if al.deadline_s == 0.0 and sc.system.slot_s <= al.deadline_margin_s:
        raise InputError(f"keeps {al.deadline_margin_s:g} s of each {sc.system.slot_s:g} s "
                         "slot (system.slot_s), which leaves the allocation no time: set a "
                         "smaller margin or allocation.deadline_s", source=source,
                         key="allocation.deadline_margin_s")
    # the envelope of a generated plan is the aircraft's: the flight side checks it
    # (isjc_cosim.flight.maneuvers.check_intensity, from the study loader and the commands)
    if not sc.eve.family and sc.eve.intensity_g != 0.0:
        raise InputError("sets the intensity of a generated plan: it needs eve.family "
                         "(weave, turn, jink or speed)", source=source, key="eve.intensity_g")


def scenario_from_dict(data: dict, source: str = "<dict>") -> Scenario:
    """Validate a nested dict (as TOML gives) into a :class:`Scenario`."""
    sc = _build(Scenario, data, "", source)
    _cross_checks(sc, source)
    return sc


def scenario_field(dotted: str) -> dataclasses.Field:
    """The dataclass field of a dotted scenario key (``"system.slot_s"``); KeyError if none."""
    cls: type = Scenario
    *path, last = dotted.split(".")
    for p in path:
        f = {f.name: f for f in dataclasses.fields(cls)}[p]
        cls = typing.get_type_hints(cls)[f.name]
        if not dataclasses.is_dataclass(cls):
            raise KeyError(dotted)
    return {f.name: f for f in dataclasses.fields(cls)}[last]


def choices(dotted: str) -> tuple:
    """The values a choice key allows (its field's ``choices``): the one definition that
    validation, the study validator and the command line's ``choices=`` all use."""
    allowed = scenario_field(dotted).metadata.get("choices")
    if not allowed:
        raise KeyError(f"{dotted} is not a choice key")
    return tuple(allowed)


def set_dotted(d: dict, dotted: str, value: Any) -> None:
    """``d["a"]["b"] = value`` for the dotted key ``"a.b"`` of a nested scenario dict."""
    node = d
    *path, last = dotted.split(".")
    for p in path:
        node = node[p]
    node[last] = value


def check_key(dotted: str, value: Any, *, source: str | None = None,
              key: str | None = None) -> Any:
    """Validate one value of the scenario key ``dotted`` against its field's type and
    bounds; the error names ``source`` and ``key`` (default the dotted key; a CLI flag
    such as ``--rate`` for an override).  Returns the value as the scenario holds it."""
    try:
        f = scenario_field(dotted)
    except KeyError:
        raise InputError("not a scenario key", source=source, key=key or dotted) from None
    return _check_value(value, f, key or dotted, source)  # type: ignore[arg-type]


def check_option(dotted: str, value: Any, option: str, *, source: str | None = None) -> Any:
    """:func:`check_key` for a command-line option that sets the scenario key ``dotted``:
    the error names the option and the key it sets."""
    try:
        return check_key(dotted, value, source=source, key=option)
    except InputError as exc:
        raise InputError(f"{exc.message} (sets {dotted})", source=source, key=option) from None


def with_overrides(sc: Scenario, overrides: dict, *, base_source: str | None = None) -> Scenario:
    """A copy of ``sc`` with ``{dotted key: (value, option)}`` overrides, each validated
    against its field and the whole against the cross-checks; errors name the option
    (a CLI flag such as ``--mse-max``), never a placeholder source.  A cross-check that
    fails between an option and a value of the scenario file ``base_source`` names both."""
    names = {}
    for dotted, (value, name) in overrides.items():
        check_option(dotted, value, name)
        names[dotted] = name
    try:
        return sc.replace(**{k: v for k, (v, _) in overrides.items()})
    except InputError as exc:
        if names.get(exc.key) is not None:
            raise InputError(f"{exc.message} (sets {exc.key})", source=base_source,
                             key=names[exc.key]) from None
        opts = ", ".join(n if n is not None else k for k, n in names.items())
        raise InputError(f"{exc.message} (with {opts})", source=base_source, key=exc.key) from None


def read_toml(path: str | Path, what: str) -> dict:
    """Parse a TOML file; any failure (unreadable, not UTF-8 text, bad TOML, nesting too
    deep to parse) is one :class:`InputError` naming the file."""
    path = Path(path)
    try:
        st = path.stat()
        if not stat.S_ISREG(st.st_mode):
            raise InputError(f"not a regular file: a {what} file is TOML text", source=str(path))
        if st.st_size > MAX_TOML_BYTES:
            raise InputError(f"{st.st_size} bytes: larger than any {what} file "
                             f"(limit {MAX_TOML_BYTES} bytes)", source=str(path))
        raw = path.read_bytes()
    except (OSError, ValueError) as exc:
        why = getattr(exc, "strerror", None) or exc
        raise InputError(f"cannot read {what} file ({why})", source=str(path)) from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b"\n") + 1
        raise InputError(f"not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset {exc.start}); "
                         f"a {what} file is TOML, saved as UTF-8", source=str(path), line=line) from None
    if "\0" in text:
        raise InputError(f"holds NUL bytes: a binary file, not a TOML {what} file",
                         source=str(path), line=text[:text.index("\0")].count("\n") + 1)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"invalid TOML: {exc}", source=str(path)) from None
    except RecursionError:
        raise InputError("invalid TOML: arrays or tables nested too deeply to parse",
                         source=str(path)) from None


def load_scenario(path: str | Path | None = None) -> Scenario:
    """Load and validate a scenario TOML file; ``None`` gives the paper's defaults."""
    if path is None:
        return Scenario()
    from .arguments import check_path
    path = check_path(path, "path")
    data = read_toml(path, "scenario")
    return scenario_from_dict(data, source=str(Path(path)))


def check_scenario_arg(value: Any, name: str = "scenario") -> Any:
    """A Scenario, a scenario TOML path, or None (the paper's defaults)."""
    if value is None or isinstance(value, Scenario):
        return value
    from .arguments import check_path
    check_path(value, name)
    return value


def check_frame(value: Any, name: str = "frame") -> None:
    """A LocalFrame, a Scenario (its origin) or None."""
    if value is not None and not isinstance(value, (LocalFrame, Scenario)):
        raise InputError(f"expected a LocalFrame, a Scenario or None, got {type(value).__name__}",
                         key=name)
