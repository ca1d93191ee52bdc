import pytest

from designer.bisection import HiEndFeasible, bisect
from designer.lmi import LmiCheck, Verdict


def fake(boundary, unknown_band=0.0):
    """A feasibility oracle: feasible below ``boundary``, unknown just above, infeasible beyond."""

    def check(tau):
        if tau < boundary:
            v = Verdict.FEASIBLE
        elif tau < boundary + unknown_band:
            v = Verdict.UNKNOWN
        else:
            v = Verdict.INFEASIBLE
        return LmiCheck(v, None, "optimal", 0.0), ""

    return check


def test_bisection_converges_to_tolerance():
    res = bisect(fake(0.2), 1e-3, 1.0, 1e-6)
    assert 0.2 - 1e-6 <= res.tau < 0.2
    assert res.upper - res.tau <= 1e-6
    assert all(s.verdict is Verdict.FEASIBLE for s in res.steps if s.tau <= res.tau)


def test_unknown_is_never_reported_as_a_bound():
    res = bisect(fake(0.2, unknown_band=0.05), 1e-3, 1.0, 1e-6)
    assert res.tau < 0.2  # the unknown band [0.2, 0.25) never raised the bound
    assert res.upper_verdict in (Verdict.UNKNOWN, Verdict.INFEASIBLE)


def test_not_certified_at_lo():
    res = bisect(fake(0.0), 1e-3, 1.0, 1e-6)
    assert res.tau is None and "not certified" in res.note


def test_feasible_hi_end_raises():
    with pytest.raises(HiEndFeasible):
        bisect(fake(2.0), 1e-3, 1.0, 1e-6)
