"""Fuzz: scenario files, study files and the options of ``run`` and ``fly``.

Hostile values go into every scenario field (the fields are read from the scenario
model, so fields added later are fuzzed too); every case must load cleanly with all its
numbers inside the bounds its field states, or be refused naming the file and the
dotted key (the option, for CLI flags).  Accepted corners run 3 slots on a recorded
track.  Classes: 3 (decoding), 4 (numbers), 5 (work), 8 (naming).
"""

from __future__ import annotations

import json
import random

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tests.fuzz.fuzz_harness import (HOSTILE_NUMBERS, HOSTILE_OTHER, expect_clean, field_default,
                          run_cli, scenario_fields, toml_text, undecodable_variants,
                          within_bounds)
from isjc_cosim.errors import InputError
from isjc_cosim.scenario import Scenario, load_scenario
from isjc_cosim.study import MAX_RUNS, load_study

FIELDS = scenario_fields()
KEYS = sorted(FIELDS)
FUZZ = settings(max_examples=100, derandomize=True, database=None, deadline=None,
                suppress_health_check=list(HealthCheck))
FUZZ_SLOW = settings(FUZZ, max_examples=3000)


@st.composite
def hostile_value(draw, key: str):
    """A value for ``key``: a hostile number or object, the default with one entry made
    hostile, or a value just inside or outside the field's bounds."""
    f = FIELDS[key]
    default = field_default(f)
    kind = draw(st.sampled_from(["number", "other", "entry", "edge", "float"]))
    if kind == "number":
        return draw(st.sampled_from(HOSTILE_NUMBERS))
    if kind == "other":
        return draw(st.sampled_from(HOSTILE_OTHER))
    if kind == "float":
        return draw(st.floats(allow_nan=True, allow_infinity=True))
    if kind == "entry" and isinstance(default, list) and default:
        v = json.loads(json.dumps(default))
        i = draw(st.integers(0, len(v) - 1))
        bad = draw(st.sampled_from(HOSTILE_NUMBERS + ["x", True, []]))
        if isinstance(v[i], list):
            v[i][draw(st.integers(0, len(v[i]) - 1))] = bad
        else:
            v[i] = bad
        return v
    lo, hi = f.metadata.get("lo"), f.metadata.get("hi")
    edges = [b for b in (lo, hi) if isinstance(b, (int, float))]
    if not edges:
        return default
    b = draw(st.sampled_from(edges))
    step = draw(st.sampled_from([0, 1e-9, -1e-9, 1, -1]))
    v = b + step * max(1.0, abs(b)) if isinstance(b, float) or step not in (0, 1, -1) else b + step
    if isinstance(default, list):
        return [v] * len(default) if default and not isinstance(default[0], list) else default
    return v


@st.composite
def hostile_scenario(draw):
    keys = draw(st.lists(st.sampled_from(KEYS), min_size=1, max_size=3, unique=True))
    return {k: draw(hostile_value(k)) for k in keys}


def _check_scenario_case(tmp_path, flat: dict) -> None:
    p = tmp_path / "fuzz.toml"
    try:
        text = toml_text(flat)
    except TypeError:
        return
    p.write_text(text, encoding="utf-8")
    out = expect_clean(lambda: load_scenario(p), "4 numbers", str(p))
    if isinstance(out, InputError):
        assert out.source == str(p) and out.key is not None, str(out)   # 8: file and key
        assert out.key in FIELDS or out.key.split(".")[0] in Scenario.__dataclass_fields__, str(out)
        return
    d = out.to_dict()
    for key, f in FIELDS.items():          # what loads is inside every stated bound
        node = d
        for part in key.split("."):
            node = node[part]
        assert within_bounds(f, node), (key, node)


@FUZZ
@given(flat=hostile_scenario())
def test_fuzz_scenario_values(tmp_path_factory, flat):
    _check_scenario_case(tmp_path_factory.mktemp("sc"), flat)


@pytest.mark.slow
@FUZZ_SLOW
@given(flat=hostile_scenario())
def test_fuzz_scenario_values_long(tmp_path_factory, flat):
    _check_scenario_case(tmp_path_factory.mktemp("sc"), flat)


def test_undecodable_scenario_and_study_files(tmp_path, capsys):
    """Class 3: Latin-1, UTF-16, binary, NUL bytes, nesting too deep for the parser."""
    base = toml_text({"system.slot_s": 1.0, "seed": 3})
    for name, payload in undecodable_variants(base).items():
        p = tmp_path / f"{name}.toml"
        p.write_bytes(payload)
        for cmd in ("run", "sweep"):
            rc, err = run_cli([cmd, str(p), "--out", str(tmp_path / "o")], capsys, "3 decoding",
                              str(p))
            assert rc == 2, (name, cmd, err)
    assert not (tmp_path / "o").exists()


# --------------------------------------------------------------------------- corners run

def _corner_cases() -> list[tuple[str, object]]:
    """(key, value) at each stated bound of every numeric field that the slot loop uses
    (the eve section is the flight's, fuzzed through ``fly``)."""
    out = []
    for key, f in FIELDS.items():
        if key.startswith("eve.") or key in ("system.n_slots", "system.n_users"):
            continue
        default = field_default(f)
        for b in (f.metadata.get("lo"), f.metadata.get("hi")):
            if b is None or isinstance(default, str):
                continue
            if isinstance(default, list):
                if default and isinstance(default[0], list):
                    continue                 # users_en: rows at the bound are in the slow run
                bs = b if isinstance(b, tuple) else (b,) * len(default)
                v = [type(d)(x) for d, x in zip(default, bs)]
                if key == "geometry.iuav_enu":
                    v[2] = max(v[2], 1.0)
            else:
                v = type(default)(b)
            if f.metadata.get("lo_open") and b is f.metadata.get("lo"):   # just inside
                v = ([x + 1e-3 * max(1.0, abs(x)) for x in v] if isinstance(v, list)
                     else v + 1e-3 * max(1.0, abs(v)))
            out.append((key, v))
    return out


def _corner_params(cases):
    return [pytest.param(key, v, id=f"{key}={str(v)[:30]}") for key, v in cases]


CORNERS = _corner_cases()


def _run_corner(track, key, value):
    from isjc_cosim.cosim import simulate
    sc = Scenario().replace(**{key: value})          # a value at a stated bound loads
    slots, summary = expect_clean(lambda: simulate(sc, track, n_slots=3), "4 numbers")
    assert len(slots) == 3
    # a weak echo is no measurement, never a diverged filter: finite estimates and
    # positive definite covariances (NEES >= 0)
    est = slots[["est_x", "est_y", "est_z", "est_vx", "est_vy", "est_vz"]].to_numpy()
    assert np.isfinite(est).all() and (slots["nees"] >= 0).all(), slots[["slot", "nees"]]


@pytest.mark.parametrize("key, value", _corner_params(random.Random(17).sample(CORNERS, 4)))
def test_bound_corners_run(recorded_track, key, value):
    """A scenario at a stated bound runs: no failure deep inside (class 4)."""
    _run_corner(recorded_track("straight"), key, value)


@pytest.mark.slow
@pytest.mark.parametrize("key, value", _corner_params(CORNERS))
def test_bound_corners_run_all(recorded_track, key, value):
    _run_corner(recorded_track("straight"), key, value)


# --------------------------------------------------------------------------- options

RUN_OPTIONS = [("--mse-max", ["nan", "inf", "-1", "0", "1e300"]),
               ("--seed", ["-1", str(2**63), str(2**64)]),
               ("--slots", ["-5", "0", "1", "10001", str(2**63)])]
FLY_OPTIONS = [("--duration", ["inf", "nan", "-1", "0", "1e7", "3601"]),
               ("--rate", ["0", "nan", "51", "1e300"]),
               ("--seed", ["-1", str(2**63)]),
               ("--wind", [["nan", "0", "0"], ["0", "1e300", "0"], ["0", "0", "inf"]])]


def test_cli_option_values(tmp_path, capsys, recorded_tlog):
    """Classes 4, 5 and 8: bad option values end in one line naming the option, before
    any flight or slot is computed; a valid value runs."""
    src = str(recorded_tlog("straight"))
    for opt, values in RUN_OPTIONS:
        for v in values:
            rc, err = run_cli(["run", "--eve-source", src, "--slots", "3", opt, v, "--out",
                               str(tmp_path / "o"), "--no-progress"], capsys, "8 naming", opt)
            assert rc == 2, (opt, v, err)
    for opt, values in FLY_OPTIONS:
        for v in values:
            argv = ["fly", "straight", "--out", str(tmp_path / "f.tlog"), opt] + (
                v if isinstance(v, list) else [v])
            rc, err = run_cli(argv, capsys, "5 work" if opt == "--duration" else "8 naming", opt)
            assert rc == 2, (opt, v, err)
    assert not (tmp_path / "o").exists() and not (tmp_path / "f.tlog").exists()
    rc, err = run_cli(["fly", "straight", "--duration", "1", "--out", str(tmp_path / "f.tlog")],
                      capsys, "5 work")
    assert rc == 0 and (tmp_path / "f.tlog").exists()


def test_unbounded_work_is_refused_before_it_starts(tmp_path, capsys):
    """Class 5: a 5000 s slot, a flight beyond the longest, more slots than the cap."""
    for flat, key in (({"system.slot_s": 5000.0}, "system.slot_s"),
                      ({"system.slot_s": 10.0, "system.n_slots": 1000}, "system.n_slots"),
                      ({"system.n_slots": 10**6}, "system.n_slots")):
        p = tmp_path / "w.toml"
        p.write_text(toml_text(flat))
        rc, err = run_cli(["run", str(p), "--slots", "2", "--out", str(tmp_path / "o")], capsys,
                          "5 work", key, "--slots")
        assert rc == 2 and str(p) in err, err


# --------------------------------------------------------------------------- studies

@st.composite
def hostile_study(draw):
    study = {}
    if draw(st.booleans()):
        study["seeds"] = draw(st.sampled_from([0, 1, 3, -1, 10**9, [1, 1], [2**63], "x", 2.5]))
    if draw(st.booleans()):
        study["seed"] = draw(st.sampled_from([0, -1, 2**63 - 1, 2**63, 1.5, "s"]))
    if draw(st.booleans()):
        study["slots"] = draw(st.sampled_from([2, 3, 0, 1, 10**6, 2**63, 3.0, "3"]))
    grid = {}
    for key in draw(st.lists(st.sampled_from(KEYS), max_size=3, unique=True)):
        if key == "seed":
            continue
        form = draw(st.sampled_from(["list", "range", "scalar"]))
        if form == "range":
            grid[key] = {"start": draw(st.sampled_from([0, 1, -1e300, 5])),
                         "stop": draw(st.sampled_from([1, 10, 1e300, 5, float("inf")])),
                         "step": draw(st.sampled_from([1, 1e-300, 0.5, 0, float("nan")]))}
        elif form == "list":
            grid[key] = draw(st.lists(hostile_value(key), min_size=0, max_size=4))
        else:
            grid[key] = draw(hostile_value(key))
    return {"study": study, "grid": grid}


def _check_study_case(tmp_path, data: dict) -> None:
    lines = ["[study]"] + [f"{k} = {_tv(v)}" for k, v in data["study"].items()] + ["[grid]"]
    for k, v in data["grid"].items():
        lines.append(f"{json.dumps(k)} = {_tv(v)}")
    p = tmp_path / "study.toml"
    p.write_text("\n".join(lines) + "\n", encoding="utf-8")
    out = expect_clean(lambda: load_study(p), "4 numbers", str(p))
    if isinstance(out, InputError):
        assert out.source == str(p) or str(p) in str(out), str(out)
        return
    runs = out.runs()
    assert 1 <= len(runs) <= MAX_RUNS
    for r in runs[:20]:
        sc = r.build_scenario().to_dict()
        for key, f in FIELDS.items():
            node = sc
            for part in key.split("."):
                node = node[part]
            assert within_bounds(f, node), (key, node)


def _tv(v):
    from tests.fuzz.fuzz_harness import toml_value
    return toml_value(v)


@FUZZ
@given(data=hostile_study())
def test_fuzz_study_files(tmp_path_factory, data):
    try:
        _tv(data)
    except TypeError:
        return
    _check_study_case(tmp_path_factory.mktemp("st"), data)


@pytest.mark.slow
@settings(FUZZ_SLOW, max_examples=1500)
@given(data=hostile_study())
def test_fuzz_study_files_long(tmp_path_factory, data):
    try:
        _tv(data)
    except TypeError:
        return
    _check_study_case(tmp_path_factory.mktemp("st"), data)
