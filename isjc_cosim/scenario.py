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
import math
import tomllib
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .errors import InputError
from .frames import LocalFrame


def _f(default, *, lo=None, hi=None, lo_open=False, choices=None, doc=""):
    """A dataclass field with validation metadata."""
    meta = {"lo": lo, "hi": hi, "lo_open": lo_open, "choices": choices, "doc": doc}
    if isinstance(default, (list, tuple, dict)):
        return field(default_factory=lambda d=default: typing.cast(Any, type(d))(d), metadata=meta)
    return field(default=default, metadata=meta)


def db_to_lin(db: float) -> float:
    return 10.0 ** (db / 10.0)


def dbm_to_w(dbm: float) -> float:
    return 10.0 ** ((dbm - 30.0) / 10.0)


@dataclass
class SystemParams:
    """Link budget and QoS (paper Section 5)."""

    n_users: int = _f(10, lo=1, hi=64, doc="K, number of ground users")
    slot_s: float = _f(1.0, lo=0.0, lo_open=True, doc="delta, slot duration [s]")
    n_slots: int = _f(92, lo=1, doc="N, number of slots")
    p_max_dbm: float = _f(30.0, lo=-30.0, hi=60.0, doc="p_max [dBm]")
    r_min: float = _f(5.0, lo=0.0, lo_open=True, doc="R_min [bit/s/Hz]")
    r_leakage: float = _f(0.01, lo=0.0, lo_open=True, doc="R_Leakage [bit/s/Hz]")
    g_mf: float = _f(1e4, lo=0.0, lo_open=True, doc="G_MF, matched-filter gain")
    sigma_k_dbm: float = _f(-99.0, doc="sigma_k^2, GU noise power [dBm]")
    sigma_e_dbm: float = _f(-99.0, doc="sigma_e^2, E-UAV noise power [dBm]")
    sigma_b_dbm: float = _f(-50.0, doc="sigma_b^2, I-UAV echo noise + residual SI [dBm]")
    beta0_sq_db: float = _f(-50.0, hi=0.0, doc="beta_0^2, channel gain at 1 m [dB]")
    rcs_m2: float = _f(0.1, lo=0.0, lo_open=True, doc="vartheta_e, E-UAV radar cross-section [m^2]")
    tx_array: list = _f([4, 4], doc="(M_b^tx, M_b^ty) transmit UPA rows, columns")
    rx_array: list = _f([4, 4], doc="(M_b^rx, M_b^ry) receive UPA rows, columns")
    eve_array: list = _f([4, 4], doc="(M_e^x, M_e^y) E-UAV UPA; M_e = product is the MRC gain")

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

    origin_lat_deg: float = _f(49.5730, lo=-90.0, hi=90.0, doc="scenario origin latitude (WGS-84)")
    origin_lon_deg: float = _f(11.0270, lo=-180.0, hi=180.0, doc="scenario origin longitude")
    origin_alt_m: float = _f(280.0, doc="scenario origin altitude above MSL [m] (ground level)")
    iuav_enu: list = _f([0.0, 0.0, 100.0], doc="q_b, hovering I-UAV position [m]")
    users_en: list = _f([
        [120.0, 60.0], [160.0, -40.0], [90.0, -140.0], [-30.0, -170.0], [-140.0, -110.0],
        [-180.0, 20.0], [-120.0, 130.0], [0.0, 170.0], [80.0, 150.0], [200.0, 100.0],
    ], doc="q_k = [x_k, y_k, 0], ground-user positions [m]; K rows")

    def frame(self) -> LocalFrame:
        """The local ENU frame about the scenario origin."""
        return LocalFrame(self.origin_lat_deg, self.origin_lon_deg, self.origin_alt_m)


@dataclass
class SensingParams:
    """Measurement-noise model sigma_i^2 = c_i / SNR (paper Sec. 3.1); see calibration.md."""

    parameter_set: str = _f("paper", choices=("paper", "crb"), doc="c_i constants: 'paper' or 'crb'")
    fc_hz: float = _f(5.8e9, lo=0.0, lo_open=True, doc="f_c, carrier frequency [Hz]")
    bandwidth_hz: float = _f(20e6, lo=0.0, lo_open=True, doc="waveform bandwidth [Hz] (crb set)")
    paper_scale: float = _f(2e-6, lo=0.0, lo_open=True,
                            doc="c_i of the 'paper' set = paper_scale * the 'crb' set (calibrated)")


@dataclass
class TrackerParams:
    """E-UAV tracker of paper Sec. 3.3: motion model, filter, process noise (calibration.md)."""

    model: str = _f("cv", choices=("cv", "ct", "ca", "imm"),
                    doc="motion model: 'cv' (eq. 10), 'ct' coordinated turn, 'ca' constant "
                        "acceleration, 'imm' interacting multiple model of imm_models")
    filter: str = _f("ukf", choices=("ekf", "iekf", "ukf"),
                     doc="'ekf' the paper's EKF, 'iekf' iterated EKF, 'ukf' unscented (default)")
    accel_psd: float = _f(2.0, lo=0.0, lo_open=True,
                          doc="q, white-acceleration PSD of Q_alpha [m^2/s^3]")
    init_pos_std_m: float = _f(10.0, lo=0.0, lo_open=True, doc="initial position std [m]")
    init_vel_std_mps: float = _f(30.0, lo=0.0, lo_open=True,
                                 doc="initial cross-range velocity std [m/s] (unobserved by nu)")
    iterations: int = _f(3, lo=1, hi=50, doc="Gauss-Newton steps of the 'iekf' update")
    ukf_kappa: float = _f(1.0, lo=0.0, doc="lambda of the unscented sigma points (weight of the centre)")
    turn_rate_psd: float = _f(1e-3, lo=0.0, lo_open=True,
                              doc="'ct': turn-rate random-walk PSD [rad^2/s^3]")
    init_turn_rate_std_dps: float = _f(15.0, lo=0.0, lo_open=True,
                                       doc="'ct': prior std of the turn rate [deg/s]")
    jerk_psd: float = _f(1.0, lo=0.0, lo_open=True, doc="'ca': white-jerk PSD [m^2/s^5]")
    init_accel_std_mps2: float = _f(3.0, lo=0.0, lo_open=True,
                                    doc="'ca': prior std of the acceleration [m/s^2]")
    imm_models: str = _f("cv,ct,ca", choices=("cv,ct", "cv,ca", "cv,ct,ca"),
                         doc="'imm': its modes, comma separated")
    imm_switch_prob: float = _f(0.05, lo=0.0, lo_open=True, hi=0.5,
                                doc="'imm': probability of leaving a mode per slot")
    adaptive: bool = _f(False, doc="NIS-driven fading factor on the predicted covariance")
    adaptive_window: int = _f(5, lo=1, hi=100, doc="updates in the fading factor's NIS mean")
    adaptive_max: float = _f(10.0, lo=1.0, doc="upper limit of the fading factor")
    uncertainty_bound: str = _f("mc", choices=("mc", "gamma"),
                                doc="sigma_h^2: 'mc' quantile of ||dh_be||^2 or the paper's ||gamma^H C||^2")
    mc_samples: int = _f(200, lo=10, hi=100000, doc="samples of the 'mc' channel-uncertainty bound")
    mc_quantile: float = _f(0.95, lo=0.5, hi=1.0, doc="quantile of ||dh_be||^2 the bound covers")
    gamma: list = _f([-2.61083e-06, -4.10159e-06, 1.11497e-06, 7.498e-06, 9.37784e-06, -2.74643e-06],
                     doc="gamma of sigma_h^2 = ||gamma^H C_e[n|n-1]||^2 (isjc.tracker.default_gamma)")


@dataclass
class AllocationParams:
    """Per-slot robust allocation (paper Sec. 4)."""

    mse_max: float = _f(14.0, lo=0.0, lo_open=True, doc="MSE_max of C4")
    scheme: str = _f("isjc", choices=("isjc", "separate"), doc="proposed ISJC or separate-sensing baseline")
    solver: str = _f("clarabel", choices=("clarabel", "scs"), doc="conic solver")


@dataclass
class EveParams:
    """The E-UAV's flight: plan, aircraft, environment, telemetry."""

    flightplan: str = _f("paper_intercept", doc="library plan name or path to a .waypoints file")
    aircraft: str = _f("aerosonde", doc="JSBSim aircraft: ours in aircraft/ or one JSBSim ships")
    wind_ned_mps: list = _f([0.0, 0.0, 0.0], doc="steady wind (north, east, down) [m/s]")
    turbulence: str = _f("none", choices=("none", "light", "moderate", "severe"), doc="Milspec/Dryden severity")
    telemetry_hz: float = _f(10.0, lo=1.0, hi=50.0, doc="MAVLink truth rate [Hz]")
    cruise_speed_mps: float = _f(23.0, lo=5.0, hi=100.0, doc="airspeed of legs without DO_CHANGE_SPEED [m/s]")
    bank_limit_deg: float = _f(50.0, lo=10.0, hi=70.0, doc="guidance bank-angle limit [deg]")
    l1_period_s: float = _f(12.0, lo=2.0, hi=60.0, doc="L1 guidance period [s]")
    fdm_hz: float = _f(100.0, lo=50.0, hi=1000.0, doc="JSBSim integration rate [Hz]")


@dataclass
class Scenario:
    """A whole co-simulation scenario."""

    seed: int = _f(0, lo=0, doc="master seed: flight turbulence, radar noise, randomisation")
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
            node = d
            *path, last = key.split(".")
            for p in path:
                node = node[p]
            node[last] = value
        return scenario_from_dict(d, source="<override>")


# --------------------------------------------------------------------------- validation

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
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise InputError(f"expected a number, got {value!r}", source=source, key=key)
        value = float(value)
        if not math.isfinite(value):
            raise InputError(f"expected a finite number, got {value!r}", source=source, key=key)
    elif tp is str:
        if not isinstance(value, str):
            raise InputError(f"expected a string, got {value!r}", source=source, key=key)
    elif tp is list:
        default = f.default_factory()  # type: ignore[misc]
        value = _check_list(value, default, key, source)
    if meta.get("choices") and value not in meta["choices"]:
        raise InputError(f"expected one of {', '.join(map(repr, meta['choices']))}, got {value!r}",
                         source=source, key=key)
    lo, hi = meta.get("lo"), meta.get("hi")
    if lo is not None and (value < lo or (meta.get("lo_open") and value == lo)):
        op = ">" if meta.get("lo_open") else ">="
        raise InputError(f"expected a value {op} {lo}, got {value!r}", source=source, key=key)
    if hi is not None and value > hi:
        raise InputError(f"expected a value <= {hi}, got {value!r}", source=source, key=key)
    return value


def _check_list(value: Any, default: list, key: str, source: str) -> list:
    """Lists keep the shape of their default: a flat vector, or rows of a fixed length."""
    if not isinstance(value, list):
        raise InputError(f"expected an array, got {value!r}", source=source, key=key)
    nested = bool(default) and isinstance(default[0], list)
    if nested:
        width = len(default[0])
        out = []
        for i, row in enumerate(value):
            if not isinstance(row, list) or len(row) != width or not all(
                    isinstance(v, (int, float)) and not isinstance(v, bool) for v in row):
                raise InputError(f"row {i} must be an array of {width} numbers, got {row!r}",
                                 source=source, key=key)
            out.append([float(v) for v in row])
        return out
    if len(value) != len(default):
        raise InputError(f"expected an array of {len(default)} numbers, got {value!r}",
                         source=source, key=key)
    is_int = all(isinstance(v, int) for v in default)
    for v in value:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or (is_int and not isinstance(v, int)):
            kind = "integers" if is_int else "numbers"
            raise InputError(f"expected an array of {len(default)} {kind}, got {value!r}",
                             source=source, key=key)
    return [int(v) for v in value] if is_int else [float(v) for v in value]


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
    for key in ("tx_array", "rx_array", "eve_array"):
        if any(m < 1 or m > 32 for m in getattr(sc.system, key)):
            raise InputError("array sizes must be 1..32", source=source, key=f"system.{key}")
    if len(sc.geometry.users_en) != sc.system.n_users:
        raise InputError(f"has {len(sc.geometry.users_en)} rows but system.n_users = "
                         f"{sc.system.n_users}", source=source, key="geometry.users_en")
    if sc.geometry.iuav_enu[2] <= 0:
        raise InputError("the I-UAV must hover above ground (z > 0)", source=source,
                         key="geometry.iuav_enu")


def scenario_from_dict(data: dict, source: str = "<dict>") -> Scenario:
    """Validate a nested dict (as TOML gives) into a :class:`Scenario`."""
    sc = _build(Scenario, data, "", source)
    _cross_checks(sc, source)
    return sc


def load_scenario(path: str | Path | None = None) -> Scenario:
    """Load and validate a scenario TOML file; ``None`` gives the paper's defaults."""
    if path is None:
        return Scenario()
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise InputError(f"cannot read scenario file ({exc.strerror})", source=str(path)) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"invalid TOML: {exc}", source=str(path)) from None
    return scenario_from_dict(data, source=str(path))
