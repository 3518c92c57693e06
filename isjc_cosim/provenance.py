"""What made a number: the software versions and the machine's arithmetic.

A seeded run is bit-exact on one machine.  On another, the BLAS kernel OpenBLAS picks for
the CPU, numpy's SIMD level and the solvers' builds round floating sums in another order,
and the closed loop (beam -> echo -> tracker -> next beam) carries those last bits forward
(``docs/calibration.md``, "Reproducibility across machines").  A sweep records
:func:`software` and :func:`machine` in its ``timing.json`` so that a results page names
the software that made its numbers, not the software that drew the page.
"""

from __future__ import annotations

import os
import platform
from importlib import metadata

#: the packages whose arithmetic or behaviour enters a run's numbers, in page order
#: (the first nine are the ones every page names; the rest are the solvers' and the
#: tables' own libraries)
VERSIONED = ("numpy", "scipy", "pandas", "cvxpy", "clarabel", "jsbsim", "pymavlink",
             "filterpy", "matplotlib", "highspy", "scs", "osqp", "qdldl", "pyarrow")
#: environment variables that change the arithmetic of a process started under them
ARITHMETIC_ENV = ("OPENBLAS_CORETYPE", "OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS",
                  "NPY_DISABLE_CPU_FEATURES", "MKL_NUM_THREADS")


def software() -> dict[str, str]:
    """``{"isjc-cosim": ..., "Python": ..., package: version}`` of this environment."""
    from . import __version__
    out = {"isjc-cosim": __version__, "Python": platform.python_version()}
    for name in VERSIONED:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _blas_kernel() -> str:
    """OpenBLAS's kernel for this CPU (what numpy's BLAS rounds with), if it says."""
    try:
        import numpy as np
        cfg = np.show_config(mode="dicts") or {}
        blas = cfg.get("Build Dependencies", {}).get("blas", {})
        name = f"{blas.get('name', '?')} {blas.get('version', '')}".strip()
    except Exception:                     # an older numpy without mode="dicts"
        name = "?"
    try:
        import ctypes

        import numpy as np
        libs = [p for p in _numpy_libs(np) if "openblas" in os.path.basename(p).lower()]
        for path in libs:
            lib = ctypes.CDLL(path)
            for sym in ("scipy_openblas_get_corename64_", "openblas_get_corename64_",
                        "openblas_get_corename"):
                fn = getattr(lib, sym, None)
                if fn is not None:
                    fn.restype = ctypes.c_char_p
                    return f"{name} ({fn().decode()})"
    except Exception:
        pass
    return name


def _numpy_libs(np) -> list[str]:
    from pathlib import Path
    root = Path(np.__file__).resolve().parent
    out = []
    for d in (root.parent / "numpy.libs", root / ".dylibs", root / "_core"):
        if d.is_dir():
            out += [str(p) for p in d.iterdir() if "blas" in p.name.lower()]
    return out


def machine() -> dict[str, object]:
    """The machine's arithmetic: CPU, numpy's SIMD features, the BLAS kernel, and the
    environment variables that change them."""
    try:
        from numpy._core._multiarray_umath import __cpu_features__ as feats
    except ImportError:                  # numpy < 2
        from numpy.core._multiarray_umath import __cpu_features__ as feats
    return {"cpu": _cpu_model(), "arch": platform.machine(),
            "numpy_simd": sorted(k for k, v in feats.items() if v),
            "blas": _blas_kernel(),
            "env": {k: os.environ[k] for k in ARITHMETIC_ENV if k in os.environ}}


def software_line(versions: dict[str, str]) -> str:
    """``isjc-cosim 0.1.0, Python 3.11.7, numpy 2.4.6, ...`` (a page's Software line)."""
    return ", ".join(f"{k} {v}" for k, v in versions.items())
