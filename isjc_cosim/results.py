"""Result records of a co-simulation: the per-slot table, the run summary, safe writing.

The column and key names are the interface contract of docs/usage.md:

* ``slots.parquet`` -- one row per slot, columns :data:`SLOT_COLUMNS` in that order;
  ``scheduled`` is a string of the 1-based indices of the scheduled ground users in
  the paper's numbering (``"1,4,7"``; ``""`` when none is scheduled).
* ``summary.json`` -- the keys :data:`SUMMARY_KEYS` (:func:`summarise`), and for an
  analysis oracle's run the key ``oracle`` (:data:`ORACLE_KEY`) after them.
* ``runs.parquet`` (sweeps) -- the summary keys plus ``flightplan``, ``seed`` and the
  study's grid parameters.

Every file is written atomically (a temporary file in the same folder, then
:func:`os.replace`), so a reader sees either the old complete file or the new complete
file, never a partial one.  A whole output folder is assembled next to its final place
and renamed into it by the application (:func:`isjc_cosim.engine.staging.staged_dir`).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any, Iterable, Iterator

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from .errors import InputError
from .evaluation.consistency import anees
from .evaluation.scoring import secrecy_outage_rate
from .isjc.tracking.coverage import CALIBRATION_COLUMNS as COVERAGE_STATE
from .isjc.interfaces import STATUSES  # noqa: F401 -- the status column says the allocator's
from .tempfiles import temp_prefix

#: The interface contract (docs/usage.md), ``slots.parquet`` columns, in order.
SLOT_COLUMNS: tuple[str, ...] = (
    "scheme", "mse_max", "seed", "flightplan", "slot", "t_s",
    "true_x", "true_y", "true_z", "true_vx", "true_vy", "true_vz",
    "est_x", "est_y", "est_z", "est_vx", "est_vy", "est_vz",
    "pred_mse", "post_mse", "sq_err", "nees", "nis",
    "n_scheduled", "scheduled", "n_secure_true", "max_true_leakage", "min_true_rate",
    "p_info_w", "p_an_w", "sensing_snr_db", "solve_s", "status",
)

#: Tracker columns after :data:`SLOT_COLUMNS` (present together, written by the slot
#: loop): the motion model, ||h_be,true - h_be[n|n-1]||^2, the bound sigma_h^2 the
#: allocator assumed, and whether the true channel lay inside it (NA in slot 1).  An IMM
#: run adds one ``mode_prob_<name>`` column per mode after them (posterior mu_j).
TRACKER_COLUMNS: tuple[str, ...] = ("tracker_model", "true_channel_err2", "sigma_h2",
                                    "inside_bound")
MODE_PROB_PREFIX = "mode_prob_"

#: Calibration columns after the constraint columns, in runs whose
#: ``tracker.uncertainty_bound`` is ``calibrated`` (NaN in slot 1): the total inflation
#: lambda of C_e[n|n-1] the bound was drawn at, its innovation and conformal factors, and
#: the posterior's estimate of the probability that the ball missed
#: (:mod:`isjc_cosim.isjc.tracking.coverage`).
CALIBRATION_COLUMNS = COVERAGE_STATE

#: Constraint columns after the tracker's (written by the slot loop,
#: :func:`isjc_cosim.isjc.allocation.binding.c4_binding`): C4's SNR s_min, the AN power
#: on the allocated beam that C4 needs and that C3 (jamming) alone needs, and whether C4
#: needs more (NaN / NA for slots serving nobody and for the separate baseline).
C4_COLUMNS: tuple[str, ...] = ("s_min", "an_c4_w", "an_jam_w", "c4_binds")

#: The secrecy column, last (after any ``mode_prob_<name>``; written by the slot loop):
#: the scheduled users whose TRUE leakage exceeds R_Leakage, the count the secrecy outage
#: is defined by (:mod:`isjc_cosim.evaluation.scoring`).
SECRECY_COLUMNS: tuple[str, ...] = ("n_leaking",)

#: The interface contract (docs/usage.md), ``summary.json`` keys, in order (``tracker_model`` last).
SUMMARY_KEYS: tuple[str, ...] = (
    "scheme", "mse_max", "slots", "avg_scheduled", "avg_secure_true", "secrecy_outage_rate",
    "pos_rmse_m", "vel_rmse_mps", "anees", "median_solve_s", "p95_solve_s", "wall_s",
    "deadline_misses", "ball_coverage",
    "tracker_model",
)

#: The summary key (and runs-table column) naming an analysis oracle's run (``matched``,
#: ``genie``); absent from a deployable tracker's summary, null in its runs-table row.
ORACLE_KEY = "oracle"

_STR_COLS = ("scheme", "flightplan", "scheduled", "status", "tracker_model")
_INT_COLS = ("seed", "slot", "n_scheduled", "n_secure_true", "n_leaking")

#: Parquet schema-metadata key under which a run file stores its summary and parameters.
RUN_META_KEY = b"isjc_cosim.run"


def format_scheduled(users: Iterable[int]) -> str:
    """0-based user indices -> the ``scheduled`` column text, 1-based, ascending (``"1,4,7"``)."""
    return ",".join(str(int(u) + 1) for u in sorted(users))


def parse_scheduled(text: str) -> list[int]:
    """The ``scheduled`` column text -> 0-based user indices."""
    return [int(s) - 1 for s in text.split(",") if s.strip()] if text else []


def tracker_columns(tracker, prediction, posterior, true_channel_err2: float) -> dict:
    """The :data:`TRACKER_COLUMNS` (and an IMM's ``mode_prob_<name>``) of one slot."""
    s2 = float(prediction.sigma_h2) if prediction is not None else math.nan
    out = {"tracker_model": str(getattr(tracker, "model", type(tracker).__name__)),
           "true_channel_err2": float(true_channel_err2), "sigma_h2": s2,
           "inside_bound": (bool(true_channel_err2 <= s2) if math.isfinite(s2) else None)}
    extras = getattr(posterior, "extras", None) or {}
    out.update({k: float(v) for k, v in extras.items() if k.startswith(MODE_PROB_PREFIX)})
    return out


def slot_row(labels: dict, slot: int, t_s: float, truth_state, estimate, *, pred_mse: float,
             post_mse: float, sq_err: float, nees: float, nis: float, scheduled,
             scored: dict, p_info_w: float, p_an_w: float, snr: float, solve_s: float,
             status: str) -> dict:
    """One row of :data:`SLOT_COLUMNS`: the run's ``labels`` (scheme, mse_max, seed,
    flightplan), the slot, the TRUE state alpha and the estimate alpha_hat[n|n], the
    tracking metrics, the allocation (``scheduled``: 0-based user indices) and its score
    against the truth (``scored``: :func:`~isjc_cosim.isjc.allocation.scoring.score`)."""
    a, x = truth_state, estimate
    return {
        **{k: labels[k] for k in ("scheme", "mse_max", "seed", "flightplan")},
        "slot": slot, "t_s": float(t_s),
        "true_x": a[0], "true_y": a[1], "true_z": a[2],
        "true_vx": a[3], "true_vy": a[4], "true_vz": a[5],
        "est_x": x[0], "est_y": x[1], "est_z": x[2],
        "est_vx": x[3], "est_vy": x[4], "est_vz": x[5],
        "pred_mse": pred_mse, "post_mse": post_mse, "sq_err": sq_err, "nees": nees, "nis": nis,
        "n_scheduled": len(scheduled), "scheduled": format_scheduled(scheduled),
        "n_secure_true": int(scored["n_secure_true"]),
        "max_true_leakage": float(scored["max_true_leakage"]),
        "min_true_rate": float(scored["min_true_rate"]),
        "p_info_w": p_info_w, "p_an_w": p_an_w,
        "sensing_snr_db": 10.0 * math.log10(snr) if snr > 0 else float("-inf"),
        "solve_s": solve_s, "status": status,
    }


def slots_frame(rows: list[dict]) -> pd.DataFrame:
    """Rows (dicts with :data:`SLOT_COLUMNS`, optionally :data:`TRACKER_COLUMNS`,
    :data:`C4_COLUMNS`, :data:`CALIBRATION_COLUMNS`, ``mode_prob_*`` and
    :data:`SECRECY_COLUMNS`) -> the typed ``slots`` table in that column order."""
    cols = list(SLOT_COLUMNS)
    for group in (TRACKER_COLUMNS, C4_COLUMNS, CALIBRATION_COLUMNS):
        if rows and all(c in rows[0] for c in group):
            cols += list(group)
    modes = [c for c in (rows[0] if rows else {}) if c.startswith(MODE_PROB_PREFIX)]
    cols += modes
    if rows and all(c in rows[0] for c in SECRECY_COLUMNS):
        cols += list(SECRECY_COLUMNS)
    for i, row in enumerate(rows):
        missing = [c for c in cols if c not in row]
        extra = [c for c in row if c not in cols]
        if missing or extra:
            raise ValueError(f"slot row {i}: missing {missing}, unexpected {extra}")
    df = pd.DataFrame(rows, columns=cols)
    return _typed(df)


def _typed(df: pd.DataFrame) -> pd.DataFrame:
    df = df.copy()
    for c in df.columns:
        if c in _STR_COLS:
            df[c] = df[c].astype(str)
        elif c in _INT_COLS:
            df[c] = df[c].astype("int64")
        elif c in ("inside_bound", "c4_binds"):
            df[c] = df[c].astype("boolean")
        elif c in SLOT_COLUMNS or c in TRACKER_COLUMNS or c in C4_COLUMNS \
                or c in CALIBRATION_COLUMNS \
                or c.startswith(MODE_PROB_PREFIX):
            df[c] = df[c].astype("float64")
    return df


def _finite(a) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    return a[np.isfinite(a)]


def _mean(a) -> float:
    a = _finite(a)
    return float(a.mean()) if a.size else float("nan")


def _ball_coverage(slots: pd.DataFrame) -> float:
    """Share of the slots with a bound (all but slot 1) whose true channel error lay inside
    C3's ball (``inside_bound``); NaN without tracker columns."""
    if "inside_bound" not in slots:
        return float("nan")
    inside = slots["inside_bound"].dropna()
    return float(inside.astype(bool).mean()) if len(inside) else float("nan")


def summarise(slots: pd.DataFrame, *, wall_s: float = float("nan"),
              state_dim: int = 6) -> dict[str, Any]:
    """The run summary (docs/usage.md) from one run's ``slots`` table.

    Parameters
    ----------
    slots : DataFrame
        One run's rows (:data:`SLOT_COLUMNS` and :data:`SECRECY_COLUMNS`).
        ``secrecy_outage_rate`` is :func:`isjc_cosim.evaluation.scoring.secrecy_outage_rate`,
        sum(n_leaking) / sum(n_scheduled), NaN when no user was ever scheduled.
    wall_s : float
        Wall-clock time of the run.
    state_dim : int
        Dimension of alpha_e; ``anees`` = mean NEES / state_dim (1 for a consistent
        filter, Li & Bar-Shalom's normalisation).

    Notes
    -----
    ``pos_rmse_m`` / ``vel_rmse_mps`` are sqrt(mean_n ||q_hat[n] - q[n]||^2) over slots
    (posterior estimates); solve-time statistics are over slots that ran the allocator
    (``solve_s`` finite, i.e. all but the initialisation slot).  ``deadline_misses``
    counts the slots whose allocation the deadline cut (status ``deadline``).
    """
    n_sched = slots["n_scheduled"].to_numpy(dtype=float)
    est = slots[["est_x", "est_y", "est_z"]].to_numpy(float)
    tru = slots[["true_x", "true_y", "true_z"]].to_numpy(float)
    estv = slots[["est_vx", "est_vy", "est_vz"]].to_numpy(float)
    truv = slots[["true_vx", "true_vy", "true_vz"]].to_numpy(float)
    solve = _finite(slots["solve_s"])
    out = {
        "scheme": str(slots["scheme"].iloc[0]) if len(slots) else "",
        "mse_max": float(slots["mse_max"].iloc[0]) if len(slots) else float("nan"),
        "slots": int(len(slots)),
        "avg_scheduled": _mean(n_sched),
        "avg_secure_true": _mean(slots["n_secure_true"]),
        "secrecy_outage_rate": secrecy_outage_rate(slots),
        "pos_rmse_m": math.sqrt(_mean(np.sum((est - tru) ** 2, axis=1))),
        "vel_rmse_mps": math.sqrt(_mean(np.sum((estv - truv) ** 2, axis=1))),
        "anees": anees(slots["nees"], state_dim),
        "median_solve_s": float(np.median(solve)) if solve.size else float("nan"),
        "p95_solve_s": float(np.percentile(solve, 95)) if solve.size else float("nan"),
        "wall_s": float(wall_s),
        "deadline_misses": int((slots["status"] == "deadline").sum()) if len(slots) else 0,
        "ball_coverage": _ball_coverage(slots),
        "tracker_model": (str(slots["tracker_model"].iloc[0])
                          if "tracker_model" in slots and len(slots) else ""),
    }
    assert tuple(out) == SUMMARY_KEYS
    return out


# --------------------------------------------------------------------------- atomic writing

def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def _atomic_path(path: Path, suffix: str = "") -> Iterator[Path]:
    """Yield a temporary path next to ``path``; on success move it into place."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=temp_prefix(path.name), suffix=suffix + ".tmp",
                               dir=path.parent)
    os.close(fd)
    tmp = Path(tmp)
    try:
        yield tmp
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def write_json(path: str | Path, data: Any) -> None:
    """Write JSON atomically (NaN written as ``null``)."""
    with _atomic_path(Path(path)) as tmp:
        tmp.write_text(json.dumps(_json_safe(data), indent=2) + "\n", encoding="utf-8")


def _json_safe(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_safe(v) for v in x]
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(float(x)) else None
    if isinstance(x, np.ndarray):
        return _json_safe(x.tolist())
    return x


def write_parquet(path: str | Path, df: pd.DataFrame, *, metadata: dict | None = None) -> None:
    """Write a DataFrame as Parquet atomically; ``metadata`` (JSON-able) goes in the schema."""
    table = pa.Table.from_pandas(df, preserve_index=False)
    if metadata is not None:
        meta = dict(table.schema.metadata or {})
        meta[RUN_META_KEY] = json.dumps(_json_safe(metadata)).encode("utf-8")
        table = table.replace_schema_metadata(meta)
    with _atomic_path(Path(path)) as tmp:
        pq.write_table(table, tmp)


def read_run_file(path: str | Path) -> tuple[pd.DataFrame, dict]:
    """A run file written by :func:`write_parquet` with metadata -> (slots, metadata)."""
    try:
        table = pq.read_table(path)
    except (OSError, pa.ArrowInvalid) as exc:
        raise InputError(f"unreadable run file ({exc})", source=str(path)) from None
    meta = (table.schema.metadata or {}).get(RUN_META_KEY)
    if meta is None:
        raise InputError("not a run file (no run metadata)", source=str(path))
    try:
        info = json.loads(meta.decode("utf-8"))
    except (UnicodeError, ValueError):
        raise InputError("unreadable run file (its run metadata is not JSON)",
                         source=str(path)) from None
    if not isinstance(info, dict):
        raise InputError("not a run file (its run metadata is not a JSON object)",
                         source=str(path))
    return table.to_pandas(), info
