"""Bisection for the largest certified delay (Table 3.1), with tri-state verdicts.

The interval [lo, hi] always has a proven-feasible lo. A step that is not proven feasible
moves hi down; only a proven-feasible step moves lo up, so an "unknown" can never become the bound.
The loop stops when hi - lo <= tol. Feasibility is assumed monotone in tau (docs/readings.md#g-monotone); the log of
every step (tau, verdict, solver status, seconds, detail) is kept so that a violation can be seen.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable

from designer.lmi import LmiCheck, Verdict


@dataclass(frozen=True)
class Step:
    tau: float
    verdict: Verdict
    status: str
    seconds: float
    detail: str = ""

    def as_dict(self) -> dict:
        return {"tau": self.tau, "verdict": self.verdict.value, "status": self.status,
                "seconds": round(self.seconds, 6), "detail": self.detail}


@dataclass(frozen=True)
class DelayBound:
    """Result of one bisection: ``tau`` is the largest delay proven feasible, or None."""

    tau: float | None
    upper: float  # smallest delay tested and not proven feasible
    upper_verdict: Verdict
    tol: float
    steps: tuple[Step, ...]
    seconds: float
    note: str = ""

    def __float__(self) -> float:
        return math.nan if self.tau is None else float(self.tau)

    def as_dict(self) -> dict:
        return {"tau": self.tau, "upper": self.upper, "upper_verdict": self.upper_verdict.value,
                "tol": self.tol, "seconds": round(self.seconds, 4), "note": self.note,
                "steps": [s.as_dict() for s in self.steps]}


Check = Callable[[float], tuple[LmiCheck, str]]


class HiEndFeasible(RuntimeError):
    """The test certified the upper end of the search interval (for a sound test: a bug, if hi is
    the exact margin)."""


def bisect(check: Check, lo: float, hi: float, tol: float,
           on_step: Callable[[Step], None] | None = None) -> DelayBound:
    """Largest tau in [lo, hi] with a FEASIBLE verdict, to within ``tol`` (absolute, seconds)."""
    if not 0 < lo < hi:
        raise ValueError(f"bisection needs 0 < lo < hi, got [{lo}, {hi}]")
    start = time.perf_counter()
    steps: list[Step] = []

    def run(tau: float) -> Verdict:
        res, detail = check(tau)
        step = Step(tau, res.verdict, res.status, res.seconds, detail)
        steps.append(step)
        if on_step is not None:
            on_step(step)
        return res.verdict

    def done(tau: float | None, upper: float, verdict: Verdict, note: str = "") -> DelayBound:
        return DelayBound(tau, upper, verdict, tol, tuple(steps), time.perf_counter() - start, note)

    v_lo = run(lo)
    if v_lo is not Verdict.FEASIBLE:
        return done(None, lo, v_lo, f"not certified even at tau = {lo:g} s")
    v_hi = run(hi)
    if v_hi is Verdict.FEASIBLE:
        raise HiEndFeasible(f"certified at the upper end tau = {hi:g} s")
    upper_verdict = v_hi
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        v = run(mid)
        if v is Verdict.FEASIBLE:
            lo = mid
        else:
            hi, upper_verdict = mid, v
    return done(lo, hi, upper_verdict)
