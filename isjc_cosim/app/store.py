"""The resumable result folder of one study (the store of ``isjc-cosim sweep``).

``DIR`` holds the result marker ``.isjc-result.json`` and ``study.json`` (the resolved
definition; a resume must match it), both written before anything else,
``runs/<run_id>.parquet`` (one file per finished run, written atomically: the run's slot
rows, with its summary and parameters in the Parquet metadata), ``flights/`` (the flight
cache) and the combined ``runs.parquet`` / ``slots.parquet`` rebuilt atomically from
them.  A sweep killed at any moment loses only the runs in flight; ``--resume`` skips
the stored ones and first deletes the temporary files a kill left
(:meth:`Store.stale_files`).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pandas as pd

from .. import results
from ..errors import InputError
from ..study import RUN_ID_COLUMNS, RunSpec, Study, _canonical, same_definition
from . import staging


class Store:
    """The resumable result folder of one study (see the module docstring)."""

    def __init__(self, root: str | Path):
        self.root = Path(root)
        self.runs_dir = self.root / "runs"
        self.flights_dir = self.root / "flights"
        self.figures_dir = self.root / "figures"

    def run_path(self, rid: str) -> Path:
        return self.runs_dir / f"{rid}.parquet"

    def check(self, study: Study | None = None, *, resume: bool = False) -> str:
        """Refuse, before any work, an ``--out`` that cannot hold a study (see
        :mod:`isjc_cosim.app.staging`): empty, the working folder or above, a file, a
        non-empty folder that is neither a study folder nor a sweep's leftovers, and
        (given ``study``) a folder of another study, or of this one without ``resume``.
        Returns ``"new"`` or ``"study"``; writes nothing."""
        state = self._state()
        if state == "study" and study is not None:
            try:
                old = json.loads((self.root / "study.json").read_text(encoding="utf-8"))
            except (OSError, UnicodeError, json.JSONDecodeError):
                old = None
            if not isinstance(old, dict) or not same_definition(old, study.definition()):
                raise InputError("holds the results of a different study definition; "
                                 "choose another --out", source=str(self.root))
            if not resume and any(self.runs_dir.glob("*.parquet")):
                raise InputError("already holds results of this study; pass --resume to "
                                 "continue it, or choose another --out", source=str(self.root))
        return state

    def _state(self) -> str:
        """``"new"`` (nothing there, or only what a killed start left) or ``"study"``."""
        root = staging.check_target(self.root)
        if not root.exists():
            return "new"
        if not root.is_dir():
            raise InputError("exists and is not a folder; choose another --out",
                             source=str(self.root), key="--out")
        mark = staging.read_marker(root)
        if mark is not None and mark["kind"] != "study":
            raise InputError(f"holds a result of '{mark.get('command')}', not a study; a "
                             "sweep never replaces it -- choose another --out",
                             source=str(self.root), key="--out")
        if (root / "study.json").exists() and mark is not None:
            return "study"
        if self._only_leftovers():
            return "new"
        raise InputError("exists and is not a study folder; choose another --out",
                         source=str(self.root), key="--out")

    def _subdirs(self) -> tuple[Path, ...]:
        return (self.runs_dir, self.flights_dir, self.figures_dir)

    def _only_leftovers(self) -> bool:
        """True if the folder holds nothing but what a sweep killed before writing
        ``study.json`` leaves: the marker, temporary files, empty store folders."""
        entries = list(self.root.iterdir())
        if entries and staging.read_marker(self.root) is None:
            return False          # the marker is written first: without it, not ours
        ours = {p.name for p in self._subdirs()}
        for e in entries:
            if e.name == staging.MARKER or (e.is_file() and staging.TEMP_FILE.match(e.name)):
                continue
            if e.name in ours and e.is_dir() and not e.is_symlink() and all(
                    f.is_file() and staging.TEMP_FILE.match(f.name) for f in e.iterdir()):
                continue
            return False
        return True

    def stale_files(self) -> list[Path]:
        """Temporary files a killed sweep left (``.NAME.XXXXXXXX.tmp|part``)."""
        out = []
        if staging.read_marker(self.root) is None:
            return out            # only a folder a sweep marked holds our temporaries
        for d in (self.root, *self._subdirs()):
            if d.is_dir() and not d.is_symlink():   # never through a link out of the folder
                out += [p for p in d.iterdir() if p.is_file() and not p.is_symlink()
                        and staging.TEMP_FILE.match(p.name)]
        return sorted(out)

    def open(self, study: Study, *, resume: bool) -> None:
        """Create the folder, or check that it holds this study (``--resume``).

        Order on creation: the marker, then ``study.json``, then ``runs/`` and
        ``flights/``, so a kill at any point leaves a folder a resume accepts.  Stale
        temporary files of a killed sweep are removed; the folder is locked against a
        second sweep into it while this one runs."""
        meta = self.root / "study.json"
        state = self.check(study, resume=resume)
        self.root.mkdir(parents=True, exist_ok=True)
        self._lock()
        for stale in self.stale_files():
            stale.unlink(missing_ok=True)
        if staging.read_marker(self.root) is None:
            staging.write_marker(self.root, staging.manifest("study", "sweep", study=study.name))
        if state == "new":
            results.write_json(meta, json.loads(_canonical(study.definition())))
        self.runs_dir.mkdir(exist_ok=True)
        self.flights_dir.mkdir(exist_ok=True)

    def _lock(self) -> None:
        import fcntl
        fd = os.open(self.root, os.O_RDONLY)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            raise InputError("is in use by another sweep; wait for it to finish",
                             source=str(self.root), key="--out") from None
        self._lock_fd = fd

    def close(self) -> None:
        """Release the folder's lock."""
        fd, self._lock_fd = getattr(self, "_lock_fd", None), None
        if fd is not None:
            os.close(fd)

    def finished(self) -> set[str]:
        """Ids of the runs stored completely (a file that cannot be read is not counted)."""
        done = set()
        for p in self.runs_dir.glob("*.parquet"):
            try:
                results.read_run_file(p)
            except InputError:
                continue
            done.add(p.stem)
        return done

    def save(self, spec: RunSpec, slots: pd.DataFrame, summary: dict) -> None:
        """Store one finished run atomically."""
        meta = {"run_id": spec.run_id, "params": spec.params, "replicate": spec.replicate,
                "seed": spec.seed, "flightplan": spec.scenario["eve"]["flightplan"],
                "summary": summary}
        results.write_parquet(self.run_path(spec.run_id), slots, metadata=meta)

    def rebuild(self, specs: list[RunSpec]) -> tuple[pd.DataFrame, pd.DataFrame]:
        """Rebuild ``runs.parquet`` and ``slots.parquet`` (atomically) from the run files.

        Rows follow the grid order of ``specs``, whatever order the runs finished in.
        """
        run_rows, slot_frames = [], []
        for spec in specs:
            p = self.run_path(spec.run_id)
            if not p.exists():
                continue
            slots, meta = results.read_run_file(p)
            extra = grid_columns(meta["params"])
            row = {"run_id": meta["run_id"], "replicate": meta["replicate"],
                   "seed": meta["seed"], "flightplan": meta["flightplan"]}
            row.update(meta["summary"])
            row.update(extra)
            run_rows.append(row)
            slots = slots.copy()
            slots["run_id"] = meta["run_id"]
            slots["replicate"] = meta["replicate"]
            for k, v in extra.items():
                slots[k] = v
            slot_frames.append(slots)
        runs = pd.DataFrame(run_rows)
        for k in results.SUMMARY_KEYS:
            if k in runs and k not in ("scheme", "slots", "tracker_model"):
                runs[k] = runs[k].astype(float)
        slots_all = pd.concat(slot_frames, ignore_index=True) if slot_frames else pd.DataFrame()
        results.write_parquet(self.root / "runs.parquet", runs)
        results.write_parquet(self.root / "slots.parquet", slots_all)
        return runs, slots_all


def grid_columns(params: dict) -> dict:
    """Grid parameters as extra table columns: the last key part (``eve.turbulence`` ->
    ``turbulence``) unless it names a contract column already carrying the value."""
    out = {}
    covered = {"allocation.mse_max", "allocation.scheme", "eve.flightplan"}
    for k, v in params.items():
        if k in covered:
            continue
        name = k.rsplit(".", 1)[-1]
        if name in results.SLOT_COLUMNS or name in results.SUMMARY_KEYS or name in out \
                or name in RUN_ID_COLUMNS:
            name = k
        out[name] = v if not isinstance(v, list) else json.dumps(v)
    return out
