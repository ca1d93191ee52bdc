"""The tri-state LMI check at the solver level: what each solver outcome becomes, against cvxpy's own solve."""

import warnings
from types import SimpleNamespace

import numpy as np
import pytest

from designer import chapter4, delay_lmis, lmi
from designer import cvx as cp
from designer.lmi import SOLVER, SOLVER_OPTIONS, Verdict

GKC_A0 = np.array([[-2.0, 0.0], [0.0, -0.9]])
GKC_A1 = np.array([[-1.0, 0.0], [-1.0, -1.0]])


@pytest.mark.parametrize("method,n_parts", [("discretized", 1), ("discretized", 2), ("implicit", 1), ("descriptor", 1)])
def test_the_direct_solve_is_cvxpys_solve_to_the_bit(method, n_parts):
    test = delay_lmis.build(method, GKC_A0, [GKC_A1], n_parts)
    for tau in (0.5, 3.0, 6.1, 8.0):
        res = test.check(tau)
        test.system.set_cvxpy_values()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            test.system.problem.solve(solver=SOLVER, warm_start=False, **SOLVER_OPTIONS)  # a fresh Clarabel
        t = float(test.system._t.value)
        by_cvxpy = t > 0 and all(np.linalg.eigvalsh(0.5 * (f.value + f.value.T))[0] > 1e-9
                                 for f in test.system._positive)
        assert res.margin == t and (res.verdict is Verdict.FEASIBLE) == by_cvxpy, (tau, res, t)


@pytest.mark.parametrize("method,n_parts", [("discretized", 1), ("discretized", 3), ("implicit", 1), ("descriptor", 1)])
def test_the_compiled_data_is_cvxpys_problem_data_to_the_bit(method, n_parts):
    """After the first check the data come from the compiled affine map, not from cvxpy: the
    same c, A (values and CSC structure) and b at new parameter values."""
    import scipy.sparse as sp

    rng = np.random.default_rng(3)
    test = delay_lmis.build(method, GKC_A0, [GKC_A1], n_parts)
    test.check(1.0)  # compiles through cvxpy
    for _ in range(4):
        if method == "discretized":
            test.set_system(rng.normal(size=(2, 2)), [rng.normal(size=(2, 2))])
        test._set_tau(float(rng.uniform(0.05, 5.0)))
        mine = test.system.problem_data()
        test.system.set_cvxpy_values()
        ref, _, _ = test.system.problem.get_problem_data(SOLVER)
        a, a_ref = mine["A"], sp.csc_array(ref["A"])
        assert a.shape == a_ref.shape
        for got, want in ((a.indptr, a_ref.indptr), (a.indices, a_ref.indices), (a.data, a_ref.data),
                          (mine["b"], ref["b"]), (mine["c"], ref["c"])):
            assert np.array_equal(got, want)


def test_unsvec_reads_clarabels_triangle():
    m = np.arange(16.0).reshape(4, 4)
    m = m + m.T
    v = [m[i, j] * (1.0 if i == j else np.sqrt(2.0)) for j in range(4) for i in range(j + 1)]  # column by column
    np.testing.assert_allclose(lmi.unsvec(np.array(v), 4), m)


def _fake(monkeypatch, status: str, tamper=None, error: Exception | None = None):
    real = lmi._clarabel

    def fake(data):
        if error is not None:
            raise error
        sol = real(data)
        x = np.array(sol.x)
        if tamper is not None:
            x = tamper(x, data)
        return SimpleNamespace(status=status, x=x)
    monkeypatch.setattr(lmi, "_clarabel", fake)


def test_an_inaccurate_status_with_a_verified_point_is_feasible(monkeypatch):
    test = delay_lmis.build("discretized", GKC_A0, [GKC_A1], 1)
    _fake(monkeypatch, "AlmostSolved")  # Clarabel's "optimal_inaccurate"
    res = test.check(3.0)
    assert res.verdict is Verdict.FEASIBLE and res.status == cp.OPTIMAL_INACCURATE


def test_a_returned_point_that_fails_the_eigenvalue_check_is_unknown(monkeypatch):
    test = delay_lmis.build("discretized", GKC_A0, [GKC_A1], 1)

    def spoil(x, data):  # keep t > 0 but move the decision variables: some F_k(x) is no longer definite
        t_col = int(np.flatnonzero(data["c"])[0])
        y = -x.copy()
        y[t_col] = x[t_col]
        return y
    _fake(monkeypatch, "Solved", tamper=spoil)
    res = test.check(3.0)
    assert res.margin > 0 and res.verdict is Verdict.UNKNOWN and res.status == cp.OPTIMAL


@pytest.mark.parametrize("error", [cp.error.SolverError("breakdown"), RuntimeError("clarabel panicked")])
def test_a_solver_error_is_unknown(monkeypatch, error):
    test = delay_lmis.build("discretized", GKC_A0, [GKC_A1], 1)
    _fake(monkeypatch, "Solved", error=error)
    res = test.check(3.0)
    assert res.verdict is Verdict.UNKNOWN and res.margin is None and "solver error" in res.status


def test_chapter_4_asks_scs_when_clarabel_gives_no_verified_point(monkeypatch):
    """Theorem 4.3.2 on a pair of double integrators: with Clarabel made to fail, SCS's solution is
    taken, the status names both, and the bound is Clarabel's own to SCS's accuracy."""
    from designer import graphs

    a, b, h = np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]]), np.array([[1.0, 1.0]])
    eig = graphs.spectrum(graphs.laplacian("path", 2)).values
    clarabel = chapter4.delay_dependent_fixed(a, b, h, np.eye(2), np.eye(1), eig, 2, tau=0.1)
    real_solve = cp.Problem.solve
    used = []

    def solve(self, *args, solver=None, **kw):
        used.append(solver)
        if solver == SOLVER:
            raise cp.error.SolverError("Clarabel made to fail")
        return real_solve(self, *args, solver=solver, **kw)
    monkeypatch.setattr(cp.Problem, "solve", solve)
    gain = chapter4.delay_dependent_fixed(a, b, h, np.eye(2), np.eye(1), eig, 2, tau=0.1)
    assert used[:2] == [SOLVER, "SCS"] and gain.status == "clarabel: solver_error; scs: optimal"
    assert gain.cost_bound == pytest.approx(clarabel.cost_bound, rel=1e-4)
    assert np.all(np.linalg.eigvals(a - b @ gain.K).real < 0)  # a stabilising gain, from SCS
