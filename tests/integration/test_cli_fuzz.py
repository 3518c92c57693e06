"""A seeded fuzz of the command line over flags and output folders.

Every case must end in success (0) or a clean refusal (2: one line, or argparse's usage
and one error line), with no traceback on stderr, and every file of the user's -- the
sentinels, the files they added to an earlier result -- intact, and no hidden staging
folder left behind.  The default suite runs a few dozen derandomised cases; the
``slow`` test runs many more (``pytest -m slow tests/integration/test_cli_fuzz.py
--hypothesis-show-statistics`` prints the cases per class).

The physics is not the subject: ``run`` reads the shipped ``straight.tlog`` for a few
slots, sweeps use the fake run of ``sweep_helpers`` and figures are stubbed.
"""

from __future__ import annotations

import atexit
import contextlib
import io
import os
import shutil
import sys
import tempfile
from pathlib import Path

import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, event, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from isjc_cosim import results  # noqa: E402
from isjc_cosim.engine import staging as outputs  # noqa: E402
from isjc_cosim.cli import main  # noqa: E402
from isjc_cosim.resources import RECORDED_DIR

from tests.integration import sweep_helpers

DATA = Path(__file__).resolve().parents[1] / "data"
SOURCE = str(RECORDED_DIR / "straight.tlog")

#: Output targets, by class: what each names in the workspace (see ``_workspace``).
OUTS = {
    "cwd": ".", "cwd_slash": "./", "empty_string": "", "parent": "..", "cwd_abs": "{ws}",
    "parent_abs": "{parent}", "root": "/", "existing_file": "somefile.txt",
    "user_folder": "mine", "earlier_result": "prev", "earlier_result_user_file": "prevx",
    "inside_result": "prev/sub", "under_a_file": "somefile.txt/run", "device": "/dev/null",
    "study_folder": "study", "new": "out/new", "empty_folder": "empty",
    "tlog_ours": "ours.tlog", "tlog_foreign": "real.tlog", "tlog_new": "new.tlog",
}


def _sentinels(ws: Path) -> dict[Path, bytes]:
    files = {ws / "thesis.tex": b"\\section{Results}\n", ws / "mine" / "data.csv": b"1,2\n",
             ws / ".hidden": b"keep", ws / "somefile.txt": b"my results",
             ws / "real.tlog": (DATA / "ardupilot_copter.tlog").read_bytes()[:4096],
             ws.parent / "above.txt": b"above the working folder"}
    for p, b in files.items():
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(b)
    return files


def _workspace(ws: Path) -> dict[Path, bytes]:
    """Sentinels, two earlier run results (one with a user's file), a study, ours.tlog."""
    files = _sentinels(ws)
    for name in ("prev", "prevx"):
        with outputs.staged_dir(ws / name) as stage:
            (stage / "summary.json").write_text("{}")
            (stage / "figures").mkdir()
            (stage / "figures" / "scene.png").write_bytes(b"png")
    (ws / "prevx" / "my_notes.md").write_bytes(b"notes")
    files[ws / "prevx" / "my_notes.md"] = b"notes"
    from isjc_cosim.engine.sweep import run_sweep
    from isjc_cosim.study import study_from_dict
    run_sweep(_tiny_study(), ws / "study", sweep_helpers.fake_run, workers=1)
    files.update({p: p.read_bytes() for p in (ws / "study").rglob("*") if p.is_file()
                  and p.name != outputs.MARKER})
    (ws / "empty").mkdir()
    from isjc_cosim.scenario import Scenario
    from isjc_cosim.synthetic import telemetry as syn
    from isjc_cosim.synthetic import trajectories
    syn.write_tlog(ws / "ours.tlog", Scenario().geometry.frame(),
                   trajectories.constant_velocity().states(1.0))
    (ws / "study.toml").write_text('[study]\nname = "tiny"\nseeds = 1\nslots = 3\nfigures = []\n'
                                   '[grid]\n"allocation.mse_max" = [8, 14]\n')
    return files


def _tiny_study():
    from isjc_cosim.study import study_from_dict
    return study_from_dict({"study": {"name": "tiny", "seeds": 1, "slots": 3, "figures": []},
                            "grid": {"allocation.mse_max": [8, 14]}}, source="study.toml")


def _maybe_bad(good: list[str], bad: list[str]):
    """Mostly valid values (so that runs get to the output), sometimes bad ones."""
    return st.one_of(st.sampled_from(good), st.sampled_from(good), st.sampled_from(bad))


_BAD_NUM = ["-1", "0", "nan", "inf", "-inf", "abc", ""]
_SEED = _maybe_bad(["0", "7", str(2 ** 31), str(2 ** 40)], ["-1", "x"])


@st.composite
def command(draw):
    cmd = draw(st.sampled_from(["run", "run", "sweep", "fly"]))
    out_class = draw(st.sampled_from(sorted(OUTS)))
    args: list[str]
    if cmd == "run":
        args = ["run", "--eve-source", SOURCE, "--no-progress",
                "--slots", draw(_maybe_bad(["2", "3"], ["-1", "0", "1", "1000000", "x"]))]
        if draw(st.booleans()):
            args += ["--seed", draw(_SEED)]
        if draw(st.booleans()):
            args += ["--mse-max", draw(_maybe_bad(["5", "14", "1e300"], _BAD_NUM))]
        if draw(st.booleans()):
            args += ["--scheme", draw(_maybe_bad(["isjc", "separate"], ["bogus"]))]
    elif cmd == "sweep":
        args = ["sweep", "study.toml", "--no-progress"]
        if draw(st.booleans()):
            args += ["--workers", draw(_maybe_bad(["1", "2"], ["0", "-3", "x"]))]
        if draw(st.booleans()):
            args += ["--resume"]
        if draw(st.booleans()):
            args += ["--dask-wait", draw(_maybe_bad(["1", "30"], _BAD_NUM))]
    else:
        args = ["fly", "straight", "--duration", draw(_maybe_bad(["2", "0.5"],
                                                                 ["0", "-1", "nan", "x"]))]
    args += ["--out", OUTS[out_class]]
    return cmd, out_class, args


_TEMPLATE: dict = {}


def _fresh_workspace(tmp: Path) -> tuple[Path, dict[Path, bytes]]:
    """A copy of one workspace built once per session (a copy of a result folder is
    still a result folder: its manifest holds sizes and hashes, not inodes)."""
    if not _TEMPLATE:
        root = Path(tempfile.mkdtemp(prefix="isjc-fuzz-template-"))
        atexit.register(shutil.rmtree, root, True)
        (root / "work").mkdir()
        files = _workspace(root / "work")
        _TEMPLATE.update(root=root, files={p.relative_to(root): b for p, b in files.items()})
    shutil.copytree(_TEMPLATE["root"], tmp, dirs_exist_ok=True, symlinks=True)
    return tmp / "work", {tmp / rel: b for rel, b in _TEMPLATE["files"].items()}


def _check_case(cmd, out_class, args) -> None:
    with tempfile.TemporaryDirectory(prefix="isjc-fuzz-") as tmp:
        ws, files = _fresh_workspace(Path(tmp))
        old_cwd = os.getcwd()
        os.chdir(ws)
        try:
            argv = [a.format(ws=ws, parent=ws.parent) for a in args]
            err = io.StringIO()
            with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
                try:
                    rc = main(argv)
                except SystemExit as exc:          # argparse: usage and one error line
                    rc = exc.code
            err = err.getvalue()
            event(f"{cmd} --out <{out_class}>: exit {rc}")
            assert rc in (0, 2), (argv, rc, err)
            assert "Traceback" not in err, (argv, err)
            if rc == 2:      # one error line, last; before it only a usage or a progress line
                lines = err.strip().splitlines()
                assert lines and lines[-1].startswith("isjc-cosim"), (argv, err)
                if not lines[0].startswith("usage:"):
                    assert all(not ln.startswith(("isjc-cosim", " ")) for ln in lines[:-1]), \
                        (argv, err)
            lost = [str(p) for p, b in files.items() if not p.is_file() or p.read_bytes() != b]
            assert not lost, (argv, "user files lost", lost)
            hidden = [p.name for p in ws.rglob(".*") if p.name.endswith((".partial", ".old"))]
            assert not hidden, (argv, "staging left behind", hidden)
        finally:
            os.chdir(old_cwd)


@pytest.fixture
def fast_physics(monkeypatch):
    """Stub the figures and the sweep's run function (not what is fuzzed here)."""
    from isjc_cosim import plots
    from isjc_cosim.engine import flights

    def stub(*a, **kw):
        return []

    monkeypatch.setattr(plots, "run_figures", stub)
    monkeypatch.setattr(plots, "study_figures", stub)
    monkeypatch.setattr(flights, "run_spec", sweep_helpers.fake_run)


_FUZZ = dict(deadline=None, derandomize=True, database=None, report_multiple_bugs=False,
             suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


@settings(max_examples=25, **_FUZZ)
@given(case=command())
def test_cli_fuzz_flags_and_outputs(fast_physics, case):
    _check_case(*case)


@pytest.mark.slow
@settings(max_examples=400, **_FUZZ)
@given(case=command())
def test_cli_fuzz_flags_and_outputs_long(fast_physics, case):
    _check_case(*case)


def test_every_output_class_is_drawn():
    """The strategy reaches every output class (the fuzz covers each)."""
    seen = set()

    @settings(max_examples=300, derandomize=True, database=None)
    @given(case=command())
    def collect(case):
        seen.add(case[1])

    collect()
    assert seen == set(OUTS)
