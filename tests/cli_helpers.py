"""Running ``isjc-cosim`` in a subprocess, and its one-line-error contract."""

from __future__ import annotations

import subprocess
import sys


def cli(*args, timeout=300, cwd=None):
    """``python3 -m isjc_cosim.cli ARGS`` with its output captured as text."""
    return subprocess.run([sys.executable, "-m", "isjc_cosim.cli", *args], capture_output=True,
                          text=True, timeout=timeout, cwd=cwd)


def one_line_error(p, *needles):
    """Exit 2, one line on stderr, no traceback, naming each of ``needles``."""
    assert p.returncode == 2, (p.returncode, p.stderr)
    err = p.stderr.strip()
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    for n in needles:
        assert n in err, err
