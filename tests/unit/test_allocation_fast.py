"""Fast allocation path: exact reductions checked against independent forms."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from tests.allocation_cases import make_slot_problems

from isjc_cosim.isjc.allocation import conic, fast, reduction, solvers
from isjc_cosim.isjc.allocation.verify import verify_allocation, VERIFY_TOL, predicted_mse, sdr_residuals
from isjc_cosim.isjc.sensing.information import required_snr
from isjc_cosim.isjc.physics.array import upa_steering


def test_steering_vectors_become_real():
    rng = np.random.default_rng(0)
    V = np.array([upa_steering(t, f, 4, 4) * np.exp(1j * ph) for t, f, ph in
                  zip(rng.uniform(-np.pi, np.pi, 8), rng.uniform(-1.5, 1.5, 8),
                      rng.uniform(0, 6, 8))])
    T, R = reduction._realify(V)
    assert np.allclose(T.conj().T @ T, np.eye(16), atol=1e-13)
    # R holds T^H (alpha v): same Gram moduli as V (phases are free in v v^H)
    G_v = np.abs(V.conj() @ V.T)
    G_r = np.abs(R @ R.T)
    assert np.allclose(G_v, G_r, atol=1e-10)
    assert reduction._realify(rng.standard_normal((3, 16)) + 1j * rng.standard_normal((3, 16))) is None


def test_real_and_complex_span_models_agree():
    """The real-symmetric reduction (conjugation symmetry) loses nothing: same optimum."""
    for p in make_slot_problems(4, 11, n_users=4):
        users = (0, 1, 2, 3)
        rr = fast.solve_feasibility_fast(p, users, field="real", objective="margin")
        rc = fast.solve_feasibility_fast(p, users, field="complex", objective="margin")
        assert rr.info["field"] == "real" and rc.info["field"] == "complex"
        assert rr.feasible == rc.feasible
        assert rr.info["margin"] == pytest.approx(rc.info["margin"], rel=1e-4, abs=1e-7)


def test_scalar_c4_equals_lmi_form():
    """C4 as a^H W_e a >= s_min / snr_per_w equals the C5 LMIs' smallest feasible SNR."""
    import cvxpy as cp

    for p in make_slot_problems(3, 5, n_users=2):
        d = np.sqrt(np.diag(p.c_pred))
        Ci = np.linalg.inv(p.c_pred) * np.outer(d, d)
        Js = p.fisher_per_snr * np.outer(d, d)
        s = cp.Variable(nonneg=True)
        t = cp.Variable(6)
        cons = [cp.sum(cp.multiply(d ** 2, t)) <= p.mse_max]
        for i in range(6):
            e = np.zeros((6, 1))
            e[i] = 1.0
            L = cp.bmat([[Ci + s * Js, e], [e.T, cp.reshape(t[i], (1, 1), order="C")]])
            cons.append(0.5 * (L + L.T) >> 0)
        cp.Problem(cp.Minimize(s), cons).solve(solver=cp.CLARABEL)
        s_min = required_snr(p.c_pred, p.fisher_per_snr, p.mse_max)
        assert s.value == pytest.approx(s_min, rel=1e-5)
        # and the share tau reproduces Tr(C_hat) = MSE_max at the MRT sensing SNR
        tau = reduction.c4_sensing_fraction(p)
        snr = tau * p.snr_per_w * p.p_max * np.vdot(p.a_sense, p.a_sense).real
        assert predicted_mse(p, snr) == pytest.approx(p.mse_max, rel=1e-8)


def _ref():
    from isjc_cosim.isjc.allocation.reference import solve_feasibility_reference
    return solve_feasibility_reference


def _check_against_reference(p, users):
    """The default pipeline (zero-forcing witness first) and the SDR-only pipeline give
    the reference's verdict; their beamformers / SDR matrices pass the numpy checks."""
    rf = fast.solve_feasibility_fast(p, users, witness=False)
    rw = fast.solve_feasibility_fast(p, users)
    rr = _ref()(p, users)
    assert not rr.solver_failed
    assert rf.feasible == rr.feasible == rw.feasible
    if rf.feasible:
        res = sdr_residuals(p, users, rf.W_users, rf.W_e)
        assert res["max"] <= VERIFY_TOL, res           # C3 checked on the full 16-dim ball
    if rw.feasible and rw.info["stage"] == "witness":
        assert verify_allocation(p, users, rw.w_users, rw.w_e).ok
    return rf.feasible


def test_fast_agrees_with_reference_tiny():
    """Same verdict as the full-space cvxpy model on 2x2 arrays (seconds): one feasible and
    one infeasible set; the fast W's pass the numpy check on the full 4-dim ball."""
    p = make_slot_problems(1, 23, n_users=2, array=(2, 2))[0]
    assert _check_against_reference(dataclasses.replace(p, r_min=2.0), (0, 1))
    assert not _check_against_reference(dataclasses.replace(p, r_min=9.0), (0, 1))


@pytest.mark.slow
def test_fast_agrees_with_reference_small():
    """Same verdict as the full 16-dim cvxpy model; returned W's pass the numpy check."""
    p_feas = make_slot_problems(1, 3, n_users=2)[0]
    assert _check_against_reference(p_feas, (0, 1))
    p_inf = dataclasses.replace(make_slot_problems(1, 4, n_users=3)[0], r_min=12.8)
    assert not _check_against_reference(p_inf, (0, 1, 2))


@pytest.mark.slow
def test_fast_agrees_with_reference_more():
    verdicts = []
    for i, p in enumerate(make_slot_problems(6, 21, n_users=3)):
        p = dataclasses.replace(p, r_min=[5.0, 12.5, 13.5][i % 3])
        verdicts.append(_check_against_reference(p, (0, 1, 2)))
    assert any(verdicts)


@pytest.mark.slow
def test_clarabel_and_scs_agree_on_20_slot_problems():
    """The same feasibility verdict from both solvers (fast path, K=3 user sets).

    Every verdict SCS reaches must match Clarabel's.  Measured: SCS stops
    at max_iters, unconverged, on 7 of these 20 problems (recorded as ``solver_failed``,
    which the scheduler turns into an AN-only slot); it must still decide most of them.
    """
    probs = make_slot_problems(20, 8, n_users=3)
    verdicts, failed = [], 0
    for i, p in enumerate(probs):
        p = dataclasses.replace(p, r_min=[5.0, 12.0][i % 2])
        users = (0, 1, 2)
        rc = fast.solve_feasibility_fast(p, users, solver="clarabel")
        rs = fast.solve_feasibility_fast(p, users, solver="scs")
        assert not rc.solver_failed
        verdicts.append(rc.feasible)
        if rs.solver_failed:
            failed += 1
            continue
        assert rc.feasible == rs.feasible, (i, rc.info.get("margin"), rs.info.get("margin"))
    assert any(verdicts) and not all(verdicts)
    assert failed < len(probs) / 2


def test_residual_check_detects_violations():
    p = make_slot_problems(1, 3, n_users=2)[0]
    r = fast.solve_feasibility_fast(p, (0, 1), witness=False)
    assert r.feasible
    ok = sdr_residuals(p, (0, 1), r.W_users, r.W_e)
    assert ok["max"] <= VERIFY_TOL
    bad = sdr_residuals(p, (0, 1), r.W_users * 1.5, r.W_e * 0.2)
    assert bad["c1"] > 0 or bad["c3"].max() > 0 or bad["c4"] > 0


def test_precheck_is_sound():
    """When a cheap necessary condition fires, the SDP agrees that the set is infeasible."""
    base = make_slot_problems(2, 9, n_users=3)
    cases = [dataclasses.replace(base[0], mse_max=1e-3),        # C4 unreachable
             dataclasses.replace(base[1], sigma_k2=base[1].sigma_k2 * 1e6)]  # power bound
    for p in cases:
        assert fast.quick_infeasible(p, (0, 1, 2)) is not None
        r = fast.solve_feasibility_fast(p, (0, 1, 2), precheck=False)
        assert not r.feasible


class PanicException(BaseException):
    """Stand-in for ``pyo3_runtime.PanicException`` (a BaseException, not an Exception)."""


def test_solver_panic_is_a_solver_failure(monkeypatch):
    """Clarabel's Rust panics (e.g. "SVD error") end as solver_failed, in both models."""
    import clarabel

    import isjc_cosim.isjc.allocation.reference as ref
    from isjc_cosim.isjc.allocation.allocator import allocate

    p = make_slot_problems(1, 4, n_users=3, array=(2, 2))[0]

    def panic(*a, **k):
        raise PanicException("SVD error")
    monkeypatch.setattr(ref, "_solve", panic)
    r = ref.solve_feasibility_reference(p, (0, 1, 2))
    assert r.solver_failed and not r.feasible and "panic" in r.info["phase_one_status"]
    assert allocate(p, method="reference").status == "solver_failed"

    class PanickingSolver:
        def __init__(self, *a, **k):
            pass

        def set_termination_callback(self, f):
            pass

        def solve(self):
            raise PanicException("SVD error")
    monkeypatch.setattr(clarabel, "DefaultSolver", PanickingSolver)
    rf = fast.solve_feasibility_fast(p, (0, 1, 2), precheck=False)
    assert rf.solver_failed and not rf.feasible and "panic" in rf.status
    assert allocate(p).status == "solver_failed"
    # anything else deriving from BaseException still propagates
    monkeypatch.setattr(ref, "_solve", lambda *a, **k: (_ for _ in ()).throw(KeyboardInterrupt()))
    with pytest.raises(KeyboardInterrupt):
        ref.solve_feasibility_reference(p, (0, 1, 2))


def test_matrix_from_params_matches_the_basis_sum():
    """The index fill used on the solver output equals X = sum_p x_p E_p."""
    rng = np.random.default_rng(3)
    for field in ("real", "complex"):
        for r in (1, 4, 11):
            E = conic._sym_basis(r, field)
            x = rng.standard_normal((3, E.shape[0]))
            np.testing.assert_array_equal(conic.matrix_from_params(x, r, field),
                                          np.tensordot(x, E, axes=(1, 0)))
            np.testing.assert_array_equal(conic.matrix_from_params(x[0], r, field),
                                          np.tensordot(x[0], E, axes=(0, 0)))


def _clarabel_optimum(cd):
    import clarabel
    import scipy.sparse as sp

    st = clarabel.DefaultSettings()
    st.verbose = False
    cones = [clarabel.NonnegativeConeT(cd.n_lin)] + [clarabel.PSDTriangleConeT(n)
                                                       for n in cd.psd_dims]
    P = sp.csc_matrix((cd.A.shape[1], cd.A.shape[1]))
    sol = clarabel.DefaultSolver(P, cd.q, cd.A, cd.b, cones, st).solve()
    assert str(sol.status) == "Solved"
    return float(np.asarray(sol.x)[cd.margin_index]), np.asarray(sol.z)


def test_margin_dual_bound_is_weak_duality_and_tight():
    """The early-stop certificate never exceeds -t* (any dual point) and reaches it at the
    dual optimum (strong duality), for feasible and infeasible sets alike."""
    rng = np.random.default_rng(5)
    for i, p in enumerate(make_slot_problems(4, 12, n_users=4)):
        p = dataclasses.replace(p, r_min=[5.0, 12.5][i % 2])
        cd = conic.build_conic(p, (0, 1, 2, 3))
        t_opt, z = _clarabel_optimum(cd)
        lb = conic.margin_dual_bound(cd, z, p, t_floor=-1.0)
        assert lb <= -t_opt + 1e-7
        assert lb >= -t_opt - 1e-5
        for _ in range(5):                                    # arbitrary (non-optimal) duals
            zz = z * rng.uniform(0.5, 1.5, z.size) + 0.01 * rng.standard_normal(z.size)
            assert conic.margin_dual_bound(cd, zz, p, t_floor=-1.0) <= -t_opt + 1e-7


def test_early_infeasibility_stop_keeps_the_verdict():
    """early_stop (default) returns the full solve's verdict; infeasible ones certified."""
    certified = 0
    for i, p in enumerate(make_slot_problems(6, 13, n_users=4)):
        p = dataclasses.replace(p, r_min=[6.0, 12.0, 13.0][i % 3])
        users = (0, 1, 2, 3)
        full = fast.solve_feasibility_fast(p, users, early_stop=False, precheck=False,
                                           objective="margin", screen=False)
        early = fast.solve_feasibility_fast(p, users, precheck=False, objective="margin",
                                            screen=False)
        assert not full.solver_failed and not early.solver_failed
        assert early.feasible == full.feasible, (i, full.info.get("margin"))
        if early.info.get("certified_infeasible"):
            certified += 1
            assert full.info["margin"] < 0
            assert early.info["iterations"] < full.info["iterations"]
        if full.feasible:
            np.testing.assert_allclose(early.W_e, full.W_e)
    assert certified >= 1


def test_nominal_c3_is_a_relaxation_of_the_robust_lmi():
    """C3 at h_be_hat only (robust=False) can only raise the optimal margin; all-robust is
    the default model; one robust user sits in between."""
    tight = {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10}
    for p in make_slot_problems(3, 17, n_users=4):
        users = (0, 1, 2, 3)
        margins = []
        for robust in ([False] * 4, [True, False, False, False], None):
            cd = conic.build_conic(p, users, robust=robust)
            out = solvers.run_clarabel(cd, tight)
            assert out.verdict == "feasible", out.status
            margins.append(float(out.x[cd.margin_index]))
        ref = conic.build_conic(p, users)
        x = solvers.run_clarabel(ref, tight).x
        assert margins[2] == pytest.approx(float(x[ref.margin_index]), abs=1e-9)
        tol = 1e-8 * (1.0 + abs(margins[2]))         # solved to a gap of 1e-10
        assert margins[0] >= margins[1] - tol and margins[1] >= margins[2] - tol


def test_feasibility_dual_bound_is_weak_duality():
    """On a feasible set no dual point, optimal or perturbed, gives a bound above 0; on an
    infeasible one the stopped feasibility solve's dual proves it (bound > 0)."""
    rng = np.random.default_rng(3)
    p = make_slot_problems(2, 13, n_users=4)[1]      # feasible (margin form: t* = 0.15)
    users = (0, 1, 2, 3)
    cd = conic.build_conic(p, users, objective="none")
    assert solvers.run_clarabel(cd, None).verdict == "feasible"
    for _ in range(20):
        z = np.abs(rng.standard_normal(cd.A.shape[0]))
        assert conic.feasibility_dual_bound(cd, z, p) <= 1e-12
    hard = dataclasses.replace(p, r_min=12.6)                 # t* = -0.03
    full = fast.solve_feasibility_fast(hard, users, objective="margin", screen=False,
                                       early_stop=False, precheck=False)
    assert not full.feasible and full.info["margin"] < 0
    cdh = conic.build_conic(hard, users, objective="none")
    out = solvers.run_clarabel(
        cdh, None, lambda z: conic.feasibility_dual_bound(cdh, z, hard) > 0.0,
        stop=solvers.FeasibilityStop(), resolve=False)
    assert out.status == "DualCertificate" and out.verdict == "infeasible"


def test_default_pipeline_keeps_the_margin_verdict():
    """Screen + feasibility form + margin fallback (the default) decides as the margin
    form solved to the end, on feasible and infeasible sets; feasible W's are PSD and
    meet the tightened C1."""
    stages = set()
    for i, p in enumerate(make_slot_problems(9, 21, n_users=4)):
        p = dataclasses.replace(p, r_min=[4.0, 9.0, 12.5][i % 3])
        users = (0, 1, 2, 3)
        full = fast.solve_feasibility_fast(p, users, objective="margin", screen=False,
                                           early_stop=False, precheck=False)
        auto = fast.solve_feasibility_fast(p, users, precheck=False, witness=False)
        wit = fast.solve_feasibility_fast(p, users, precheck=False)
        assert not full.solver_failed and not auto.solver_failed and not wit.solver_failed
        assert auto.feasible == full.feasible, (i, full.info.get("margin"), auto.info["stage"])
        assert wit.feasible == full.feasible, (i, full.info.get("margin"), wit.info["stage"])
        stages.add(auto.info["stage"])
        stages.add(wit.info["stage"])
        if auto.feasible:
            assert auto.info["stage"] in ("feasibility", "margin")
            res = sdr_residuals(p, users, auto.W_users, auto.W_e)
            assert res["max"] <= 1e-6
        else:
            assert auto.n_solves >= 1 and wit.n_solves >= 1
        if wit.info["stage"] == "witness":
            assert wit.n_solves == 0 and verify_allocation(p, users, wit.w_users, wit.w_e).ok
    assert {"feasibility", "witness"} <= stages
