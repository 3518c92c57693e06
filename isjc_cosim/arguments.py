"""Argument checks of the public Python API: one :class:`InputError` naming the argument.

The functions of :data:`isjc_cosim.__all__` call these first, so a wrong type or value
(``simulate(42, ...)``, ``n_slots=2.5``, ``tracker=object()``, ``workers=0``) ends in
one error that says which argument and what was expected, never a ``TypeError``,
``AttributeError`` or numpy's ``ValueError`` from deep inside the slot loop.
"""

from __future__ import annotations

import math
import numbers
import os
from typing import Any, Iterable

from .errors import InputError

#: most local worker processes a sweep or search starts: each holds its own interpreter,
#: JSBSim and solver (about 190 MB), so a mistyped count stops at the argument check
#: instead of forking until memory runs out
MAX_WORKERS = 1024


def check_sysid(value: Any, name: str) -> int | None:
    """A MAVLink system id, 1..255 (0 addresses every system: no vehicle sends as 0);
    None picks the one vehicle that sends positions."""
    return check_int(value, name, lo=1, hi=255, optional=True)


def _got(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def check_path(value: Any, name: str, *, optional: bool = False) -> Any:
    """A path: a non-empty ``str`` or :class:`os.PathLike` without NUL (or None)."""
    if value is None and optional:
        return None
    if isinstance(value, os.PathLike):
        value = os.fspath(value)
        if isinstance(value, bytes):
            value = os.fsdecode(value)
    if not isinstance(value, str) or not value.strip():
        raise InputError(f"expected a path (str or os.PathLike), got {_got(value)}", key=name)
    if "\0" in value:
        raise InputError("the path holds a NUL character", key=name)
    return value


def check_int(value: Any, name: str, *, lo: int, hi: int | None = None,
              optional: bool = False) -> int | None:
    """An integer in [lo, hi]: ``bool``, floats (``2.5``, ``nan``) and strings refused."""
    if value is None and optional:
        return None
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise InputError(f"expected an integer, got {_got(value)}", key=name)
    v = int(value)
    if v < lo or (hi is not None and v > hi):
        rng = f">= {lo}" if hi is None else f"in {lo}..{hi}"
        raise InputError(f"expected an integer {rng}, got {v}", key=name)
    return v


def check_number(value: Any, name: str, *, lo: float = -math.inf, hi: float = math.inf,
                 optional: bool = False, open_lo: bool = False) -> float | None:
    """A finite real number in [lo, hi] (``(lo, hi]`` with ``open_lo``)."""
    if value is None and optional:
        return None
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise InputError(f"expected a number, got {_got(value)}", key=name)
    v = float(value)
    if not math.isfinite(v) or v < lo or v > hi or (open_lo and v == lo):
        left = "(" if open_lo else "["
        raise InputError(f"expected a finite number in {left}{lo:g}, {hi:g}], got {_got(value)}",
                         key=name)
    return v


def check_bool(value: Any, name: str) -> bool:
    if not isinstance(value, bool):
        raise InputError(f"expected True or False, got {_got(value)}", key=name)
    return value


def check_str(value: Any, name: str, *, optional: bool = False) -> str | None:
    if value is None and optional:
        return None
    if not isinstance(value, str):
        raise InputError(f"expected a string, got {_got(value)}", key=name)
    if "\0" in value:
        raise InputError("the string holds a NUL character", key=name)
    return value


def check_implements(obj: Any, name: str, methods: Iterable[str], protocol: str) -> None:
    """``obj`` is None or has every one of ``methods`` callable (a protocol's shape)."""
    if obj is None:
        return
    missing = [m for m in methods if not callable(getattr(obj, m, None))]
    if missing:
        raise InputError(f"{type(obj).__name__} does not implement {protocol} (no "
                         f"{', '.join(missing)}); see docs/api.md", key=name)


def check_options(options: dict, fn, name: str) -> None:
    """Every key of ``options`` is a keyword parameter of ``fn``."""
    import inspect
    params = inspect.signature(fn).parameters
    known = [p for p, v in params.items() if v.kind is v.KEYWORD_ONLY]
    for k in options:
        if k not in known:
            raise InputError(f"unknown option (known: {', '.join(known)})", key=f"{name}.{k}")


def check_slots_table(slots: Any, name: str, columns: Iterable[str]) -> None:
    """A non-empty pandas DataFrame holding ``columns`` (a run's ``slots`` table)."""
    import pandas as pd
    if not isinstance(slots, pd.DataFrame):
        raise InputError(f"expected a run's slots table (a pandas DataFrame), got "
                         f"{_got(slots)}", key=name)
    missing = [c for c in columns if c not in slots.columns]
    if missing:
        raise InputError(f"lacks the column(s) {', '.join(missing)} of a slots table "
                         "(isjc_cosim.results.SLOT_COLUMNS)", key=name)
    if slots.empty:
        raise InputError("holds no slot", key=name)
