"""The output policy and the CLI error boundary: nothing of the user's is ever lost, and
every failure is one line on stderr.

Each test works in a folder of sentinel files (the user's data); every sentinel must
survive byte for byte.  The ``run`` command reads the shipped ``straight.tlog`` for 2
slots; its figures are replaced by a stub (``quick_figures``) because plotting is not
what these tests are about and takes most of a run's time.
"""

from __future__ import annotations

import errno
import json
import os
from pathlib import Path

import pytest

from isjc_cosim.engine import staging as outputs
from isjc_cosim.cli import EXIT_BUG, main
from isjc_cosim.resources import RECORDED_DIR

DATA = Path(__file__).resolve().parents[1] / "data"
SOURCE = str(RECORDED_DIR / "straight.tlog")


def run_args(out) -> list[str]:
    return ["run", "--eve-source", SOURCE, "--slots", "2", "--no-progress", "--out", str(out)]


def sentinels(folder: Path) -> dict[Path, bytes]:
    """A user's files: text, a binary, a file in a subfolder, a hidden file."""
    files = {folder / "thesis.tex": b"\\section{Results}\n",
             folder / "data.bin": bytes(range(256)),
             folder / "notes" / "todo.md": b"- rerun with 5 seeds\n",
             folder / ".hidden": b"keep me"}
    for p, b in files.items():
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(b)
    return files


def assert_intact(files: dict[Path, bytes]) -> None:
    lost = [str(p) for p, b in files.items() if not p.is_file() or p.read_bytes() != b]
    assert not lost, f"user files lost or changed: {lost}"


def one_line_error(capsys, rc, *needles, code=2) -> str:
    err = capsys.readouterr().err.strip()
    assert rc == code, err
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    for n in needles:
        assert n in err, err
    return err


@pytest.fixture
def quick_figures(monkeypatch):
    from isjc_cosim import plots

    def stub(sc, slots, out_dir):
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / "scene.png").write_bytes(b"\x89PNG stub " + str(len(slots)).encode())
        return [out_dir / "scene.png"]

    monkeypatch.setattr(plots, "run_figures", stub)


@pytest.fixture
def workspace(tmp_path, monkeypatch):
    ws = tmp_path / "work"
    ws.mkdir()
    monkeypatch.chdir(ws)
    return ws


# --------------------------------------------------------------------------- data loss

@pytest.mark.parametrize("out", [".", "", "./", "..", "ABS_PARENT"])
def test_out_the_working_folder_or_above_is_refused(workspace, capsys, quick_figures, out):
    files = sentinels(workspace)
    files.update(sentinels(workspace.parent / "above"))
    out = str(workspace.parent) if out == "ABS_PARENT" else out
    one_line_error(capsys, main(run_args(out)), "--out")
    assert_intact(files)
    assert sorted(p.name for p in workspace.iterdir()) == [".hidden", "data.bin", "notes",
                                                           "thesis.tex"]


def test_out_an_existing_file_is_refused(workspace, capsys, quick_figures):
    files = sentinels(workspace)
    (workspace / "somefile.txt").write_text("my results")
    files[workspace / "somefile.txt"] = b"my results"
    one_line_error(capsys, main(run_args("somefile.txt")), "somefile.txt", "not a folder")
    assert_intact(files)


def test_out_a_folder_not_ours_is_refused(workspace, capsys, quick_figures):
    files = sentinels(workspace / "mine")
    one_line_error(capsys, main(run_args("mine")), "mine", outputs.MARKER)
    assert_intact(files)


def test_a_manifest_naming_files_outside_its_folder_is_not_ours(workspace, capsys, quick_figures):
    """A result folder received from elsewhere whose manifest names ``../victim.txt`` or an
    absolute path (with the right hashes) is refused: nothing outside it is deleted."""
    import hashlib
    victim = workspace / "victim.txt"
    victim.write_text("precious user data")
    rec = {"size": victim.stat().st_size, "sha256": hashlib.sha256(victim.read_bytes()).hexdigest()}
    for name, key in (("received", "../victim.txt"), ("received_abs", str(victim))):
        folder = workspace / name
        folder.mkdir()
        (folder / outputs.MARKER).write_text(json.dumps(
            {"tool": outputs.TOOL, "kind": "run", "files": {key: rec}}))
        one_line_error(capsys, main(run_args(name)), name, outputs.MARKER)
        assert victim.read_text() == "precious user data"


def test_rerun_replaces_a_whole_result_but_never_a_users_file(workspace, capsys, quick_figures):
    files = sentinels(workspace)
    assert main(run_args("out/run")) == 0
    run = workspace / "out" / "run"
    first = {p: p.read_bytes() for p in run.rglob("*") if p.is_file()}
    assert run / outputs.MARKER in first and run / "slots.parquet" in first
    # the same command again: the earlier result is replaced as a whole
    capsys.readouterr()
    assert main(run_args("out/run")) == 0
    assert {p.relative_to(run) for p in run.rglob("*")} == {p.relative_to(run) for p in first} \
        | {Path("figures")}
    assert sorted(p.name for p in (workspace / "out").iterdir()) == ["run"]   # nothing hidden left
    # a file the user added to the result folder: refused, named, kept
    (run / "figures" / "annotated.png").write_bytes(b"my annotations")
    (run / "analysis.ipynb").write_text("{}")
    files.update({run / "figures" / "annotated.png": b"my annotations",
                  run / "analysis.ipynb": b"{}"})
    before = {p: p.read_bytes() for p in run.rglob("*") if p.is_file()}
    capsys.readouterr()
    one_line_error(capsys, main(run_args("out/run")), "analysis.ipynb", "figures/annotated.png",
                   "never deleted")
    assert_intact(files)
    assert {p: p.read_bytes() for p in run.rglob("*") if p.is_file()} == before
    # a result file the user changed is theirs now
    (run / "analysis.ipynb").unlink()
    (run / "figures" / "annotated.png").unlink()
    (run / "summary.json").write_text('{"edited": true}')
    one_line_error(capsys, main(run_args("out/run")), "summary.json (changed")
    assert (run / "summary.json").read_text() == '{"edited": true}'
    assert_intact({p: b for p, b in files.items() if run not in p.parents})


def test_run_never_replaces_a_study_folder(workspace, capsys, quick_figures):
    from tests.integration import sweep_helpers
    from isjc_cosim.engine.sweep import run_sweep
    from isjc_cosim.study import study_from_dict
    st = study_from_dict({"study": {"name": "s", "seeds": 1, "slots": 2, "figures": []}},
                         source="s.toml")
    run_sweep(st, workspace / "study", sweep_helpers.fake_run, workers=1)
    before = {p: p.read_bytes() for p in (workspace / "study").rglob("*") if p.is_file()}
    one_line_error(capsys, main(run_args("study")), "study", "never replaces")
    assert_intact(before)


def test_empty_folder_is_used(workspace, quick_figures):
    (workspace / "fresh").mkdir()
    assert main(run_args("fresh")) == 0
    assert (workspace / "fresh" / "slots.parquet").is_file()


# --------------------------------------------------------------------------- fly --out

def _our_tlog(path: Path) -> None:
    from isjc_cosim.scenario import Scenario
    from isjc_cosim.synthetic import telemetry as syn
    from isjc_cosim.synthetic import trajectories
    syn.write_tlog(path, Scenario().geometry.frame(), trajectories.constant_velocity().states(1.0))


@pytest.mark.parametrize("case", ["folder", "text", "foreign_tlog", "text_tlog", "no_suffix",
                                  "empty", "device"])
def test_fly_out_never_replaces_what_is_not_ours(workspace, capsys, case):
    files = sentinels(workspace / "keep")
    target = {"folder": "keep", "text": "keep/thesis.tex", "foreign_tlog": "real.tlog",
              "text_tlog": "notes.tlog", "no_suffix": "flight.txt", "empty": "", "device": "/dev/null"}[case]
    if case == "foreign_tlog":   # a real vehicle's log, stamped with wall-clock time
        files[workspace / "real.tlog"] = (DATA / "ardupilot_copter.tlog").read_bytes()
    if case == "text_tlog":
        files[workspace / "notes.tlog"] = b"not telemetry"
    for p, b in files.items():
        p.write_bytes(b)
    rc = main(["fly", "straight", "--out", target, "--duration", "2"])
    one_line_error(capsys, rc, "--out")
    assert_intact(files)


def test_fly_out_replaces_its_own_tlog(tmp_path):
    p = tmp_path / "f.tlog"
    _our_tlog(p)
    assert outputs.check_tlog_target(str(p)) == p.resolve()
    p.write_bytes(b"")
    assert outputs.check_tlog_target(str(p)) == p.resolve()


# --------------------------------------------------------------------------- the error boundary

def test_unwritable_path_is_one_line(workspace, capsys, quick_figures):
    (workspace / "afile").write_text("x")
    err = one_line_error(capsys, main(run_args("afile/sub/run")), "afile")
    assert "Not a directory" in err
    assert (workspace / "afile").read_text() == "x"


def test_read_only_folder_is_one_line(workspace, capsys, quick_figures, monkeypatch):
    ro = workspace / "ro"
    ro.mkdir()
    if os.geteuid() == 0:
        # root ignores permission bits: the kernel's answer to mkdir in a read-only
        # folder, raised where the staging folder is made
        import tempfile
        real = tempfile.mkdtemp

        def read_only(*a, dir=None, **kw):
            if dir is not None and Path(dir).resolve() == ro.resolve():
                raise PermissionError(errno.EACCES, os.strerror(errno.EACCES),
                                      str(Path(dir) / "x"))
            return real(*a, dir=dir, **kw)

        monkeypatch.setattr(tempfile, "mkdtemp", read_only)
    else:
        ro.chmod(0o555)
    try:
        one_line_error(capsys, main(run_args("ro/run")), "ro", "Permission denied")
    finally:
        ro.chmod(0o755)
    assert list(ro.iterdir()) == []


def test_full_disk_keeps_the_earlier_result(workspace, capsys, quick_figures, monkeypatch):
    assert main(run_args("out/run")) == 0
    run = workspace / "out" / "run"
    before = {p: p.read_bytes() for p in run.rglob("*") if p.is_file()}
    import pyarrow.parquet as pq

    def full(table, where, **kw):      # as the kernel reports it: the file being written
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(where))

    monkeypatch.setattr(pq, "write_table", full)
    capsys.readouterr()
    err = one_line_error(capsys, main(run_args("out/run")), "No space left on device",
                         "out/run/.slots.parquet")
    assert ".partial" not in err                  # the user's --out, not the staging folder
    assert {p: p.read_bytes() for p in run.rglob("*") if p.is_file()} == before
    assert sorted(p.name for p in (workspace / "out").iterdir()) == ["run"]


@pytest.mark.parametrize("exc, needle", [
    (UnicodeDecodeError("utf-8", b"\xff", 0, 1, "invalid start byte"), "UTF-8"),
    (RecursionError("maximum recursion depth exceeded"), "nested too deeply"),
])
def test_decoding_and_nesting_errors_are_one_line(workspace, capsys, monkeypatch, exc, needle):
    from isjc_cosim.app import run as run_cmd

    def boom(*a, **kw):
        raise exc

    monkeypatch.setattr(run_cmd, "load_scenario", boom)
    one_line_error(capsys, main(["run", "mine.toml", "--out", "o"]), needle, "mine.toml")


def test_a_bug_is_one_line_and_a_log_file(workspace, capsys, monkeypatch):
    from isjc_cosim.app import run as run_cmd

    def bug(*a, **kw):
        return 1 / 0

    monkeypatch.setattr(run_cmd, "simulate", bug)
    files = sentinels(workspace)
    err = one_line_error(capsys, main(run_args("results/run")), "internal error",
                         "ZeroDivisionError", code=EXIT_BUG)
    logs = list((workspace / "results").glob("isjc-cosim-error-*.log"))
    assert len(logs) == 1 and str(logs[0].name) in err
    text = logs[0].read_text()
    assert "Traceback" in text and "ZeroDivisionError" in text and "--eve-source" in text
    assert [p.name for p in (workspace / "results").iterdir()] == [logs[0].name]  # no result
    assert_intact(files)


def test_interrupt_is_130(workspace, capsys, monkeypatch):
    from isjc_cosim.app import run as run_cmd

    def interrupted(*a, **kw):
        raise KeyboardInterrupt

    monkeypatch.setattr(run_cmd, "simulate", interrupted)
    assert main(run_args("o")) == 130
    assert "Traceback" not in capsys.readouterr().err
    assert not (workspace / "o").exists()


# --------------------------------------------------------------------------- sweep --out

@pytest.mark.parametrize("out", ["", ".", "somefile.txt", "mine", "run_result"])
def test_sweep_out_not_a_study_folder_is_refused(workspace, capsys, quick_figures, out):
    files = sentinels(workspace)
    (workspace / "somefile.txt").write_text("x")
    files[workspace / "somefile.txt"] = b"x"
    files.update(sentinels(workspace / "mine"))
    if out == "run_result":
        assert main(run_args("run_result")) == 0
        files.update({p: p.read_bytes() for p in (workspace / "run_result").rglob("*")
                      if p.is_file()})
        capsys.readouterr()
    study = workspace / "s.toml"
    study.write_text('[study]\nseeds = 1\nslots = 2\n')
    files[study] = study.read_bytes()
    one_line_error(capsys, main(["sweep", str(study), "--out", out, "--no-progress"]), "--out")
    assert_intact(files)
    assert not (workspace / "out").exists()
    marker = workspace / "run_result" / outputs.MARKER
    if marker.exists():
        assert json.loads(marker.read_text())["kind"] == "run"
