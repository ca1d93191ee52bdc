import numpy as np
import pytest

from designer import delay_lmis
from designer.bisection import bisect
from designer.characteristic import delay_margin
from designer.lmi import Verdict

GKC_A0 = np.array([[-2.0, 0.0], [0.0, -0.9]])
GKC_A1 = np.array([[-1.0, 0.0], [-1.0, -1.0]])


def largest(method, a0, a1, hi, n_parts=1, tol=1e-4):
    lmi = delay_lmis.build(method, a0, [a1], n_parts)
    return bisect(lambda t: (lmi.check(t), ""), 1e-3, hi, tol).tau


@pytest.mark.parametrize("n_parts,expected", [(1, 6.0593), (2, 6.1655)])
def test_discretized_reproduces_gu_kharitonov_chen(n_parts, expected):
    # docs/readings.md#c5-sign, the book's check: r_max 6.0593 / 6.1655 / 6.1712 for n_p = 1 / 2 / 3, analytic 6.17258.
    # With the printed "+" in (B.44) the test would certify beyond the analytic limit.
    exact = delay_margin(GKC_A0, GKC_A1).tau
    tau = largest("discretized", GKC_A0, GKC_A1, exact, n_parts)
    assert tau == pytest.approx(expected, abs=2e-4)
    assert tau < exact


@pytest.mark.parametrize("method", ["implicit", "descriptor"])
def test_other_methods_are_below_the_analytic_limit(method):
    exact = delay_margin(GKC_A0, GKC_A1).tau
    tau = largest(method, GKC_A0, GKC_A1, exact)
    assert 0 < tau < exact


def test_scalar_delayed_integrator_bounds_below_pi_over_2():
    a0, a1 = np.zeros((1, 1)), -np.ones((1, 1))
    # a0 = 0 is only marginally stable; the LMIs must still certify some tau and stay below pi/2
    for method in delay_lmis.METHODS:
        tau = largest(method, a0 - 1e-9, a1, np.pi / 2)
        assert tau is not None and tau < np.pi / 2


def test_feasibility_is_certified_by_eigenvalues():
    lmi = delay_lmis.discretized(GKC_A0, [GKC_A1], 1)
    ok = lmi.check(3.0)
    assert ok.verdict is Verdict.FEASIBLE and ok.margin > 0
    bad = lmi.check(6.5)  # beyond the analytic limit 6.17258
    assert bad.verdict is not Verdict.FEASIBLE


def test_vertices_share_variables():
    # the vertex LMI at {A1, 2 A1} certifies both, so it is at most the harder one's bound
    exact = min(delay_margin(GKC_A0, GKC_A1).tau, delay_margin(GKC_A0, 2 * GKC_A1).tau)
    lmi = delay_lmis.implicit(GKC_A0, [GKC_A1, 2 * GKC_A1])
    both = bisect(lambda t: (lmi.check(t), ""), 1e-3, exact, 1e-4).tau
    single = largest("implicit", GKC_A0, 2 * GKC_A1, exact)
    assert both <= single + 1e-4


@pytest.mark.parametrize("method", ["implicit", "discretized", "descriptor"])
def test_no_certificate_at_or_beyond_the_exact_margin_checked_directly(method):
    # The bisections above stop at the exact margin, so "bound < exact" holds by construction there.
    # Here each LMI is solved on its own at delays past the margin: a certificate there is unsound.
    exact = delay_margin(GKC_A0, GKC_A1).tau
    lmi = delay_lmis.build(method, GKC_A0, [GKC_A1], 1)
    for factor in (1.0005, 1.05, 1.5, 3.0):
        assert lmi.check(factor * exact).verdict is not Verdict.FEASIBLE, factor


@pytest.mark.parametrize("n_parts,published", [(1, 6.0593), (2, 6.1655)])
def test_the_published_bound_is_where_feasibility_ends(n_parts, published):
    # Gu, Kharitonov & Chen's r_max, checked at delays on either side without a bisection
    lmi = delay_lmis.build("discretized", GKC_A0, [GKC_A1], n_parts)
    assert lmi.check(published - 2e-3).verdict is Verdict.FEASIBLE
    assert lmi.check(published + 2e-3).verdict is not Verdict.FEASIBLE
