"""Running ``isjc-cosim`` (or any Python child) in a subprocess, and its one-line-error
contract.  The suite's one ``cli`` helper: a test file imports it, never defines its own."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

#: the checkout's root, the folder the ``tests`` package sits in
REPO = Path(__file__).resolve().parents[1]


def cli(*args, timeout=300, cwd=None):
    """``python3 -m isjc_cosim.cli ARGS`` with its output captured as text."""
    return subprocess.run([sys.executable, "-m", "isjc_cosim.cli", *args], capture_output=True,
                          text=True, timeout=timeout, cwd=cwd)


def run_main(capsys, *args):
    """``isjc-cosim ARGS`` in this process (``isjc_cosim.cli.main``): its exit status and
    what it printed, as ``(rc, stdout, stderr)`` from pytest's ``capsys``."""
    from isjc_cosim.cli import main
    rc = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return rc, out, err


def child_env() -> dict:
    """The environment of a child Python process that imports the suite's helpers by name
    (``from tests.integration import sweep_helpers``): the checkout's root first on its
    ``PYTHONPATH``, as pytest puts it first on this process's ``sys.path``."""
    extra = [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]
    return {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), *extra])}


def one_line_error(p, *needles):
    """Exit 2, one line on stderr, no traceback, naming each of ``needles``."""
    assert p.returncode == 2, (p.returncode, p.stderr)
    err = p.stderr.strip()
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    for n in needles:
        assert n in err, err
