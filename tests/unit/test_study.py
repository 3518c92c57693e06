"""Study files: schema validation naming the key, grid expansion, order-free seeding."""

from __future__ import annotations

import functools
import itertools
import json

import pytest

from isjc_cosim.errors import InputError
from isjc_cosim.study import load_study, run_id, run_seed, study_from_dict


def _study(**grid):
    return {"study": {"name": "t", "seeds": 2, "slots": 5}, "grid": grid}


@functools.lru_cache(maxsize=None)
def _library(name: str):
    """A library study, loaded once for the tests that only read it (a load expands and
    validates every run)."""
    return load_study(name)


def test_library_studies_load_and_cover_the_issue():
    fig4 = _library("paper_fig4")
    assert fig4.axes["allocation.mse_max"][0] == 5 and fig4.axes["allocation.mse_max"][-1] == 26
    assert set(fig4.axes["allocation.scheme"]) == {"isjc", "separate"}
    assert fig4.base["eve"]["flightplan"] == "paper_intercept" and len(fig4.replicates) > 1
    man = _library("maneuvers")
    from isjc_cosim.resources import FLIGHTPLAN_DIR
    from isjc_cosim.flight.aircraft import LIBRARY_AIRCRAFT
    plans = {p.stem for p in FLIGHTPLAN_DIR.glob("*.waypoints")}
    fixed_wing = plans - set(LIBRARY_AIRCRAFT)
    assert fixed_wing and set(man.axes["eve.flightplan"]) == fixed_wing
    # the multirotor plans have their own study, flown by the quad
    cop = _library("copter_trackers")
    assert set(cop.axes["eve.flightplan"]) == {p for p, a in LIBRARY_AIRCRAFT.items() if a == "quad"}
    assert cop.base["eve"]["aircraft"] == "quad" and set(cop.axes["tracker.model"]) == {"cv", "imm"}
    assert man.axes["allocation.mse_max"] == [8, 14, 20]
    assert set(man.axes["eve.turbulence"]) == {"none", "moderate"}


def test_coverage_study_crosses_every_plan_with_both_trackers_and_bounds():
    """Every fixed-wing library plan x {cv, imm} x {mc, calibrated}, >= 3 replicates, at
    the default coverage target (the comparison docs/results/coverage/ reports; the
    multirotor plans fly another aircraft, so they cannot share its grid)."""
    from isjc_cosim.flight.aircraft import LIBRARY_AIRCRAFT
    from isjc_cosim.resources import FLIGHTPLAN_DIR
    from isjc_cosim.scenario import Scenario
    cov = _library("coverage")
    plans = {p.stem for p in FLIGHTPLAN_DIR.glob("*.waypoints")} - set(LIBRARY_AIRCRAFT)
    assert plans and set(cov.axes["eve.flightplan"]) == plans
    assert set(cov.axes["tracker.model"]) == {"cv", "imm"}
    assert set(cov.axes["tracker.uncertainty_bound"]) == {"mc", "calibrated"}
    assert len(cov.replicates) >= 3
    assert cov.base["tracker"]["coverage"] == Scenario().tracker.coverage == 0.95


def test_regime_studies_span_what_the_claims_need():
    """>= 5 paper_scale values over 4 decades around the default, >= 3 jamming levels,
    an interior MSE_max between two ends, both schemes, >= 3 replicates; the readings
    study crosses both uncertainty bounds with both baseline readings."""
    import math
    from isjc_cosim.scenario import Scenario
    reg = _library("regimes")
    scales = reg.axes["sensing.paper_scale"]
    default = Scenario().sensing.paper_scale
    assert len(scales) >= 5 and math.log10(max(scales) / min(scales)) >= 4
    assert min(scales) < default < max(scales)
    leak = reg.axes["system.r_leakage"]
    assert len(leak) >= 3 and min(leak) < Scenario().system.r_leakage < max(leak)
    assert len(reg.axes["allocation.mse_max"]) >= 3
    for st in (reg, _library("regimes_readings"), _library("regimes_crb")):
        assert set(st.axes["allocation.scheme"]) == {"isjc", "separate"}
        assert len(st.replicates) >= 3
        assert st.base["eve"]["flightplan"] == "paper_intercept"
    rd = _library("regimes_readings")
    assert set(rd.axes["tracker.uncertainty_bound"]) == {"mc", "gamma"}
    assert set(rd.axes["allocation.baseline_leakage"]) == {"time_scaled", "per_symbol"}
    assert _library("regimes_crb").base["sensing"]["parameter_set"] == "crb"


def test_grid_is_the_product_of_axes_and_replicates():
    st = study_from_dict(_study(**{"allocation.mse_max": [5, 14], "allocation.scheme":
                                   ["isjc", "separate"], "eve.turbulence": ["none", "light"]}))
    runs = st.runs()
    assert len(runs) == 2 * 2 * 2 * 2
    assert len({r.run_id for r in runs}) == len(runs)
    combos = {(r.params["allocation.mse_max"], r.params["allocation.scheme"],
               r.params["eve.turbulence"], r.replicate) for r in runs}
    assert combos == set(itertools.product([5, 14], ["isjc", "separate"], ["none", "light"], [0, 1]))
    for r in runs:
        sc = r.build_scenario()
        assert sc.allocation.mse_max == r.params["allocation.mse_max"]
        assert sc.system.n_slots == 5 and sc.seed == r.seed


def test_seeds_depend_on_parameters_not_order():
    a = study_from_dict(_study(**{"allocation.mse_max": [5, 14], "eve.turbulence": ["none", "light"]}))
    b = study_from_dict(_study(**{"eve.turbulence": ["light", "none"], "allocation.mse_max": [14, 5]}))
    sa = {r.run_id: r.seed for r in a.runs()}
    sb = {r.run_id: r.seed for r in b.runs()}
    # the same runs, listed in another order, get the same ids only when the params
    # dicts compare equal irrespective of key order
    key = lambda r: (r.params["allocation.mse_max"], r.params["eve.turbulence"], r.replicate)
    assert {key(r): r.seed for r in a.runs()} == {key(r): r.seed for r in b.runs()}
    assert sa == sb
    # common random numbers over allocation settings; distinct seeds otherwise
    by = {key(r): r.seed for r in a.runs()}
    assert by[(5, "none", 0)] == by[(14, "none", 0)]
    assert by[(5, "none", 0)] != by[(5, "light", 0)]
    assert by[(5, "none", 0)] != by[(5, "none", 1)]
    # and the master seed changes every seed
    c = study_from_dict({"study": {"seeds": 2, "slots": 5, "seed": 1},
                         "grid": {"allocation.mse_max": [5, 14], "eve.turbulence": ["none", "light"]}})
    assert not set(r.seed for r in c.runs()) & set(sa.values())


def test_oracle_runs_share_the_cv_runs_flights_and_noise():
    """matched and genie are seeded as the cv run of their grid point and replicate
    (paired costs on common random numbers); imm keeps its own seeds."""
    st = study_from_dict(_study(**{"tracker.model": ["cv", "imm", "matched", "genie"],
                                   "eve.flightplan": ["straight", "s_turns"]}))
    seed = {(r.params["tracker.model"], r.params["eve.flightplan"], r.replicate): r.seed
            for r in st.runs()}
    for plan, rep in itertools.product(("straight", "s_turns"), (0, 1)):
        assert seed[("matched", plan, rep)] == seed[("genie", plan, rep)] \
            == seed[("cv", plan, rep)] != seed[("imm", plan, rep)]
    assert seed[("matched", "straight", 0)] != seed[("matched", "straight", 1)]
    assert seed[("matched", "straight", 0)] != seed[("matched", "s_turns", 0)]


def test_run_id_and_seed_are_pure_functions():
    assert run_id({"a": 1, "b": "x"}, 0) == run_id({"b": "x", "a": 1}, 0)
    assert run_id({"a": 1}, 0) != run_id({"a": 1}, 1)
    d = {"seed": 0, "allocation": {"mse_max": 5}, "eve": {"turbulence": "none"}}
    e = {"seed": 9, "allocation": {"mse_max": 26}, "eve": {"turbulence": "none"}}
    assert run_seed(0, 0, d) == run_seed(0, 0, e)
    assert 0 <= run_seed(0, 0, d) < 2 ** 31


def test_range_axis_is_inclusive():
    st = study_from_dict(_study(**{"allocation.mse_max": {"start": 5, "stop": 26, "step": 3}}))
    assert st.axes["allocation.mse_max"] == [5, 8, 11, 14, 17, 20, 23, 26]


def test_nested_tables_equal_dotted_keys():
    a = study_from_dict({"study": {"seeds": 1}, "base": {"eve": {"turbulence": "light"}},
                         "grid": {"allocation": {"mse_max": [5, 6]}}})
    b = study_from_dict({"study": {"seeds": 1}, "base": {"eve.turbulence": "light"},
                         "grid": {"allocation.mse_max": [5, 6]}})
    assert [r.run_id for r in a.runs()] == [r.run_id for r in b.runs()]
    assert [r.seed for r in a.runs()] == [r.seed for r in b.runs()]


@pytest.mark.parametrize("data, key", [
    ({"study": {"seedz": 3}}, "study.seedz"),
    ({"studdy": {}}, "studdy"),
    ({"grid": {"allocation.mse_mx": [5]}}, "grid.allocation.mse_mx"),
    ({"grid": {"allocation.mse_max": [-1]}}, "grid.allocation.mse_max[0]"),
    ({"grid": {"allocation.mse_max": 14}}, "grid.allocation.mse_max"),
    ({"grid": {"allocation.mse_max": []}}, "grid.allocation.mse_max"),
    ({"grid": {"allocation.mse_max": [5, 5]}}, "grid.allocation.mse_max"),
    ({"grid": {"allocation.scheme": ["isjc", "joint"]}}, "grid.allocation.scheme[1]"),
    ({"grid": {"seed": [1, 2]}}, "grid.seed"),
    ({"base": {"eve.turbulance": "none"}}, "base.eve.turbulance"),
    ({"study": {"seeds": 0}}, "study.seeds"),
    ({"study": {"seeds": [1, 1]}}, "study.seeds"),
    ({"study": {"slots": 0}}, "study.slots"),
    ({"study": {"figures": ["fig5"]}}, "study.figures"),
    ({"grid": {"allocation.mse_max": {"start": 5, "stop": 1}}}, "grid.allocation.mse_max"),
])
def test_bad_study_keys_give_one_clear_error(data, key):
    with pytest.raises(InputError) as exc:
        study_from_dict(data, source="s.toml")
    msg = str(exc.value)
    assert "s.toml" in msg and f"'{key}'" in msg and "\n" not in msg


def test_bad_study_file(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text("[study]\nseeds = \n")
    with pytest.raises(InputError, match="bad.toml.*invalid TOML"):
        load_study(p)
    with pytest.raises(InputError, match="no such study"):
        load_study(tmp_path / "missing.toml")
    base = tmp_path / "base.toml"
    base.write_text("[allocation]\nmse_max = 9.0\n")
    p.write_text('[study]\nscenario = "base.toml"\n[grid]\n"allocation.scheme" = ["isjc"]\n')
    assert load_study(p).runs()[0].build_scenario().allocation.mse_max == 9.0


def test_a_key_added_later_reseeds_no_run_at_its_default():
    """A key marked seeded=False leaves every run seed as it was before the key existed
    (the published studies keep their seeds), and changes it once set away from its
    default (outside the allocation section, which never enters a seed); every key added
    since the seeds were fixed carries the mark."""
    from pathlib import Path

    from isjc_cosim.scenario import Scenario, unseeded_defaults
    from isjc_cosim.study import _flatten, _has_dotted

    frozen = {line.strip() for line in
              (Path(__file__).parents[1] / "data" / "seeded_keys.txt").read_text().splitlines()
              if line.strip() and not line.startswith("#")}
    keys = set(_flatten(Scenario().to_dict()))
    late = unseeded_defaults()
    assert late, "no key marked seeded=False: nothing to check"
    assert keys - frozen == set(late), "a new scenario key must be marked seeded=False"
    assert not frozen - keys, "a key that entered the published seeds is gone"
    d = Scenario().to_dict()
    untouched = json_copy(d)
    before = json_copy(d)
    for key in late:                        # the scenario as it was before these keys
        section, leaf = key.rsplit(".", 1)
        del before[section][leaf]
        assert _has_dotted(d, key)
    for rep in (0, 3):
        assert run_seed(11, rep, d) == run_seed(11, rep, before)
    assert d == untouched                   # the caller's scenario is not edited
    for key, default in late.items():
        section, leaf = key.rsplit(".", 1)
        e = json_copy(d)
        e[section][leaf] = default + 2.5 if isinstance(default, float) else None
        if section == "allocation":         # never seeded: runs differing in it share noise
            assert run_seed(11, 0, e) == run_seed(11, 0, d)
        else:
            assert run_seed(11, 0, e) != run_seed(11, 0, d)


def test_published_studies_keep_the_run_seeds_their_pages_were_made_with():
    """The library studies' (run id, seed) pairs hash to what they were when the pages in
    docs/results were generated (tests/data/published_seeds.json): a change that re-seeds
    them, through the seed rule or a default, makes those pages unrepeatable."""
    import hashlib
    from pathlib import Path

    want = json.loads((Path(__file__).parents[1] / "data" / "published_seeds.json").read_text())
    for name, digest in want.items():
        st = _library(name)
        pairs = [list(p) for p in st.seeds()]
        assert hashlib.sha256(json.dumps(pairs).encode()).hexdigest() == digest, name
    assert st.seeds() == [(r.run_id, r.seed) for r in st.runs()]    # the runs' own seeds


def test_a_study_folder_from_before_a_new_key_still_resumes(tmp_path):
    """study.json written before a seeded=False key existed describes the same runs; any
    other difference still refuses the folder."""
    from isjc_cosim.engine.store import Store
    from isjc_cosim.scenario import unseeded_defaults
    from isjc_cosim.study import same_definition

    st = study_from_dict(_study(**{"allocation.mse_max": [5, 14]}))
    Store(tmp_path / "s").open(st, resume=False)
    meta = tmp_path / "s" / "study.json"
    old = json.loads(meta.read_text())
    for key in unseeded_defaults():
        section, leaf = key.rsplit(".", 1)
        del old["base"][section][leaf]
    meta.write_text(json.dumps(old))
    assert Store(tmp_path / "s").check(st, resume=True) == "study"
    for key in unseeded_defaults():          # false is not the number 0
        section, leaf = key.rsplit(".", 1)
        assert not same_definition({**old, "base": {**old["base"], section: {
            **old["base"][section], leaf: False}}}, st.definition())
    old["base"]["tracker"]["accel_psd"] = 3.0
    assert not same_definition(old, st.definition())
    meta.write_text(json.dumps(old))
    with pytest.raises(InputError, match="different study definition"):
        Store(tmp_path / "s").check(st, resume=True)


def json_copy(d):
    return json.loads(json.dumps(d))
