"""The resumable result folder of one study (the store of ``isjc-cosim sweep``).

``DIR`` holds the result marker ``.isjc-result.json`` and ``study.json`` (the resolved
definition; a resume must match it), both written before anything else,
``runs/<run_id>.parquet`` (one file per finished run, written atomically: the run's slot
rows, with its summary and parameters in the Parquet metadata), ``flights/`` (the flight
cache) and the combined ``runs.parquet`` / ``slots.parquet`` rebuilt atomically from
them.  A sweep killed at any moment loses only the runs in flight; ``--resume`` skips
the stored ones and first deletes the temporary files a kill left
(:meth:`Store.stale_files`: only names carrying a token the marker records).

``study.json`` also records the SHA-256 of every input file the runs read (flight
plans, aircraft, the base scenario file) under ``inputs``; a resume whose inputs
changed is refused, naming the file, so one study never mixes two versions of a plan.
It records, under ``sweep_argument``, the study as the user named it to ``sweep`` (a
library study's name or the path of a file, as typed), which the results page's
reproduction command repeats; neither key takes part in a resume's comparison.
A stored run file is counted only when the run id and parameters inside it are those
of the run its name says.
"""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from .. import results
from ..errors import InputError
from ..resources import DATA_DIR, TOP_LEVEL_LIBRARIES, library_dir
from ..study import RUN_ID_COLUMNS, RunSpec, Study, _canonical, same_definition
from . import staging


#: the key of ``study.json`` naming the study as the user gave it to ``sweep``
SWEEP_ARGUMENT = "sweep_argument"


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
        :mod:`isjc_cosim.engine.staging`): empty, the working folder or above, a file, a
        non-empty folder that is neither a study folder nor a sweep's leftovers, and
        (given ``study``) a folder of another study, or of this one without ``resume``.
        Returns ``"new"`` or ``"study"``; writes nothing."""
        state = self._state()
        if state == "study" and study is not None:
            try:
                old = json.loads((self.root / "study.json").read_text(encoding="utf-8"))
            except (OSError, UnicodeError, json.JSONDecodeError):
                old = None
            inputs = old.pop("inputs", None) if isinstance(old, dict) else None
            if isinstance(old, dict):
                old.pop(SWEEP_ARGUMENT, None)
            if not isinstance(old, dict) or not same_definition(old, study.definition()):
                raise InputError("holds the results of a different study definition; "
                                 "choose another --out", source=str(self.root))
            check_inputs(inputs, study, self.root)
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
        tokens = self._tokens()
        for e in entries:
            if e.name == staging.MARKER or (e.is_file() and staging.is_our_temp(e.name, tokens)):
                continue
            if e.name in ours and e.is_dir() and not e.is_symlink() and all(
                    f.is_file() and staging.is_our_temp(f.name, tokens) for f in e.iterdir()):
                continue
            return False
        return True

    def _tokens(self) -> list[str]:
        mark = staging.read_marker(self.root)
        toks = (mark or {}).get("temp_tokens")
        return [t for t in toks if isinstance(t, str)] if isinstance(toks, list) else []

    def stale_files(self) -> list[Path]:
        """Temporary files a killed sweep left: named with a token the folder's marker
        records (see :mod:`isjc_cosim.tempfiles`); any other name is the user's."""
        out = []
        if staging.read_marker(self.root) is None:
            return out            # only a folder a sweep marked holds our temporaries
        tokens = self._tokens()
        for d in (self.root, *self._subdirs()):
            if d.is_dir() and not d.is_symlink():   # never through a link out of the folder
                out += [p for p in d.iterdir() if p.is_file() and not p.is_symlink()
                        and staging.is_our_temp(p.name, tokens)]
        return sorted(out)

    #: what a sweep writes in its folder: never through a link
    WRITES = ("runs", "flights", "figures", "runs.parquet", "slots.parquet", "study.json",
              "timing.json")

    def open(self, study: Study, *, resume: bool, given: str | None = None) -> None:
        """Create the folder, or check that it holds this study (``--resume``).

        Order on creation: the marker, then ``study.json``, then ``runs/`` and
        ``flights/``, so a kill at any point leaves a folder a resume accepts.  Stale
        temporary files of a killed sweep are removed; the folder is locked against a
        second sweep into it while this one runs.  ``given``: the study as the user named
        it (recorded in a new folder's ``study.json``)."""
        meta = self.root / "study.json"
        self.check(study, resume=resume)
        self.root.mkdir(parents=True, exist_ok=True)
        self._lock()
        try:
            state = self.check(study, resume=resume)   # again, now that we hold the lock
            staging.refuse_links(self.root, (*self.WRITES, staging.MARKER))
            mark = staging.read_marker(self.root)
            token = staging.temp_token()
            if mark is None:
                staging.write_marker(self.root, staging.manifest("study", "sweep",
                                                                 study=study.name))
            elif token not in self._tokens():  # recorded before this session writes any
                mark["temp_tokens"] = self._tokens() + [token]
                staging.write_marker(self.root, mark)
            for stale in self.stale_files():
                stale.unlink(missing_ok=True)
            if state == "new":
                definition = json.loads(_canonical(study.definition()))
                definition["inputs"] = input_digests(study)
                if given is not None:
                    definition[SWEEP_ARGUMENT] = str(given)
                results.write_json(meta, definition)
            self.runs_dir.mkdir(exist_ok=True)
            self.flights_dir.mkdir(exist_ok=True)
        except BaseException:
            self.close()
            raise

    def _lock(self) -> None:
        """One sweep per folder (:func:`~.staging.out_lock`); released by :meth:`close`."""
        lock = staging.out_lock(self.root.resolve(), self.root)
        lock.__enter__()
        self._lock_cm = lock

    def close(self) -> None:
        """Release the folder's lock."""
        lock, self._lock_cm = getattr(self, "_lock_cm", None), None
        if lock is not None:
            lock.__exit__(None, None, None)

    def finished(self, specs: list[RunSpec] | None = None) -> set[str]:
        """Ids of the runs stored completely (a file that cannot be read is not counted).

        Given the study's ``specs``, a file whose run id or parameters differ from the
        run its name says (a copied or foreign file) is refused, naming it."""
        done = set()
        by_id = {s.run_id: s for s in specs} if specs is not None else None
        for p in sorted(self.runs_dir.glob("*.parquet")):
            try:
                _, meta = read_run(p)
            except InputError:
                continue
            if by_id is not None:
                check_run_meta(p, meta, by_id.get(p.stem))
            done.add(p.stem)
        return done

    def save(self, spec: RunSpec, slots: pd.DataFrame, summary: dict) -> None:
        """Store one finished run atomically."""
        from ..flight.maneuvers import plan_name
        ev = spec.scenario["eve"]
        # a generated plan is named by its family and intensity, as in its slots table
        plan = plan_name(ev["family"], ev["intensity_g"]) if ev.get("family") else ev["flightplan"]
        meta = {"run_id": spec.run_id, "params": spec.params, "replicate": spec.replicate,
                "seed": spec.seed, "flightplan": plan, "summary": summary}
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
            slots, meta = read_run(p)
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


#: The keys of a run file's metadata (:meth:`Store.save`).
RUN_META_KEYS = ("run_id", "params", "replicate", "seed", "flightplan", "summary")


def read_run(path: Path) -> tuple[pd.DataFrame, dict]:
    """A stored run file: its slots and metadata, every key :meth:`Store.save` writes
    present (InputError naming the file otherwise)."""
    slots, meta = results.read_run_file(path)
    missing = [k for k in RUN_META_KEYS if k not in meta]
    if missing:
        raise InputError(f"not a run file of a sweep (its run metadata lacks "
                         f"{', '.join(missing)})", source=str(path))
    if not isinstance(meta["params"], dict) or not isinstance(meta["summary"], dict):
        raise InputError("not a run file of a sweep (its params or summary is not a table)",
                         source=str(path))
    return slots, meta


def check_run_meta(path: Path, meta: dict, spec: RunSpec | None) -> None:
    """Refuse a stored run file that is not the run its name says (InputError naming it)."""
    rel = f"runs/{path.name}"
    if spec is None:
        raise InputError("is not a run of this study (no run of its grid has this id); "
                         "move it out of runs/", source=str(path))
    for key, want in (("run_id", spec.run_id), ("replicate", spec.replicate),
                      ("seed", spec.seed)):
        if meta.get(key) != want:
            raise InputError(f"holds {key} {short(meta.get(key))}, but {rel} is run "
                             f"{spec.run_id} ({key} {short(want)}): a copied or foreign "
                             "file -- move it out of runs/ and --resume reruns it",
                             source=str(path))
    if _canonical(meta.get("params")) != _canonical(spec.params):
        raise InputError(f"holds the parameters {short(meta.get('params'))}, not those of run "
                         f"{spec.run_id} ({short(spec.params)}) -- move it out of runs/ and "
                         "--resume reruns it", source=str(path))


def short(v) -> str:
    text = json.dumps(v, default=str)
    return text if len(text) <= 80 else text[:77] + "..."


#: how ``study.json`` names an input that is package data: by this prefix and its path
#: in the data folder, so a study folder (and a committed one) carries no machine's path
PACKAGE_DATA = "isjc_cosim/data/"


def _libraries() -> dict[str, Path]:
    """Key prefix -> folder of the top-level libraries (``flightplans/x.waypoints``)."""
    return {f"{name}/": library_dir(name) for name in TOP_LEVEL_LIBRARIES}


def input_key(path: Path) -> str:
    """``study.json``'s name of an input file: ``flightplans/...`` or ``aircraft/...`` for
    the top-level libraries, ``isjc_cosim/data/...`` for other package data, the absolute
    path for the user's own file."""
    p = Path(path).resolve()
    for prefix, folder in (*_libraries().items(), (PACKAGE_DATA, DATA_DIR)):
        try:
            return prefix + p.relative_to(folder.resolve()).as_posix()
        except ValueError:
            continue
    return str(p)


def canonical_key(key: str) -> str:
    """A key as :func:`input_key` writes it now: a study folder written while the
    libraries were package data names them ``isjc_cosim/data/flightplans/...``."""
    for name in TOP_LEVEL_LIBRARIES:
        old = f"{PACKAGE_DATA}{name}/"
        if key.startswith(old):
            return f"{name}/" + key[len(old):]
    return key


def input_path(key: str) -> Path:
    """The file an :func:`input_key` (of now or of an older study folder) names on this
    machine."""
    key = canonical_key(key)
    for prefix, folder in _libraries().items():
        if key.startswith(prefix):
            return folder / key[len(prefix):]
    if key.startswith(PACKAGE_DATA):
        return DATA_DIR / key[len(PACKAGE_DATA):]
    return Path(key)


def input_digests(study: Study) -> dict:
    """{:func:`input_key`: SHA-256} of every input file the study's runs read."""
    return {input_key(p): staging._sha256(p) for p in study.input_files()}


def _recorded_inputs(recorded) -> dict:
    # a folder written when package data was recorded by absolute path names it so
    return {input_key(Path(k)) if Path(k).is_absolute() else canonical_key(k): v
            for k, v in recorded.items()}


def changed_inputs(recorded) -> dict:
    """{key: "gone" | "changed"} for each input ``study.json`` recorded whose file on this
    machine is missing or no longer has the recorded SHA-256 (empty for a folder written
    before inputs were recorded)."""
    if not isinstance(recorded, dict):
        return {}
    out = {}
    for key, digest in _recorded_inputs(recorded).items():
        try:
            if staging._sha256(input_path(key)) != digest:
                out[key] = "changed"
        except OSError:
            out[key] = "gone"
    return out


def check_inputs(recorded, study: Study, root: Path) -> None:
    """Refuse a resume whose input files changed since ``study.json`` recorded them."""
    if not isinstance(recorded, dict):
        return                    # a study folder written before inputs were recorded
    now = {input_key(p) for p in study.input_files()}
    for key, why in changed_inputs(recorded).items():
        if why == "gone":
            raise InputError(f"an input of the study in {root} is gone (it read this file "
                             "when the study began); restore it, or sweep into a new --out",
                             source=key)
        raise InputError(f"changed since the study in {root} began (SHA-256 differs); a "
                         "resume would mix runs of two versions -- restore it, or sweep "
                         "into a new --out", source=key)
    extra = sorted(now - set(_recorded_inputs(recorded)))
    if extra:
        raise InputError(f"is read by this study but was not when the study in {root} "
                         "began; sweep into a new --out", source=extra[0])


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
