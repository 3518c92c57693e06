"""The output policy: where results may be written, and what may be replaced.

Nothing isjc-cosim did not write is ever deleted or overwritten.

* Every result folder carries a marker, :data:`MARKER` (``.isjc-result.json``): a small
  manifest naming what wrote it (tool, version, command, kind ``run`` or ``study``, UTC
  time) and, for a run folder, every file written with its size and SHA-256.
* ``--out`` is refused, before any work, when it is empty, the working folder or one of
  its parents, an existing file (or device, or anything but a folder), or an existing
  non-empty folder without the marker.
* A previous run folder is replaced only as a whole result: when every entry in it is a
  file its manifest lists, unchanged.  A file the user added (or changed) is never
  deleted: the run is refused with one line naming it.  There is no option that deletes
  foreign files; move them out, or choose another ``--out``.
* The new result is assembled in a hidden staging folder next to the target and renamed
  into place only when complete; the old result is moved aside first and then deleted
  file by file from its manifest (each file's hash checked again), so whatever is not
  ours survives even a race.
* A ``.tlog`` output (``fly --out``) may replace only an empty file or a tlog written by
  isjc-cosim (first record stamped at the simulation epoch); anything else is refused.
* A study folder (``sweep``) is never replaced: it is created, or resumed
  (:class:`isjc_cosim.engine.store.Store`).
* Each command replaces only a result of its own kind: a run folder (``run``), a results
  page (``report``) or a study (``sweep``); a marker of another kind is refused.
* Temporary files carry a random token of the process tree that wrote them
  (:func:`temp_token`), recorded in the folder's marker; only files with a recorded
  token are ever cleaned, so a user's ``.notes.20241231.tmp`` is never one of ours.
* Nothing is written inside the installed package, and nothing through a symbolic link
  inside a result (figures, tables, the flight cache).
* One writer per ``--out``: :func:`out_lock` refuses a second one while the first
  runs; a lock whose holder has died is taken over.

Refusals are :class:`~isjc_cosim.errors.InputError` naming the path and ``--out``.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import errno
import hashlib
import json
import os
import re
import shutil
import stat
import sys
import tempfile
from pathlib import Path
from typing import Iterator

from ..errors import InputError
from ..mavlink.encode import EPOCH_US
from ..mavlink.tlog import _STAMP
from ..results import _umask, write_json
from ..tempfiles import TEMP_FILE, is_our_temp, temp_prefix, temp_token  # noqa: F401

#: Name of the manifest written into every result folder.
MARKER = ".isjc-result.json"
TOOL = "isjc-cosim"
#: The kinds of result folder, and the command that makes each.
KINDS = {"run": "run", "report": "page", "sweep": "study", "worst-case": "search"}
_LIST_MAX = 3


def _package_dir() -> Path:
    return Path(__file__).resolve().parent.parent


def check_not_in_package(final: Path, out, option: str) -> None:
    """Refuse a target inside the installed package (its data ships with it)."""
    pkg = _package_dir()
    if final == pkg or pkg in final.parents:
        raise _refuse(out, f"lies inside the installed isjc-cosim package ({pkg}); its "
                      "files are never written -- choose a folder of your own", option)


def _show(out) -> str:
    return '""' if str(out) == "" else str(out)


def _refuse(out, message: str, option: str = "--out") -> InputError:
    return InputError(message, source=_show(out), key=option)


def check_target(out, *, option: str = "--out") -> Path:
    """The absolute target of ``--out``; refused if empty or the working folder or above."""
    if out is None or str(out).strip() == "":
        raise _refuse(out, "is empty; give an output path", option)
    if "\0" in str(out):
        raise _refuse(out.replace("\0", "\\0") if isinstance(out, str) else out,
                      "holds a NUL character", option)
    final = Path(out).expanduser().resolve()
    cwd = Path.cwd().resolve()
    if final == cwd or final in cwd.parents:
        raise _refuse(out, "is the working folder or one of its parents; results go into "
                      "a folder of their own (e.g. out/run)", option)
    check_not_in_package(final, out, option)
    return final


# --------------------------------------------------------------------------- manifests

def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _version() -> str:
    from .. import __version__
    return __version__


def manifest(kind: str, command: str, files: dict | None = None, **extra) -> dict:
    """The marker's content: what wrote the folder, and (run folders) its files."""
    m = {"tool": TOOL, "version": _version(), "kind": kind, "command": command,
         "written_utc": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
         "temp_tokens": [temp_token()], **extra}
    if files is not None:
        m["files"] = files
    return m


def read_marker(folder: Path) -> dict | None:
    """The marker of ``folder`` if it holds a readable one written by isjc-cosim."""
    p = Path(folder) / MARKER
    try:
        if not p.is_file():
            return None
        m = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(m, dict) or m.get("tool") != TOOL or m.get("kind") not in KINDS.values():
        return None
    if m["kind"] == "run" and m.get("command") == "report":
        m["kind"] = "page"        # pages written before pages had a kind of their own
    files = m.get("files", {})
    if not isinstance(files, dict) or not all(map(_plain_entry, files.items())):
        return None           # a manifest we could not have written: not ours
    return m


def _plain_entry(item) -> bool:
    """A manifest entry as we write it: a relative path inside the folder (no ``..``, not
    absolute) with its integer size and SHA-256 text."""
    rel, rec = item
    if not isinstance(rel, str) or not rel or "\\" in rel:
        return False
    parts = Path(rel).parts
    if Path(rel).is_absolute() or any(p in ("", ".", "..") for p in parts):
        return False
    return (isinstance(rec, dict) and isinstance(rec.get("size"), int)
            and isinstance(rec.get("sha256"), str))


def write_marker(folder: Path, data: dict) -> None:
    """Write the marker atomically."""
    write_json(Path(folder) / MARKER, data)


def _entries(d: Path, prefix: str = "", *, into=lambda rel: True) -> Iterator[tuple[str, os.DirEntry]]:
    """Entries under ``d`` (relative POSIX path, entry), symlinks not followed; a folder
    is entered only where ``into(rel)`` is true."""
    with os.scandir(d) as it:
        entries = sorted(it, key=lambda e: e.name)
    for e in entries:
        rel = prefix + e.name
        yield rel, e
        if e.is_dir(follow_symlinks=False) and into(rel):
            yield from _entries(Path(e.path), rel + "/", into=into)


def file_table(root: Path) -> dict:
    """{relative path: {size, sha256}} of every regular file under ``root`` but the marker."""
    out = {}
    for rel, e in _entries(root):
        if rel != MARKER and e.is_file(follow_symlinks=False):
            out[rel] = {"size": e.stat(follow_symlinks=False).st_size,
                        "sha256": _sha256(Path(e.path))}
    return out


def _matches(path: Path, rec: dict) -> bool:
    try:
        st = path.lstat()
        return (stat.S_ISREG(st.st_mode) and st.st_size == rec.get("size")
                and _sha256(path) == rec.get("sha256"))
    except OSError:
        return False


def foreign_entries(root: Path, mark: dict) -> list[str]:
    """Entries of a run folder its manifest does not account for (added or changed).

    A folder the manifest does not imply is named alone, not entered."""
    files = mark.get("files") or {}
    ours_dirs = {p.as_posix() for rel in files for p in Path(rel).parents}
    out = []
    for rel, e in _entries(root, into=lambda rel: rel in ours_dirs):
        if rel == MARKER:
            continue
        if e.is_dir(follow_symlinks=False):
            if rel not in ours_dirs:
                out.append(rel + "/")
        elif rel not in files:
            out.append(rel)
        elif not _matches(Path(e.path), files[rel]):
            out.append(f"{rel} (changed since isjc-cosim wrote it)")
    return out


def _name_list(items: list[str]) -> str:
    head = ", ".join(items[:_LIST_MAX])
    return head + (f" and {len(items) - _LIST_MAX} more" if len(items) > _LIST_MAX else "")


# --------------------------------------------------------------------------- run folders

_WHAT = {"run": "a run's result", "page": "a results page", "study": "the results of a study",
         "search": "a worst-case search"}


def check_result_dir(out, *, option: str = "--out", kind: str = "run") -> tuple[Path, str]:
    """Check the target of a run folder (or, ``kind="page"``, a results page); return
    (absolute path, ``"new"`` | ``"empty"`` | ``"replace"``).

    Refused (InputError, one line): see the module docstring.
    """
    final = check_target(out, option=option)
    try:
        st = final.stat()
    except FileNotFoundError:
        return final, "new"
    if not stat.S_ISDIR(st.st_mode):
        raise _refuse(out, "exists and is not a folder; isjc-cosim never replaces a file "
                      "with a result folder -- choose another --out", option)
    if not any(final.iterdir()):
        return final, "empty"
    mark = read_marker(final)
    if mark is None:
        raise _refuse(out, f"exists and is not an isjc-cosim result folder (no {MARKER}); "
                      "isjc-cosim replaces only its own results -- choose a new or empty "
                      "folder", option)
    if mark["kind"] != kind:
        raise _refuse(out, f"holds {_WHAT[mark['kind']]} (written by "
                      f"'{mark.get('command')}'), which '{_MAKER[kind]}' never replaces -- "
                      "choose another --out", option)
    foreign = foreign_entries(final, mark)
    if foreign:
        raise _refuse(out, f"holds files isjc-cosim did not write: {_name_list(foreign)}; "
                      "they are never deleted -- move them out of the folder, or choose "
                      "another --out", option)
    return final, "replace"


def _remove_result(folder: Path, mark: dict) -> bool:
    """Delete the files of an old result that still match its manifest; True if all gone."""
    files = mark.get("files") or {}
    inside = folder.resolve()
    for rel, rec in files.items():
        p = folder / rel
        # never through a link out of the folder: only files that really lie in it
        if (not p.is_symlink() and p.resolve().parent.is_relative_to(inside)
                and _matches(p, rec)):
            p.unlink()
    (folder / MARKER).unlink(missing_ok=True)
    dirs = sorted({p for rel in files for p in (folder / rel).parents
                   if p != folder and folder in p.parents}, key=lambda p: -len(p.parts))
    for d in dirs:
        with contextlib.suppress(OSError):
            d.rmdir()
    try:
        folder.rmdir()
        return True
    except OSError:
        return False


@contextlib.contextmanager
def staged_result(out, *, command: str = "run", option: str = "--out") -> Iterator[Path]:
    """Build a run folder next to ``out``; on success mark it and rename it into place.

    The target is checked (:func:`check_result_dir`) before the body runs and again
    before the swap.  On an exception the staging folder (ours alone) is removed and
    the target is untouched.
    """
    kind = KINDS.get(command, "run")
    final, _ = check_result_dir(out, option=option, kind=kind)
    final.parent.mkdir(parents=True, exist_ok=True)
    with out_lock(final, out, option):
        check_result_dir(out, option=option, kind=kind)   # again, now that we hold it
        stage = Path(tempfile.mkdtemp(prefix=f".{final.name}.", suffix=".partial",
                                      dir=final.parent))
        os.chmod(stage, 0o777 & ~_umask())
        try:
            yield stage
            write_marker(stage, manifest(kind, command, file_table(stage)))
            _swap_in(stage, out, final, option, kind)
        except BaseException:
            shutil.rmtree(stage, ignore_errors=True)
            raise


_MAKER = {kind: command for command, kind in KINDS.items()}


def _swap_in(stage: Path, out, final: Path, option: str, kind: str = "run") -> None:
    _, state = check_result_dir(out, option=option, kind=kind)  # again: files may be added
    if state != "replace":
        os.replace(stage, final)   # onto nothing or an empty folder; refuses anything else
        return
    mark = read_marker(final)
    old = Path(tempfile.mkdtemp(prefix=f".{final.name}.", suffix=".old", dir=final.parent))
    os.replace(final, old)         # onto the empty folder just made
    try:
        os.replace(stage, final)
    except BaseException:
        os.replace(old, final)
        raise
    if not _remove_result(old, mark):
        print(f"isjc-cosim: warning: kept {old}: it holds files isjc-cosim did not write",
              file=sys.stderr)


# --------------------------------------------------------------------------- tlog files

def _written_by_us(path: Path) -> bool:
    """A tlog of ours: its first record stamped at the simulation epoch (t = 0)."""
    with open(path, "rb") as fh:
        head = fh.read(9)
    return len(head) == 9 and _STAMP.unpack(head[:8])[0] == EPOCH_US and head[8] in (0xFD, 0xFE)


def check_tlog_target(out, *, option: str = "--out") -> Path:
    """Check a ``.tlog`` file target (``fly --out``); return its absolute path.

    Refused: empty, not ending in ``.tlog``, an existing folder or non-regular file, or
    an existing non-empty file that is not a tlog written by isjc-cosim.
    """
    if out is None or str(out).strip() == "":
        raise _refuse(out, "is empty; give a .tlog file name", option)
    p = Path(out).expanduser()
    if p.suffix.lower() != ".tlog" or str(out).endswith(("/", os.sep)):
        raise _refuse(out, "expected a file name ending in .tlog", option)
    final = p.resolve()
    check_not_in_package(final, out, option)
    try:
        st = final.stat()
    except FileNotFoundError:
        return final
    if stat.S_ISDIR(st.st_mode):
        raise _refuse(out, "is an existing folder; give a .tlog file name", option)
    if not stat.S_ISREG(st.st_mode):
        raise _refuse(out, "exists and is not a regular file", option)
    if st.st_size and not _written_by_us(final):
        raise _refuse(out, "exists and is not a tlog written by isjc-cosim; it is never "
                      "replaced -- choose another name", option)
    return final



#: a run's result folder, assembled next to ``--out`` and renamed into place when complete
staged_dir = staged_result


# --------------------------------------------------------------------------- one writer

#: First bytes of a lock file of ours (then the holder's pid).
_LOCK_HEAD = b"isjc-cosim lock\n"
#: Descriptors of the locks this process holds: a forked worker closes its copies
#: (:func:`close_inherited_locks`), so a lock lives exactly as long as its holder.
_HELD: set[int] = set()


def lock_path(final: Path) -> Path:
    """The lock file of the output ``final``: ``.NAME.isjc-lock`` beside it."""
    return final.parent / f".{final.name}.isjc-lock"


def _holder(fd: int) -> str:
    try:
        text = os.pread(fd, 64, 0)
    except OSError:
        return ""
    pid = text[len(_LOCK_HEAD):].split(b"\n")[0].decode("ascii", "replace").strip()
    return f" (pid {pid})" if pid.isdigit() else ""


@contextlib.contextmanager
def out_lock(final: Path, out=None, option: str = "--out") -> Iterator[None]:
    """Hold the lock of ``final`` for the block; a second writer of it is refused.

    The lock is :func:`fcntl.flock` on ``.NAME.isjc-lock`` beside ``final``: the kernel
    drops it when its holder dies (even by ``kill -9``), so a stale lock is simply taken
    over.  The file is removed when the block ends; a lock file replaced under us (by
    such a removal) is locked afresh."""
    import fcntl
    path = lock_path(final)
    shown = out if out is not None else final
    path.parent.mkdir(parents=True, exist_ok=True)
    while True:
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC | os.O_NOFOLLOW, 0o666)
        except OSError as exc:
            if exc.errno in (errno.ELOOP, errno.ENOTDIR):
                raise _refuse(shown, f"its lock {path.name} is not a file of ours; remove "
                              "it or choose another --out", option) from None
            raise
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode) or (st.st_size and not os.pread(
                fd, len(_LOCK_HEAD), 0) == _LOCK_HEAD):
            os.close(fd)
            raise _refuse(shown, f"{path} exists and is not an isjc-cosim lock; it is never "
                          "replaced -- move it, or choose another --out", option)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            who = _holder(fd)
            os.close(fd)
            raise _refuse(shown, f"is being written by another isjc-cosim{who}; wait for it "
                          "to finish, or choose another --out", option) from None
        try:
            now = os.stat(path, follow_symlinks=False)
        except FileNotFoundError:
            now = None
        if now is None or (now.st_dev, now.st_ino) != (st.st_dev, st.st_ino):
            os.close(fd)           # removed by the holder we waited on: lock the new one
            continue
        break
    os.ftruncate(fd, 0)
    os.pwrite(fd, _LOCK_HEAD + f"{os.getpid()}\n".encode(), 0)
    _HELD.add(fd)
    try:
        yield
    finally:
        _HELD.discard(fd)
        with contextlib.suppress(OSError):
            os.unlink(path)        # while holding it: a waiter then locks a fresh file
        os.close(fd)


def close_inherited_locks() -> None:
    """In a forked worker: close the copies of the parent's lock descriptors."""
    for fd in list(_HELD):
        with contextlib.suppress(OSError):
            os.close(fd)
    _HELD.clear()


# --------------------------------------------------------------------------- links, files

def refuse_links(root: Path, names, *, option: str = "--out") -> None:
    """Refuse a result folder where one of ``names`` (relative paths we write) is a
    symbolic link, or a folder among them holds one: never write through a link."""
    root = Path(root)
    for rel in names:
        p = root / rel
        if p.is_symlink():
            raise _refuse(root, f"{rel} is a symbolic link; isjc-cosim never writes through "
                          "a link inside a result -- replace it with a folder or file of "
                          "its own", option)
        if p.is_dir():
            for e in os.scandir(p):
                if e.is_symlink():
                    raise _refuse(root, f"{rel}/{e.name} is a symbolic link; isjc-cosim "
                                  "never writes through a link inside a result -- remove "
                                  "it", option)


#: First key of an ``.npz`` written by isjc-cosim (``inspect --save-npz``).
NPZ_MARK = "isjc_cosim"


def check_file_target(out, *, suffix: str, option: str, ours) -> Path:
    """Check a single-file output (``--save-npz``): its absolute path.

    Refused: empty, not ending in ``suffix``, the package, an existing folder, link or
    non-regular file, and an existing file for which ``ours(path)`` is false."""
    if out is None or str(out).strip() == "":
        raise _refuse(out, f"is empty; give a {suffix} file name", option)
    p = Path(out).expanduser()
    if p.suffix.lower() != suffix or str(out).endswith(("/", os.sep)):
        raise _refuse(out, f"expected a file name ending in {suffix}", option)
    if p.is_symlink():
        raise _refuse(out, "is a symbolic link; isjc-cosim never writes through one",
                      option)
    final = p.absolute()
    check_not_in_package(final.resolve(), out, option)
    try:
        st = final.stat()
    except FileNotFoundError:
        return final
    if stat.S_ISDIR(st.st_mode):
        raise _refuse(out, f"is an existing folder; give a {suffix} file name", option)
    if not stat.S_ISREG(st.st_mode):
        raise _refuse(out, "exists and is not a regular file", option)
    if st.st_size and not ours(final):
        raise _refuse(out, f"exists and is not a {suffix} written by isjc-cosim; it is "
                      "never replaced -- choose another name", option)
    return final


def npz_is_ours(path: Path) -> bool:
    """An ``.npz`` written by :func:`write_npz` (its :data:`NPZ_MARK` entry present)."""
    import numpy as np
    try:
        with np.load(path, allow_pickle=False) as z:
            return NPZ_MARK in z.files
    except Exception:  # noqa: BLE001 - anything numpy cannot read is not ours
        return False


def write_npz(out, arrays: dict, *, option: str = "--save-npz") -> Path:
    """Write ``arrays`` to the ``.npz`` ``out`` atomically, under the ``--out`` policy."""
    import numpy as np
    from ..results import _atomic_path
    final = check_file_target(out, suffix=".npz", option=option, ours=npz_is_ours)
    with out_lock(final, out, option):
        with _atomic_path(final) as tmp:
            with open(tmp, "wb") as fh:
                np.savez(fh, **{NPZ_MARK: np.array(TOOL)}, **arrays)
    return final
