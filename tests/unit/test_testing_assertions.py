"""The plugin's assertions on constructed slot tables: what passes, what fails, and why.

The NEES/NIS of a constructed table come from Gaussian errors drawn with a known
covariance and scored by ``consistency.nees``/``nis``: with the filter's covariance the
errors are consistent; drawn three times wider, the filter is overconfident.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pandas as pd
import pytest
from scipy.stats import binom, chi2

from isjc_cosim import results
from isjc_cosim.evaluation.consistency import nees, nis
from isjc_cosim.testing import assert_c4, assert_consistent, assert_secure


def _row(n: int, **kw) -> dict:
    row = {c: 0.0 for c in results.SLOT_COLUMNS}
    row.update(scheme="isjc", mse_max=14.0, seed=0, flightplan="constructed", slot=n,
               t_s=float(n - 1), scheduled="", n_scheduled=0, n_secure_true=0, n_leaking=0,
               pred_mse=float("nan"), nis=float("nan"), status="an_only" if n == 1 else "optimal")
    row.update(kw)
    return row


def _table(rows):
    return results.slots_frame(rows)


def _filter_table(n_slots: int, rng, scale: float = 1.0):
    """Slots whose errors are N(0, scale^2 P) against a filter reporting P (and S)."""
    rows = []
    A = rng.normal(size=(6, 6))
    P = A @ A.T + 6 * np.eye(6)
    B = rng.normal(size=(4, 4))
    S = B @ B.T + 4 * np.eye(4)
    Lp, Ls = np.linalg.cholesky(P), np.linalg.cholesky(S)
    for n in range(1, n_slots + 1):
        e = scale * Lp @ rng.standard_normal(6)
        y = scale * Ls @ rng.standard_normal(4)
        rows.append(_row(n, nees=nees(e, P, np.zeros(6)),
                         nis=nis(y, S) if n > 1 else float("nan")))
    return _table(rows)


def test_consistent_filter_passes():
    assert_consistent(_filter_table(92, np.random.default_rng(1)))


def test_false_rejection_rate_is_that_of_the_two_bands():
    """Consistent filters fail about 1 - prob^2 of the time (NEES and NIS tested)."""
    rng = np.random.default_rng(7)
    trials, fails, n = 200, 0, 30
    P = np.diag([4.0, 9.0, 1.0, 0.5, 0.2, 0.1])
    for _ in range(trials):
        e = rng.multivariate_normal(np.zeros(6), P, size=n)
        y = rng.standard_normal((n, 4))
        slots = pd.DataFrame({"slot": np.arange(1, n + 1),
                              "nees": np.einsum("ij,ij->i", e, np.linalg.solve(P, e.T).T),
                              "nis": np.r_[np.nan, np.sum(y[1:] ** 2, axis=1)]})
        try:
            assert_consistent(slots, prob=0.95)
        except AssertionError:
            fails += 1
    p = 1 - 0.95 ** 2
    lo, hi = binom.ppf([0.0005, 0.9995], trials, p)
    assert lo <= fails <= hi, (fails, lo, hi)


def test_overconfident_filter_fails_naming_band_and_worst_slots():
    slots = _filter_table(50, np.random.default_rng(2), scale=3.0)
    with pytest.raises(AssertionError) as exc:
        assert_consistent(slots, prob=0.95)
    msg = str(exc.value)
    n = 50
    lo, hi = chi2.ppf([0.025, 0.975], 6 * n) / n
    assert f"[{lo:.3g}, {hi:.3g}] of chi2(6 n)/n" in msg
    assert "overconfident" in msg and f"mean NEES {slots['nees'].mean():.3g} over 50 slots" in msg
    worst = slots.sort_values("nees", ascending=False)["slot"].head(5).tolist()
    listed = re.search(r"worst slots \(slot: NEES\): ([^;]*)", msg).group(1)
    assert [int(s.split(":")[0]) for s in listed.split(", ")] == worst
    # the NIS is also three times too wide: its band is named as well
    m = 49
    lo4, hi4 = chi2.ppf([0.025, 0.975], 4 * m) / m
    assert f"[{lo4:.3g}, {hi4:.3g}] of chi2(4 n)/n" in msg


def test_pessimistic_filter_fails_with_the_smallest_slots():
    slots = _filter_table(50, np.random.default_rng(3), scale=0.4)
    with pytest.raises(AssertionError, match="below \\(pessimistic") as exc:
        assert_consistent(slots)
    best = slots.sort_values("nees")["slot"].iloc[0]
    assert re.search(rf"worst slots \(slot: NEES\): {best}:", str(exc.value))


def test_burn_in_leaves_out_the_initial_transient():
    slots = _filter_table(92, np.random.default_rng(4))
    slots.loc[slots["slot"] <= 3, "nees"] = 500.0         # an initialisation transient
    with pytest.raises(AssertionError, match="worst slots \\(slot: NEES\\): 1: 500"):
        assert_consistent(slots)
    assert_consistent(slots, burn_in=3)


def test_min_inside_requires_the_share_in_the_per_slot_band():
    slots = _filter_table(92, np.random.default_rng(5))
    lo, hi = chi2.ppf([0.025, 0.975], 6)
    share = float(np.mean((slots["nees"] >= lo) & (slots["nees"] <= hi)))
    assert_consistent(slots, min_inside=share - 0.01)
    with pytest.raises(AssertionError, match="fewer than the required"):
        assert_consistent(slots, min_inside=min(share + 0.02, 1.0))


def test_missing_nees_fails_and_missing_nis_is_not_tested():
    slots = _filter_table(40, np.random.default_rng(6))
    slots["nis"] = float("nan")
    assert_consistent(slots)
    slots["nees"] = float("nan")
    with pytest.raises(AssertionError, match="no finite NEES"):
        assert_consistent(slots)


# ------------------------------------------------------------------------ assert_secure

def _secure_table(triples):
    """Per slot (scheduled, securely served, leaking above R_Leakage)."""
    return _table([_row(i + 1, n_scheduled=k, n_secure_true=s, n_leaking=leak,
                        max_true_leakage=0.01 * (1 + leak), min_true_rate=1.0)
                   for i, (k, s, leak) in enumerate(triples)])


def test_secure_run_passes_and_outage_is_counted_over_scheduled_users():
    assert_secure(_secure_table([(0, 0, 0), (5, 5, 0), (4, 4, 0)]))
    slots = _secure_table([(0, 0, 0), (5, 4, 1), (5, 3, 2), (10, 10, 0)])  # 3 of 20 leak
    assert_secure(slots, max_outage=0.15)
    with pytest.raises(AssertionError) as exc:
        assert_secure(slots, max_outage=0.1)
    msg = str(exc.value)
    assert "secrecy outage 0.15 > max_outage 0.1" in msg and "3 of 20 scheduled users" in msg
    assert "worst slots (slot: count/scheduled" in msg and msg.index("3: 2/5") < msg.index("2: 1/5")


def test_the_assertion_tests_the_summary_s_outage_and_names_the_second_meaning():
    """Users short of R_min that do not leak are no secrecy outage (the summary's rate
    and the assertion's agree); they are insecure service, asserted by its own name."""
    slots = _secure_table([(5, 3, 1), (5, 5, 0), (6, 4, 0)])    # 1 of 16 leaks, 4 insecure
    rate = results.summarise(slots)["secrecy_outage_rate"]
    assert rate == pytest.approx(1 / 16)
    assert_secure(slots, max_outage=rate)
    with pytest.raises(AssertionError, match="secrecy outage 0.0625 > max_outage"):
        assert_secure(slots, max_outage=np.nextafter(rate, 0.0))
    assert_secure(slots, max_outage=rate, max_insecure=0.25)
    with pytest.raises(AssertionError) as exc:
        assert_secure(slots, max_outage=rate, max_insecure=0.2)
    msg = str(exc.value)
    assert "insecure-service rate 0.25 > max_insecure 0.2" in msg and "4 of 16" in msg
    assert "secrecy outage" not in msg


def test_a_run_that_serves_nobody_is_not_called_secure():
    with pytest.raises(AssertionError, match="no user was scheduled"):
        assert_secure(_secure_table([(0, 0, 0), (0, 0, 0)]))


# ------------------------------------------------------------------------ assert_c4

def test_c4_checked_only_where_the_allocator_applied_it():
    rows = [_row(1), _row(2, pred_mse=13.9), _row(3, pred_mse=14.0 * (1 + 1e-8)),
            _row(4, pred_mse=30.0, status="an_only"), _row(5, pred_mse=40.0, status="solver_failed")]
    assert_c4(_table(rows))


def test_c4_violation_names_the_slots():
    rows = [_row(1), _row(2, pred_mse=13.0), _row(3, pred_mse=14.5), _row(4, pred_mse=15.4)]
    with pytest.raises(AssertionError) as exc:
        assert_c4(_table(rows))
    msg = str(exc.value)
    assert "in 2 of 3 slots" in msg and "4: 15.4 > 14 (+10%), 3: 14.5 > 14" in msg


def test_c4_unreported_or_never_applied_fails():
    with pytest.raises(AssertionError, match="2: nan > 14"):
        assert_c4(_table([_row(1), _row(2)]))
    with pytest.raises(AssertionError, match="never applied"):
        assert_c4(_table([_row(1), _row(2, status="an_only", pred_mse=1.0)]))
    assert math.isinf(_table([_row(2, pred_mse=1e9, mse_max=math.inf)])["mse_max"][0])
    assert_c4(_table([_row(2, pred_mse=1e9, mse_max=math.inf)]))
